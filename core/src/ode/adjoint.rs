//! The discrete adjoint: the gradient of a function of the final state,
//! chained backwards through the stages of every accepted step.
//!
//! For a step `xₙ₊₁ = xₙ + h Σ bᵢ kᵢ`, `kᵢ = f(tₙ + cᵢh, Xᵢ, p)`,
//! `Xᵢ = xₙ + h Σⱼ<ᵢ aᵢⱼ kⱼ`, and `λ = ∂L/∂xₙ₊₁`, the reverse step is
//! ```text
//! k̄ᵢ = h bᵢ λ                          (all i)
//! for i = s … 1:  (X̄ᵢ, p̄ᵢ) = kᵢ's pullback(k̄ᵢ);  k̄ⱼ += h aᵢⱼ X̄ᵢ (j < i)
//! λₙ = λ + Σᵢ X̄ᵢ,   p̄ += Σᵢ p̄ᵢ
//! ```
//! with the step sizes of the forward run (frozen). Stages that feed neither
//! the solution nor a later stage — Dopri5's FSAL stage, whose weight is 0 —
//! get no cotangent and are not recomputed; that is how FSAL is handled
//! correctly: the value is the next step's first stage, which that step
//! differentiates.
//!
//! An integral cost `Q = ∫ g(t, x, p) dt` is taken as the method's own
//! quadrature over its stages, `Q = Σₙ hₙ Σᵢ bᵢ g(tₙ + cᵢhₙ, Xᵢ)` — exactly
//! what augmenting the state with `q̇ = g` would compute, except that `q`
//! does not take part in error control (as CVODES's quadratures by
//! default). Its reverse step adds `h bᵢ ∂g/∂Xᵢ` to each stage's cotangent.
//!
//! Memory and cost: by default the forward run stores each accepted step's
//! start state, time, size and index, `(N + 3)·8` bytes per step (40 for
//! the 2-state car, as measured); the reverse pass
//! recomputes a step's stages through the generated pullbacks (one primal
//! evaluation per needed stage, storing only that step's stage closures)
//! and runs their reverse sweeps.
//!
//! With `Options::max_checkpoints = Some(b)` the forward run keeps at most
//! `b` checkpoints, thinned online (every other one dropped when full, so
//! they stay evenly spaced without knowing the step count); a checkpoint is
//! the controller's whole state (time, state, FSAL stage, next trial step),
//! `(2N + 4)·8` bytes, and nothing is stored per step. The reverse pass
//! replays each segment between checkpoints from its checkpoint — the same
//! operations on the same values, rejected trials included, so the
//! gradient is bit-for-bit the full-memory one — placing at most `b`
//! further states at a time by binomial checkpointing (Revolve: with `s`
//! free slots and at most `r` replays per step, `C(s + r, s)` steps can be
//! reversed). For `M` steps it holds at most `2b` states (the checkpoints
//! and the slots), whatever `M`, and replays each step at most `r` times,
//! the least `r` with `C(b + r, b) ≥ L` for the longest segment `L`
//! between checkpoints (`L ≤ 2M/b`: the online thinning keeps them evenly
//! spaced), with the rejected trials of the forward run, on top of the one
//! pullback pass. Measured (`cargo bench -p adrift-tests --bench memory`,
//! the seed's step steer forced to 10³…10⁶ equal steps, `b = 32`): 41 KB …
//! 42 MB without a budget, 6.9 KB with it at every step count, 1 / 2 / 3 /
//! 4 replays.

use super::audit::Parts;
use super::breaks::StepAt;
use super::checkpoints::for_each_step_rev;
use super::dense::{dense_partials, weights};
use super::events::hit_adjoint;
use super::explicit::{dispatch, stage_time};
use super::implicit;
use super::options::Stats;
use super::problem::Problem;
use super::solution::Solution;
use super::tableau::Dense;
use super::tableau::Tableau;
use super::{CostVjp, RhsVjp, combine, first_non_finite};
use crate::Tangent;
use crate::error::Error;

