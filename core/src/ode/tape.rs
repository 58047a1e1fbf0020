//! The run and its adjoint in one call, keeping each stage's pullback from
//! the forward pass ([`adjoint_run`], [`Problem::solve_adjoint`](super::Problem::solve_adjoint)).
//!
//! A run's own reverse pass ([`Run::adjoint`](super::Run::adjoint)) stores a
//! state per step and re-runs each stage's forward sweep to get its
//! pullback. Here the forward pass evaluates every stage through its
//! pullback (whose primal output equals `f`'s bit for bit, so the steps are
//! the plain run's) and keeps the closures of the accepted steps, so the
//! reverse pass runs only the reverse sweeps. The closures are the model's
//! own generated type, stored unboxed. A budget decides: a run whose tape
//! would pass [`Options::max_tape_bytes`] drops it and recomputes, as
//! the plain reverse pass does.
//!
//! FSAL: Dopri5's first stage is the last stage of the step before, so its
//! cotangent is carried to that step and added to its last stage's (one
//! call of that closure for both uses); the first step's first stage, from
//! the controller's start, is pulled back afresh.

use super::adjoint::{Gradient, StageBack, finite_gradient};
use super::adjoint::{adjoint_events, adjoint_piece};
use super::audit::Parts;
use super::breaks::StepAt;
use super::cursor::{Accepted, Stepper};
use super::engine::{Failed, run};
use super::explicit::{Primal, dispatch, stage_time};
use super::options::{Method, Stats};
use super::problem::Problem;
use super::solution::Solution;
use super::tableau::Tableau;
use super::{RhsVjp, combine, first_non_finite};
use crate::Tangent;
use crate::error::Error;

/// One accepted step's record: its stages, their pullbacks (the first
/// stage's is `None` when it was the previous step's last), and where it
/// sits among the breakpoints.
struct Taped<O, const N: usize, const S: usize> {
    pbs: [Option<O>; S],
    k: [[f64; N]; S],
    at: StepAt,
}

struct Taping<'a, M: RhsVjp<N>, O, F, const N: usize, const S: usize> {
    m: &'a M,
    tab: &'a Tableau<S>,
    p: &'a M::P,
    pull: F,
    trial: [Option<O>; S],
    trial_at: StepAt,
    tape: Vec<Taped<O, N, S>>,
    /// Past the budget: the tape is dropped and stages are plain evaluations.
    over: bool,
    per_step: usize,
    budget: usize,
}

impl<M, O, F, const N: usize, const S: usize> Stepper<N, S> for Taping<'_, M, O, F, N, S>
where
    M: RhsVjp<N>,
    F: FnMut(f64, &[f64; N]) -> ([f64; N], O),
{
    fn stages(
        &mut self,
        t: f64,
        h: f64,
        x: &[f64; N],
        k1: Option<[f64; N]>,
        at: StepAt,
        stats: &mut Stats,
    ) -> Result<Option<[[f64; N]; S]>, Error> {
        let mut k = [[0.0; N]; S];
        self.trial = [const { None }; S];
        self.trial_at = at;
        for i in 0..S {
            if i == 0
                && let Some(k1) = k1
            {
                k[0] = k1;
                continue;
            }
            let xi = combine(x, h, &self.tab.a[i][..i], &k[..i]);
            let ti = stage_time(t, self.tab.c[i], h, at.lim);
            stats.rhs_evals += 1;
            if self.over {
                k[i] = self.m.eval(ti, &xi, self.p);
                continue;
            }
            let (ki, pb) = (self.pull)(ti, &xi);
            k[i] = ki;
            self.trial[i] = Some(pb);
        }
        Ok(Some(k))
    }

    fn probe(
        &mut self,
        step: (f64, f64, &[f64; N]),
        k: &[[f64; N]; S],
        sg: (&[f64; N], &super::probe::Forcing<N>),
        ds1: Option<[f64; N]>,
        at: StepAt,
        stats: &mut Stats,
    ) -> Result<Option<[[f64; N]; S]>, Error> {
        super::probe::stages(self.m, self.tab, self.p, step, k, sg, ds1, at, None, stats)
    }

    fn accept(&mut self, st: &Accepted<N, S>) {
        if self.over {
            return;
        }
        if (self.tape.len() + 1).saturating_mul(self.per_step) > self.budget {
            self.over = true;
            self.tape = Vec::new();
            return;
        }
        self.tape.push(Taped {
            pbs: std::mem::replace(&mut self.trial, [const { None }; S]),
            k: st.k,
            at: self.trial_at,
        });
    }
}

