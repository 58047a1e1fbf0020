//! Discrete forward sensitivities: tangents of `(x0, p)` carried through the
//! same stages of the same accepted steps as the primal.
//!
//! For a step `xₙ₊₁ = xₙ + h Σ bᵢ kᵢ` with `kᵢ = f(tₙ + cᵢh, Xᵢ, p)` and
//! `Xᵢ = xₙ + h Σⱼ aᵢⱼ kⱼ`, the tangent recurrence is
//! `dXᵢ = dxₙ + h Σⱼ aᵢⱼ dkⱼ`, `dkᵢ = ∂f/∂x·dXᵢ + ∂f/∂p·dp` (one `_jvp`
//! call, which also returns `kᵢ`), `dxₙ₊₁ = dxₙ + h Σ bᵢ dkᵢ`. The step
//! sizes are those the controller chose for the primal (frozen); FSAL reuses
//! the last stage's tangent as the next first stage's, exactly as for the
//! primal. All directions share the pass: each stage evaluates the model
//! once for all of them ([`RhsJvp::jvp_many`]), which for `rhs!` models
//! with more directions than states builds the local Jacobian from `N`
//! pullbacks, so all 15 parameters of a 2-state model cost two reverse
//! sweeps per stage, not fifteen JVPs.
//!
//! With `Options::tangent_error_control` the tangents join the error norm,
//! so the steps also control the sensitivities' error. Use it to check that
//! a frozen-step gradient is trustworthy: where the primal alone lets the
//! controller take steps the tangent dynamics cannot follow (a state at
//! rest has a zero error estimate, so the steps grow to the stability
//! limit), the two gradients differ.

use super::breaks::{Breaks, StepAt};
use super::controller::wrms;
use super::cursor::{Accepted, Stepper};
use super::dense::{dense, dense_partials};
use super::engine::run;
use super::events::{Event, EventHit, hit_tangent};
use super::explicit::{dispatch, stage_time};
use super::implicit;
use super::options::{Method, Options, Stats};
use super::problem::Problem;
use super::replay::last_step;
use super::solution::Solution;
use super::tableau::Tableau;
use super::validate::{check_inputs, check_params};
use super::{RhsJvp, combine, first_non_finite};
use crate::Tangent;
use crate::error::Error;
use nalgebra::DMatrix;

struct Stage<'a, M: RhsJvp<N>, const N: usize, const S: usize> {
    m: &'a M,
    tab: &'a Tableau<S>,
    p: &'a M::P,
    dp: Vec<M::P>,
    /// Per direction: the tangent state and the stage tangents of the trial step.
    dx: Vec<[f64; N]>,
    dk: Vec<[[f64; N]; S]>,
    /// The last stage tangent of the last accepted step (FSAL).
    dk1: Option<Vec<[f64; N]>>,
    /// Scratch per direction: one stage's input and output tangents.
    dxi: Vec<[f64; N]>,
    dki: Vec<[f64; N]>,
    /// An implicit method's factorised iteration matrix of the trial step
    /// (the probe's preconditioner).
    lu: Option<implicit::Lu<N>>,
    /// Per direction: the tangents of the dense outputs.
    outs: Vec<Vec<[f64; N]>>,
    /// Per direction: the tangents of the breakpoints (sorted as the run's).
    dtau: Vec<Vec<f64>>,
    /// Per direction: `(dt, dh)` of the trial step (zero unless an end is a
    /// moving breakpoint).
    moved: Vec<(f64, f64)>,
    events: &'a [Event<'a, N, M::P>],
    opts: &'a Options,
    /// Per direction: `(dt*, dx*)` of each event that fired.
    hits: Vec<Vec<(f64, [f64; N])>>,
    /// Per direction: the tangent of the final state when a terminal event
    /// ended the run.
    stop: Option<Vec<[f64; N]>>,
    /// Per direction: each component's largest size at a step's end.
    peaks: Vec<[f64; N]>,
}