/// The gradient of a loss with respect to the initial state and the
/// parameters, with what the reverse pass cost.
#[derive(Clone, Debug)]
pub struct Gradient<const N: usize, P> {
    pub x0: [f64; N],
    pub p: P,
    /// `vjp_evals`: stage pullbacks of the right-hand side run;
    /// `rhs_evals` (and `rejected`): right-hand sides evaluated (and trial
    /// steps rejected) to replay the steps between checkpoints.
    pub stats: Stats,
    /// What the parameters' cotangent was made of (the audit's trigger).
    pub(crate) parts: Parts,
}

impl<const N: usize, P: crate::Tangent> Gradient<N, P> {
    /// `x0`'s cotangent, then `p`'s flattened (for the audit).
    pub(crate) fn flat(&self) -> Vec<f64> {
        let mut v = self.x0.to_vec();
        v.extend(crate::flatten(&self.p));
        v
    }

    /// How far the parameters' cotangent cancels (`Parts::gain`), `floors`
    /// the audit's (`x0`'s, then `p`'s), on a run at `rtol`.
    pub(crate) fn gain(&self, floors: &[f64], rtol: f64) -> f64 {
        let p = crate::flatten(&self.p);
        self.parts.gain(&p, floors.get(N..).unwrap_or(&[]), rtol)
    }
}

impl<const N: usize, P> Gradient<N, P> {
    /// `(x0, p)`.
    ///
    /// ```
    /// # use adrift::{differentiable, rhs};
    /// # #[differentiable]
    /// # fn decay(t: f64, x: [f64; 1], k: &f64) -> [f64; 1] {
    /// #     [-k * x[0]]
    /// # }
    /// # rhs!(Decay = decay; 1, f64);
    /// use adrift::ode::{Options, Problem, Seed};
    ///
    /// let opts = Options { rtol: 1e-10, atol: 1e-12, ..Options::default() };
    /// let run = Problem::new(&Decay, (0.0, 2.0), [1.0], 0.5).options(opts).solve().unwrap();
    /// let (bar_x0, bar_k) = run.adjoint(Seed::final_state([1.0])).unwrap().into_parts();
    /// // x(T) = x0 e^{−kT}: d/dx0 is x(T) itself (x0 = 1), d/dk is −T x(T).
    /// assert!((bar_x0[0] - run.final_state[0]).abs() < 1e-15);
    /// assert!((bar_k + 2.0 * (-1.0_f64).exp()).abs() < 1e-8);
    /// ```
    pub fn into_parts(self) -> ([f64; N], P) {
        (self.x0, self.p)
    }
}

/// The gradient of `L(x(t_end), y(τ₁), …, (t*₁, x*₁), …)` — a loss of the
/// final state, the outputs and the times and states of the events that
/// fired ([`Run::adjoint`](super::Run::adjoint)): `bar_outputs[k]` for each
/// output time and `bar_events[j] = (∂L/∂t*ⱼ, ∂L/∂x*ⱼ)` for `sol.events[j]`,
/// one each. With a terminal event, `bar` is the cotangent of the final
/// state, which is the event state. Each event enters the reverse sweep at
/// its step, as an output cotangent at `t*` plus the implicit function
/// theorem's term for `t*`'s motion ([`events`](super) module).
pub(crate) fn adjoint_events<M: RhsVjp<N>, const N: usize>(
    pr: &Problem<'_, M, N>,
    sol: &Solution<N>,
    bar: [f64; N],
    bar_outputs: &[[f64; N]],
    bar_events: &[(f64, [f64; N])],
) -> Result<Gradient<N, M::P>, Error> {
    // One cotangent per output and per event that fired, zeros spelled
    // out: an empty slice read as zeros dropped a loss's event terms
    // without a word (d t*/d p came out 0).
    if bar_outputs.len() != sol.output_times.len() {
        // A terminal event drops the outputs after it.
        let stop = match sol.stopped() {
            Some(hit) if sol.output_times.len() < pr.outputs.len() => format!(
                " (of the {} asked for: the run stopped at t = {}, before the others)",
                pr.outputs.len(),
                crate::num(hit.t)
            ),
            _ => String::new(),
        };
        return Err(Error::InvalidArgument(format!(
            "{} output cotangents for {} output times{stop}: give one per output in \
             run.outputs ([0.0; N] for an output the loss does not use), or leave the seed's \
             outputs out for a loss without output terms",
            bar_outputs.len(),
            sol.output_times.len()
        )));
    }
    if bar_events.len() != sol.events.len() {
        return Err(Error::InvalidArgument(format!(
            "{} event cotangents for {} events that fired: give one (∂L/∂t*, ∂L/∂x*) per event \
             in run.events ((0.0, [0.0; N]) for an event the loss does not use), or leave the \
             seed's events out for a loss without event terms",
            bar_events.len(),
            sol.events.len()
        )));
    }
    let no_cost = None::<&NoCost<M::P>>;
    adjoint(pr, no_cost, sol, (bar, 0.0), bar_outputs, bar_events).map(|(_, g)| g)
}

