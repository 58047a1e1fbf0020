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
//!   the step (lu.rs). A stage starts from the line through the two stages
//!   before it, at its node, and is iterated until the error its update
//!   leaves, estimated from the convergence rate `θ` as `θ/(1 − θ)·‖Δ‖`
//!   (Hairer & Wanner IV.8), is below [`NEWTON_KAPPA`] of the tolerance in
//!   the error norm: iterating further changes the stage by less than the
//!   step's own error, so it buys nothing. A stage that does not converge
//!   gets a Jacobian at its own iterate once; failing again, the step is
//!   rejected and retried at a quarter of its size. The iteration is a pure
//!   function of the step's start, size and the stage: every pass that
//!   solves a step again (a sensitivity run, a replay) gets the same bits.
//! - **Derivatives** (sens.rs, adjoint.rs): with `Jᵢ = ∂f/∂x(Tᵢ, Yᵢ)` fresh
//!   at the computed stage, the tangent is
//!   `(I − hγJᵢ) dkᵢ = Jᵢ dzᵢ + ∂f/∂p dp + ∂f/∂t dTᵢ`, and the adjoint solves
//!   the transposed system `(I − hγJᵢ)ᵀ uᵢ = k̄ᵢ` and pulls `uᵢ` back through
//!   `f` (VJPs only: no second derivatives, unlike a Rosenbrock method).
//!   Nothing of the iteration is differentiated. The contract, precisely:
//!   the derivative passes give the derivative of the method with its stage
//!   equations solved exactly, evaluated at the computed stages. That is the
//!   derivative of a consistent discretisation of the sensitivity equations,
//!   so it is the solution's to the run's tolerance; it differs from the
//!   derivative of the computed iterates by the iteration's own error
//!   (below `NEWTON_KAPPA` of the tolerance), which central differences of
//!   whole re-runs show as noise at that level. Forward and adjoint are
//!   exact transposes of each other (the dot-product identity to
//!   round-off).

use super::explicit::stage_time;
use super::options::Stats;
use super::tableau::Tableau;
use super::{Rhs, combine};
use crate::error::Error;

/// Newton stops when the error left in the stage, estimated from the
/// convergence rate, is below this fraction of the tolerance
/// (`rtol·|Y| + atol` in every component): the stage's error is then a
/// small part of the step's local error (SUNDIALS' ESDIRK takes 0.1,
/// Hairer's RADAU5 0.03; the derivative passes' central-difference checks
/// want the smaller).
pub const NEWTON_KAPPA: f64 = 0.01;

/// A stage whose update is this small relative to itself is converged
/// whatever the tolerance (round-off: no further iteration helps).
const ROUND_OFF: f64 = 1e-14;

/// The most Newton iterations per stage before the Jacobian is refreshed
/// (and, a second time, the step is rejected).
pub const MAX_NEWTON: usize = 12;

/// `∂f/∂x` at `(t, x)`, by `N` JVPs of the model, row-major.
pub(crate) fn jacobian<M: Rhs<N> + ?Sized, const N: usize>(
    m: &M,
    t: f64,
    x: &[f64; N],
    p: &M::P,
    stats: &mut Stats,
) -> Result<Vec<f64>, Error> {
    let mut j = vec![0.0; N * N];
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
            j[r * N + c] = col[r];
        }
        stats.jvp_evals += 1;
    }
    stats.jacobians += 1;
    if let Some(at) = j.iter().position(|v| !v.is_finite()) {
        return Err(Error::NotFinite {
            what: "Jacobian",
            t,
            component: at / N,
        });
    }
    Ok(j)
}

/// The LU factorisation of `I − hγJ` (`transpose`: to solve with its
/// transpose, [`solve`] then applying `(I − hγJ)⁻ᵀ`).
pub(crate) fn iteration_matrix<const N: usize>(
    j: &[f64],
    hg: f64,
    transpose: bool,
    stats: &mut Stats,
) -> Lu<N> {
    let mut m: Vec<f64> = j.iter().map(|v| -hg * v).collect();
    for d in 0..N {
        m[d * N + d] += 1.0;
    }
    stats.factorizations += 1;
    Lu {
        lu: super::lu::Lu::new(m),
        transpose,
    }
}

/// A factorised iteration matrix, solved with as itself or as its transpose.
pub(crate) struct Lu<const N: usize> {
    lu: super::lu::Lu<N>,
    transpose: bool,
}