impl<M: RhsJvp<N>, const N: usize, const S: usize> Stage<'_, M, N, S> {
    /// The tangent along direction `d` of the step's interpolant at the
    /// fixed time `t + θh`: with a moving step, θ moves.
    fn fixed_time_tangent(&self, d: usize, st: &Accepted<N, S>, theta: f64) -> [f64; N] {
        let dxn = self.end_tangent(d, st.h, &st.k);
        let o = dense(self.tab.dense, &self.dx[d], &dxn, &self.dk[d], st.h, theta);
        let (dt, dh) = self.moved[d];
        if (dt, dh) == (0.0, 0.0) {
            return o;
        }
        let (by_h, by_theta) = dense_partials(self.tab.dense, &st.x, &st.xn, &st.k, st.h, theta);
        let dtheta = -(dt + theta * dh) / st.h;
        combine(&o, 1.0, &[dh, dtheta], &[by_h, by_theta])
    }

    /// The stages of an implicit step (the primal's own computation, so the
    /// same bits), then their tangents by the implicit function theorem at
    /// each converged stage: `(I − hγJᵢ) dkᵢ = Jᵢ dzᵢ + ∂f/∂p dp + ∂f/∂t dTᵢ`.
    #[allow(clippy::too_many_arguments)]
    fn implicit_stages(
        &mut self,
        t: f64,
        h: f64,
        x: &[f64; N],
        k1: Option<[f64; N]>,
        at: StepAt,
        moving: bool,
        stats: &mut Stats,
    ) -> Result<Option<[[f64; N]; S]>, Error> {
        let tab = self.tab;
        let tols = (self.opts.rtol, self.opts.atol);
        let Some((k, lu)) =
            implicit::stages(self.m, tab, t, h, at.lim, x, self.p, k1, tols, stats)?
        else {
            return Ok(None);
        };
        self.lu = Some(lu);
        let nd = self.dx.len();
        if nd == 0 {
            return Ok(Some(k));
        }
        let zero = M::P::zero();
        for i in 0..S {
            let (c, ti) = (tab.c[i], stage_time(t, tab.c[i], h, at.lim));
            if i == 0
                && let (Some(_), Some(dk1)) = (k1, self.dk1.as_ref())
            {
                for d in 0..nd {
                    self.dk[d][0] = dk1[d];
                }
                continue;
            }
            let y = implicit::stage_value(tab, x, h, &k, i);
            // dzᵢ, with a moving step's h in every coefficient up to aᵢᵢ.
            for d in 0..nd {
                self.dxi[d] = combine(&self.dx[d], h, &tab.a[i][..i], &self.dk[d][..i]);
                let dh = self.moved[d].1;
                if dh != 0.0 {
                    self.dxi[d] = combine(&self.dxi[d], dh, &tab.a[i][..=i], &k[..=i]);
                }
            }
            self.m
                .jvp_many(ti, &y, self.p, &self.dxi, &self.dp, &mut self.dki, stats);
            if moving {
                let (_, ft) = self.m.jvp_t(ti, &y, self.p, 1.0, &[0.0; N], &zero);
                stats.jvp_evals += 1;
                for d in 0..nd {
                    let dt = self.moved[d].0 + c * self.moved[d].1;
                    if dt != 0.0 {
                        self.dki[d] = combine(&self.dki[d], dt, &[1.0], &[ft]);
                    }
                }
            }
            if i == 0 || tab.a[i][i] == 0.0 {
                for d in 0..nd {
                    self.dk[d][i] = self.dki[d];
                }
                continue;
            }
            let jac = implicit::jacobian(self.m, ti, &y, self.p, stats)?;
            let lu = implicit::iteration_matrix(&jac, h * tab.a[i][i], false, stats);
            for d in 0..nd {
                let Some(dk) = implicit::solve(&lu, &self.dki[d]) else {
                    return Err(Error::NotFinite {
                        what: "stage tangent (singular iteration matrix)",
                        t: ti,
                        component: 0,
                    });
                };
                self.dk[d][i] = dk;
            }
        }
        Ok(Some(k))
    }

    /// The tangent of `xₙ₊₁ = xₙ + h Σ bᵢ kᵢ` along direction `d`.
    fn end_tangent(&self, d: usize, h: f64, k: &[[f64; N]; S]) -> [f64; N] {
        let mut dxn = combine(&self.dx[d], h, &self.tab.b, &self.dk[d]);
        let dh = self.moved[d].1;
        if dh != 0.0 {
            dxn = combine(&dxn, dh, &self.tab.b, k);
        }
        dxn
    }
}

