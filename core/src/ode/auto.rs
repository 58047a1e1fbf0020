//! [`Method::Auto`](super::Method::Auto): Dopri5 or KenCarp4, step by
//! step, for what each costs there.
//!
//! KenCarp4 takes far fewer steps where a stiff mode holds Dopri5 at its
//! stability limit, but each step costs more (five implicit stages, a
//! Jacobian and an LU: 3–7× a Dopri5 step with its adjoint on the
//! work-precision bench). So the stiff method pays only where the
//! explicit one would take many stability-limited steps, and only there:
//! Van der Pol at μ = 1000 is stiff on its slow branches and not through
//! its jumps, HIRES stiff after its first seconds and not in its last
//! decay, the trimmed braking car stiff once its wheels slip.
//!
//! A run is a chain of pieces, each one method's (engine.rs), switched at
//! an accepted step's node (never a breakpoint's):
//! - at `t0`, KenCarp4 if the eigenvalues of `∂f/∂x` there (`N` JVPs;
//!   `h·|Re λ| ≤ 3.3`) would hold Dopri5 to more than [`AUTO_STEPS`]
//!   steps and a *trial* of ten KenCarp4 steps ([`pays`], with the probe
//!   and through the breakpoints) finds its steps longer than Dopri5's by
//!   more than its cost a step ([`switch_pays`]: about `1 + 0.7·N` Dopri5
//!   steps with the adjoint gradient, as measured on the bench);
//! - in a Dopri5 piece, after [`AUTO_STREAK`] steps held by stability
//!   (six calm steps end a streak; [`Watch::near_edge`]: dopri5.f's
//!   estimate of `h·ρ` on the probe or the state, at no evaluation, or the
//!   step against the piece's starting modes' stability step) on a piece
//!   whose pace projects past `AUTO_STEPS`, by the same trial from there;
//!   a candidate the trial declines is tried again only after the piece
//!   has doubled its steps;
//! - in a KenCarp4 piece, every [`BACK_EVERY`] steps, by the modes at the
//!   node: back to Dopri5 where its stability step, times that cost,
//!   exceeds twice KenCarp4's recent step ([`back_pays`]; the factor two
//!   keeps a run from switching back and forth where both cost alike).
//!
//! The steps already taken are kept at a switch (only the trial's are
//! lost work, `Stats::discarded_steps`), and the derivative passes chain
//! the pieces, each differentiating the steps its method took, so the
//! derivatives are the discrete switched run's, exactly.

use super::breaks::StepAt;
use super::controller::{estimate, grow_factor, shrink_factor, wrms};
use super::implicit;
use super::options::{Options, Stats};
use super::probe;
use super::tableau;
use super::{Rhs, combine};

/// The stability-limited Dopri5 steps over a run past which KenCarp4 is
/// tried: below it, a restart or a trial costs more than it can save.
pub const AUTO_STEPS: usize = 500;

/// Dopri5 steps held by stability, with fewer than six calm ones between,
/// that make a run a candidate.
pub const AUTO_STREAK: usize = 15;

/// `h·ρ` from which a Dopri5 step counts as held by its stability: 80 %
/// of its limit. dopri5.f's 3.25 let half the steps of a run held at
/// `h·λ ≈ 0.93–1.12 × 3.3` (a steer actuator at tight tolerances) pass as
/// calm, and the streak rarely reached 15.
pub(crate) const NEAR_EDGE: f64 = 0.8 * DOPRI5_LIMIT;

/// Dopri5's stability limit on the negative real axis.
const DOPRI5_LIMIT: f64 = 3.3;

/// How a Dopri5 run is watched for stiffness.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Watch {
    /// Watched at all (KenCarp4 is possible: the model has forward mode).
    pub on: bool,
    /// Dopri5's stability step by the fastest decaying mode at `t0` (∞:
    /// none known): steps of 70 % of it or more count as held by it, where
    /// dopri5.f's own estimate of `h·ρ` runs low (a fast mode that the
    /// state hardly excites reads as a slower one).
    pub stable_step: f64,
    /// KenCarp4 steps the choice at `t0` tried (the run counts them in
    /// `Stats::discarded_steps`).
    pub trial_steps: usize,
}

impl Watch {
    pub(crate) const OFF: Watch = Watch {
        on: false,
        stable_step: f64::INFINITY,
        trial_steps: 0,
    };