/// Integrates like [`simulate`](super::engine::simulate) and returns the
/// run with the gradient of `L(x(t1))` (`bar = ∂L/∂x(t1)`) with respect to
/// `x0` and `p` ([`Problem::solve_adjoint`](super::Problem::solve_adjoint)):
/// the reverse pass's gradient, to round-off, at less cost: the stages'
/// pullbacks are kept from the forward pass (within
/// [`Options::max_tape_bytes`]; explicit methods without a checkpoint
/// budget — otherwise it is a run and its reverse pass).
pub(crate) fn adjoint_run<'a, M: RhsVjp<N>, const N: usize>(
    pr: &Problem<'a, M, N>,
    bar: [f64; N],
) -> Result<(Solution<N>, Gradient<N, M::P>), Error> {
    let (m, span, p, opts) = (pr.model, pr.span, &pr.p, &pr.options);
    if let Some(c) = first_non_finite(&bar) {
        return Err(Error::NotFinite {
            what: "cotangent",
            t: span.1,
            component: c,
        });
    }
    let recompute = |sol: Solution<N>| {
        let g = adjoint_events(pr, &sol, bar, &[], &[])?;
        Ok((sol, g))
    };
    let (method, watch) = super::engine::resolve(pr)?;
    if method == Method::KenCarp4 || opts.max_checkpoints.is_some() {
        return recompute(super::engine::simulate(pr)?);
    }
    dispatch!(method, |tab| {
        let pull = |t: f64, x: &[f64; N]| m.pullback(t, x, p);
        let mut st = Taping {
            m,
            tab,
            p,
            pull,
            trial: [const { None }; _],
            trial_at: StepAt::of(&Default::default(), span.0, span.1),
            tape: Vec::new(),
            over: false,
            per_step: 0,
            budget: opts.max_tape_bytes,
        };
        st.per_step =
            std::mem::size_of_val(&st.trial) + std::mem::size_of::<[[f64; N]; 1]>() * tab.a.len();
        // Watched, the first piece is taped and the rest of a switched run
        // reversed from its record.
        let solved = if watch.on {
            let mut plain = |sub: &Problem<'a, M, N>, method: Method, w, carried, k: usize| {
                if k == 0 {
                    return run(sub, tab, method, &mut st, w, carried);
                }
                dispatch!(method, |t| run(
                    sub,
                    t,
                    method,
                    &mut Primal::new(m, t, p, &sub.options),
                    w,
                    carried
                ))
            };
            super::engine::pieces(pr, (method, watch), &mut plain)
        } else {
            run(pr, tab, method, &mut st, watch, None).map_err(|e| Failed::of(e, false))
        };
        let sol = match solved {
            Ok(sol) => sol,
            // Dopri5 ran out of steps before its watch decided: KenCarp4 may not.
            Err(f) if watch.on && f.first_out_of_steps(method) => {
                let stiff = super::engine::simulate(&super::engine::stiff_fallback(pr))?;
                return recompute(stiff.with_discarded(opts.max_steps + watch.trial_steps));
            }
            Err(f) => return Err(f.error),
        };
        sol.steps_checked()?;
        if st.over {
            return recompute(sol);
        }
        let Taping { tape, mut pull, .. } = st;
        let Some((first, rest)) = sol.pieces.split_first() else {
            let g = reverse(m, tab, &sol, (p, bar, 0.0), tape, &mut pull)?;
            return Ok((sol, g));
        };
        // The later pieces first, as `Run::adjoint` takes them; the taped
        // one with their cotangent at its end.
        let mut lam = bar;
        let mut bar_p = M::P::zero();
        let mut stats = Stats::default();
        let mut later = Parts::new(<M::P as Tangent>::DIM, 0.0);
        for pc in rest.iter().rev() {
            let g = adjoint_piece(&pc.piece_problem(pr), pc, lam, later.reach)?;
            lam = g.x0;
            bar_p.accumulate(&g.p);
            stats.add(&g.stats);
            later.reach = g.parts.reach;
            later.join(&g.parts);
        }
        let mut g = reverse(m, tab, first, (p, lam, later.reach), tape, &mut pull)?;
        g.p.accumulate(&bar_p);
        g.stats.add(&stats);
        g.parts.join(&later);
        Ok((sol, g))
    })
}