impl<M: RhsJvp<N>, const N: usize, const S: usize> Stepper<N, S> for Stage<'_, M, N, S> {
    fn stages(
        &mut self,
        t: f64,
        h: f64,
        x: &[f64; N],
        k1: Option<[f64; N]>,
        at: StepAt,
        stats: &mut Stats,
    ) -> Result<Option<[[f64; N]; S]>, Error> {
        let nd = self.dx.len();
        let mut moving = false;
        for d in 0..nd {
            self.moved[d] = if at.touches() {
                at.moved(&self.dtau[d])
            } else {
                (0.0, 0.0)
            };
            moving |= self.moved[d] != (0.0, 0.0);
        }
        if self.tab.gamma != 0.0 {
            return self.implicit_stages(t, h, x, k1, at, moving, stats);
        }
        let mut k = [[0.0; N]; S];
        for i in 0..S {
            let a = &self.tab.a[i][..i];
            let xi = combine(x, h, a, &k[..i]);
            let (c, ti) = (self.tab.c[i], stage_time(t, self.tab.c[i], h, at.lim));
            let reuse = i == 0 && k1.is_some() && (nd == 0 || self.dk1.is_some());
            if reuse {
                if let (Some(k1), Some(dk1)) = (k1, self.dk1.as_ref()) {
                    k[0] = k1;
                    for d in 0..nd {
                        self.dk[d][0] = dk1[d];
                    }
                } else if let Some(k1) = k1 {
                    k[0] = k1;
                }
                continue;
            }
            if nd == 0 {
                k[i] = self.m.eval(ti, &xi, self.p);
                stats.rhs_evals += 1;
                continue;
            }
            // A moving step: Xᵢ = xₙ + h Σ aᵢⱼ kⱼ also moves with h, and
            // Tᵢ = t + cᵢh with t and h.
            for d in 0..nd {
                self.dxi[d] = combine(&self.dx[d], h, a, &self.dk[d][..i]);
                let dh = self.moved[d].1;
                if dh != 0.0 {
                    self.dxi[d] = combine(&self.dxi[d], dh, a, &k[..i]);
                }
            }
            let dti = |d: usize, moved: &[(f64, f64)]| moved[d].0 + c * moved[d].1;
            if nd == 1 {
                // One direction: straight to the JVP, no scratch.
                let (ki, dki) = if moving {
                    let dt = dti(0, &self.moved);
                    self.m.jvp_t(ti, &xi, self.p, dt, &self.dxi[0], &self.dp[0])
                } else {
                    self.m.jvp(ti, &xi, self.p, &self.dxi[0], &self.dp[0])
                };
                k[i] = ki;
                self.dk[0][i] = dki;
                stats.jvp_evals += 1;
                continue;
            }
            k[i] = self
                .m
                .jvp_many(ti, &xi, self.p, &self.dxi, &self.dp, &mut self.dki, stats);
            if moving {
                // ∂f/∂t once, for the directions that move the stage time.
                let zero = M::P::zero();
                let (_, ft) = self.m.jvp_t(ti, &xi, self.p, 1.0, &[0.0; N], &zero);
                stats.jvp_evals += 1;
                for d in 0..nd {
                    let dt = dti(d, &self.moved);
                    if dt != 0.0 {
                        self.dki[d] = combine(&self.dki[d], dt, &[1.0], &[ft]);
                    }
                }
            }
            for d in 0..nd {
                self.dk[d][i] = self.dki[d];
            }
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
        let pre = (self.lu.as_ref()).map(|lu| (lu, (self.opts.rtol, self.opts.atol)));
        super::probe::stages(self.m, self.tab, self.p, step, k, sg, ds1, at, pre, stats)
    }

    fn extra_error(&self, h: f64, e: &[f64; S], opts: &Options) -> f64 {
        let mut worst = 0.0_f64;
        for d in 0..self.dx.len() {
            let mut est = [0.0; N];
            for (i, dki) in self.dk[d].iter().enumerate() {
                for c in 0..N {
                    est[c] += h * e[i] * dki[c];
                }
            }
            let dxn = combine(&self.dx[d], h, &self.tab.b, &self.dk[d]);
            worst = worst.max(wrms(&est, &self.dx[d], &dxn, opts));
        }
        worst
    }

    fn output(&mut self, at: Option<(&Accepted<N, S>, f64)>) {
        for d in 0..self.dx.len() {
            let o = match at {
                None => self.dx[d],
                Some((st, theta)) => self.fixed_time_tangent(d, st, theta),
            };
            self.outs[d].push(o);
        }
    }

    fn event(&mut self, st: &Accepted<N, S>, hit: &EventHit<N>) -> Result<(), Error> {
        let e = self.events[hit.event];
        let mut finals = Vec::with_capacity(self.dx.len());
        for d in 0..self.dx.len() {
            let fixed = self.fixed_time_tangent(d, st, hit.theta);
            let (dt, dx) = hit_tangent(e.g, hit, self.p, &fixed, &self.dp[d])?;
            self.hits[d].push((dt, dx));
            finals.push(dx);
        }
        if e.terminal {
            self.stop = Some(finals);
        }
        Ok(())
    }

    fn accept(&mut self, st: &Accepted<N, S>) {
        for d in 0..self.dx.len() {
            self.dx[d] = self.end_tangent(d, st.h, &st.k);
            for (peak, v) in self.peaks[d].iter_mut().zip(&self.dx[d]) {
                *peak = peak.max(v.abs());
            }
        }
        if self.tab.fsal {
            self.dk1 = Some(self.dk.iter().map(|dk| dk[S - 1]).collect());
        }
    }

    fn controls_steps(&self) -> bool {
        !self.dx.is_empty()
    }
}

