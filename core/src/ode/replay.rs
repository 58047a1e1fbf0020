//! The run's step sequence taken again: at other inputs with the steps
//! frozen ([`replay`], the discrete map the derivative passes
//! differentiate, for checking them by finite differences), and the last
//! step recomputed from a checkpoint ([`last_step`]).

use super::checkpoints::replayable;
use super::dense::dense;
use super::events::{self, Event, StepCurve};
use super::explicit::{Primal, dispatch, stages};
use super::implicit;
use super::options::Stats;
use super::problem::Problem;
use super::solution::Solution;
use super::tableau::Tableau;
use super::validate::check_params;
use super::{Rhs, combine, first_non_finite};
use crate::error::Error;

/// Re-runs the step sequence of `sol` (its exact step sizes, no error
/// control) from `x0` with parameters `p`: the discrete map whose exact
/// derivatives the forward and reverse passes compute, for checking them by
/// finite differences with frozen steps ([`Run::replay`](super::Run::replay)).
/// The nodes at the model's breakpoints move with `p` (the steps on either
/// side change size), all others stay; each event of `sol.events` is
/// located again on its step's replayed interpolant, as `(t*, x*)`, and
/// with a terminal event the final state is its `x*`. Needs the full step
/// record (a run without `max_checkpoints`).
#[allow(clippy::type_complexity)]
pub(crate) fn replay<M: Rhs<N>, const N: usize>(
    pr: &Problem<'_, M, N>,
    sol: &Solution<N>,
    x0: [f64; N],
    p: &M::P,
) -> Result<([f64; N], Vec<[f64; N]>, Vec<(f64, [f64; N])>), Error> {
    let (m, events) = (pr.model, &pr.events[..]);
    fn go<M: Rhs<N>, const N: usize, const S: usize>(
        m: &M,
        tab: &Tableau<S>,
        sol: &Solution<N>,
        x0: [f64; N],
        p: &M::P,
        events: &[Event<'_, N, M::P>],
    ) -> Result<([f64; N], Vec<[f64; N]>, Vec<(f64, [f64; N])>), Error> {
        let list = m.breakpoints(p);
        if list.len() != sol.breaks.len || list.iter().any(|v| !v.is_finite()) {
            return Err(Error::InvalidArgument(format!(
                "at these parameters the model gives {} breakpoints, the run had {} (or one is \
                 not finite): replay at parameters with as many breakpoints",
                list.len(),
                sol.breaks.len
            )));
        }
        let node = |t: f64| match sol.breaks.at(t) {
            Some(j) => (list[sol.breaks.index[j]], true),
            None => (t, false),
        };
        let mut x = x0;
        let mut evals = 0;
        // Outputs at t0 come first: the initial state.
        let mut outs: Vec<[f64; N]> = (sol.output_steps.iter())
            .take_while(|at| at.is_none())
            .map(|_| x0)
            .collect();
        let mut hits = Vec::with_capacity(sol.events.len());
        for (n, &h0) in sol.h.iter().enumerate() {
            let ((t, moved_t), (tn, moved_tn)) = (node(sol.t[n]), node(sol.t[n + 1]));
            let moved = moved_t || moved_tn;
            let h = if moved { tn - t } else { h0 };
            if !(h > 0.0) {
                return Err(Error::ReplayTooFar {
                    t: sol.t[n],
                    what: "a breakpoint moves past its step",
                });
            }
            let lim = if moved_tn || sol.breaks.end == Some(tn) {
                tn.next_down()
            } else {
                f64::INFINITY
            };
            let k = if tab.gamma != 0.0 {
                let tols = (sol.opts.rtol, sol.opts.atol);
                let mut stats = Stats::default();
                implicit::stages(m, tab, t, h, lim, &x, p, None, tols, &mut stats)?
                    .map(|(k, _)| k)
                    .ok_or(Error::ReplayTooFar {
                        t: sol.t[n],
                        what: "the stage equations do not converge",
                    })?
            } else {
                stages(m, tab, t, h, lim, &x, p, None, &mut evals)
            };
            let xn = combine(&x, h, &tab.b, &k);
            while let Some(&Some((on, theta))) = sol.output_steps.get(outs.len()) {
                if on != n {
                    break;
                }
                let theta = if moved {
                    (sol.output_times[outs.len()] - t) / h
                } else {
                    theta
                };
                outs.push(dense(tab.dense, &x, &xn, &k, h, theta));
            }
            // A problem without events has no hits to locate.
            let here = sol.events.iter().filter(|e| e.step == n);
            if !events.is_empty() && here.clone().next().is_some() {
                let curve = StepCurve {
                    kind: tab.dense,
                    t,
                    h,
                    tn,
                    x: &x,
                    xn: &xn,
                    k: &k,
                };
                let found = events::find(events, &curve, p, n)?;
                for old in here {
                    let Some(new) =
                        (found.iter().filter(|f| f.event == old.event)).min_by(|a, b| {
                            (a.theta - old.theta)
                                .abs()
                                .total_cmp(&(b.theta - old.theta).abs())
                        })
                    else {
                        return Err(Error::ReplayTooFar {
                            t: sol.t[n],
                            what: "an event of the run no longer fires",
                        });
                    };
                    hits.push((new.t, new.x));
                }
            }
            x = xn;
            if let Some(c) = first_non_finite(&x) {
                return Err(Error::NotFinite {
                    what: "state",
                    t: sol.t[n + 1],
                    component: c,
                });
            }
        }
        if sol.stopped().is_some()
            && let Some(&(_, xs)) = hits.last()
        {
            x = xs;
        }
        Ok((x, outs, hits))
    }
    if !sol.pieces.is_empty() {
        // A switched run: its pieces in turn, each from the last one's end.
        let (mut x, mut outs, mut hits) = (x0, Vec::new(), Vec::new());
        for pc in &sol.pieces {
            let (xn, o, h) = replay(&pc.piece_problem(pr), pc, x, p)?;
            x = xn;
            outs.extend(o);
            hits.extend(h);
        }
        return Ok((x, outs, hits));
    }
    if sol.h.len() != sol.steps() {
        return Err(Error::InvalidOption(
            "replay needs every step size: solve the problem without max_checkpoints".into(),
        ));
    }
    check_params(p)?;
    if let Some(c) = first_non_finite(&x0) {
        return Err(Error::NotFinite {
            what: "initial state",
            t: sol.span.0,
            component: c,
        });
    }
    dispatch!(sol.method, |tab| go(m, tab, sol, x0, p, events))
}

/// The last step `(t, h, x)` of the run (`None` if it took none),
/// recomputed from the last checkpoint when the steps were not all stored.
pub(crate) fn last_step<M: Rhs<N>, const N: usize, const S: usize>(
    m: &M,
    tab: &Tableau<S>,
    sol: &Solution<N>,
    p: &M::P,
) -> Result<Option<(f64, f64, [f64; N])>, Error> {
    let Some(n) = sol.steps().checked_sub(1) else {
        return Ok(None);
    };
    if sol.cursors.is_empty() {
        return Ok(Some((sol.t[n], sol.h[n], sol.x[n])));
    }
    replayable(sol)?;
    // The last checkpoint before the last step (the very last one may sit
    // at t1 itself, where no step is left to take); step 0's always exists.
    let Some(mut cur) = sol.cursors.iter().rev().find(|c| c.n <= n).copied() else {
        return Err(Error::ReplayMismatch { t: sol.span.0 });
    };
    let mut stats = Stats::default();
    let mut primal = Primal::new(m, tab, p, &sol.opts);
    loop {
        let st = cur.step(
            tab,
            sol.target,
            &sol.breaks,
            &sol.opts,
            &mut primal,
            &mut stats,
        )?;
        if cur.n > n {
            if (cur.t, cur.x) != sol.last_node() {
                return Err(Error::ReplayMismatch { t: cur.t });
            }
            return Ok(Some((st.t, st.h, st.x)));
        }
        if cur.t >= sol.span.1 {
            return Err(Error::ReplayMismatch { t: cur.t });
        }
    }
}
