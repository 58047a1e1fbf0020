//! Checks of derivative code: the tests adrift runs on every generated
//! function, offered to users for their own functions and custom rules.
//!
//! Over a range, in one line: `#[differentiable(check(x = -1.0..1.0))]`
//! writes a `#[test]` that runs [`gradient`] at drawn points (the runner is
//! [`Property`]). At one point: [`gradient`].
//!
//! [`gradient`] checks a JVP/VJP pair at a point three ways:
//! 1. **Finite differences.** The directional derivative `J·v` against a
//!    Romberg-extrapolated central difference along `v`: with
//!    `D(h) = (f(x+hv) − f(x−hv)) / 2h` and `R(h) = (4·D(h/2) − D(h)) / 3`,
//!    the estimate is `(16·R(h/2) − R(h)) / 15` at `h = 1e-3`. Its truncation
//!    error is O(h⁶) (negligible for a smooth function and `v` scaled to the
//!    inputs) and its rounding error about `ε‖f‖/h` ≈ 1e-12‖f‖, so the check
//!    accepts `‖fd − J·v‖∞ ≤ 1e-7·‖J·v‖∞ + 1e-9·‖f(x)‖∞`: any derivative
//!    wrong by more than one part in 10⁷ fails. Where the stencil `x ± hv`
//!    straddles a branch switch or a kink, no finite difference is a
//!    derivative: then `R(h)`, `R(h/2)`, `R(h/4)` disagree without
//!    converging like a smooth function's O(h⁴) error (each difference 8 to
//!    32 times the next), or (for a kink exactly at x) the second
//!    difference `f(x+hv) − 2f(x) + f(x−hv)` fails to scale like a smooth
//!    function's; the point is marked `fd_smooth = false`, and this
//!    comparison is skipped there (the other two checks still apply). That
//!    depends on `f` alone, so it never hides a wrong JVP, and a smooth but
//!    strongly curved `f` (a stiff tyre curve) is still compared.
//! 2. **The dot-product identity** `⟨J·v, w⟩ = ⟨v, Jᵀ·w⟩` between the JVP and
//!    the VJP, to 1e-12 relative to the sum of the magnitudes of the terms of
//!    both inner products. Where a derivative is itself a sum that cancels
//!    (it vanishes at x), no summation order agrees to 1e-12 of the tiny
//!    result, so the check also measures the rounding noise of each mode by
//!    linearity — `J·(v+u) − J·u − J·v`, `J·(3v)/3 − J·v` and the same for
//!    `Jᵀ` are zero in exact arithmetic — and accepts 16 times that noise on
//!    top. A wrong
//!    partial gives an error of the size of the result and still fails.
//! 3. **Bit-equal primals**: the primal outputs of the JVP and the VJP equal
//!    `f(x)` bit for bit.
//!
//! ```
//! use adrift::{check, differentiable};
//!
//! #[differentiable]
//! fn f(x: [f64; 2]) -> f64 {
//!     x[0].sin() * x[1].exp()
//! }
//!
//! let report = check::gradient(
//!     |x: &[f64; 2]| f(*x),
//!     |x: &[f64; 2], v: &[f64; 2]| f_jvp(*x, *v),
//!     |x: &[f64; 2], w: &f64| {
//!         let (y, (bar_x,)) = f_vjp(*x, *w);
//!         (y, bar_x)
//!     },
//!     &[0.3, -0.2],
//!     &[1.0, 0.5],
//!     &1.0,
//! );
//! report.assert_ok();
//! ```

use crate::Tangent;

mod property;
pub use property::{CASES, Property};

/// The step of the central difference (before extrapolation).
pub const FD_STEP: f64 = 1e-3;
/// Accepted finite-difference error, relative to ‖J·v‖∞.
pub const FD_RTOL: f64 = 1e-7;
/// Accepted finite-difference error, relative to ‖f(x)‖∞ (rounding).
pub const FD_FTOL: f64 = 1e-9;
/// How much a difference must shrink per halving of the step to count as
/// the O(h⁴) error of a smooth function: between this and 4 times this
/// (16 in the limit; a kink at the point gives 2, one inside the widest
/// stencil only, far more).
pub const SMOOTH_RATIO: f64 = 8.0;
/// Accepted relative violation of the dot-product identity.
pub const DOT_RTOL: f64 = 1e-12;