/// The tangents of a run, per direction.
#[derive(Clone, Debug)]
pub struct Tangents<const N: usize> {
    /// `dx(t1)` for each direction.
    pub final_state: Vec<[f64; N]>,
    /// `dx(τ)` at each output time, for each direction (`outputs[d][k]`).
    pub outputs: Vec<Vec<[f64; N]>>,
    /// `(dt*, dx*)` of each event that fired, for each direction
    /// (`events[d][j]` for `sol.events[j]`).
    pub events: Vec<Vec<(f64, [f64; N])>>,
    /// Per direction: each component's largest size over the steps (for
    /// the audit's trigger, `audit::tangent_gain`).
    pub(crate) peaks: Vec<[f64; N]>,
}

impl<const N: usize> Tangents<N> {
    /// Every tangent in one list (for the audit).
    pub(crate) fn flat(&self) -> Vec<f64> {
        let mut v: Vec<f64> = self.final_state.iter().flatten().copied().collect();
        v.extend(self.outputs.iter().flatten().flatten());
        for (dt, dx) in self.events.iter().flatten() {
            v.push(*dt);
            v.extend(dx);
        }
        v
    }

    /// Per direction: each component's largest size over the final
    /// state, the outputs and the events (the audit's group sizes).
    pub(crate) fn sizes(&self) -> Vec<[f64; N]> {
        let mut v: Vec<[f64; N]> = (self.final_state.iter()).map(|x| x.map(f64::abs)).collect();
        let mut widen = |d: usize, x: &[f64; N]| {
            for (s, x) in v[d].iter_mut().zip(x) {
                *s = s.max(x.abs());
            }
        };
        for (d, outs) in self.outputs.iter().enumerate() {
            outs.iter().for_each(|y| widen(d, y));
        }
        for (d, evs) in self.events.iter().enumerate() {
            evs.iter().for_each(|(_, x)| widen(d, x));
        }
        v
    }

    /// The audit's group of each entry of [`flat`](Self::flat): a
    /// direction's tangent of one state component (over the final state,
    /// the outputs and the events), or its event times.
    pub(crate) fn groups(&self) -> Vec<usize> {
        let group = |d: usize, i: usize| d * (N + 1) + i;
        let mut v: Vec<usize> = (0..self.final_state.len())
            .flat_map(|d| (0..N).map(move |i| group(d, i)))
            .collect();
        for (d, outs) in self.outputs.iter().enumerate() {
            v.extend(outs.iter().flat_map(|_| (0..N).map(move |i| group(d, i))));
        }
        for (d, evs) in self.events.iter().enumerate() {
            for _ in evs {
                v.push(group(d, N));
                v.extend((0..N).map(|i| group(d, i)));
            }
        }
        v
    }
}

