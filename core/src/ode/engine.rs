//! The run: [`simulate`] resolves the method (`Method::Auto`'s choice at
//! `t0`, auto.rs) and chains the pieces of a run that switches method
//! ([`pieces`]); [`run`] walks the accepted steps of one method through a
//! pass's [`Stepper`], taking the dense outputs and the events, recording
//! the states (or checkpoints) the reverse pass needs, and, watched, ends
//! its piece where another method would take the rest for less.

use super::Rhs;
use super::auto;
use super::breaks::Breaks;
use super::cursor::{Cursor, Stepper};
use super::dense::dense;
use super::events::{self, EventHit, StepCurve};
use super::explicit::{Primal, dispatch};
use super::options::{Method, Stats};
use super::probe::Growth;
use super::probe::{Forcing, Probed};
use super::problem::Problem;
use super::solution::{Next, Solution, Switch};
use super::tableau::Tableau;
use super::validate::{check_inputs, check_params};
use crate::error::Error;

/// The probe's tangent and forcing handed from one piece to the next.
pub(crate) type Carried<const N: usize> = Option<([f64; N], Forcing<N>)>;

/// Integrates `ẋ = f(t, x, p)` over `span` from `x0` ([`Problem::solve`](super::Problem::solve)):
/// the accepted steps, the states at `outputs` (sorted times in the span,
/// from the method's dense output), the events that fired (a terminal one
/// ends the run) and the final state. `Method::Auto` takes Dopri5 or
/// KenCarp4 at `t0`, watches the run, and goes on with the other method
/// where it would take the rest for less (auto.rs).
pub(crate) fn simulate<M: Rhs<N>, const N: usize>(
    pr: &Problem<'_, M, N>,
) -> Result<Solution<N>, Error> {
    let go = |sub: &Problem<'_, M, N>, method: Method, watch: auto::Watch, carried| {
        dispatch!(method, |tab| run(
            sub,
            tab,
            method,
            &mut Primal::new(sub.model, tab, &sub.p, &sub.options),
            watch,
            carried,
        ))
    };
    let (method, watch) = resolve(pr)?;
    if !watch.on {
        return go(pr, method, watch, None);
    }
    match pieces(pr, (method, watch), |sub, method, watch, carried, _| {
        go(sub, method, watch, carried)
    }) {
        Ok(sol) => Ok(sol),
        // A watched Dopri5 run that ran out of steps before its watch
        // decided: KenCarp4 may not.
        Err(f) if f.first_out_of_steps(method) => {
            let lost = pr.options.max_steps + watch.trial_steps;
            let stiff = stiff_fallback(pr);
            go(&stiff, Method::KenCarp4, auto::Watch::OFF, None).map(|sol| sol.with_discarded(lost))
        }
        Err(f) => Err(f.error),
    }
}

/// The run a watched Dopri5 attempt that ran out of `max_steps` hands
/// over: KenCarp4 from `t0`, with `max_steps` counted at
/// [`Options::stiff_step_weight`](super::Options::stiff_step_weight) a step.
pub(crate) fn stiff_fallback<'a, M: Rhs<N>, const N: usize>(
    pr: &Problem<'a, M, N>,
) -> Problem<'a, M, N> {
    let o = &pr.options;
    let options = super::Options {
        max_steps: weighted(o.max_steps, Method::KenCarp4, o),
        ..o.clone()
    };
    pr.clone().method(Method::KenCarp4).options(options)
}

/// What is left of a budget of `left` Dopri5 steps in steps of `method`
/// (at least one).
fn weighted(left: usize, method: Method, o: &super::Options) -> usize {
    if method == Method::KenCarp4 {
        ((left as f64 / o.stiff_step_weight) as usize).max(1)
    } else {
        left
    }
}

/// A watched run that failed, and whether in its first piece.
pub(crate) struct Failed {
    pub error: Error,
    first: bool,
}

impl Failed {
    pub(crate) fn of(error: Error, first: bool) -> Self {
        Failed { error, first }
    }

    /// The first piece, by Dopri5, ran out of `max_steps` before its watch
    /// decided (a run that switched and ran out later keeps its error).
    pub(crate) fn first_out_of_steps(&self, method: Method) -> bool {
        self.first && method == Method::Dopri5 && matches!(self.error, Error::MaxSteps { .. })
    }
}

