//! The probe: one tangent carried through every step and, in the
//! adaptive methods, held to the tolerances, so that the step sequence the
//! derivative passes freeze is one on which the derivatives are the
//! solution's.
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
//! times the steps on the seed problem.) An implicit method weighs its
//! error against its own size in the state's units, as a sensitivity's
//! is; an explicit one, component by component ([`error`]).
//!
//! The stages use [`Rhs::state_jvp`]: `dkᵢ = J(Tᵢ, Xᵢ)·(s + h Σⱼ aᵢⱼ dkⱼ) + g`
//! (the primal takes them with its own stages in one JVP pass each,
//! [`Rhs::eval_state_jvp`]). Every pass (the primal, a sensitivity run, a
//! replay from a checkpoint) computes them by the same operations, so
//! every pass takes the same steps.
//!
//! KenCarp4 carries it too: L-stable, it does not let a fast mode grow,
//! but where the state is at rest its steps grow to the span's length
//! and skip the transients a parameter starts in the tangents (1.4e-3
//! off at every rtol on a model at rest). Its probe stages solve
//! `(I − hγJᵢ) dkᵢ = Jᵢ zᵢ + g(Tᵢ)` with `Jᵢ` at each converged stage, by
//! iterating with the step's own factorisation and one JVP at the stage an
//! iteration (about two a stage; the step's starting Jacobian alone, with
//! no iteration, was off by `O(h)` wherever `J` moves and asked for 20×
//! the steps on stiff problems).
//!
//! The fixed-step methods carry it with no error control to hold it:
//! there it only watches for a step past the stability limit of a mode
//! ([`STRIKES`]), where the derivative passes are then refused.

use super::Rhs;
use super::breaks::StepAt;
use super::combine;
use super::explicit::stage_time;
use super::implicit;
use super::options::Stats;
use super::tableau::Tableau;
use crate::error::Error;

/// What became of the probe in a run, which the derivative passes consult.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Probed {
    /// Every adaptive step was controlled with the probe, every fixed
    /// step was within the stability limits.
    Yes,
    /// `Options::probe` was off: the derivatives are the discrete map's.
    Off,
    /// The model has no `state_jvp`, so nothing could check the steps.
    NoJacobian,
    /// The probe's tangent stopped being finite at `t` (a model whose
    /// derivative is singular there): the steps from `t` on were chosen
    /// without it.
    Lost { t: f64 },
    /// A fixed step `h` past the stability limit of a mode of `∂f/∂x`
    /// from `t` on (`h·|λ|` about `h_lambda`; `stable` a step that would
    /// do).
    Unstable {
        t: f64,
        h: f64,
        h_lambda: f64,
        stable: f64,
    },
}

/// Fixed steps in a row whose probe shows a mode the steps amplify and the
/// solution damps ([`growing_mode`]) that mark the steps unstable for the
/// derivatives. A mode that grows in the solution (an unstable car's) is
/// not one.
pub(crate) const STRIKES: usize = 3;