/// Integrates like [`simulate`](super::engine::simulate) and returns, for
/// each direction `(dx0, dp)`, the tangents of the final state, of the
/// outputs and of each event that fired ([`Problem::solve_jvp`](super::Problem::solve_jvp)).
/// The step sequence is the primal's (frozen): the result is the exact
/// derivative of the discrete solution. An event's tangent `(dt*, dx*)`
/// comes from the implicit function theorem at the root; with a terminal
/// event, the final state's tangent is the event state's, `t*` moving.
pub(crate) fn simulate_jvp<'a, M: RhsJvp<N>, const N: usize>(
    pr: &Problem<'a, M, N>,
    directions: &[([f64; N], M::P)],
) -> Result<(Solution<N>, Tangents<N>), Error> {
    let (m, span, x0, p, opts) = (pr.model, pr.span, pr.x0, &pr.p, &pr.options);
    let (outputs, events) = (&pr.outputs[..], &pr.events[..]);
    check_inputs(span, &x0, opts, outputs, pr.method)?;
    check_directions(directions)?;
    check_params(p)?;
    // The tangents carried from piece to piece of a switched run, and
    // gathered over them.
    let dx0: Vec<[f64; N]> = directions.iter().map(|d| d.0).collect();
    let mut dx = dx0.clone();
    let start_peaks: Vec<[f64; N]> = dx0.iter().map(|d| d.map(f64::abs)).collect();
    let mut peaks = start_peaks.clone();
    let mut outs = vec![Vec::new(); directions.len()];
    let mut hits = vec![Vec::new(); directions.len()];
    let dp: Vec<M::P> = directions.iter().map(|d| d.1).collect();
    let mut piece = |sub: &Problem<'a, M, N>, method: Method, watch, carried, k: usize| {
        if k == 0 {
            dx.clone_from(&dx0);
            peaks.clone_from(&start_peaks);
            outs.iter_mut().for_each(Vec::clear);
            hits.iter_mut().for_each(Vec::clear);
        }
        let dtau = breakpoint_tangents(m, p, sub.span, dp.iter())?;
        dispatch!(method, |tab| {
            let mut st = Stage {
                dtau,
                moved: vec![(0.0, 0.0); dx.len()],
                events,
                opts: &sub.options,
                hits: vec![Vec::new(); dx.len()],
                stop: None,
                peaks: peaks.clone(),
                m,
                tab,
                p,
                dp: dp.clone(),
                dx: dx.clone(),
                dk: vec![[[0.0; N]; _]; dx.len()],
                dk1: None,
                dxi: vec![[0.0; N]; dx.len()],
                dki: vec![[0.0; N]; dx.len()],
                lu: None,
                outs: vec![Vec::new(); dx.len()],
            };
            let sol = run(sub, tab, method, &mut st, watch, carried)?;
            sol.steps_checked()?;
            dx = st.stop.take().unwrap_or(st.dx);
            peaks = st.peaks;
            for (all, new) in outs.iter_mut().zip(st.outs) {
                all.extend(new);
            }
            for (all, new) in hits.iter_mut().zip(st.hits) {
                all.extend(new);
            }
            Ok(sol)
        })
    };
    let (method, watch) = super::engine::resolve(pr)?;
    let solved = if watch.on {
        super::engine::pieces(pr, (method, watch), &mut piece)
    } else {
        piece(pr, method, watch, None, 0).map_err(|error| super::engine::Failed::of(error, false))
    };
    let sol = match solved {
        Ok(sol) => sol,
        // A watched Dopri5 run that ran out of steps before its watch
        // decided: KenCarp4 may not.
        Err(f) if f.first_out_of_steps(method) => {
            let lost = opts.max_steps + watch.trial_steps;
            let off = super::auto::Watch::OFF;
            piece(
                &super::engine::stiff_fallback(pr),
                Method::KenCarp4,
                off,
                None,
                0,
            )?
            .with_discarded(lost)
        }
        Err(f) => return Err(f.error),
    };
    // A NaN tangent with a finite primal would otherwise pass silently.
    let t1 = sol.stopped().map_or(span.1, |hit| hit.t);
    let hit_states = hits.iter().flatten().map(|h| &h.1);
    for d in (dx.iter().chain(outs.iter().flatten())).chain(hit_states) {
        if let Some(c) = first_non_finite(d) {
            return Err(Error::NotFinite {
                what: "tangent",
                t: t1,
                component: c,
            });
        }
    }
    Ok((
        sol,
        Tangents {
            final_state: dx,
            outputs: outs,
            events: hits,
            peaks,
        },
    ))
}