/// The gradient of a function of a piece's final state (`bar`), on a piece
/// of a switched run whose later pieces' loss's sensitivity reached `reach`
/// ([`Parts`]).
pub(crate) fn adjoint_piece<M: RhsVjp<N>, const N: usize>(
    pr: &Problem<'_, M, N>,
    sol: &Solution<N>,
    bar: [f64; N],
    reach: f64,
) -> Result<Gradient<N, M::P>, Error> {
    adjoint(pr, None::<&NoCost<M::P>>, sol, (bar, reach), &[], &[]).map(|(_, g)| g)
}

/// The integral cost `Q = ∫ g(t, x, p) dt` over the run, computed by the
/// method's quadrature on the recorded stages, and the gradient of
/// `L(x(t1)) + Q` with respect to `x0` and `p` (`bar = ∂L/∂x(t1)`; zeros
/// for `Q` alone) ([`Run::adjoint_integral`](super::Run::adjoint_integral)).
pub(crate) fn adjoint_integral<M: RhsVjp<N>, G: CostVjp<N, P = M::P>, const N: usize>(
    pr: &Problem<'_, M, N>,
    g: &G,
    sol: &Solution<N>,
    bar: [f64; N],
) -> Result<(f64, Gradient<N, M::P>), Error> {
    sol.not_stopped("adjoint_integral")?;
    let (q, grad) = adjoint(pr, Some(g), sol, (bar, 0.0), &[], &[])?;
    if !q.is_finite() {
        return Err(Error::NotFinite {
            what: "integral cost",
            t: sol.span.1,
            component: 0,
        });
    }
    Ok((q, grad))
}

/// The absent running cost.
struct NoCost<P>(std::marker::PhantomData<P>);

impl<P: Tangent, const N: usize> CostVjp<N> for NoCost<P> {
    type P = P;
    fn pullback(
        &self,
        _: f64,
        _: &[f64; N],
        _: &P,
    ) -> (f64, impl FnOnce(f64) -> (f64, [f64; N], P) + use<P, N>) {
        (0.0, |_| (0.0, [0.0; N], P::zero()))
    }
}

