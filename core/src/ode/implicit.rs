//! The stages of an ESDIRK step (explicit first stage, singly diagonally
//! implicit: [`kencarp4`](super::tableau::kencarp4)).
//!
//! Stage `i ≥ 1` solves `Yᵢ = zᵢ + hγ f(Tᵢ, Yᵢ)` with
//! `zᵢ = xₙ + h Σⱼ<ᵢ aᵢⱼ kⱼ`, and `kᵢ = (Yᵢ − zᵢ)/(hγ)` (the form that does
//! not amplify the iteration's error by a stiff `∂f/∂x`).
//!
//! - **Newton.** Modified Newton with the exact Jacobian `J = ∂f/∂x` at the
//!   step's start, formed from `N` JVPs of the model (no finite
//!   differences), and one LU factorisation of `I − hγJ` for all stages of
//!   the step (nalgebra). Each stage is iterated to round-off — until the
//!   update is below `NEWTON_TOL` relative to the stage, or stops shrinking
//!   there — because the derivative passes differentiate the *solution* of
//!   the stage equations (the implicit function theorem), which the
//!   computed stages must then be, to round-off. A stage that does not
//!   converge gets a Jacobian at its own iterate once; failing again, the
//!   step is rejected and retried at a quarter of its size.
//! - **Derivatives** (sens.rs, adjoint.rs): with `Jᵢ = ∂f/∂x(Tᵢ, Yᵢ)` fresh
//!   at the converged stage, the tangent is
//!   `(I − hγJᵢ) dkᵢ = Jᵢ dzᵢ + ∂f/∂p dp + ∂f/∂t dTᵢ`, and the adjoint solves
//!   the transposed system `(I − hγJᵢ)ᵀ uᵢ = k̄ᵢ` and pulls `uᵢ` back through
//!   `f` (VJPs only: no second derivatives, unlike a Rosenbrock method).
//!   Nothing of the iteration is differentiated.

use super::explicit::stage_time;
use super::options::Stats;
use super::tableau::Tableau;
use super::{Rhs, combine};
use crate::error::Error;
use nalgebra::{DMatrix, DVector, LU};

/// Newton stops when every component of the update is below this times
/// the stage's size (or `atol`'s scale for components near zero).
pub const NEWTON_TOL: f64 = 1e-13;

/// The most Newton iterations per stage before the Jacobian is refreshed
/// (and, a second time, the step is rejected).
pub const MAX_NEWTON: usize = 12;

/// `∂f/∂x` at `(t, x)`, by `N` JVPs of the model.
pub(crate) fn jacobian<M: Rhs<N> + ?Sized, const N: usize>(
    m: &M,
    t: f64,
    x: &[f64; N],
    p: &M::P,
    stats: &mut Stats,
) -> Result<DMatrix<f64>, Error> {
    let mut j = DMatrix::zeros(N, N);
    for c in 0..N {
        let mut e = [0.0; N];
        e[c] = 1.0;
        let Some(col) = m.state_jvp(t, x, p, &e) else {
            return Err(Error::InvalidOption(
                "Method::KenCarp4 needs the model's Jacobian: declare it with rhs! \
                 (or implement Rhs::state_jvp)"
                    .into(),
            ));
        };
        for r in 0..N {
            j[(r, c)] = col[r];
        }
        stats.jvp_evals += 1;
    }
    stats.jacobians += 1;
    if j.iter().any(|v| !v.is_finite()) {
        return Err(Error::NotFinite {
            what: "Jacobian",
            t,
            component: j.iter().position(|v| !v.is_finite()).unwrap_or(0) % N.max(1),
        });
    }
    Ok(j)
}

/// The LU factorisation of `I − hγJ` (or of its transpose).
pub(crate) fn iteration_matrix(
    j: &DMatrix<f64>,
    hg: f64,
    transpose: bool,
    stats: &mut Stats,
) -> LU<f64, nalgebra::Dyn, nalgebra::Dyn> {
    let n = j.nrows();
    let mut m = DMatrix::identity(n, n) - j * hg;
    if transpose {
        m.transpose_mut();
    }
    stats.factorizations += 1;
    m.lu()
}

/// `lu⁻¹ · v`, or `None` if the matrix is singular.
pub(crate) fn solve<const N: usize>(
    lu: &LU<f64, nalgebra::Dyn, nalgebra::Dyn>,
    v: &[f64; N],
) -> Option<[f64; N]> {
    let x = lu.solve(&DVector::from_column_slice(v))?;
    let mut out = [0.0; N];
    out.copy_from_slice(x.as_slice());
    out.iter().all(|v| v.is_finite()).then_some(out)
}