/// Directions must be finite: a NaN in one would surface as a tangent at
/// the end of the run, far from its cause.
fn check_directions<const N: usize, P: Tangent>(directions: &[([f64; N], P)]) -> Result<(), Error> {
    for (d, (dx0, dp)) in directions.iter().enumerate() {
        if let Some(c) = first_non_finite(dx0) {
            return Err(Error::InvalidArgument(format!(
                "direction {d}: its dx0[{c}] is {}: give finite directions",
                dx0[c]
            )));
        }
        let flat = crate::flatten(dp);
        if let Some(c) = flat.iter().position(|v| !v.is_finite()) {
            let name = (crate::names::<P>("").get(c).cloned())
                .filter(|n| !n.is_empty())
                .unwrap_or_else(|| format!("component {c}"));
            return Err(Error::InvalidArgument(format!(
                "direction {d}: its dp `{name}` is {}: give finite directions",
                flat[c]
            )));
        }
    }
    Ok(())
}

/// The tangents of `d x(t1) / d x0` and `d x(t1) / d p`, all in one pass
/// over the steps: the initial state's unit directions, then each
/// parameter's in the order of [`names`](crate::names) ([`matrices`]).
pub(crate) fn sensitivities<M: RhsJvp<N>, const N: usize>(
    pr: &Problem<'_, M, N>,
) -> Result<(Solution<N>, Tangents<N>), Error> {
    let dim = <M::P as Tangent>::DIM;
    let mut dirs = Vec::with_capacity(N + dim);
    for j in 0..N {
        let mut e = [0.0; N];
        e[j] = 1.0;
        dirs.push((e, M::P::zero()));
    }
    for j in 0..dim {
        let mut e = vec![0.0; dim];
        e[j] = 1.0;
        dirs.push(([0.0; N], M::P::read_flat(&e)));
    }
    simulate_jvp(pr, &dirs)
}

/// The sensitivity matrices `∂x(t1)/∂x0` and `∂x(t1)/∂p` of
/// [`sensitivities`]' tangents.
pub(crate) fn matrices<const N: usize>(tans: &Tangents<N>) -> (DMatrix<f64>, DMatrix<f64>) {
    let dim = tans.final_state.len() - N;
    let dx0 = DMatrix::from_fn(N, N, |i, j| tans.final_state[j][i]);
    let dp = DMatrix::from_fn(N, dim, |i, j| tans.final_state[N + j][i]);
    (dx0, dp)
}