    /// Whether an accepted step of size `h` with dopri5.f's estimate
    /// `h_rho` is held by Dopri5's stability.
    pub(crate) fn near_edge(&self, h: f64, h_rho: f64) -> bool {
        h_rho > NEAR_EDGE || h >= 0.7 * self.stable_step
    }
}

/// What `Method::Auto` starts with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Start {
    /// KenCarp4 from `t0`, watched, after a trial (its steps in the watch).
    Stiff(Watch),
    /// Dopri5, watched.
    Explicit { watch: Watch },
}

/// The choice at `t0`, from the linearisation there and, for a candidate,
/// a trial.
pub(crate) fn start<M: Rhs<N>, const N: usize>(
    m: &M,
    span: (f64, f64),
    x0: &[f64; N],
    p: &M::P,
    opts: &Options,
) -> Start {
    // No forward mode: no KenCarp4.
    let Some(modes) = probe::decaying_modes(m, span.0, x0, p, &mut 0) else {
        return Start::Explicit { watch: Watch::OFF };
    };
    let mut watch = Watch {
        on: true,
        stable_step: f64::INFINITY,
        trial_steps: 0,
    };
    let fastest = modes.iter().fold(0.0_f64, |a, e| a.max(-e.re));
    if fastest > 0.0 {
        watch.stable_step = DOPRI5_LIMIT / fastest;
    }
    let steps = (span.1 - span.0) * fastest / DOPRI5_LIMIT;
    // The probe as the run would start it.
    let probe = opts.probe.then(|| {
        let floor = probe::floor(opts.rtol, opts.atol);
        ([0.0; N], probe::Forcing::new(x0, floor, span))
    });
    // From t0 there is no prefix to redo: the steps' ratio against the cost.
    if steps > AUTO_STEPS as f64 {
        let trial = (span.0, *x0);
        let gain = pays(
            m,
            p,
            trial,
            probe,
            watch.stable_step,
            span.1,
            opts,
            &mut watch.trial_steps,
        );
        if switch_pays::<N>(gain) {
            return Start::Stiff(Watch {
                stable_step: f64::INFINITY,
                ..watch
            });
        }
    }
    Start::Explicit { watch }
}

/// Whether a watched Dopri5 run is a candidate: `streak` steps in a row at
/// the stability limit, `n` steps taken to `t`.
pub(crate) fn candidate(streak: usize, n: usize, t: f64, span: (f64, f64)) -> bool {
    if streak < AUTO_STREAK || !(t > span.0) {
        return false;
    }
    let projected = n as f64 * (span.1 - span.0) / (t - span.0);
    projected > AUTO_STEPS as f64
}

/// A KenCarp4 step's cost in Dopri5 steps, for `N` states, the primal and
/// its adjoint gradient together: measured 3.0 at N = 3 (a 1 ms steer
/// actuator), 4.0 at N = 5 (the braking car) and 6.6 at N = 8 (HIRES) on
/// the work-precision bench — the Jacobian's
/// `N` JVPs and five Newton-solved stages, and in the adjoint a Jacobian
/// and a transposed solve at each implicit stage, against seven explicit
/// stages and their pullbacks.
fn cost_ratio(n: usize) -> f64 {
    1.0 + 0.7 * n as f64
}

/// KenCarp4 steps a trial takes.
const TRIAL_STEPS: usize = 10;

