//! The run: [`simulate`] resolves the method (`Method::Auto`'s choice,
//! auto.rs, and a stiff Dopri5 attempt handed to KenCarp4), and [`run`]
//! walks the accepted steps of one method through a pass's [`Stepper`],
//! taking the dense outputs and the events, and recording the states (or
//! checkpoints) the reverse pass needs.

use super::Rhs;
use super::auto;
use super::breaks::Breaks;
use super::cursor::{Cursor, Stepper};
use super::dense::dense;
use super::events::{self, StepCurve};
use super::explicit::{Primal, dispatch};
use super::options::{Method, Stats};
use super::probe::Probed;
use super::problem::Problem;
use super::solution::Solution;
use super::tableau::Tableau;
use super::validate::{check_inputs, check_params};
use crate::error::Error;

/// Integrates `ẋ = f(t, x, p)` over `span` from `x0` ([`Problem::solve`](super::Problem::solve)):
/// the accepted steps, the states at `outputs` (sorted times in the span,
/// from the method's dense output), the events that fired (a terminal one
/// ends the run) and the final state. `Method::Auto` starts with Dopri5
/// watched for stiffness and hands a stiff run to KenCarp4 (auto.rs).
pub(crate) fn simulate<M: Rhs<N>, const N: usize>(
    pr: &Problem<'_, M, N>,
) -> Result<Solution<N>, Error> {
    let go = |method: Method, watch: auto::Watch| {
        dispatch!(method, |tab| run(
            pr,
            tab,
            method,
            &mut Primal::new(pr.model, tab, &pr.p, &pr.options),
            watch,
        ))
    };
    let off = auto::Watch::OFF;
    match resolve(pr)? {
        (method, watch) if !watch.on => go(method, watch),
        (_, watch) => match go(Method::Dopri5, watch) {
            Ok(sol) if !sol.restart => Ok(sol),
            Ok(first) => go(Method::KenCarp4, off).map(|sol| first.discarded(sol)),
            // Dopri5 ran out of steps before its watch decided: KenCarp4
            // may not.
            Err(Error::MaxSteps { max_steps, .. }) => {
                let lost = max_steps + watch.trial_steps;
                go(Method::KenCarp4, off).map(|sol| sol.with_discarded(lost))
            }
            Err(e) => Err(e),
        },
    }
}

/// The method a run starts with and whether Dopri5 is watched for
/// stiffness (`Method::Auto`, auto.rs); other methods are themselves.
pub(crate) fn resolve<M: Rhs<N>, const N: usize>(
    pr: &Problem<'_, M, N>,
) -> Result<(Method, auto::Watch), Error> {
    if pr.method != Method::Auto {
        return Ok((pr.method, auto::Watch::OFF));
    }
    let (m, span, x0, p, opts) = (pr.model, pr.span, &pr.x0, &pr.p, &pr.options);
    // The inputs are checked before the model is evaluated on them.
    check_inputs(span, x0, opts, &[], Method::Dopri5)?;
    check_params(p)?;
    Ok(match auto::start(m, span, x0, p, opts) {
        auto::Start::Stiff(trial_steps) => (
            Method::KenCarp4,
            auto::Watch {
                trial_steps,
                ..auto::Watch::OFF
            },
        ),
        auto::Start::Explicit { watch } => (Method::Dopri5, watch),
    })
}