/// What [`gradient`] measured.
#[derive(Clone, Debug)]
pub struct Report {
    /// `J·v` from the JVP.
    pub jvp: Vec<f64>,
    /// The Romberg-extrapolated central difference along `v`.
    pub fd: Vec<f64>,
    /// `‖fd − J·v‖∞`.
    pub fd_error: f64,
    /// The accepted `fd_error`.
    pub fd_tolerance: f64,
    /// The extrapolations with steps `h` and `h/2` agree: `f` is smooth over
    /// the stencil, so `fd_error` is meaningful.
    pub fd_smooth: bool,
    /// `⟨J·v, w⟩`.
    pub dot_jvp: f64,
    /// `⟨v, Jᵀ·w⟩`.
    pub dot_vjp: f64,
    /// `|⟨J·v, w⟩ − ⟨v, Jᵀ·w⟩|` over the sum of the terms' magnitudes.
    pub dot_error: f64,
    /// The rounding noise of the two inner products, measured by linearity,
    /// relative to the same scale.
    pub dot_noise: f64,
    /// The primal outputs of the JVP and the VJP equal `f(x)` bit for bit.
    pub primal_bit_equal: bool,
}

/// A failed check, with the numbers.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CheckError {
    /// The JVP disagrees with finite differences.
    #[error("J·v differs from finite differences by {error:e} (tolerance {tolerance:e})")]
    FiniteDifference { error: f64, tolerance: f64 },
    /// The JVP and VJP are not transposes of each other.
    #[error(
        "dot-product identity violated: <Jv,w> = {jvp:e}, <v,J'w> = {vjp:e} (relative {relative:e})"
    )]
    DotProduct { jvp: f64, vjp: f64, relative: f64 },
    /// A companion's primal output differs from the function's.
    #[error("the primal output of the JVP or VJP differs from f(x) in its bits")]
    Primal,
    /// Something came out NaN or infinite.
    #[error("a derivative or finite difference is not finite")]
    NotFinite,
}

impl Report {
    /// `Ok` when all three checks pass.
    ///
    /// ```
    /// use adrift::check::{self, CheckError};
    ///
    /// // Hand-written derivatives of f(x) = x², with the VJP off by a factor 2:
    /// let report = check::gradient(
    ///     |x: &f64| x * x,
    ///     |x: &f64, v: &f64| (x * x, 2.0 * x * v),
    ///     |x: &f64, w: &f64| (x * x, x * w),
    ///     &1.5,
    ///     &1.0,
    ///     &1.0,
    /// );
    /// assert!(report.fd_error <= report.fd_tolerance); // the JVP is right
    /// assert!(matches!(report.result(), Err(CheckError::DotProduct { .. })));
    /// ```
    pub fn result(&self) -> Result<(), CheckError> {
        let finite = self.jvp.iter().chain(&self.fd).all(|v| v.is_finite())
            && self.dot_jvp.is_finite()
            && self.dot_vjp.is_finite();
        if !finite {
            return Err(CheckError::NotFinite);
        }
        if !self.primal_bit_equal {
            return Err(CheckError::Primal);
        }
        if self.fd_smooth && self.fd_error > self.fd_tolerance {
            return Err(CheckError::FiniteDifference {
                error: self.fd_error,
                tolerance: self.fd_tolerance,
            });
        }
        if self.dot_error > DOT_RTOL + 16.0 * self.dot_noise {
            return Err(CheckError::DotProduct {
                jvp: self.dot_jvp,
                vjp: self.dot_vjp,
                relative: self.dot_error,
            });
        }
        Ok(())
    }

    /// Panics with the numbers unless all three checks pass (for tests).
    ///
    /// ```should_panic
    /// // A JVP of sin that returns sin instead of cos fails the check:
    /// adrift::check::gradient(
    ///     |x: &f64| x.sin(),
    ///     |x: &f64, v: &f64| (x.sin(), x.sin() * v),
    ///     |x: &f64, w: &f64| (x.sin(), x.sin() * w),
    ///     &0.3,
    ///     &1.0,
    ///     &1.0,
    /// )
    /// .assert_ok();
    /// ```
    #[track_caller]
    pub fn assert_ok(&self) {
        if let Err(e) = self.result() {
            panic!("derivative check failed: {e}\n{self:#?}");
        }
    }
}

/// `x + h·v`, built on `x` so that its passive fields (flags, counts) are
/// the primal's, not the direction's zeros.
fn axpy<X: Tangent>(x: &X, h: f64, v: &X) -> X {
    let mut step = *v;
    step.scale(h);
    let mut out = *x;
    out.accumulate(&step);
    out
}