/// The reverse pass over the tape (see adjoint.rs for the recurrence).
fn reverse<M, O, F, const N: usize, const S: usize>(
    m: &M,
    tab: &Tableau<S>,
    sol: &Solution<N>,
    (p, bar, reach): (&M::P, [f64; N], f64),
    mut tape: Vec<Taped<O, N, S>>,
    pull: &mut F,
) -> Result<Gradient<N, M::P>, Error>
where
    M: RhsVjp<N>,
    O: FnOnce([f64; N]) -> (f64, [f64; N], M::P),
    F: FnMut(f64, &[f64; N]) -> ([f64; N], O),
{
    let mut lam = bar;
    let mut bar_p = M::P::zero();
    let mut bar_tau = vec![0.0; sol.breaks.times.len()];
    let mut carry: Option<[f64; N]> = None;
    let mut stats = Stats::default();
    let mut parts = Parts::new(<M::P as Tangent>::DIM, reach);
    for n in (0..sol.steps()).rev() {
        let Some(Taped { mut pbs, k, at }) = tape.pop() else {
            return Err(Error::ReplayMismatch { t: sol.t[n] });
        };
        let h = sol.h[n];
        let mut bar_k = [[0.0; N]; S];
        for i in 0..S {
            for d in 0..N {
                bar_k[i][d] = h * tab.b[i] * lam[d];
            }
        }
        if let Some(c) = carry.take() {
            for d in 0..N {
                bar_k[S - 1][d] += c[d];
            }
        }
        let (mut bar_t, mut bar_h) = (0.0, 0.0);
        if at.touches() {
            for i in 0..S {
                for d in 0..N {
                    bar_h += tab.b[i] * lam[d] * k[i][d];
                }
            }
        }
        let mut lam_n = lam;
        for i in (0..S).rev() {
            let pb = match pbs[i].take() {
                Some(pb) => pb,
                // The previous step's last stage: its closure takes this
                // cotangent too.
                None if i == 0 && n > 0 => {
                    carry = Some(bar_k[0]);
                    continue;
                }
                // The first step's first stage, from the controller's start.
                None => pull(sol.t[0], &sol.x[0]).1,
            };
            let (bt, bx, bp) = pb(bar_k[i]);
            stats.vjp_evals += 1;
            bar_p.accumulate(&bp);
            let mut back = StageBack {
                lam_n: &mut lam_n,
                bar_k: &mut bar_k,
                bar_t: &mut bar_t,
                bar_h: &mut bar_h,
            };
            back.add(tab, &at, i, h, &k, bt, &bx);
        }
        lam = lam_n;
        at.close(bar_t, bar_h, &mut bar_tau);
        let ends = (&sol.x[n], &sol.final_state);
        parts.step(&lam, ends, (sol.opts.rtol, sol.opts.atol), &bar_p);
    }
    if bar_tau.iter().any(|&b| b != 0.0) {
        // Coincident breakpoints: each one's gradient, which must agree.
        sol.breaks.check_together(
            |j| bar_tau[j] != 0.0,
            |i| {
                let mut e = vec![0.0; sol.breaks.len];
                e[i] = 1.0;
                crate::flatten(&m.breakpoints_vjp(p, &e))
            },
        )?;
        let moved = m.breakpoints_vjp(p, &sol.breaks.scatter(&bar_tau));
        parts.once(&moved);
        bar_p.accumulate(&moved);
    }
    finite_gradient(&lam, &bar_p, sol.span.0)?;
    Ok(Gradient {
        x0: lam,
        p: bar_p,
        stats,
        parts,
    })
}
