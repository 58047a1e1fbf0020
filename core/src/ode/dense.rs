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