/// The probe's error norm: the RMS of its estimate `est` over the scale
/// `atol + rtol·max(|s|, |sₙ|)` in each component, and for an `implicit`
/// method `σ·(atol + rtol·max(|x|, |xₙ|))` besides, `σ` the probe's size
/// against the state's ([`size`]).
///
/// An explicit method's probe must see a fast mode grow past the
/// stability limit in whatever component it starts, however small the
/// probe is there: each component is held to its own relative accuracy.
/// (Scaled by `σ`, a 200 1/s lag at rest beside a slow state let Dopri5
/// past its limit and its derivative came out 0.6 % off at rtol 1e-4,
/// against 6e-5.)
///
/// An L-stable method lets no mode grow, and there a tangent's error
/// matters against the tangent's own size in the state's units — the
/// state's tolerance scaled by `σ`, as CVODES scales a sensitivity's
/// absolute tolerance by the parameter's (`atolS = atol/p̄`) — not against
/// a component where it happens to be small. Held to `rtol·|s|` alone, a
/// component that is a near-cancellation of larger ones asked for its
/// relative accuracy: the trimmed braking car's load transfer (`∝ Fx_f +
/// Fx_r`, the probe's slips a difference of speeds 100× larger) held
/// KenCarp4 to 1.3–2.4× the steps the state needed, with the parameters'
/// derivatives no more accurate for it. At `t₀` the probe is zero,
/// `σ = 0`, and a transient starting from rest is held to its own
/// relative accuracy.
pub(crate) fn error<const N: usize>(
    est: &[f64; N],
    (s, sn): (&[f64; N], &[f64; N]),
    (x, xn): (&[f64; N], &[f64; N]),
    opts: &super::options::Options,
    implicit: bool,
) -> f64 {
    if N == 0 {
        return 0.0;
    }
    let floor = floor(opts.rtol, opts.atol);
    let mut sigma = 0.0_f64;
    if implicit {
        for d in 0..N {
            let sd = s[d].abs().max(sn[d].abs());
            sigma = sigma.max(sd / (x[d].abs().max(xn[d].abs()) + floor));
        }
    }
    let mut sum = 0.0;
    for d in 0..N {
        let sc = opts.atol
            + opts.rtol * s[d].abs().max(sn[d].abs())
            + sigma * (opts.atol + opts.rtol * x[d].abs().max(xn[d].abs()));
        if est[d] != 0.0 {
            sum += (est[d] / sc) * (est[d] / sc);
        }
    }
    (sum / N as f64).sqrt()
}

/// `max |vᵢ| / (|xᵢ| + floor)`.
pub(crate) fn size<const N: usize>(v: &[f64; N], x: &[f64; N], floor: f64) -> f64 {
    let mut size = 0.0_f64;
    for d in 0..N {
        size = size.max(v[d].abs() / (x[d].abs() + floor));
    }
    size
}

/// `Some((h|λ|, a step that would do))` when a fixed step amplifies a
/// mode the solution damps. From three probe values `s₀, s₁, s₂` with `J sᵢ`
/// known, the increments `d₀ = s₁ − s₀`, `d₁ = s₂ − s₁` evolve by the
/// steps' homogeneous map (the forcing, nearly constant over a step,
/// cancels), so they span the modes that map favours; the Ritz values of
/// `J` on that span (a 2×2 problem, with `J d` from the `J s` known) are
/// those modes' `λ`, real or a complex pair. A value with `Re λ < 0` (the
/// solution decays) and `|R(hλ)| > 1` (the method's stability function:
/// the step grows it) is an instability of the steps: past Euler's and
/// Heun's limit of 2 on the real axis, RK4's of 2.79, or — Euler and Heun
/// hold no part of the imaginary axis — any lightly damped oscillation.
pub(crate) fn growing_mode<const N: usize, const S: usize>(
    tab: &Tableau<S>,
    h: f64,
    [(s0, j0), (s1, j1), (s2, j2)]: [([f64; N], [f64; N]); 3],
    x: &[f64; N],
    floor: f64,
) -> Option<(f64, f64)> {
    // Weighted by the state's size, so that no unit dominates.
    let w = |d: usize| x[d].abs() + floor;
    let (mut a, mut b, mut ja, mut jb) = ([0.0; N], [0.0; N], [0.0; N], [0.0; N]);
    for d in 0..N {
        a[d] = (s1[d] - s0[d]) / w(d);
        b[d] = (s2[d] - s1[d]) / w(d);
        ja[d] = (j1[d] - j0[d]) / w(d);
        jb[d] = (j2[d] - j1[d]) / w(d);
    }
    let dot = |u: &[f64; N], v: &[f64; N]| (0..N).map(|d| u[d] * v[d]).sum::<f64>();
    let (gaa, gab, gbb) = (dot(&a, &a), dot(&a, &b), dot(&b, &b));
    let det_g = gaa * gbb - gab * gab;
    // The 2×2 Ritz matrix G⁻¹H, or the Rayleigh quotient where the two
    // increments are parallel (a single real mode).
    let values: Vec<nalgebra::Complex<f64>> = if det_g > 1e-12 * gaa * gbb && det_g > 0.0 {
        let (haa, hab, hba, hbb) = (dot(&a, &ja), dot(&a, &jb), dot(&b, &ja), dot(&b, &jb));
        let m = [
            (gbb * haa - gab * hba) / det_g,
            (gbb * hab - gab * hbb) / det_g,
            (gaa * hba - gab * haa) / det_g,
            (gaa * hbb - gab * hab) / det_g,
        ];
        let (tr, det) = (m[0] + m[3], m[0] * m[3] - m[1] * m[2]);
        let disc = nalgebra::Complex::new(tr * tr / 4.0 - det, 0.0).sqrt();
        let half = nalgebra::Complex::new(tr / 2.0, 0.0);
        vec![half + disc, half - disc]
    } else if gbb > 0.0 {
        vec![nalgebra::Complex::new(dot(&b, &jb) / gbb, 0.0)]
    } else {
        return None;
    };
    values
        .into_iter()
        .filter(|l| l.re.is_finite() && l.im.is_finite() && l.re < 0.0)
        .map(|l| l * h)
        .filter(|&z| stability(tab, z).norm() > 1.0 + 1e-9)
        .map(|z| {
            // The largest fraction of the step at which |R| ≤ 1, by bisection.
            let (mut lo, mut hi) = (0.0, 1.0);
            for _ in 0..40 {
                let mid = 0.5 * (lo + hi);
                if stability(tab, z * mid).norm() <= 1.0 {
                    lo = mid
                } else {
                    hi = mid
                }
            }
            (z.norm(), 0.9 * lo * h)
        })
        .max_by(|p, q| p.0.total_cmp(&q.0))
}