/// One method's run of the problem (`method`, resolved from `Method::Auto`
/// where it asks), its stages taken by `stepper`.
pub(crate) fn run<M: Rhs<N>, St: Stepper<N, S>, const N: usize, const S: usize>(
    pr: &Problem<'_, M, N>,
    tab: &Tableau<S>,
    method: Method,
    stepper: &mut St,
    watch: auto::Watch,
) -> Result<Solution<N>, Error> {
    let (m, span, x0, p, opts) = (pr.model, pr.span, pr.x0, &pr.p, &pr.options);
    let (outputs, events) = (&pr.outputs[..], &pr.events[..]);
    check_inputs(span, &x0, opts, outputs, method)?;
    if !events.is_empty() && !method.has_dense() {
        return Err(Error::InvalidOption(
            "events are located on a dense output: Method::Auto, Method::Dopri5 or Method::KenCarp4".into(),
        ));
    }
    check_params(p)?;
    let (t0, t1) = span;
    let mut stats = Stats::default();
    let breaks = Breaks::of(m, p, span)?;
    let mut cur = Cursor::start(m, tab, (t0, t1), x0, p, opts, &mut stats)?;
    let mut sol = Solution {
        method,
        span,
        t: Vec::new(),
        x: Vec::new(),
        x_steps: Vec::new(),
        h: Vec::new(),
        output_times: outputs.to_vec(),
        outputs: Vec::with_capacity(outputs.len()),
        output_steps: Vec::with_capacity(outputs.len()),
        final_state: x0,
        stats,
        cursors: Vec::new(),
        opts: opts.clone(),
        replayable: !(opts.tangent_error_control && stepper.controls_steps()),
        breaks,
        events: Vec::new(),
        stop_end: None,
        probed: Probed::Yes,
        restart: false,
        stages: Vec::new(),
    };
    record(&mut sol, &cur, None);
    let keep_stages = tab.gamma != 0.0 && opts.max_checkpoints.is_none();
    let mut next_out = 0;
    while next_out < outputs.len() && outputs[next_out] <= t0 {
        sol.outputs.push(x0);
        sol.output_steps.push(None);
        stepper.output(None);
        next_out += 1;
    }
    // `Method::Auto`'s watch, as dopri5.f counts: steps at the stability
    // limit since the streak began (six calm steps in a row end it), when
    // and at which step it began, the step count before which no trial is
    // taken again, and the steps held by stability in all.
    let (mut streak, mut calm, mut since, mut next_trial) = (0, 0, (t0, 0), 0);
    let mut held = 0;
    stats.discarded_steps += watch.trial_steps;
    while cur.t < t1 {
        let n = cur.n;
        let t_before = cur.t;
        let st = cur.step(tab, t1, &sol.breaks, opts, stepper, &mut stats)?;
        if watch.near_edge(st.h, st.h_rho) {
            held += 1;
            if streak == 0 {
                since = (t_before, n);
            }
            (streak, calm) = (streak + 1, 0);
        } else {
            calm += 1;
            if calm == 6 {
                streak = 0;
            }
        }
        if watch.on && n + 1 >= next_trial && auto::candidate(streak, n + 1, cur.t, span) {
            let h = (cur.t - since.0) / (n + 1 - since.1) as f64;
            let probe = cur.probe_state();
            let tried = &mut stats.discarded_steps;
            let gain = auto::pays(m, p, (cur.t, cur.x), probe, h, t1, opts, tried);
            if auto::restart_pays::<N>((held, n + 1 - held), gain, h, t1 - cur.t) {
                sol.restart = true;
                sol.stats = stats;
                return Ok(sol);
            }
            next_trial = 2 * (n + 1);
        }
        let hits = if events.is_empty() {
            Vec::new()
        } else {
            let curve = StepCurve {
                kind: tab.dense,
                t: st.t,
                h: st.h,
                tn: st.tn,
                x: &st.x,
                xn: &st.xn,
                k: &st.k,
            };
            events::find(events, &curve, p, n)?
        };
        let stop = hits.last().filter(|h| events[h.event].terminal).copied();
        let until = stop.map_or(cur.t, |h| h.t);
        // Dense output inside the accepted step (up to a terminal event).
        while next_out < outputs.len() && outputs[next_out] <= until {
            let theta = (outputs[next_out] - st.t) / st.h;
            sol.outputs
                .push(dense(tab.dense, &st.x, &st.xn, &st.k, st.h, theta));
            sol.output_steps.push(Some((n, theta)));
            stepper.output(Some((&st, theta)));
            next_out += 1;
        }
        for hit in &hits {
            stepper.event(&st, hit)?;
        }
        sol.events.extend(hits);
        stats.accepted += 1;
        record(&mut sol, &cur, Some(st.h));
        if keep_stages {
            sol.stages.extend_from_slice(&st.k);
        }
        if let Some(hit) = stop {
            sol.stop_end = Some((cur.t, cur.x));
            sol.output_times.truncate(next_out);
            sol.final_state = hit.x;
            sol.stats = stats;
            sol.probed = cur.probed();
            return Ok(sol);
        }
        stepper.accept(&st);
    }
    sol.final_state = cur.x;
    sol.stats = stats;
    sol.probed = cur.probed();
    Ok(sol)
}

/// Records the state after the newest accepted step (`h`: its size; `None`
/// for the initial state): everything without a budget; with one, only the
/// controller's state at multiples of a stride that doubles (dropping every
/// other checkpoint) whenever the budget would be exceeded.
fn record<const N: usize>(sol: &mut Solution<N>, cur: &Cursor<N>, h: Option<f64>) {
    let n = cur.n;
    let Some(budget) = sol.opts.max_checkpoints else {
        sol.t.push(cur.t);
        sol.h.extend(h);
        sol.x.push(cur.x);
        sol.x_steps.push(n);
        return;
    };
    let stride = if sol.x_steps.len() >= 2 {
        sol.x_steps[1] - sol.x_steps[0]
    } else {
        1
    };
    if !n.is_multiple_of(stride) {
        return;
    }
    sol.cursors.push(*cur);
    sol.x.push(cur.x);
    sol.x_steps.push(n);
    if sol.x.len() > budget {
        let stride = 2 * stride;
        sol.cursors.retain(|c| c.n.is_multiple_of(stride));
        sol.x = sol.cursors.iter().map(|c| c.x).collect();
        sol.x_steps = sol.cursors.iter().map(|c| c.n).collect();
    }
}