/// The adjoint pass: `bar` the final state's cotangent and `reach` what
/// the loss's sensitivity reached after this run's end ([`Parts`]).
fn adjoint<M: RhsVjp<N>, G: CostVjp<N, P = M::P>, const N: usize>(
    pr: &Problem<'_, M, N>,
    cost: Option<&G>,
    sol: &Solution<N>,
    (bar, reach): ([f64; N], f64),
    bar_outputs: &[[f64; N]],
    bar_events: &[(f64, [f64; N])],
) -> Result<(f64, Gradient<N, M::P>), Error> {
    if !sol.pieces.is_empty() {
        return chained(pr, cost, sol, (bar, reach), bar_outputs, bar_events);
    }
    let (p, events) = (&pr.p, &pr.events[..]);
    let (t0, t1) = sol.span;
    let bad = |what, c| Error::NotFinite {
        what,
        t: t1,
        component: c,
    };
    sol.steps_checked()?;
    if let Some(c) = first_non_finite(&bar) {
        return Err(bad("cotangent", c));
    }
    // An output's cotangent is named by its own time, not the span's end.
    for (ybar, &t) in bar_outputs.iter().zip(&sol.output_times) {
        if let Some(component) = first_non_finite(ybar) {
            return Err(Error::NotFinite {
                what: "output cotangent",
                t,
                component,
            });
        }
    }
    // The outputs' cotangents by the step they fell in (in step order), or
    // at t0: the initial state itself.
    let mut in_steps = Vec::new();
    let mut at_start = [0.0; N];
    for (at, ybar) in sol.output_steps.iter().zip(bar_outputs) {
        // An output the loss does not use costs the reverse pass nothing.
        if ybar.iter().all(|&v| v == 0.0) {
            continue;
        }
        match at {
            None => (0..N).for_each(|d| at_start[d] += ybar[d]),
            Some((n, theta)) => in_steps.push((*n, *theta, *ybar)),
        }
    }
    // An event's cotangent is named by the event's time; component 0 is
    // ∂L/∂t*'s, then ∂L/∂x*'s from 1.
    for ((bt, bx), hit) in bar_events.iter().zip(&sol.events) {
        let c = (!bt.is_finite())
            .then_some(0)
            .or_else(|| first_non_finite(bx).map(|c| c + 1));
        if let Some(component) = c {
            return Err(Error::NotFinite {
                what: "event cotangent (∂L/∂t*, then ∂L/∂x*)",
                t: hit.t,
                component,
            });
        }
    }
    // Events enter at their steps: an output cotangent at t* and the
    // implicit function theorem's term for t*'s motion. A terminal event's
    // state is the final state, so `bar` is its cotangent and nothing
    // reaches the end of its (whole) step.
    let mut lam_end = bar;
    let mut bar_p_events = M::P::zero();
    let stop = sol.stopped().map(|_| sol.events.len() - 1);
    if stop.is_some() {
        lam_end = [0.0; N];
    }
    for (j, hit) in sol.events.iter().enumerate() {
        let (bt, mut bx) = bar_events.get(j).copied().unwrap_or((0.0, [0.0; N]));
        if stop == Some(j) {
            (0..N).for_each(|d| bx[d] += bar[d]);
        }
        if bt == 0.0 && bx.iter().all(|&v| v == 0.0) {
            continue;
        }
        let (gp, ybar) = hit_adjoint(events[hit.event].g, hit, p, bt, &bx)?;
        bar_p_events.accumulate(&gp);
        in_steps.push((hit.step, hit.theta, ybar));
    }
    in_steps.sort_by_key(|o| o.0);
    let mut stats = Stats::default();
    let mut parts = Parts::new(<M::P as Tangent>::DIM, reach);
    let (mut lam, mut bar_p, q) = dispatch!(sol.method, |t| reverse(
        pr,
        cost,
        (t, sol),
        lam_end,
        &in_steps,
        (&mut stats, &mut parts)
    ))?;
    parts.once(&bar_p_events);
    bar_p.accumulate(&bar_p_events);
    for d in 0..N {
        lam[d] += at_start[d];
    }
    finite_gradient(&lam, &bar_p, t0)?;
    Ok((
        q,
        Gradient {
            x0: lam,
            p: bar_p,
            stats,
            parts,
        },
    ))
}