/// The pieces of a watched run (`Method::Auto`), joined: `piece(sub,
/// method, watch, carried, k)` runs piece `k` — the problem `sub` from
/// where the last piece ended, with the outputs left — by `method`, and
/// the next one starts where it ends at a switch. Each piece's step budget
/// is what the earlier ones left of `max_steps`, a KenCarp4 step counted
/// as `Options::stiff_step_weight` of them.
pub(crate) fn pieces<'a, M: Rhs<N>, const N: usize>(
    pr: &Problem<'a, M, N>,
    (method, watch): (Method, auto::Watch),
    mut piece: impl FnMut(
        &Problem<'a, M, N>,
        Method,
        auto::Watch,
        Carried<N>,
        usize,
    ) -> Result<Solution<N>, Error>,
) -> Result<Solution<N>, Failed> {
    let (mut sub, mut method, mut watch) = (pr.clone(), method, watch);
    let mut carried = None;
    let mut done: Vec<Solution<N>> = Vec::new();
    let max_steps = pr.options.max_steps;
    let weight = |m: Method| {
        if m == Method::KenCarp4 {
            pr.options.stiff_step_weight
        } else {
            1.0
        }
    };
    sub.options.max_steps = weighted(max_steps, method, &pr.options);
    let mut tried = 0.0;
    loop {
        if done.len() + 1 >= auto::MAX_PIECES {
            watch.on = false;
        }
        let first = done.is_empty();
        let mut sol = match piece(&sub, method, watch, carried, done.len()) {
            Ok(sol) => sol,
            // The budget is the whole run's.
            Err(Error::MaxSteps { t, .. }) => {
                let error = Error::MaxSteps { max_steps, t };
                return Err(Failed { error, first });
            }
            Err(error) => return Err(Failed { error, first }),
        };
        let Some(next) = sol.switch.take() else {
            done.push(sol);
            break;
        };
        tried += (sol.stats.accepted + sol.stats.rejected) as f64 * weight(method);
        if tried >= max_steps as f64 {
            let error = Error::MaxSteps {
                max_steps,
                t: sol.span.1,
            };
            return Err(Failed {
                error,
                first: false,
            });
        }
        sub.span.0 = sol.span.1;
        sub.x0 = sol.final_state;
        sub.outputs.drain(..sol.output_times.len());
        sub.options = super::Options {
            h0: Some(next.h0),
            max_steps: weighted(max_steps - tried as usize, next.method, &pr.options),
            ..pr.options.clone()
        };
        sub.method = next.method;
        method = next.method;
        watch = auto::Watch {
            on: true,
            stable_step: next.stable_step,
            trial_steps: 0,
        };
        carried = next.probe;
        done.push(sol);
    }
    Ok(join(pr, done))
}

/// One solution of a run's pieces: their steps, states, outputs and events
/// in a row (a lone piece is the run itself), the pieces kept whole for
/// the derivative passes.
fn join<M: Rhs<N>, const N: usize>(
    pr: &Problem<'_, M, N>,
    mut pieces: Vec<Solution<N>>,
) -> Solution<N> {
    if pieces.len() == 1 {
        return pieces.remove(0);
    }
    let (first, last) = (&pieces[0], &pieces[pieces.len() - 1]);
    let mut sol = Solution {
        method: first.method,
        switches: Vec::new(),
        span: pr.span,
        t: Vec::new(),
        h: Vec::new(),
        x: Vec::new(),
        x_steps: Vec::new(),
        output_times: Vec::new(),
        outputs: Vec::new(),
        final_state: last.final_state,
        stats: Stats::default(),
        output_steps: Vec::new(),
        cursors: Vec::new(),
        opts: pr.options.clone(),
        replayable: pieces.iter().all(|pc| pc.replayable),
        breaks: first.breaks.clone(),
        events: Vec::new(),
        stop_end: last.stop_end,
        probed: (pieces.iter().map(|pc| pc.probed))
            .find(|pr| *pr != Probed::Yes)
            .unwrap_or(Probed::Yes),
        switch: None,
        target: pr.span.1,
        pieces: Vec::new(),
        stages: Vec::new(),
        probe_growth: (pieces.iter().skip(1))
            .fold(first.probe_growth, |g, pc| g.then(&pc.probe_growth)),
    };
    let mut offset = 0;
    for (k, pc) in pieces.iter().enumerate() {
        // A later piece's first node is the last one's end.
        let later = usize::from(k > 0);
        sol.t.extend(&pc.t[later.min(pc.t.len())..]);
        sol.h.extend(&pc.h);
        for (x, &n) in pc.x.iter().zip(&pc.x_steps) {
            if k == 0 || n > 0 {
                sol.x.push(*x);
                sol.x_steps.push(n + offset);
            }
        }
        sol.output_times.extend(&pc.output_times);
        sol.outputs.extend(&pc.outputs);
        (sol.output_steps).extend(
            pc.output_steps
                .iter()
                .map(|at| at.map(|(n, th)| (n + offset, th))),
        );
        (sol.events).extend(pc.events.iter().map(|e| EventHit {
            step: e.step + offset,
            ..*e
        }));
        sol.stats.add(&pc.stats);
        if k > 0 {
            sol.switches.push(Switch {
                t: pc.span.0,
                step: offset,
                to: pc.method,
            });
        }
        offset += pc.steps();
    }
    sol.pieces = pieces;
    sol
}

/// The method a run starts with and whether it is watched for a switch
/// (`Method::Auto`, auto.rs); other methods are themselves, unwatched.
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
        auto::Start::Stiff(watch) => (Method::KenCarp4, watch),
        auto::Start::Explicit { watch } => (Method::Dopri5, watch),
    })
}