/// The stability function `R(z)` of an explicit tableau: one step of
/// `y′ = λy` from `y = 1` with `z = hλ`.
fn stability<const S: usize>(
    tab: &Tableau<S>,
    z: nalgebra::Complex<f64>,
) -> nalgebra::Complex<f64> {
    let one = nalgebra::Complex::new(1.0, 0.0);
    let mut k = [nalgebra::Complex::new(0.0, 0.0); S];
    for i in 0..S {
        let mut arg = one;
        for j in 0..i {
            arg += k[j] * tab.a[i][j];
        }
        k[i] = z * arg;
    }
    let mut r = one;
    for i in 0..S {
        r += k[i] * tab.b[i];
    }
    r
}

/// The probe's forcing `g(t) = g₀ (1 + (t − t₀)/(t₁ − t₀))`: a fixed
/// deterministic direction `g₀`, every component of size 0.5 to 1 with
/// mixed signs, scaled by the state's size (`|x₀| + floor`) per length of
/// the span, times 10³ — the probe moves each state by about a thousand
/// times its own size over the run, so that its error is measured against
/// `rtol` of its size, not `atol` (it is linear: its size is free). It
/// drifts in time so that the probe never sits exactly at a fixed point of
/// a fast mode: a constant forcing let it reach one in floating point
/// (every stage exactly zero in that mode), blind to an unstable step
/// there while the adjoint, which has no such fixed point, blew up.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Forcing<const N: usize> {
    g: [f64; N],
    t0: f64,
    rate: f64,
}

impl<const N: usize> Forcing<N> {
    pub(crate) fn new(x0: &[f64; N], floor: f64, (t0, t1): (f64, f64)) -> Self {
        let mut g = [0.0; N];
        for d in 0..N {
            // The golden ratio's fractional parts are equidistributed: no
            // two components alike, no component zero.
            let u = ((d as f64 + 1.0) * 0.618_033_988_749_895).fract();
            let sign = if (d * 7 + 3) % 5 < 2 { -1.0 } else { 1.0 };
            g[d] = sign * (0.5 + 0.5 * u) * (x0[d].abs() + floor) * 1e3 / (t1 - t0);
        }
        Forcing {
            g,
            t0,
            rate: 1.0 / (t1 - t0),
        }
    }

    /// `g(t + dt)`, with `t − t₀` taken before `dt` is added: far from the
    /// time origin `t + c·h` rounds to the spacing of `t` (2 at 1e16),
    /// and a forcing read at the rounded stage times is not smooth.
    pub(crate) fn at(&self, t: f64, dt: f64) -> [f64; N] {
        let f = 1.0 + ((t - self.t0) + dt) * self.rate;
        self.g.map(|v| v * f)
    }