/// The adjoint of a switched run: its pieces last to first, each one's
/// `x0` cotangent the final cotangent of the piece before, their
/// parameter cotangents and integral costs summed; the outputs' and the
/// events' cotangents (none given: zeros) handed to the piece they fell in.
fn chained<M: RhsVjp<N>, G: CostVjp<N, P = M::P>, const N: usize>(
    pr: &Problem<'_, M, N>,
    cost: Option<&G>,
    sol: &Solution<N>,
    (bar, reach): ([f64; N], f64),
    bar_outputs: &[[f64; N]],
    bar_events: &[(f64, [f64; N])],
) -> Result<(f64, Gradient<N, M::P>), Error> {
    let (mut lam, mut bar_p, mut q) = (bar, M::P::zero(), 0.0);
    let mut stats = Stats::default();
    let mut parts = Parts::new(<M::P as Tangent>::DIM, reach);
    let (mut outs, mut evs) = (bar_outputs.len(), bar_events.len());
    for pc in sol.pieces.iter().rev() {
        // (An empty list stays empty: a loss without those terms.)
        let o = outs.saturating_sub(pc.output_times.len())..outs;
        let e = evs.saturating_sub(pc.events.len())..evs;
        (outs, evs) = (o.start, e.start);
        let (qk, g) = adjoint(
            &pc.piece_problem(pr),
            cost,
            pc,
            (lam, parts.reach),
            &bar_outputs[o],
            &bar_events[e],
        )?;
        lam = g.x0;
        bar_p.accumulate(&g.p);
        q += qk;
        stats.add(&g.stats);
        parts.join(&g.parts);
    }
    Ok((
        q,
        Gradient {
            x0: lam,
            p: bar_p,
            stats,
            parts,
        },
    ))
}

