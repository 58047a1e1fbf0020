//! The probe: one tangent carried through every Dopri5 step and held to
//! the tolerances, so that the step sequence the derivative passes freeze
//! is one on which the derivatives are the solution's.
//!
//! Frozen-step derivatives are exact for the discrete map. Where nothing
//! in the *state* limits the step — a model started at an equilibrium of a
//! fast mode, a trimmed car whose wheel-spin modes are at rest — the error
//! estimate is round-off, the controller grows `h` past the explicit
//! stability limit (Dopri5: `|hλ| ≈ 3.3`), and the tangent of the fast
//! mode, which the state never excites, grows instead of decaying: both
//! passes then agree with each other (one is the transpose of the other)
//! and both are wrong.
//!
//! The probe is the tangent of a pseudo-parameter that moves the
//! equilibrium of every mode: `s′ = J s + g` from `s = 0`, with `g` a
//! fixed pseudo-random vector scaled by the state's size. It behaves as a
//! parameter's tangent does — a transient in every mode of `J = ∂f/∂x`
//! where the parameter starts to act, then a quasi-steady response — so
//! its local error (the method's embedded estimate, the state's norm and
//! tolerances) joins the step controller without asking more of the steps
//! than the parameters' tangents need: a transient the steps do not
//! resolve, or a fast mode an unstable step lets grow from round-off,
//! shows in it as in them, whatever the parameters, and the adjoint (the
//! exact transpose of the same tangent map) is resolved with them. (A free
//! random direction decays for ever and, renormalised, asked for three
//! times the steps on the seed problem.)
//!
//! The stages use [`Rhs::state_jvp`]: `dkᵢ = J(Tᵢ, Xᵢ)·(s + h Σⱼ aᵢⱼ dkⱼ) + g`.
//! Every pass (the primal, a sensitivity run, a replay from a checkpoint)
//! computes them by the same operations, so every pass takes the same
//! steps.
//!
//! Only the explicit adaptive method carries it. KenCarp4 is L-stable and
//! stiffly accurate: a fast mode's tangent decays in its steps as the
//! solution's does, however large `hλ` (tested on the same problems to the
//! run's tolerance), and a probe through its implicit stages would need a
//! Jacobian per stage. The fixed-step methods take the steps the user
//! chose; their derivatives are those steps' map.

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

/// The probe's forcing: a deterministic direction with every component of
/// size 0.5 to 1 and mixed signs, scaled by the state's size
/// (`|x₀| + floor`) per length of the span, times 10³: the probe moves each
/// state by about a thousand times its own size over the run, so that its
/// error is measured against `rtol` of its size, not `atol` (it is
/// linear: its size is free).
pub(crate) fn forcing<const N: usize>(x0: &[f64; N], floor: f64, span: f64) -> [f64; N] {
    let mut g = [0.0; N];
    for d in 0..N {
        // The golden ratio's fractional parts are equidistributed: no two
        // components alike, no component zero.
        let u = ((d as f64 + 1.0) * 0.618_033_988_749_895).fract();
        let sign = if (d * 7 + 3) % 5 < 2 { -1.0 } else { 1.0 };
        g[d] = sign * (0.5 + 0.5 * u) * (x0[d].abs() + floor) * 1e3 / span;
    }
    g
}

/// The size below which a component is measured against `atol`'s scale
/// (under pure absolute control, `rtol = 0`, a thousand times `atol`).
pub(crate) fn floor(rtol: f64, atol: f64) -> f64 {
    if rtol > 0.0 { atol / rtol } else { 1e3 * atol }
}

/// The power of two to scale the probe (and its forcing) by: 1 unless it
/// has grown past 2⁶⁰ times the state's size (an unstable model over a
/// long run), which would end in an overflow.
pub(crate) fn rescale<const N: usize>(s: &[f64; N], x: &[f64; N], floor: f64) -> f64 {
    let mut size = 0.0_f64;
    for d in 0..N {
        size = size.max(s[d].abs() / (x[d].abs() + floor));
    }
    if size.is_finite() && size > 2f64.powi(60) {
        (-size.log2().floor()).exp2()
    } else {
        1.0
    }
}

/// The probe's first stage `J(t, x)·s + g` (`None`: no `state_jvp`).
pub(crate) fn first_stage<M: Rhs<N> + ?Sized, const N: usize>(
    m: &M,
    t: f64,
    x: &[f64; N],
    p: &M::P,
    s: &[f64; N],
    g: &[f64; N],
) -> Option<[f64; N]> {
    m.state_jvp(t, x, p, s)
        .map(|js| combine(g, 1.0, &[1.0], &[js]))
}

/// The step's stages and the probe's together, each stage by one
/// [`Rhs::eval_state_jvp`] (for `rhs!` models one pass of the JVP, where
/// `stages` takes an evaluation and a JVP): the same values, bit for bit,
/// as `explicit::stages` and [`stages`] give. The probe's are `None` for
/// a model without `state_jvp`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn with_stages<M: Rhs<N> + ?Sized, const N: usize, const S: usize>(
    m: &M,
    tab: &Tableau<S>,
    p: &M::P,
    (t, h, x): (f64, f64, &[f64; N]),
    k1: Option<[f64; N]>,
    (s, g): (&[f64; N], &[f64; N]),
    ds1: Option<[f64; N]>,
    at: StepAt,
    stats: &mut Stats,
) -> ([[f64; N]; S], Option<[[f64; N]; S]>) {
    let mut k = [[0.0; N]; S];
    let mut ds = [[0.0; N]; S];
    let mut ok = true;
    for i in 0..S {
        let xi = combine(x, h, &tab.a[i][..i], &k[..i]);
        let si = combine(s, h, &tab.a[i][..i], &ds[..i]);
        let ti = stage_time(t, tab.c[i], h, at.lim);
        let (known_k, known_ds) = if i == 0 { (k1, ds1) } else { (None, None) };
        match (known_k, known_ds) {
            (Some(ki), Some(dsi)) => (k[i], ds[i]) = (ki, dsi),
            (Some(ki), None) => {
                k[i] = ki;
                stats.probe_evals += 1;
                match first_stage(m, ti, &xi, p, &si, g) {
                    Some(d) => ds[i] = d,
                    None => ok = false,
                }
            }
            (None, _) => {
                stats.rhs_evals += 1;
                stats.probe_evals += 1;
                let (f, js) = m.eval_state_jvp(ti, &xi, p, &si);
                k[i] = f;
                match js {
                    Some(js) => ds[i] = combine(g, 1.0, &[1.0], &[js]),
                    None => ok = false,
                }
            }
        }
    }
    (k, ok.then_some(ds))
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
    (s, g): (&[f64; N], &[f64; N]),
    ds1: Option<[f64; N]>,
    at: StepAt,
    stats: &mut Stats,
) -> Result<Option<[[f64; N]; S]>, Error> {
    let mut ds = [[0.0; N]; S];
    ds[0] = match ds1 {
        Some(d) => d,
        None => {
            stats.probe_evals += 1;
            match first_stage(m, t, x, p, s, g) {
                Some(d) => d,
                None => return Ok(None),
            }
        }
    };
    for i in 1..S {
        let xi = combine(x, h, &tab.a[i][..i], &k[..i]);
        let si = combine(s, h, &tab.a[i][..i], &ds[..i]);
        stats.probe_evals += 1;
        match first_stage(m, stage_time(t, tab.c[i], h, at.lim), &xi, p, &si, g) {
            Some(d) => ds[i] = d,
            None => return Ok(None),
        }
    }
    Ok(Some(ds))
}