/// How many times longer than Dopri5's `h` KenCarp4's steps from `(t, x)`
/// are (0: it cannot take them): a trial of [`TRIAL_STEPS`] accepted steps
/// (fewer if it reaches `end`), from ten times `h`, under the run's
/// tolerances and step controller, measured by its mean step after the
/// first (which starts from a guess). A transient at the start, or a kink
/// the trial steps across, holds it short: a steer ramp at `t0` declines
/// the trial there, and the run's watch takes it up again after the ramp.
/// (The longest three steps in a row were too kind: they sent a lag of
/// 20 1/s over 40 s to KenCarp4, 2.3× slower there.) Its trial steps are
/// added to `tried` (`Stats::discarded_steps`): lost work, as a discarded
/// attempt's.
#[allow(clippy::too_many_arguments)]
pub(crate) fn pays<M: Rhs<N>, const N: usize>(
    m: &M,
    p: &M::P,
    (t0, x0): (f64, [f64; N]),
    probe: Option<([f64; N], probe::Forcing<N>)>,
    h: f64,
    end: f64,
    opts: &Options,
    tried: &mut usize,
) -> f64 {
    let tab = tableau::kencarp4();
    let Some(e) = tab.e else {
        return 0.0;
    };
    let (mut t, mut x) = (t0, x0);
    let mut probe = probe;
    let mut step = (10.0 * h).min(opts.max_step);
    let mut stats = Stats::default();
    let (mut accepted, mut tries) = (0, 0);
    // Where the first accepted step ended (the trial's own start-up).
    let mut after_first = t0;
    while accepted < TRIAL_STEPS && t < end && tries < 4 * TRIAL_STEPS {
        tries += 1;
        *tried += 1;
        let hs = step.min(end - t);
        let tols = (opts.rtol, opts.atol);
        let (k, lu) =
            match implicit::stages(m, &tab, t, hs, f64::INFINITY, &x, p, None, tols, &mut stats) {
                Ok(Some(solved)) => solved,
                Ok(None) => {
                    step *= 0.25;
                    continue;
                }
                // No Jacobian, or a model that fails there: Dopri5 it is.
                Err(_) => return 0.0,
            };
        let xn = combine(&x, hs, &tab.b, &k);
        let mut err = wrms(&estimate(hs, &e, &k), &x, &xn, opts);
        // The probe holds the run's steps as much as the state does (its
        // drifting forcing keeps a steady run's tangents moving): the
        // trial carries it too, or it measures steps the run never takes.
        let mut probe_next = probe;
        if let Some((s, g)) = probe {
            let at = StepAt::of(&Default::default(), t, t + hs);
            let pre = Some((&lu, tols));
            match super::probe::stages(
                m,
                &tab,
                p,
                (t, hs, &x),
                &k,
                (&s, &g),
                None,
                at,
                pre,
                &mut stats,
            ) {
                Ok(Some(ds)) => {
                    let sn = combine(&s, hs, &tab.b, &ds);
                    let est = estimate(hs, &e, &ds);
                    err = err.max(super::probe::error(&est, (&s, &sn), (&x, &xn), opts, true));
                    probe_next = Some((sn, g));
                }
                _ => return 0.0,
            }
        }
        if !err.is_finite() {
            return 0.0;
        }
        if err <= 1.0 {
            probe = probe_next;
            accepted += 1;
            t += hs;
            if accepted == 1 {
                after_first = t;
            }
            x = xn;
            step = (hs * grow_factor(err, tab.order, false, opts)).min(opts.max_step);
        } else {
            step = hs * shrink_factor(err, tab.order, opts);
        }
    }
    if accepted == 0 {
        return 0.0;
    }
    // The mean step after the first (all of them, if that is all there
    // is), against Dopri5's, and KenCarp4's cost a step.
    let mean = if accepted >= 2 {
        (t - after_first) / (accepted - 1) as f64
    } else {
        t - t0
    };
    mean / h
}

/// Whether KenCarp4, whose steps a trial measured `gain` times Dopri5's,
/// takes the rest of a run for less than Dopri5: its steps longer by more
/// than its cost a step. (The Dopri5 steps already taken are kept.)
pub(crate) fn switch_pays<const N: usize>(gain: f64) -> bool {
    gain > cost_ratio(N)
}

/// KenCarp4 steps between looks at the modes, for a switch back to Dopri5.
pub(crate) const BACK_EVERY: usize = 25;

/// The most pieces a run is cut into: past it the last one keeps its
/// method (a run that would switch back and forth more often gains
/// nothing by it).
pub(crate) const MAX_PIECES: usize = 16;

/// Whether Dopri5 takes the rest of a stiff piece for less than KenCarp4,
/// whose steps are `h` long at `(t, x)`: the modes there (`N` JVPs, in
/// `stats.jvp_evals`) hold Dopri5 to `3.3/|λ|max`; it pays where
/// `cost_ratio` of those steps are longer than `h` by a margin of two,
/// the gap that keeps a run from switching back and forth where either
/// method costs about the same (KenCarp4 is taken for a gain past
/// `cost_ratio`, given back below half of it). Gives Dopri5's stability
/// step there.
pub(crate) fn back_pays<M: Rhs<N>, const N: usize>(
    m: &M,
    (t, x): (f64, &[f64; N]),
    p: &M::P,
    h: f64,
    stats: &mut Stats,
) -> Option<f64> {
    let modes = probe::decaying_modes(m, t, x, p, &mut stats.jvp_evals)?;
    let fastest = modes.iter().fold(0.0_f64, |a, e| a.max(e.norm()));
    let stable = if fastest > 0.0 {
        DOPRI5_LIMIT / fastest
    } else {
        f64::INFINITY
    };
    (cost_ratio(N) * stable > 2.0 * h).then_some(stable)
}
