//! The interpolant of one accepted step — Dopri5's continuous extension,
//! or the cubic Hermite interpolant of the step's end values and slopes —
//! as a value, as a linear map `y = (1 − c)·xₙ + c·xₙ₊₁ + h Σ wᵢ kᵢ` (for
//! the adjoint), and its derivatives in the step size and in θ (for outputs
//! in a step whose ends move with a breakpoint, and for events).

use super::tableau::{DOPRI5_DENSE, Dense};

/// The interpolant at `t + θh`; linear in `x`, `xn` and `k`, so it also
/// maps tangents.
pub(crate) fn dense<const N: usize, const S: usize>(
    kind: Dense,
    x: &[f64; N],
    xn: &[f64; N],
    k: &[[f64; N]; S],
    h: f64,
    theta: f64,
) -> [f64; N] {
    if kind != Dense::Dopri5 {
        let (c, w) = weights::<S>(kind, theta);
        let mut out = [0.0; N];
        for d in 0..N {
            let mut z = 0.0;
            for i in 0..S {
                z += w[i] * k[i][d];
            }
            out[d] = (1.0 - c) * x[d] + c * xn[d] + h * z;
        }
        return out;
    }
    // Hairer's contd5 form (see tableau.rs).
    let mut out = [0.0; N];
    let th1 = 1.0 - theta;
    for d in 0..N {
        let r = xn[d] - x[d];
        let u = h * k[0][d] - r;
        let w = r - h * k[S - 1][d] - u;
        let mut z = 0.0;
        for (i, ki) in k.iter().enumerate() {
            z += DOPRI5_DENSE[i] * ki[d];
        }
        let z = h * z;
        out[d] = x[d] + theta * (r + th1 * (u + theta * (w + th1 * z)));
    }
    out
}

/// The coefficients `(c, w)` of the interpolant at θ as the linear map
/// `y = (1 − c)·xₙ + c·xₙ₊₁ + h Σ wᵢ kᵢ`.
pub(crate) fn weights<const S: usize>(kind: Dense, theta: f64) -> (f64, [f64; S]) {
    let th1 = 1.0 - theta;
    let mut w = [0.0; S];
    match kind {
        Dense::Dopri5 => {
            // Expanding Hairer's form.
            let (a, b, c, d) = (
                theta,
                theta * th1,
                theta * theta * th1,
                theta * theta * th1 * th1,
            );
            for (i, di) in DOPRI5_DENSE.iter().enumerate().take(S) {
                w[i] = d * di;
            }
            w[0] += b - c;
            w[S - 1] -= c;
            (a - b + 2.0 * c, w)
        }
        Dense::Hermite | Dense::None => {
            // h₀₁ = 3θ² − 2θ³; h₁₀ = θ(1 − θ)², h₁₁ = −θ²(1 − θ).
            w[0] += theta * th1 * th1;
            w[S - 1] -= theta * theta * th1;
            (theta * theta * (3.0 - 2.0 * theta), w)
        }
    }
}

/// The θ-derivatives of [`weights`].
fn weights_dtheta<const S: usize>(kind: Dense, theta: f64) -> (f64, [f64; S]) {
    let th1 = 1.0 - theta;
    let mut w = [0.0; S];
    match kind {
        Dense::Dopri5 => {
            // Of (θ, θ(1−θ), θ²(1−θ), θ²(1−θ)²):
            let (da, db, dc, dd) = (
                1.0,
                1.0 - 2.0 * theta,
                theta * (2.0 - 3.0 * theta),
                2.0 * theta * th1 * (1.0 - 2.0 * theta),
            );
            for (i, di) in DOPRI5_DENSE.iter().enumerate().take(S) {
                w[i] = dd * di;
            }
            w[0] += db - dc;
            w[S - 1] -= dc;
            (da - db + 2.0 * dc, w)
        }
        Dense::Hermite | Dense::None => {
            w[0] += th1 * (1.0 - 3.0 * theta);
            w[S - 1] -= theta * (2.0 - 3.0 * theta);
            (6.0 * theta * th1, w)
        }
    }
}

/// `(∂y/∂h, ∂y/∂θ)` of the interpolant `y(x, xₙ₊₁, k, h, θ)` at fixed `x`,
/// `xₙ₊₁` and `k`: the terms an output picks up when its step's ends move
/// (a breakpoint moving with the parameters), where `h` and `θ = (τ − t)/h`
/// move with them; `∂y/∂θ / h` is the interpolant's slope (events).
pub(crate) fn dense_partials<const N: usize, const S: usize>(
    kind: Dense,
    x: &[f64; N],
    xn: &[f64; N],
    k: &[[f64; N]; S],
    h: f64,
    theta: f64,
) -> ([f64; N], [f64; N]) {
    let (_, w) = weights::<S>(kind, theta);
    let (dc, dw) = weights_dtheta::<S>(kind, theta);
    let (mut by_h, mut by_theta) = ([0.0; N], [0.0; N]);
    for d in 0..N {
        by_theta[d] = dc * (xn[d] - x[d]);
        for i in 0..S {
            by_h[d] += w[i] * k[i][d];
            by_theta[d] += h * dw[i] * k[i][d];
        }
    }
    (by_h, by_theta)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The partials against central differences of the interpolant itself,
    /// and the linear form against the value, for both kinds.
    #[test]
    fn partials_are_the_interpolants_derivatives() {
        let x = [0.3, -1.2];
        let xn = [0.5, -0.9];
        let k: [[f64; 2]; 7] =
            std::array::from_fn(|i| [0.1 * i as f64 - 0.2, 0.05 * (i * i) as f64]);
        let (h, theta) = (0.37, 0.61);
        for kind in [Dense::Dopri5, Dense::Hermite] {
            let (by_h, by_theta) = dense_partials(kind, &x, &xn, &k, h, theta);
            let e = 1e-6;
            let y = |h: f64, th: f64| dense(kind, &x, &xn, &k, h, th);
            let (c, w) = weights::<7>(kind, theta);
            for d in 0..2 {
                let fd_h = (y(h + e, theta)[d] - y(h - e, theta)[d]) / (2.0 * e);
                let fd_t = (y(h, theta + e)[d] - y(h, theta - e)[d]) / (2.0 * e);
                assert!(
                    (fd_h - by_h[d]).abs() < 1e-9,
                    "{kind:?}: {fd_h} vs {}",
                    by_h[d]
                );
                assert!(
                    (fd_t - by_theta[d]).abs() < 1e-9,
                    "{kind:?}: {fd_t} vs {}",
                    by_theta[d]
                );
                let lin: f64 =
                    (1.0 - c) * x[d] + c * xn[d] + h * (0..7).map(|i| w[i] * k[i][d]).sum::<f64>();
                assert!((lin - y(h, theta)[d]).abs() < 1e-14);
            }
        }
        // Hermite: the ends and their slopes.
        let yh = |th: f64| dense(Dense::Hermite, &x, &xn, &k, h, th);
        assert_eq!((yh(0.0), yh(1.0)), (x, xn));
        let (_, s0) = dense_partials(Dense::Hermite, &x, &xn, &k, h, 0.0);
        let (_, s1) = dense_partials(Dense::Hermite, &x, &xn, &k, h, 1.0);
        for d in 0..2 {
            assert!((s0[d] / h - k[0][d]).abs() < 1e-14 && (s1[d] / h - k[6][d]).abs() < 1e-14);
        }
    }
}