fn reverse<M: RhsVjp<N>, G: CostVjp<N, P = M::P>, const N: usize, const S: usize>(
    pr: &Problem<'_, M, N>,
    cost: Option<&G>,
    (tab, sol): (&Tableau<S>, &Solution<N>),
    bar: [f64; N],
    outputs: &[(usize, f64, [f64; N])],
    (stats, parts): (&mut Stats, &mut Parts),
) -> Result<([f64; N], M::P, f64), Error> {
    let (m, p) = (pr.model, &pr.p);
    // Which stages carry a cotangent: those with a weight (in the solution
    // and the quadrature alike), or feeding a later stage that does.
    let needed_for = |dense: bool| {
        let mut needed = [false; S];
        for i in (0..S).rev() {
            needed[i] = tab.b[i] != 0.0
                || (dense && (tab.dense == Dense::Dopri5 || i == 0 || i == S - 1))
                || tab.gamma != 0.0
                || ((i + 1)..S).any(|j| needed[j] && tab.a[j][i] != 0.0);
        }
        needed
    };
    let (plain, with_dense) = (needed_for(false), needed_for(true));
    let mut lam = bar;
    let mut bar_p = M::P::zero();
    let mut q = 0.0;
    let mut pullbacks = 0;
    let mut next_out = outputs.len();
    // The cotangents of the breakpoints (sorted as the run's): only steps
    // with a breakpoint at an end move with one.
    let mut bar_tau = vec![0.0; sol.breaks.times.len()];
    // What re-solving implicit stages costs (the closure cannot borrow `stats`).
    let mut inner = Stats::default();
    for_each_step_rev(m, tab, sol, p, stats, |n, t, h, tn, x| {
        let at = StepAt::of(&sol.breaks, t, tn);
        let first = outputs[..next_out].partition_point(|o| o.0 < n);
        let outs = &outputs[first..next_out];
        next_out = first;
        let needed = if outs.is_empty() { plain } else { with_dense };
        // Outputs inside this step: their cotangents reach xₙ, xₙ₊₁ and the stages.
        let mut lam_extra = [0.0; N];
        let mut bar_k_dense = [[0.0; N]; S];
        for (_, theta, ybar) in outs {
            let (c, w) = weights::<S>(tab.dense, *theta);
            for d in 0..N {
                lam_extra[d] += (1.0 - c) * ybar[d];
                lam[d] += c * ybar[d];
                for i in 0..S {
                    bar_k_dense[i][d] += h * w[i] * ybar[d];
                }
            }
        }
        // Forward through the stages, keeping their pullbacks. An implicit
        // method's stages are the forward run's (kept by it, or, replayed
        // from a checkpoint, solved again: the same bits), and each
        // implicit stage keeps the factorised transpose of its iteration
        // matrix at the converged stage.
        let implicit = if tab.gamma != 0.0 {
            match sol.stages.get(n * S..(n + 1) * S) {
                // As the forward run kept them.
                Some(kept) => Some(std::array::from_fn::<_, S, _>(|i| kept[i])),
                None => {
                    let tols = (sol.opts.rtol, sol.opts.atol);
                    match implicit::stages(m, tab, t, h, at.lim, x, p, None, tols, &mut inner)? {
                        Some((k, _)) => Some(k),
                        None => return Err(Error::ReplayMismatch { t }),
                    }
                }
            }
        } else {
            None
        };
        let mut lus: [Option<_>; S] = [const { None }; S];
        let mut k = [[0.0; N]; S];
        let mut xs = [[0.0; N]; S];
        let mut pbs: [Option<_>; S] = [const { None }; S];
        let mut gpbs: [Option<_>; S] = [const { None }; S];
        let mut gs = [0.0; S];
        for i in 0..S {
            if !needed[i] {
                continue;
            }
            let ti = stage_time(t, tab.c[i], h, at.lim);
            xs[i] = match &implicit {
                Some(kk) => implicit::stage_value(tab, x, h, kk, i),
                None => combine(x, h, &tab.a[i][..i], &k[..i]),
            };
            let (ki, pb) = m.pullback(ti, &xs[i], p);
            pullbacks += 1;
            k[i] = implicit.map_or(ki, |kk| kk[i]);
            pbs[i] = Some(pb);
            if implicit.is_some() && tab.a[i][i] != 0.0 {
                let jac = implicit::jacobian(m, ti, &xs[i], p, &mut inner)?;
                lus[i] = Some(implicit::iteration_matrix(
                    &jac,
                    h * tab.a[i][i],
                    true,
                    &mut inner,
                ));
            }
            if let Some(g) = cost
                && tab.b[i] != 0.0
            {
                let (gi, gpb) = g.pullback(ti, &xs[i], p);
                q += h * tab.b[i] * gi;
                gs[i] = gi;
                gpbs[i] = Some(gpb);
            }
        }
        // A moving step: the cotangents of its start time and size.
        let (mut bar_t, mut bar_h) = (0.0, 0.0);
        if at.touches() {
            for i in 0..S {
                if tab.b[i] != 0.0 {
                    for d in 0..N {
                        bar_h += tab.b[i] * lam[d] * k[i][d];
                    }
                }
            }
            // An output's θ = (τ − t)/h moves with t and h.
            for (_, theta, ybar) in outs {
                let xn = combine(x, h, &tab.b, &k);
                let (by_h, by_theta) = dense_partials(tab.dense, x, &xn, &k, h, *theta);
                let mut bar_theta = 0.0;
                for d in 0..N {
                    bar_h += ybar[d] * by_h[d];
                    bar_theta += ybar[d] * by_theta[d];
                }
                bar_t -= bar_theta / h;
                bar_h -= bar_theta * theta / h;
            }
        }
        // Backward.
        let mut bar_k = bar_k_dense;
        for i in 0..S {
            for d in 0..N {
                bar_k[i][d] += h * tab.b[i] * lam[d];
            }
        }
        let mut lam_n = lam;
        for d in 0..N {
            lam_n[d] += lam_extra[d];
        }
        for i in (0..S).rev() {
            let Some(pb) = pbs[i].take() else {
                continue;
            };
            // The running cost at the stage, whose state an implicit stage
            // also reaches through hγ kᵢ.
            let cost_bar = gpbs[i].take().map(|gpb| gpb(h * tab.b[i]));
            if let (Some((_, gx, _)), true) = (&cost_bar, tab.a[i][i] != 0.0) {
                for d in 0..N {
                    bar_k[i][d] += h * tab.a[i][i] * gx[d];
                }
            }
            // An implicit stage: (I − hγJᵢ)ᵀ u = k̄ᵢ, then u through f.
            let u = match &lus[i] {
                Some(lu) => implicit::solve(lu, &bar_k[i]).ok_or(Error::NotFinite {
                    what: "stage cotangent (singular iteration matrix)",
                    t,
                    component: 0,
                })?,
                None => bar_k[i],
            };
            let (mut bt, mut bx, bp) = pb(u);
            bar_p.accumulate(&bp);
            if let Some((gt, gx, gp)) = cost_bar {
                for d in 0..N {
                    bx[d] += gx[d];
                }
                bar_p.accumulate(&gp);
                bt += gt;
                bar_h += tab.b[i] * gs[i];
            }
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
        parts.step(
            &lam,
            (x, &sol.final_state),
            (sol.opts.rtol, sol.opts.atol),
            &bar_p,
        );
        Ok(())
    })?;
    stats.vjp_evals += pullbacks;
    stats.rhs_evals += inner.rhs_evals;
    stats.jvp_evals += inner.jvp_evals;
    stats.jacobians += inner.jacobians;
    stats.factorizations += inner.factorizations;
    stats.newton_iterations += inner.newton_iterations;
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
    Ok((lam, bar_p, q))
}

/// Where a stage's cotangents go once its pullback has given `(bt, bx)`
/// (`bx`: the cotangent of the stage's input `Xᵢ`): to `xₙ` and to the
/// earlier stages through `Xᵢ = xₙ + h Σⱼ aᵢⱼ kⱼ`, and, in a step whose ends
/// move with a breakpoint, to its start time and size through
/// `Tᵢ = t + cᵢh` and the `h` in `Xᵢ` (the diagonal `aᵢᵢ` of an implicit
/// stage included). Shared by the recomputing and the taped reverse pass.
pub(crate) struct StageBack<'a, const N: usize, const S: usize> {
    pub lam_n: &'a mut [f64; N],
    pub bar_k: &'a mut [[f64; N]; S],
    pub bar_t: &'a mut f64,
    pub bar_h: &'a mut f64,
}