    pub(crate) fn scaled(&self, c: f64) -> Self {
        Forcing {
            g: self.g.map(|v| v * c),
            ..*self
        }
    }
}

/// The size below which a component is measured against `atol`'s scale
/// (under pure absolute control, `rtol = 0`, a thousand times `atol`).
/// Under pure relative control, `atol = 0`, the error norm has no scale
/// and any size will do but none: a state of zeros gave a probe of zeros,
/// which checked nothing (−1.2e71 by every pass where the answer was 1).
pub(crate) fn floor(rtol: f64, atol: f64) -> f64 {
    if atol == 0.0 {
        1.0
    } else if rtol > 0.0 {
        atol / rtol
    } else {
        1e3 * atol
    }
}

/// `hρ` of an explicit step, by dopri5.f's estimate on the probe or the
/// state (Hairer, Nørsett & Wanner I, §II.10): the last two stages, both
/// at `t + h`, give `hρ ≈ h‖dkₛ − dkₛ₋₁‖/‖Sₛ − Sₛ₋₁‖`; past 3.25 Dopri5 is
/// at its real-axis limit (3.3). 0 where it says nothing (a tableau whose
/// last two nodes are not both 1, as Dopri5's are, or equal stages).
pub(crate) fn stiffness<const N: usize, const S: usize>(
    tab: &Tableau<S>,
    h: f64,
    s: &[f64; N],
    ds: &[[f64; N]; S],
    sn: &[f64; N],
) -> f64 {
    if S < 2 || tab.gamma != 0.0 || tab.c[S - 1] != 1.0 || tab.c[S - 2] != 1.0 {
        return 0.0;
    }
    let before = combine(s, h, &tab.a[S - 2][..S - 2], &ds[..S - 2]);
    let (mut num, mut den) = (0.0, 0.0);
    for d in 0..N {
        num += (ds[S - 1][d] - ds[S - 2][d]).powi(2);
        den += (sn[d] - before[d]).powi(2);
    }
    if den > 0.0 {
        h * (num / den).sqrt()
    } else {
        0.0
    }
}

/// The decaying modes (eigenvalues with `Re λ < 0`) of `∂f/∂x` at
/// `(t, x)`, by `N` JVPs (counted in `evals`) and a Schur decomposition:
/// `None` for a model without forward mode; none where the Jacobian is not
/// finite or its Schur form does not converge.
pub(crate) fn decaying_modes<M: Rhs<N> + ?Sized, const N: usize>(
    m: &M,
    t: f64,
    x: &[f64; N],
    p: &M::P,
    evals: &mut usize,
) -> Option<Vec<nalgebra::Complex<f64>>> {
    let mut j = nalgebra::DMatrix::zeros(N, N);
    for c in 0..N {
        let mut e = [0.0; N];
        e[c] = 1.0;
        *evals += 1;
        let col = m.state_jvp(t, x, p, &e)?;
        for r in 0..N {
            j[(r, c)] = col[r];
        }
    }
    if N == 0 || j.iter().any(|v| !v.is_finite()) {
        return Some(Vec::new());
    }
    let Some(schur) = nalgebra::Schur::try_new(j, f64::EPSILON, 10_000) else {
        return Some(Vec::new());
    };
    Some(
        schur
            .complex_eigenvalues()
            .iter()
            .filter(|e| e.re < 0.0)
            .copied()
            .collect(),
    )
}

/// `hρ` past which a Dopri5 step is at its stability limit (dopri5.f).
pub(crate) const EDGE: f64 = 3.25;

/// The `h|λ|` an explicit method's steps are held to where the probe
/// checks them: inside Dopri5's real-axis limit of 3.3.
pub(crate) const EDGE_HOLD: f64 = 3.0;

