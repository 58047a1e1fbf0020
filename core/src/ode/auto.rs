//! [`Method::Auto`](super::Method::Auto): the choice between Dopri5 and
//! KenCarp4 for a run.
//!
//! KenCarp4 takes far fewer steps where a stiff mode holds Dopri5 at its
//! stability limit, but each step costs more (five implicit stages, a
//! Jacobian and an LU: 4–10× a Dopri5 step on the work-precision bench).
//! So the stiff method pays only where the explicit one would take many
//! stability-limited steps: the bench's trimmed braking car (wheel-spin
//! modes near 400 1/s over 3 s, 371–1348 Dopri5 steps) runs faster with
//! Dopri5 at every tolerance, HIRES (10⁴ steps) 15× faster with KenCarp4,
//! and Robertson, Van der Pol at μ = 1000 and Pollution do not finish
//! with Dopri5 at all.
//!
//! Two tests, both by counts of stability-limited steps:
//! - at `t0`, the eigenvalues of `∂f/∂x` (`N` JVPs): the steps Dopri5's
//!   stability (`h·|Re λ| ≤ 3.3`) would need over the span if the fastest
//!   decaying mode stayed as fast;
//! - during a Dopri5 run, dopri5.f's test on the probe at each step
//!   (`Stats::stiff_steps`, no evaluation): [`AUTO_STREAK`] steps in a row
//!   at the limit, on a run whose pace so far projects past [`AUTO_STEPS`],
//!   stop it, and the run starts again with KenCarp4 (a mode that becomes
//!   stiff on the way, as Robertson's). The prefix is lost work, bounded by
//!   the steps that showed the stiffness.
//!
//! Each run is one method's, so the derivative passes differentiate the
//! steps that run took; switching back and forth inside one run is not
//! done.

use super::Rhs;
use super::options::Options;

/// The stability-limited Dopri5 steps over a run past which the stiff
/// method is chosen.
pub const AUTO_STEPS: usize = 2000;

/// Consecutive Dopri5 steps at the stability limit that show a run stiff.
pub const AUTO_STREAK: usize = 15;

/// Dopri5's stability limit on the negative real axis.
const DOPRI5_LIMIT: f64 = 3.3;

/// What `Method::Auto` starts with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Start {
    /// KenCarp4 from `t0`.
    Stiff,
    /// Dopri5, watched by the probe (`watch`: KenCarp4 is possible and
    /// the probe is on).
    Explicit { watch: bool },
}

/// The choice at `t0`, from the linearisation there.
pub(crate) fn start<M: Rhs<N>, const N: usize>(
    m: &M,
    span: (f64, f64),
    x0: &[f64; N],
    p: &M::P,
    opts: &Options,
) -> Start {
    let mut j = nalgebra::DMatrix::zeros(N, N);
    for c in 0..N {
        let mut e = [0.0; N];
        e[c] = 1.0;
        // No forward mode: no KenCarp4, and no probe to watch with.
        let Some(col) = m.state_jvp(span.0, x0, p, &e) else {
            return Start::Explicit { watch: false };
        };
        for r in 0..N {
            j[(r, c)] = col[r];
        }
    }
    let watch = opts.probe;
    if j.iter().any(|v| !v.is_finite()) {
        return Start::Explicit { watch };
    }
    let Some(schur) = nalgebra::Schur::try_new(j, f64::EPSILON, 10_000) else {
        return Start::Explicit { watch };
    };
    let fastest = (schur.complex_eigenvalues().iter())
        .filter(|e| e.re < 0.0)
        .fold(0.0_f64, |a, e| a.max(-e.re));
    let steps = (span.1 - span.0) * fastest / DOPRI5_LIMIT;
    if steps > AUTO_STEPS as f64 {
        Start::Stiff
    } else {
        Start::Explicit { watch }
    }
}

/// Whether a watched Dopri5 run should start again with KenCarp4: `streak`
/// steps in a row at the stability limit, `n` steps taken to `t`.
pub(crate) fn stiff(streak: usize, n: usize, t: f64, span: (f64, f64)) -> bool {
    if streak < AUTO_STREAK || !(t > span.0) {
        return false;
    }
    let projected = n as f64 * (span.1 - span.0) / (t - span.0);
    projected > AUTO_STEPS as f64
}
