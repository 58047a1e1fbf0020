//! The probe: one tangent carried through every adaptive step and held to
//! the tolerances, so that the step sequence the derivative passes freeze
//! is one on which the derivatives are the solution's.
//!
//! Frozen-step derivatives are exact for the discrete map. Where nothing
//! in the *state* limits the step — a model started at an equilibrium of a
//! fast mode, a trimmed car whose wheel-spin modes are at rest — the error
//! estimate is round-off, the controller grows `h` past the explicit
//! stability limit (Dopri5: `|hλ| ≈ 3.3`), and the tangent map of the fast
//! mode, which the state never excites, grows instead of decaying: both
//! passes then agree with each other (one is the transpose of the other)
//! and both are wrong. An implicit method is stable there but skips the
//! fast transient that a parameter excites in the tangent.
//!
//! A tangent along a fixed pseudo-random state direction excites every
//! mode of `∂f/∂x`. Its local error (the method's embedded estimate of the
//! tangent, the same norm and tolerances as the state's) joins the step
//! controller: a mode the steps do not resolve, or let grow, shows in it
//! whatever the parameters, so the parameters' tangents and the adjoint
//! (the exact transpose of the same tangent map) are resolved with it. It
//! is renormalised by a power of two after each accepted step (exact, so a
//! replay from a checkpoint reproduces it bit for bit), which keeps it at
//! the state's size while it aligns with the slowest-decaying mode; a
//! fast mode that an unstable step lets grow from round-off then shows
//! within a few steps, as it would in the parameters' tangents.
//!
//! The probe's stages use [`Rhs::state_jvp`]: `dkᵢ = J(Tᵢ, Xᵢ)·(s + h Σⱼ aᵢⱼ dkⱼ)`.
//! Every pass (the primal, a sensitivity run, a replay from a checkpoint)
//! computes them by the same operations, so every pass takes the same
//! steps.
//!
//! Only the explicit adaptive method carries it. KenCarp4 is L-stable and
//! stiffly accurate: a fast mode's tangent decays in its steps as the
//! solution's does, however large `hλ` (tested on the same problems to
//! the run's tolerance), and a probe through its implicit stages would
//! need a Jacobian per stage. The fixed-step methods take the steps the
//! user chose; their derivatives are those steps' map.

use super::Rhs;
use super::breaks::StepAt;
use super::combine;
use super::explicit::stage_time;
use super::options::Stats;
use super::tableau::Tableau;
use crate::error::Error;

/// What became of the probe in a run, which the derivative passes consult.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Probed {
    /// Every Dopri5 step was controlled with the probe (or the method
    /// carries none: KenCarp4, the fixed-step methods).
    Yes,
    /// `Options::probe` was off: the derivatives are the discrete map's.
    Off,
    /// The model has no `state_jvp`, so nothing could check the steps.
    NoJacobian,
    /// The probe's tangent stopped being finite at `t` (a model whose
    /// derivative is singular there): the steps from `t` on were chosen
    /// without it.
    Lost { t: f64 },
}

/// A deterministic direction with every component of size 0.5 to 1 and
/// mixed signs, scaled by the state's size (`|x| + floor`).
pub(crate) fn initial<const N: usize>(x: &[f64; N], floor: f64) -> [f64; N] {
    let mut s = [0.0; N];
    for d in 0..N {
        // The golden ratio's fractional parts are equidistributed: no two
        // components alike, no component zero.
        let u = ((d as f64 + 1.0) * 0.618_033_988_749_895).fract();
        let sign = if (d * 7 + 3) % 5 < 2 { -1.0 } else { 1.0 };
        s[d] = sign * (0.5 + 0.5 * u) * (x[d].abs() + floor);
    }
    s
}

/// The size below which a component is measured against `atol`'s scale.
pub(crate) fn floor(rtol: f64, atol: f64) -> f64 {
    atol / rtol.max(1e-3)
}

/// The power of two that brings `max |sᵢ| / (|xᵢ| + floor)` into `[1, 2)`
/// (`None`: the probe vanished or is not finite).
pub(crate) fn renormaliser<const N: usize>(s: &[f64; N], x: &[f64; N], floor: f64) -> Option<f64> {
    let mut size = 0.0_f64;
    for d in 0..N {
        size = size.max(s[d].abs() / (x[d].abs() + floor));
    }
    if !(size.is_finite() && size > 0.0) {
        return None;
    }
    if (1.0..2.0).contains(&size) {
        return Some(1.0);
    }
    Some((-size.log2().floor()).exp2())
}

/// The probe's stages for a trial step whose stages `k` are computed
/// (`ds1`: the first stage, known from the previous step's last for an
/// FSAL method, or the rejected trial's from the same point). `Ok(None)`:
/// the model has no `state_jvp`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn stages<M: Rhs<N> + ?Sized, const N: usize, const S: usize>(
    m: &M,
    tab: &Tableau<S>,
    p: &M::P,
    (t, h, x): (f64, f64, &[f64; N]),
    k: &[[f64; N]; S],
    s: &[f64; N],
    ds1: Option<[f64; N]>,
    at: StepAt,
    stats: &mut Stats,
) -> Result<Option<[[f64; N]; S]>, Error> {
    let mut ds = [[0.0; N]; S];
    ds[0] = match ds1 {
        Some(d) => d,
        None => {
            stats.probe_evals += 1;
            match m.state_jvp(t, x, p, s) {
                Some(d) => d,
                None => return Ok(None),
            }
        }
    };
    for i in 1..S {
        let xi = combine(x, h, &tab.a[i][..i], &k[..i]);
        let si = combine(s, h, &tab.a[i][..i], &ds[..i]);
        stats.probe_evals += 1;
        match m.state_jvp(stage_time(t, tab.c[i], h, at.lim), &xi, p, &si) {
            Some(d) => ds[i] = d,
            None => return Ok(None),
        }
    }
    Ok(Some(ds))
}