/// The largest step an explicit method may take from `(t0, x0)` with its
/// derivatives the solution's: [`EDGE_HOLD`]` / |λ|` of the fastest
/// decaying mode of `∂f/∂x` there (`N` JVPs and an eigen-decomposition;
/// ∞ if there is none, or it cannot be formed).
///
/// The probe's error alone let steps past the limit where a fast mode's
/// tangent component is small against its slow ones: the seed's car at
/// 0.7 m/s (a 246 1/s mode) took 278 of its 438 Dopri5 steps past it, and
/// d r/d rear_scale came out 3.1e-5 off at rtol 1e-10; held to
/// `3/|λ|`, 468 steps and the derivative to 10 digits. A mode that grows
/// is the solution's own and not a bound.
pub(crate) fn stable_cap<M: Rhs<N> + ?Sized, const N: usize>(
    m: &M,
    t0: f64,
    x0: &[f64; N],
    p: &M::P,
    stats: &mut Stats,
) -> f64 {
    let modes = decaying_modes(m, t0, x0, p, &mut stats.probe_evals).unwrap_or_default();
    let fastest = modes.iter().fold(0.0_f64, |a, e| a.max(e.norm()));
    if fastest > 0.0 {
        EDGE_HOLD / fastest
    } else {
        f64::INFINITY
    }
}

/// How far the probe grew over a run: each component's largest `|s|` and
/// the state's largest `|x|`, in the probe's current units (its
/// rescalings applied to the peaks as to the probe), and its value at the
/// end. The step loop keeps it beside the cursor, which the checkpoints
/// copy and which needs none of it. [`Growth::gain`] weighs each component by the state's own largest
/// size, a scale fixed over the run: against the state's size at the time,
/// a state starting from rest made the probe's first steps its peak (the
/// seed's step steer read 700 at atol 1e-15).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Growth<const N: usize> {
    pub probe_peak: [f64; N],
    pub state_peak: [f64; N],
    pub last: [f64; N],
    /// The base-2 logarithm of the rescalings so far (which an earlier
    /// piece's peaks have not had, [`Growth::then`]).
    pub shift: f64,
}

impl<const N: usize> Growth<N> {
    /// Nothing seen yet, from the state `x0`.
    pub(crate) fn start(x0: &[f64; N]) -> Self {
        Growth {
            probe_peak: [0.0; N],
            state_peak: x0.map(f64::abs),
            last: [0.0; N],
            shift: 0.0,
        }
    }

    /// After an accepted step to `x` with the probe `s`, rescaled so far by
    /// `2^shift`.
    pub(crate) fn step(&mut self, s: &[f64; N], x: &[f64; N], shift: f64) {
        let c = (shift - self.shift).exp2();
        for d in 0..N {
            self.probe_peak[d] = (self.probe_peak[d] * c).max(s[d].abs());
            self.state_peak[d] = self.state_peak[d].max(x[d].abs());
            self.last[d] = s[d];
        }
        self.shift = shift;
    }

    /// This piece's growth followed by a later piece's (which carried the
    /// probe on from this one's end).
    pub(crate) fn then(&self, later: &Growth<N>) -> Growth<N> {
        let mut g = *later;
        let carried = later.shift.exp2();
        for d in 0..N {
            g.probe_peak[d] = later.probe_peak[d].max(self.probe_peak[d] * carried);
            g.state_peak[d] = later.state_peak[d].max(self.state_peak[d]);
        }
        g.shift += self.shift;
        g
    }

    /// The probe's largest size against its size at the end, each
    /// component weighed by the state's largest `|x|` plus `floor`: at
    /// least 1, ∞ where the probe ended at zero after growing.
    pub(crate) fn gain(&self, floor: f64) -> f64 {
        let weigh = |v: &[f64; N]| {
            (0..N).fold(0.0_f64, |m, d| {
                m.max(v[d].abs() / (self.state_peak[d] + floor))
            })
        };
        let (peak, last) = (weigh(&self.probe_peak), weigh(&self.last));
        if peak == 0.0 {
            1.0
        } else if last == 0.0 {
            f64::INFINITY
        } else {
            (peak / last).max(1.0)
        }
    }
}

/// The power of two to scale the probe (and its forcing) by: 1 unless it
/// has grown past 2⁶⁰ times the state's size (an unstable model over a
/// long run), which would end in an overflow.
pub(crate) fn rescale<const N: usize>(s: &[f64; N], x: &[f64; N], floor: f64) -> f64 {
    let size = size(s, x, floor);
    if size.is_finite() && size > 2f64.powi(60) {
        (-size.log2().floor()).exp2()
    } else {
        1.0
    }
}