/// The stage values `Yᵢ = xₙ + h Σⱼ≤ᵢ aᵢⱼ kⱼ` (the diagonal included).
pub(crate) fn stage_value<const N: usize, const S: usize>(
    tab: &Tableau<S>,
    x: &[f64; N],
    h: f64,
    k: &[[f64; N]; S],
    i: usize,
) -> [f64; N] {
    combine(x, h, &tab.a[i][..=i], &k[..=i])
}

/// The stages of one ESDIRK step from `x` at `t` with step `h`; `Ok(None)`
/// when Newton's method does not converge at this `h`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn stages<M: Rhs<N> + ?Sized, const N: usize, const S: usize>(
    m: &M,
    tab: &Tableau<S>,
    t: f64,
    h: f64,
    lim: f64,
    x: &[f64; N],
    p: &M::P,
    k1: Option<[f64; N]>,
    (rtol, atol): (f64, f64),
    stats: &mut Stats,
) -> Result<Option<[[f64; N]; S]>, Error> {
    let mut k = [[0.0; N]; S];
    k[0] = match k1 {
        Some(k1) => k1,
        None => {
            stats.rhs_evals += 1;
            m.eval(t, x, p)
        }
    };
    // At the step's own start no smaller step helps: the model's failure.
    if let Some(c) = k[0].iter().position(|v| !v.is_finite()) {
        return Err(Error::NotFinite {
            what: "derivative",
            t,
            component: c,
        });
    }
    let hg = h * tab.gamma;
    if !hg.is_normal() {
        // A step so small that hγ leaves the normal floats: no stage can
        // be divided by it (the engine shrinks the step to underflow).
        return Ok(None);
    }
    let mut jac = jacobian(m, t, x, p, stats)?;
    let mut lu = iteration_matrix(&jac, hg, false, stats);
    // Components this small are measured against atol's scale.
    let floor = if rtol > 0.0 { atol / rtol } else { atol };
    for i in 1..S {
        let z = combine(x, h, &tab.a[i][..i], &k[..i]);
        let ti = stage_time(t, tab.c[i], h, lim);
        let mut solved = None;
        for attempt in 0..2 {
            if attempt == 1 {
                // A Jacobian at the stage itself, once.
                let y = combine(&z, hg, &[1.0], &[k[i - 1]]);
                jac = jacobian(m, ti, &y, p, stats)?;
                lu = iteration_matrix(&jac, hg, false, stats);
            }
            solved = newton(m, ti, &z, hg, k[i - 1], p, &lu, floor, stats);
            if solved.is_some() {
                break;
            }
        }
        let Some(y) = solved else {
            return Ok(None);
        };
        for d in 0..N {
            k[i][d] = (y[d] - z[d]) / hg;
        }
    }
    Ok(Some(k))
}

/// Modified Newton on `Y = z + hγ f(T, Y)` from the predictor `z + hγ k₀`.
#[allow(clippy::too_many_arguments)]
fn newton<M: Rhs<N> + ?Sized, const N: usize>(
    m: &M,
    t: f64,
    z: &[f64; N],
    hg: f64,
    k0: [f64; N],
    p: &M::P,
    lu: &LU<f64, nalgebra::Dyn, nalgebra::Dyn>,
    floor: f64,
    stats: &mut Stats,
) -> Option<[f64; N]> {
    let mut y = combine(z, hg, &[1.0], &[k0]);
    let mut last = f64::INFINITY;
    for it in 0..MAX_NEWTON {
        let f = m.eval(t, &y, p);
        stats.rhs_evals += 1;
        stats.newton_iterations += 1;
        let mut res = [0.0; N];
        for d in 0..N {
            res[d] = z[d] + hg * f[d] - y[d];
        }
        let dy = solve(lu, &res)?;
        let mut size = 0.0_f64;
        for d in 0..N {
            y[d] += dy[d];
            size = size.max(dy[d].abs() / (y[d].abs() + floor));
        }
        if !size.is_finite() {
            return None;
        }
        if size <= NEWTON_TOL {
            return Some(y);
        }
        // At round-off the updates stop shrinking: converged, if small.
        if it >= 2 && size >= last {
            return (size <= 1e3 * NEWTON_TOL).then_some(y);
        }
        // Diverging, or converging too slowly to finish in time.
        if it >= 1 && size > 0.9 * last {
            return None;
        }
        last = size;
    }
    None
}