/// `d x(t1) / d t1` of the discrete solution: the earlier steps frozen, the
/// last step's size `t1 − t_last` (and its stage times) moving with `t1`.
/// For a loss `L(x(t1))`, `dL/dt1 = ∂L/∂x(t1) · d_final_d_t_end`.
///
pub(crate) fn d_final_d_t_end<M: RhsJvp<N>, const N: usize>(
    pr: &Problem<'_, M, N>,
    sol: &Solution<N>,
) -> Result<[f64; N], Error> {
    fn go<M: RhsJvp<N>, const N: usize, const S: usize>(
        m: &M,
        tab: &Tableau<S>,
        sol: &Solution<N>,
        p: &M::P,
    ) -> Result<[f64; N], Error> {
        let Some((t, h, x)) = last_step(m, tab, sol, p)? else {
            return Ok([0.0; N]);
        };
        let lim = sol.breaks.limit(sol.span.1);
        let mut stats = Stats::default();
        // An implicit method's stages, solved as the run solved them.
        let implicit = if tab.gamma != 0.0 {
            let tols = (sol.opts.rtol, sol.opts.atol);
            match implicit::stages(m, tab, t, h, lim, &x, p, None, tols, &mut stats)? {
                Some((k, _)) => Some(k),
                None => return Err(Error::ReplayMismatch { t }),
            }
        } else {
            None
        };
        let mut k = [[0.0; N]; S];
        let mut dk = [[0.0; N]; S];
        for i in 0..S {
            let xi = match &implicit {
                Some(kk) => implicit::stage_value(tab, &x, h, kk, i),
                None => combine(&x, h, &tab.a[i][..i], &k[..i]),
            };
            // dXᵢ = Σⱼ aᵢⱼ (kⱼ + h dkⱼ) (the implicit part through the
            // solve below), dtᵢ = cᵢ.
            let mut dxi = [0.0; N];
            for j in 0..i {
                for d in 0..N {
                    dxi[d] += tab.a[i][j] * (k[j][d] + h * dk[j][d]);
                }
            }
            let ti = stage_time(t, tab.c[i], h, lim);
            let (ki, mut dki) = m.jvp_t(ti, &xi, p, tab.c[i], &dxi, &M::P::zero());
            k[i] = implicit.map_or(ki, |kk| kk[i]);
            let g = tab.a[i][i];
            if implicit.is_some() && g != 0.0 {
                // kᵢ = f(Tᵢ, zᵢ + hγkᵢ): (I − hγJ) dkᵢ = J(dzᵢ + γkᵢ) + cᵢ f_t.
                let jac = implicit::jacobian(m, ti, &xi, p, &mut stats)?;
                let (_, jk) = m.jvp_t(ti, &xi, p, 0.0, &k[i], &M::P::zero());
                for d in 0..N {
                    dki[d] += g * jk[d];
                }
                let lu = implicit::iteration_matrix(&jac, h * g, false, &mut stats);
                dki = implicit::solve(&lu, &dki).ok_or(Error::NotFinite {
                    what: "derivative with respect to t_end (singular iteration matrix)",
                    t: ti,
                    component: 0,
                })?;
            }
            dk[i] = dki;
        }
        let mut out = [0.0; N];
        for i in 0..S {
            for d in 0..N {
                out[d] += tab.b[i] * (k[i][d] + h * dk[i][d]);
            }
        }
        match first_non_finite(&out) {
            Some(c) => Err(Error::NotFinite {
                what: "derivative with respect to t_end",
                t: sol.span.1,
                component: c,
            }),
            None => Ok(out),
        }
    }
    sol.not_stopped("d_final_d_t_end")?;
    // A switched run's end moves only its last piece's last step.
    if let Some(last) = sol.pieces.last() {
        return d_final_d_t_end(&last.piece_problem(pr), last);
    }
    sol.steps_checked()?;
    dispatch!(sol.method, |tab| go(pr.model, tab, sol, &pr.p))
}

/// Per direction, the tangents of the run's breakpoints (sorted as
/// [`Breaks`] sorts them) along the direction's `dp`.
pub(crate) fn breakpoint_tangents<'a, M: RhsJvp<N>, const N: usize>(
    m: &M,
    p: &M::P,
    span: (f64, f64),
    dps: impl Iterator<Item = &'a M::P>,
) -> Result<Vec<Vec<f64>>, Error>
where
    M::P: 'a,
{
    let breaks = Breaks::of(m, p, span)?;
    dps.map(|dp| {
        let all = m.breakpoints_jvp(p, dp);
        if all.len() != breaks.len {
            return Err(Error::InvalidArgument(format!(
                "breakpoints_jvp gave {} tangents for {} breakpoints: give one per breakpoint",
                all.len(),
                breaks.len
            )));
        }
        breaks.check_together(|_| true, |i| vec![all[i]])?;
        match all.iter().position(|v| !v.is_finite()) {
            Some(c) => Err(Error::NotFinite {
                what: "breakpoint tangent",
                t: span.0,
                component: c,
            }),
            None => Ok(breaks.pick(&all)),
        }
    })
    .collect()
}