/// The probe's stage `J(tᵢ, x)·s + g` (`None`: no `state_jvp`), with `g`
/// the forcing at the stage ([`Forcing::at`]).
pub(crate) fn first_stage<M: Rhs<N> + ?Sized, const N: usize>(
    m: &M,
    ti: f64,
    x: &[f64; N],
    p: &M::P,
    s: &[f64; N],
    g: &[f64; N],
) -> Option<[f64; N]> {
    m.state_jvp(ti, x, p, s)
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
    (s, g): (&[f64; N], &Forcing<N>),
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
                match first_stage(m, ti, &xi, p, &si, &g.at(t, tab.c[i] * h)) {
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
                    Some(js) => ds[i] = combine(&g.at(t, tab.c[i] * h), 1.0, &[1.0], &[js]),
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
    (s, g): (&[f64; N], &Forcing<N>),
    ds1: Option<[f64; N]>,
    at: StepAt,
    pre: Option<Preconditioner<'_, N>>,
    stats: &mut Stats,
) -> Result<Option<[[f64; N]; S]>, Error> {
    let mut ds = [[0.0; N]; S];
    ds[0] = match ds1 {
        Some(d) => d,
        None => {
            stats.probe_evals += 1;
            match first_stage(m, t, x, p, s, &g.at(t, 0.0)) {
                Some(d) => d,
                None => return Ok(None),
            }
        }
    };
    if tab.gamma != 0.0 {
        return implicit_stages(m, tab, p, (t, h, x), k, (s, g), ds, at, pre, stats);
    }
    for i in 1..S {
        let xi = combine(x, h, &tab.a[i][..i], &k[..i]);
        let si = combine(s, h, &tab.a[i][..i], &ds[..i]);
        stats.probe_evals += 1;
        let gi = g.at(t, tab.c[i] * h);
        match first_stage(m, stage_time(t, tab.c[i], h, at.lim), &xi, p, &si, &gi) {
            Some(d) => ds[i] = d,
            None => return Ok(None),
        }
    }
    Ok(Some(ds))
}

/// What an ESDIRK's probe stages are solved with: the factorised
/// `I − hγJ` the trial step's stages were (`J` at the step's start, or at
/// a stage where Newton refreshed it), and the tolerances.
pub(crate) type Preconditioner<'a, const N: usize> = (&'a implicit::Lu<N>, (f64, f64));

/// Iterations of a probe stage before its own Jacobian is formed instead.
const MAX_PROBE_ITERATIONS: usize = 6;