/// `lu⁻¹ · v` (or `lu⁻ᵀ · v`), or `None` if the matrix is singular.
pub(crate) fn solve<const N: usize>(lu: &Lu<N>, v: &[f64; N]) -> Option<[f64; N]> {
    if lu.transpose {
        lu.lu.solve_transpose(v)
    } else {
        lu.lu.solve(v)
    }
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

/// The stages of one ESDIRK step from `x` at `t` with step `h`, and the
/// factorised iteration matrix the last stage was solved with (the
/// probe's preconditioner, probe.rs); `Ok(None)` when Newton's method does
/// not converge at this `h`.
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
) -> Result<Option<([[f64; N]; S], Lu<N>)>, Error> {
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
    // The convergence rate's factor θ/(1 − θ), carried from stage to stage
    // of the step (a stage's first update has no rate of its own).
    let mut eta: f64 = 1.0;
    for i in 1..S {
        let z = combine(x, h, &tab.a[i][..i], &k[..i]);
        let ti = stage_time(t, tab.c[i], h, lim);
        let mut solved = None;
        // As RADAU5 does: the last rate, relaxed towards 1.
        eta = eta.max(f64::EPSILON).powf(0.8);
        for attempt in 0..2 {
            if attempt == 1 {
                // A Jacobian at the stage itself, once.
                let y = combine(&z, hg, &[1.0], &[k[i - 1]]);
                jac = jacobian(m, ti, &y, p, stats)?;
                lu = iteration_matrix(&jac, hg, false, stats);
                eta = 1.0;
            }
            let stage = Stage {
                t: ti,
                z: &z,
                hg,
                tols: (rtol, atol),
            };
            solved = newton(m, &stage, predict(tab, &k, i), p, &lu, &mut eta, stats);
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
    Ok(Some((k, lu)))
}

/// The predicted slope of stage `i`: the line through the two stages
/// before it, at its node (the stage before, for the first implicit one).
pub(crate) fn predict<const N: usize, const S: usize>(
    tab: &Tableau<S>,
    k: &[[f64; N]; S],
    i: usize,
) -> [f64; N] {
    if i < 2 || tab.c[i - 1] == tab.c[i - 2] {
        return k[i - 1];
    }
    let w = (tab.c[i] - tab.c[i - 1]) / (tab.c[i - 1] - tab.c[i - 2]);
    let mut out = k[i - 1];
    for d in 0..N {
        out[d] += w * (k[i - 1][d] - k[i - 2][d]);
    }
    out
}

/// One implicit stage's equation `Y = z + hγ f(T, Y)`, and the tolerances
/// its error is measured in.
struct Stage<'a, const N: usize> {
    t: f64,
    z: &'a [f64; N],
    hg: f64,
    tols: (f64, f64),
}

/// Modified Newton on `Y = z + hγ f(T, Y)` from the predictor `z + hγ k₀`,
/// stopped by the convergence-rate test ([`NEWTON_KAPPA`]); `None` when it
/// diverges or would not converge in [`MAX_NEWTON`] iterations.
fn newton<M: Rhs<N> + ?Sized, const N: usize>(
    m: &M,
    st: &Stage<'_, N>,
    k0: [f64; N],
    p: &M::P,
    lu: &Lu<N>,
    eta: &mut f64,
    stats: &mut Stats,
) -> Option<[f64; N]> {
    let (rtol, atol) = st.tols;
    let mut y = combine(st.z, st.hg, &[1.0], &[k0]);
    let mut last = f64::INFINITY;
    for it in 0..MAX_NEWTON {
        let f = m.eval(st.t, &y, p);
        stats.rhs_evals += 1;
        stats.newton_iterations += 1;
        let mut res = [0.0; N];
        for d in 0..N {
            res[d] = st.z[d] + st.hg * f[d] - y[d];
        }
        let dy = solve(lu, &res)?;
        // The update in units of the tolerance, and relative to the stage.
        let (mut size, mut rel) = (0.0_f64, 0.0_f64);
        for d in 0..N {
            y[d] += dy[d];
            let w = rtol * y[d].abs() + atol;
            size = size.max(if w > 0.0 { dy[d].abs() / w } else { 0.0 });
            rel = rel.max(dy[d].abs() / y[d].abs().max(f64::MIN_POSITIVE));
        }
        if !(size.is_finite() && rel.is_finite()) {
            return None;
        }
        if rel <= ROUND_OFF {
            return Some(y);
        }
        if it > 0 {
            let theta = size / last;
            // Diverging, or converging too slowly to finish in time.
            if theta >= 0.9 {
                return None;
            }
            *eta = theta / (1.0 - theta);
        }
        if *eta * size <= NEWTON_KAPPA {
            return Some(y);
        }
        last = size;
    }
    None
}
