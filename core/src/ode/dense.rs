//! Dopri5's continuous extension (the interpolant of one accepted step):
//! its value, its coefficients as a linear map (for the adjoint), and its
//! derivatives in the step size and in θ (for outputs in a step whose ends
//! move with a breakpoint).

use super::tableau::DOPRI5_DENSE;

/// Dopri5's continuous extension at `t + θh` (see tableau.rs); linear in
/// `x`, `xn` and `k`, so it also maps tangents.
pub(crate) fn dense<const N: usize, const S: usize>(
    x: &[f64; N],
    xn: &[f64; N],
    k: &[[f64; N]; S],
    h: f64,
    theta: f64,
) -> [f64; N] {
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

/// The coefficients of Dopri5's continuous extension at θ, as a linear map
/// `y = (1 − c)·xₙ + c·xₙ₊₁ + h Σ wᵢ kᵢ` (expanding the form in tableau.rs).
pub(crate) fn dense_weights(theta: f64) -> (f64, [f64; 7]) {
    let th1 = 1.0 - theta;
    let (a, b, c, d) = (
        theta,
        theta * th1,
        theta * theta * th1,
        theta * theta * th1 * th1,
    );
    let mut w = [0.0; 7];
    for (i, di) in DOPRI5_DENSE.iter().enumerate() {
        w[i] = d * di;
    }
    w[0] += b - c;
    w[6] -= c;
    (a - b + 2.0 * c, w)
}

/// `(∂y/∂h, ∂y/∂θ)` of the continuous extension `y(x, xₙ₊₁, k, h, θ)` at
/// fixed `x`, `xₙ₊₁` and `k`: the terms an output picks up when its step's
/// ends move (a breakpoint moving with the parameters), where `h` and
/// `θ = (τ − t)/h` move with them.
pub(crate) fn dense_partials<const N: usize, const S: usize>(
    x: &[f64; N],
    xn: &[f64; N],
    k: &[[f64; N]; S],
    h: f64,
    theta: f64,
) -> ([f64; N], [f64; N]) {
    let (_, w) = dense_weights(theta);
    let (dc, dw) = dense_weights_dtheta(theta);
    let (mut by_h, mut by_theta) = ([0.0; N], [0.0; N]);
    for d in 0..N {
        by_theta[d] = dc * (xn[d] - x[d]);
        for i in 0..S.min(7) {
            by_h[d] += w[i] * k[i][d];
            by_theta[d] += h * dw[i] * k[i][d];
        }
    }
    (by_h, by_theta)
}

/// The θ-derivatives of [`dense_weights`].
fn dense_weights_dtheta(theta: f64) -> (f64, [f64; 7]) {
    let th1 = 1.0 - theta;
    // Of (θ, θ(1−θ), θ²(1−θ), θ²(1−θ)²):
    let (da, db, dc, dd) = (
        1.0,
        1.0 - 2.0 * theta,
        theta * (2.0 - 3.0 * theta),
        2.0 * theta * th1 * (1.0 - 2.0 * theta),
    );
    let mut w = [0.0; 7];
    for (i, di) in DOPRI5_DENSE.iter().enumerate() {
        w[i] = dd * di;
    }
    w[0] += db - dc;
    w[6] -= dc;
    (da - db + 2.0 * dc, w)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The partials against central differences of the interpolant itself.
    #[test]
    fn partials_are_the_interpolants_derivatives() {
        let x = [0.3, -1.2];
        let xn = [0.5, -0.9];
        let k: [[f64; 2]; 7] =
            std::array::from_fn(|i| [0.1 * i as f64 - 0.2, 0.05 * (i * i) as f64]);
        let (h, theta) = (0.37, 0.61);
        let (by_h, by_theta) = dense_partials(&x, &xn, &k, h, theta);
        let e = 1e-6;
        for d in 0..2 {
            let fd_h = (dense(&x, &xn, &k, h + e, theta)[d] - dense(&x, &xn, &k, h - e, theta)[d])
                / (2.0 * e);
            let fd_t = (dense(&x, &xn, &k, h, theta + e)[d] - dense(&x, &xn, &k, h, theta - e)[d])
                / (2.0 * e);
            assert!((fd_h - by_h[d]).abs() < 1e-9, "{fd_h} vs {}", by_h[d]);
            assert!(
                (fd_t - by_theta[d]).abs() < 1e-9,
                "{fd_t} vs {}",
                by_theta[d]
            );
        }
    }
}