impl<const N: usize, const S: usize> StageBack<'_, N, S> {
    #[allow(clippy::too_many_arguments)]
    pub fn add(
        &mut self,
        tab: &Tableau<S>,
        at: &StepAt,
        i: usize,
        h: f64,
        k: &[[f64; N]; S],
        bt: f64,
        bx: &[f64; N],
    ) {
        if at.touches() {
            *self.bar_t += bt;
            *self.bar_h += tab.c[i] * bt;
            for j in 0..=i {
                if tab.a[i][j] != 0.0 {
                    for d in 0..N {
                        *self.bar_h += tab.a[i][j] * bx[d] * k[j][d];
                    }
                }
            }
        }
        for d in 0..N {
            self.lam_n[d] += bx[d];
        }
        for j in 0..i {
            let c = h * tab.a[i][j];
            if c != 0.0 {
                for d in 0..N {
                    self.bar_k[j][d] += c * bx[d];
                }
            }
        }
    }
}

/// The gradient's last check: finite, or an error naming the part.
pub(crate) fn finite_gradient<const N: usize, P: Tangent>(
    lam: &[f64; N],
    bar_p: &P,
    t0: f64,
) -> Result<(), Error> {
    if let Some(c) = first_non_finite(lam) {
        return Err(Error::NotFinite {
            what: "gradient (initial state)",
            t: t0,
            component: c,
        });
    }
    if let Some(c) = crate::flatten(bar_p).iter().position(|v| !v.is_finite()) {
        return Err(Error::NotFinite {
            what: "gradient (parameters)",
            t: t0,
            component: c,
        });
    }
    Ok(())
}