fn bits<R: Tangent>(r: &R) -> Vec<u64> {
    crate::flatten(r).iter().map(|v| v.to_bits()).collect()
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0_f64, |m, x| m.max(x.abs()))
}

/// The central difference of `f` along `v` with step `h`.
fn central<X: Tangent, R: Tangent>(f: &impl Fn(&X) -> R, x: &X, v: &X, h: f64) -> Vec<f64> {
    let p = crate::flatten(&f(&axpy(x, h, v)));
    let m = crate::flatten(&f(&axpy(x, -h, v)));
    p.iter().zip(&m).map(|(a, b)| (a - b) / (2.0 * h)).collect()
}

/// Romberg-extrapolated central difference of `f` at `x` along `v` (see
/// the module docs).
///
/// ```
/// use adrift::check::directional_fd;
///
/// // f(x, y) = (x y, sin x) along v = (1, 0): (y, cos x).
/// let d = directional_fd(|p: &[f64; 2]| [p[0] * p[1], p[0].sin()], &[1.0, 2.0], &[1.0, 0.0]);
/// assert!((d[0] - 2.0).abs() < 1e-10 && (d[1] - 1.0_f64.cos()).abs() < 1e-10);
/// ```
pub fn directional_fd<X: Tangent, R: Tangent>(f: impl Fn(&X) -> R, x: &X, v: &X) -> Vec<f64> {
    romberg(
        &richardson(&f, x, v, FD_STEP),
        &richardson(&f, x, v, FD_STEP / 2.0),
    )
}

fn romberg(r1: &[f64], r2: &[f64]) -> Vec<f64> {
    r1.iter()
        .zip(r2)
        .map(|(a, b)| (16.0 * b - a) / 15.0)
        .collect()
}

fn richardson<X: Tangent, R: Tangent>(f: &impl Fn(&X) -> R, x: &X, v: &X, h: f64) -> Vec<f64> {
    let d1 = central(f, x, v, h);
    let d2 = central(f, x, v, h / 2.0);
    d1.iter()
        .zip(&d2)
        .map(|(a, b)| (4.0 * b - a) / 3.0)
        .collect()
}