/// An ESDIRK's probe stages: `(I − hγJᵢ) dkᵢ = Jᵢ zᵢ + g(Tᵢ)` with
/// `zᵢ = s + h Σⱼ<ᵢ aᵢⱼ dkⱼ` and `Jᵢ` at the converged stage. Each is
/// solved by iterating `dk ← dk + (I − hγJ)⁻¹ rᵢ(dk)` on its residual
/// `rᵢ(dk) = Jᵢ(zᵢ + hγ dk) + g − dk` (one JVP at the stage an iteration)
/// with the step's factorisation, from the previous stage's value, until
/// the error left is below `NEWTON_KAPPA` of the tolerance, as the stages
/// themselves are. The step's `J` on the left only sets how fast it
/// converges (`Jᵢ` on the right gives the fixed point), where solving with
/// it alone was `O(h)` off and asked for 20× the steps on stiff problems.
/// A stage that does not converge in [`MAX_PROBE_ITERATIONS`] gets its
/// own Jacobian and LU (`N` JVPs), as every stage took before.
#[allow(clippy::too_many_arguments)]
fn implicit_stages<M: Rhs<N> + ?Sized, const N: usize, const S: usize>(
    m: &M,
    tab: &Tableau<S>,
    p: &M::P,
    (t, h, x): (f64, f64, &[f64; N]),
    k: &[[f64; N]; S],
    (s, g): (&[f64; N], &Forcing<N>),
    mut ds: [[f64; N]; S],
    at: StepAt,
    pre: Option<Preconditioner<'_, N>>,
    stats: &mut Stats,
) -> Result<Option<[[f64; N]; S]>, Error> {
    let hg = h * tab.gamma;
    // The convergence rate's factor θ/(1 − θ), carried from stage to stage
    // and relaxed towards 1 as Newton's is (implicit.rs): a stage whose
    // first update is already below the tolerance then stops there.
    let mut eta: f64 = 1.0;
    for i in 1..S {
        let yi = implicit::stage_value(tab, x, h, k, i);
        let ti = stage_time(t, tab.c[i], h, at.lim);
        let zi = combine(s, h, &tab.a[i][..i], &ds[..i]);
        let gi = g.at(t, tab.c[i] * h);
        if let Some((lu, tols)) = pre {
            eta = eta.max(f64::EPSILON).powf(0.8);
            let start = implicit::predict(tab, &ds, i);
            match iterate(
                m,
                (ti, &yi, p),
                (&zi, &gi, hg),
                start,
                lu,
                tols,
                &mut eta,
                stats,
            ) {
                Iterated::Converged(d) => {
                    ds[i] = d;
                    continue;
                }
                Iterated::NoJacobian => return Ok(None),
                Iterated::Slow => eta = 1.0,
            }
        }
        let mut own = Stats::default();
        let jac = implicit::jacobian(m, ti, &yi, p, &mut own)?;
        let lu = implicit::iteration_matrix(&jac, hg, false, &mut own);
        stats.probe_evals += own.jvp_evals + 1;
        let Some(rhs) = first_stage(m, ti, &yi, p, &zi, &gi) else {
            return Ok(None);
        };
        let Some(d) = implicit::solve(&lu, &rhs) else {
            return Ok(None);
        };
        ds[i] = d;
    }
    Ok(Some(ds))
}

/// How a probe stage's iteration ended.
enum Iterated<const N: usize> {
    Converged([f64; N]),
    /// Not converging fast enough: the stage's own Jacobian will do.
    Slow,
    /// The model has no `state_jvp`.
    NoJacobian,
}

/// The iteration of [`implicit_stages`] for one stage.
#[allow(clippy::too_many_arguments)]
fn iterate<M: Rhs<N> + ?Sized, const N: usize>(
    m: &M,
    (ti, yi, p): (f64, &[f64; N], &M::P),
    (zi, gi, hg): (&[f64; N], &[f64; N], f64),
    mut d: [f64; N],
    lu: &implicit::Lu<N>,
    (rtol, atol): (f64, f64),
    eta: &mut f64,
    stats: &mut Stats,
) -> Iterated<N> {
    let mut last = f64::INFINITY;
    for it in 0..MAX_PROBE_ITERATIONS {
        let dir = combine(zi, hg, &[1.0], &[d]);
        stats.probe_evals += 1;
        let Some(jd) = m.state_jvp(ti, yi, p, &dir) else {
            return Iterated::NoJacobian;
        };
        let mut r = [0.0; N];
        for c in 0..N {
            r[c] = jd[c] + gi[c] - d[c];
        }
        let Some(delta) = implicit::solve(lu, &r) else {
            return Iterated::Slow;
        };
        // The update of the probe's stage value `zᵢ + hγ dk`, in units of
        // the tolerance.
        let mut size = 0.0_f64;
        for c in 0..N {
            d[c] += delta[c];
            let w = rtol * (zi[c] + hg * d[c]).abs() + atol;
            size = size.max(if w > 0.0 {
                (hg * delta[c]).abs() / w
            } else {
                0.0
            });
        }
        if !size.is_finite() {
            return Iterated::Slow;
        }
        if size == 0.0 {
            return Iterated::Converged(d);
        }
        if it > 0 {
            let theta = size / last;
            if theta >= 0.9 {
                return Iterated::Slow;
            }
            *eta = theta / (1.0 - theta);
        }
        if *eta * size <= implicit::NEWTON_KAPPA {
            return Iterated::Converged(d);
        }
        last = size;
    }
    Iterated::Slow
}