/// One method's run of the problem (`method`, resolved from `Method::Auto`
/// where it asks), its stages taken by `stepper`, the probe `carried` from
/// an earlier piece (none: it starts here). Watched, it ends at the node
/// where the other method would take the rest for less, saying so in
/// `Solution::switch`.
pub(crate) fn run<M: Rhs<N>, St: Stepper<N, S>, const N: usize, const S: usize>(
    pr: &Problem<'_, M, N>,
    tab: &Tableau<S>,
    method: Method,
    stepper: &mut St,
    watch: auto::Watch,
    carried: Carried<N>,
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
    let mut cur = Cursor::start(m, tab, (t0, t1), x0, p, opts, carried, &mut stats)?;
    let mut sol = Solution {
        method,
        switches: Vec::new(),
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
        switch: None,
        target: t1,
        pieces: Vec::new(),
        stages: Vec::new(),
        probe_growth: Growth::start(&x0),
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
    // `Method::Auto`'s watch of an explicit piece, as dopri5.f counts:
    // steps at the stability limit since the streak began (six calm steps
    // in a row end it), when and at which step it began, and the step
    // count before which no trial is taken again.
    let (mut streak, mut calm, mut since, mut next_trial) = (0, 0, (t0, 0), 0);
    // The stiff method's watch: where the last look at the modes was, and
    // the steps since.
    let explicit = tab.gamma == 0.0;
    let mut back = (t0, 0);
    stats.discarded_steps += watch.trial_steps;
    while cur.t < t1 {
        let n = cur.n;
        let t_before = cur.t;
        let st = cur.step(tab, t1, &sol.breaks, opts, stepper, &mut stats)?;
        if watch.near_edge(st.h, st.h_rho) {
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
        // Watched: where the other method would take the rest for less,
        // this piece ends after the step (never on a breakpoint, whose
        // node moves with the parameters).
        let mut next = None;
        let switchable = watch.on && cur.t < t1 && sol.breaks.at(cur.t).is_none();
        if switchable
            && explicit
            && n + 1 >= next_trial
            && auto::candidate(streak, n + 1, cur.t, span)
        {
            let h = (cur.t - since.0) / (n + 1 - since.1) as f64;
            let probe = cur.probe_state();
            let tried = &mut stats.discarded_steps;
            let gain = auto::pays(m, p, (cur.t, cur.x), probe, h, t1, opts, tried);
            if auto::switch_pays::<N>(gain) {
                next = Some(Next {
                    method: Method::KenCarp4,
                    h0: gain * h,
                    stable_step: f64::INFINITY,
                    probe,
                });
            }
            next_trial = 2 * (n + 1);
        }
        // The steps about a breakpoint are short by their restart, not by
        // the stiffness: the window for a look at the modes starts after it.
        if !explicit && sol.breaks.at(cur.t).is_some() {
            back = (cur.t, 0);
        }
        if switchable && !explicit {
            back.1 += 1;
            if back.1 == auto::BACK_EVERY {
                let mean = (cur.t - back.0) / auto::BACK_EVERY as f64;
                back = (cur.t, 0);
                if let Some(stable_step) =
                    auto::back_pays(m, (cur.t, &cur.x), p, mean.max(st.h), &mut stats)
                {
                    next = Some(Next {
                        method: Method::Dopri5,
                        h0: st.h.min(0.8 * stable_step),
                        stable_step,
                        probe: cur.probe_state(),
                    });
                }
            }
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
            let mut hits = events::find(events, &curve, p, n)?;
            events::model_slopes(&mut hits, tab.dense, |t, x| {
                stats.rhs_evals += 1;
                m.eval(t, x, p)
            });
            hits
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
        if let Some((s, shift)) = cur.probe_scaled() {
            sol.probe_growth.step(s, &cur.x, shift);
        }
        if keep_stages {
            sol.stages.extend_from_slice(&st.k);
        }
        if let Some(hit) = stop {
            sol.stop_end = Some((cur.t, cur.x));
            sol.output_times.truncate(next_out);
            sol.final_state = hit.x;
            sol.stats = implicit(stats, method);
            sol.probed = cur.probed();
            return Ok(sol);
        }
        stepper.accept(&st);
        if next.is_some() {
            // The outputs after it are the next piece's.
            sol.span.1 = cur.t;
            sol.output_times.truncate(next_out);
            sol.switch = next;
            break;
        }
    }
    sol.final_state = cur.x;
    sol.stats = implicit(stats, method);
    sol.probed = cur.probed();
    Ok(sol)
}

/// `stats` with its steps counted as implicit where `method`'s are.
fn implicit(mut stats: Stats, method: Method) -> Stats {
    if method == Method::KenCarp4 {
        stats.implicit_steps = stats.accepted + stats.rejected;
    }
    stats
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