/// Checks a JVP/VJP pair of `f` at `x`, with tangent `v` and cotangent `w`
/// (see the module docs for the tolerances). All three closures take the
/// differentiable inputs packed into one [`Tangent`] value `X`.
///
/// ```
/// use adrift::check;
///
/// // A hand-written rule for r = √(x² + y²), as for a custom derivative:
/// let r = |p: &[f64; 2]| p[0].hypot(p[1]);
/// let report = check::gradient(
///     r,
///     |p: &[f64; 2], v: &[f64; 2]| (r(p), (p[0] * v[0] + p[1] * v[1]) / r(p)),
///     |p: &[f64; 2], w: &f64| (r(p), [p[0] * w / r(p), p[1] * w / r(p)]),
///     &[3.0, 4.0],
///     &[1.0, -0.5],
///     &1.0,
/// );
/// report.assert_ok();
/// assert!((report.jvp[0] - 0.2).abs() < 1e-15); // (3 − 2) / 5
/// assert!(report.fd_smooth && report.primal_bit_equal);
/// ```
pub fn gradient<X: Tangent, R: Tangent>(
    f: impl Fn(&X) -> R,
    jvp: impl Fn(&X, &X) -> (R, R),
    vjp: impl Fn(&X, &R) -> (R, X),
    x: &X,
    v: &X,
    w: &R,
) -> Report {
    let y = f(x);
    let (y1, jv) = jvp(x, v);
    let (y2, jtw) = vjp(x, w);
    let primal_bit_equal = bits(&y) == bits(&y1) && bits(&y) == bits(&y2);

    let jv_flat = crate::flatten(&jv);
    let r1 = richardson(&f, x, v, FD_STEP);
    let r2 = richardson(&f, x, v, FD_STEP / 2.0);
    let fd = romberg(&r1, &r2);
    let fd_error = inf_norm(
        &fd.iter()
            .zip(&jv_flat)
            .map(|(a, b)| a - b)
            .collect::<Vec<_>>(),
    );
    let fd_tolerance = FD_RTOL * inf_norm(&jv_flat) + FD_FTOL * inf_norm(&crate::flatten(&y));
    // Is the stencil free of kinks and branch switches? Two tests, each at
    // three step sizes, so that a smooth but strongly curved f (a stiff tyre
    // curve, whose higher derivatives make both differences large at h) is
    // told apart from a kink by how the differences *scale* with h:
    // - a kink exactly at x fools the comparison of extrapolations (every
    //   stencil straddles it symmetrically), but not the second difference
    //   s(h) = f(x+hv) − 2f(x) + f(x−hv): where f is smooth, s(h) − 4·s(h/2)
    //   is O(h⁴) and shrinks 16-fold per halving; at a kink it is the slope
    //   jump times h and halves with h;
    // - a switch inside the stencil makes the extrapolations R(h), R(h/2),
    //   R(h/4) disagree, not converging like the O(h⁴) error of a smooth f.
    let y_flat = crate::flatten(&y);
    let second = |h: f64| -> Vec<f64> {
        let p = crate::flatten(&f(&axpy(x, h, v)));
        let m = crate::flatten(&f(&axpy(x, -h, v)));
        p.iter()
            .zip(&m)
            .zip(&y_flat)
            .map(|((p, m), y)| p - 2.0 * y + m)
            .collect()
    };
    let diff = |a: &[f64], b: &[f64], k: f64| {
        inf_norm(&a.iter().zip(b).map(|(a, b)| a - k * b).collect::<Vec<_>>())
    };
    let (s1, s2, s3) = (
        second(FD_STEP),
        second(FD_STEP / 2.0),
        second(FD_STEP / 4.0),
    );
    let (k1, k2) = (diff(&s1, &s2, 4.0), diff(&s2, &s3, 4.0));
    // (A kink of slope jump Δ at x gives k1 ≈ Δ·h and k1/k2 ≈ 2; one inside
    // the widest stencil only, k1/k2 ≫ 16; smooth f, 16.)
    let smooth_scaling = |a: f64, b: f64| SMOOTH_RATIO * b <= a && a <= 4.0 * SMOOTH_RATIO * b;
    let no_kink = k1 <= fd_tolerance * FD_STEP || smooth_scaling(k1, k2);
    let r3 = richardson(&f, x, v, FD_STEP / 4.0);
    let (e1, e2) = (diff(&r1, &r2, 1.0), diff(&r2, &r3, 1.0));
    let no_switch = e1 <= fd_tolerance || (e2 <= fd_tolerance && smooth_scaling(e1, e2));
    let fd_smooth = no_kink && no_switch;

    let dot_jvp = jv.dot(w);
    let dot_vjp = v.dot(&jtw);
    let mag = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(p, q)| (p * q).abs()).sum::<f64>();
    let scale = mag(&jv_flat, &crate::flatten(w)) + mag(&crate::flatten(v), &crate::flatten(&jtw));
    let rel = |d: f64| if scale == 0.0 { d } else { d / scale };
    let dot_error = rel((dot_jvp - dot_vjp).abs());
    // Rounding noise by linearity, along companions u, z of v, w.
    let u = X::read_flat(&rolled(&crate::flatten(v)));
    let z = R::read_flat(&rolled(&crate::flatten(w)));
    let mut vu = *v;
    vu.accumulate(&u);
    let mut wz = *w;
    wz.accumulate(&z);
    // And along 3v, 3w: the same direction, so the same cancellations, but
    // other roundings (a factor of 2 would round the same way).
    let (mut v3, mut w3) = (*v, *w);
    v3.scale(3.0);
    w3.scale(3.0);
    let noise_jvp = (jvp(x, &vu).1.dot(w) - jvp(x, &u).1.dot(w) - dot_jvp).abs()
        + (jvp(x, &v3).1.dot(w) / 3.0 - dot_jvp).abs();
    let noise_vjp = (v.dot(&vjp(x, &wz).1) - v.dot(&vjp(x, &z).1) - dot_vjp).abs()
        + (v.dot(&vjp(x, &w3).1) / 3.0 - dot_vjp).abs();
    let dot_noise = rel(noise_jvp + noise_vjp);
    Report {
        jvp: jv_flat,
        fd,
        fd_error,
        fd_tolerance,
        fd_smooth,
        dot_jvp,
        dot_vjp,
        dot_error,
        dot_noise,
        primal_bit_equal,
    }
}

/// A second direction for the linearity test: the components rotated by
/// one and scaled by 0.7.
fn rolled(v: &[f64]) -> Vec<f64> {
    (0..v.len()).map(|i| 0.7 * v[(i + 1) % v.len()]).collect()
}
