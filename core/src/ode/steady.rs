//! Steady states: `f(t, x*, p) = 0` by Newton's method, their stability,
//! and their gradients by the implicit function theorem.
//!
//! Newton: `J(xₖ) Δ = −f(xₖ)` with the Jacobian assembled from `N` JVP
//! columns and solved by LU; stop when `‖f‖∞ ≤ tol`. At the root, with
//! `J_x = ∂f/∂x` and `J_p = ∂f/∂p`, `dx*/dp = −J_x⁻¹ J_p`, so the gradient of
//! a scalar `wᵀx*` costs one transposed solve `J_xᵀ λ = w` and one VJP:
//! `d(wᵀx*)/dp = −J_pᵀ λ`. Stability: the eigenvalues of `J_x`.

use super::validate::{check_params, check_same_params};
use super::{RhsJvp, RhsVjp, first_non_finite};
use crate::Tangent;
use crate::error::{Error, num};
use nalgebra::{Complex, DMatrix, DVector, Schur};

/// A steady state and what is known about it.
#[derive(Clone, Debug)]
pub struct Steady<const N: usize> {
    pub x: [f64; N],
    /// `‖f(t, x, p)‖∞` at `x`.
    pub residual: f64,
    pub iterations: usize,
    /// `∂f/∂x` at `x`.
    pub jacobian: DMatrix<f64>,
    /// The eigenvalues of the Jacobian.
    pub eigenvalues: Vec<Complex<f64>>,
    /// All eigenvalues have a negative real part.
    pub stable: bool,
    /// The time and the parameters (flattened) it was solved for: its
    /// gradient is taken with these, and only these.
    pub(crate) t: f64,
    pub(crate) params: Vec<f64>,
}

/// The most Newton iterations [`NewtonOptions::max_iterations`] may allow:
/// Newton converges in a handful or not at all, so a larger cap only turns
/// an answer into a hang.
pub const MAX_NEWTON_ITERATIONS: usize = 10_000;

/// Newton's method options.
#[derive(Clone, Debug)]
pub struct NewtonOptions {
    /// Accept when `‖f‖∞ ≤ tol` (finite, ≥ 0).
    pub tol: f64,
    /// At most [`MAX_NEWTON_ITERATIONS`].
    pub max_iterations: usize,
}

impl Default for NewtonOptions {
    fn default() -> Self {
        NewtonOptions {
            tol: 1e-12,
            max_iterations: 50,
        }
    }
}

fn jacobian<M: RhsJvp<N>, const N: usize>(
    m: &M,
    t: f64,
    x: &[f64; N],
    p: &M::P,
) -> ([f64; N], DMatrix<f64>) {
    let mut f = [0.0; N];
    let mut j = DMatrix::zeros(N, N);
    for c in 0..N {
        let mut e = [0.0; N];
        e[c] = 1.0;
        let (fx, col) = m.jvp(t, x, p, &e, &M::P::zero());
        f = fx;
        for r in 0..N {
            j[(r, c)] = col[r];
        }
    }
    (f, j)
}

/// The time of an autonomous steady state is still an input: NaN is no time.
fn check_time(t: f64) -> Result<(), Error> {
    if t.is_finite() {
        Ok(())
    } else {
        Err(Error::InvalidOption(format!(
            "the time must be finite (got {})",
            num(t)
        )))
    }
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |a: f64, b| a.max(b.abs()))
}

/// Newton's method from `start` for `f(t, x, p) = 0`.
///
/// ```
/// use adrift::{differentiable, rhs};
/// use adrift::ode::{steady_state, NewtonOptions};
///
/// /// Logistic growth ẋ = r x (1 − x): equilibria at 0 and 1.
/// #[differentiable]
/// fn logistic(t: f64, x: [f64; 1], r: &f64) -> [f64; 1] {
///     [r * x[0] * (1.0 - x[0])]
/// }
/// rhs!(Logistic = logistic; 1, f64);
///
/// let opts = NewtonOptions::default();
/// let full = steady_state(&Logistic, 0.0, [0.7], &2.0, &opts).unwrap();
/// assert!((full.x[0] - 1.0).abs() < 1e-12 && full.residual <= opts.tol);
/// assert!(full.stable && (full.eigenvalues[0].re + 2.0).abs() < 1e-10); // f'(1) = −r
/// let empty = steady_state(&Logistic, 0.0, [0.1], &2.0, &opts).unwrap();
/// assert!(empty.x[0].abs() < 1e-12 && !empty.stable); // f'(0) = r > 0
/// ```
pub fn steady_state<M: RhsJvp<N>, const N: usize>(
    m: &M,
    t: f64,
    start: [f64; N],
    p: &M::P,
    opts: &NewtonOptions,
) -> Result<Steady<N>, Error> {
    if let Some(c) = first_non_finite(&start) {
        return Err(Error::NotFinite {
            what: "Newton start",
            t,
            component: c,
        });
    }
    check_time(t)?;
    check_params(p)?;
    if !(opts.tol >= 0.0 && opts.tol.is_finite()) {
        return Err(Error::InvalidOption(format!(
            "Newton tolerance must be finite and non-negative (got {})",
            num(opts.tol)
        )));
    }
    if opts.max_iterations > MAX_NEWTON_ITERATIONS {
        return Err(Error::InvalidOption(format!(
            "max_iterations must be at most {MAX_NEWTON_ITERATIONS} (got {})",
            opts.max_iterations
        )));
    }
    let mut x = start;
    let mut it = 0;
    loop {
        let (f, j) = jacobian(m, t, &x, p);
        if let Some(c) = first_non_finite(&f) {
            return Err(Error::NotFinite {
                what: "residual",
                t,
                component: c,
            });
        }
        if let Some(c) = j.iter().position(|v| !v.is_finite()) {
            return Err(Error::NotFinite {
                what: "Jacobian",
                t,
                component: c,
            });
        }
        let residual = inf_norm(&f);
        if residual <= opts.tol {
            // The QR iteration converges for finite matrices; the cap only
            // turns a pathological case into an error instead of a hang.
            let Some(schur) = Schur::try_new(j.clone(), f64::EPSILON, 10_000) else {
                return Err(Error::NewtonFailed {
                    iterations: it,
                    residual,
                });
            };
            let eigenvalues: Vec<Complex<f64>> =
                schur.complex_eigenvalues().iter().copied().collect();
            let stable = eigenvalues.iter().all(|e| e.re < 0.0);
            return Ok(Steady {
                x,
                residual,
                iterations: it,
                jacobian: j,
                eigenvalues,
                stable,
                t,
                params: crate::flatten(p),
            });
        }
        if it == opts.max_iterations {
            return Err(Error::NewtonFailed {
                iterations: it,
                residual,
            });
        }
        let rhs = DVector::from_iterator(N, f.iter().map(|v| -v));
        let Some(delta) = j.lu().solve(&rhs) else {
            return Err(Error::SingularJacobian { residual });
        };
        for d in 0..N {
            x[d] += delta[d];
        }
        it += 1;
    }
}

/// `∂f/∂x` at any state and its eigenvalues: the modes there, to size a
/// step (an explicit method is stable for `h·|λ|` within its region:
/// Dopri5's reaches about 3.3 on the negative real axis) or to check one.
#[derive(Clone, Debug)]
pub struct Linearisation {
    pub jacobian: DMatrix<f64>,
    pub eigenvalues: Vec<Complex<f64>>,
}

impl Linearisation {
    /// The largest `|λ|`: the fastest mode.
    pub fn spectral_radius(&self) -> f64 {
        self.eigenvalues
            .iter()
            .fold(0.0, |a: f64, e| a.max(e.norm()))
    }
}

/// The Jacobian `∂f/∂x` at `(t, x)` (from `N` JVPs, exact) and its
/// eigenvalues.
///
/// ```
/// use adrift::{differentiable, rhs};
/// use adrift::ode::linearise;
///
/// /// A wheel's spin mode (1/τ = 250 1/s) driving a slow one.
/// #[differentiable]
/// fn two(t: f64, x: [f64; 2], tau: &f64) -> [f64; 2] {
///     [-x[0] / tau, x[0] - 0.5 * x[1]]
/// }
/// rhs!(Two = two; 2, f64);
///
/// let l = linearise(&Two, 0.0, [1.0, 0.0], &0.004).unwrap();
/// assert!((l.spectral_radius() - 250.0).abs() < 1e-9);
/// assert_eq!(l.jacobian[(1, 0)], 1.0);
/// // Dopri5 is stable up to h ≈ 3.3 / 250 = 13 ms on this model.
/// ```
pub fn linearise<M: RhsJvp<N>, const N: usize>(
    m: &M,
    t: f64,
    x: [f64; N],
    p: &M::P,
) -> Result<Linearisation, Error> {
    if let Some(c) = first_non_finite(&x) {
        return Err(Error::NotFinite {
            what: "state",
            t,
            component: c,
        });
    }
    if !t.is_finite() {
        return Err(Error::InvalidArgument(format!(
            "linearise: the time must be finite (got {})",
            num(t)
        )));
    }
    check_params(p)?;
    let (_, j) = jacobian(m, t, &x, p);
    if let Some(c) = j.iter().position(|v| !v.is_finite()) {
        return Err(Error::NotFinite {
            what: "Jacobian",
            t,
            component: c % N.max(1),
        });
    }
    let Some(schur) = Schur::try_new(j.clone(), f64::EPSILON, 10_000) else {
        return Err(Error::InvalidArgument(
            "the eigenvalues of the Jacobian did not converge".into(),
        ));
    };
    Ok(Linearisation {
        eigenvalues: schur.complex_eigenvalues().iter().copied().collect(),
        jacobian: j,
    })
}

/// `d(wᵀ x*)/dp` at a steady state, by the implicit function theorem: one
/// transposed solve and one VJP.
///
/// ```
/// use adrift::{differentiable, rhs, Tangent};
/// use adrift::ode::{steady_gradient, steady_state, NewtonOptions};
///
/// #[derive(Clone, Copy, Tangent)]
/// struct Tank { a: f64, b: f64 }
/// /// Inflow a, outflow b x: the level settles at x* = a / b.
/// #[differentiable]
/// fn tank(t: f64, x: [f64; 1], p: &Tank) -> [f64; 1] {
///     [p.a - p.b * x[0]]
/// }
/// rhs!(TankModel = tank; 1, Tank);
///
/// let p = Tank { a: 3.0, b: 2.0 };
/// let s = steady_state(&TankModel, 0.0, [0.0], &p, &NewtonOptions::default()).unwrap();
/// assert!((s.x[0] - 1.5).abs() < 1e-12);
/// // d x*/d a = 1/b, d x*/d b = −a/b².
/// let g = steady_gradient(&TankModel, 0.0, &s, &p, [1.0]).unwrap();
/// assert!((g.a - 0.5).abs() < 1e-12 && (g.b + 0.75).abs() < 1e-12);
/// ```
pub fn steady_gradient<M: RhsVjp<N>, const N: usize>(
    m: &M,
    t: f64,
    steady: &Steady<N>,
    p: &M::P,
    w: [f64; N],
) -> Result<M::P, Error> {
    check_time(t)?;
    check_params(p)?;
    if t.to_bits() != steady.t.to_bits() {
        return Err(Error::Mismatch {
            what: "time",
            of: "steady state",
            component: 0,
            given: t,
            used: steady.t,
        });
    }
    check_same_params(p, &steady.params, "steady state")?;
    if let Some(c) = first_non_finite(&w) {
        return Err(Error::NotFinite {
            what: "steady-state cotangent",
            t,
            component: c,
        });
    }
    let rhs = DVector::from_iterator(N, w.iter().copied());
    let Some(lam) = steady.jacobian.transpose().lu().solve(&rhs) else {
        return Err(Error::SingularJacobian {
            residual: steady.residual,
        });
    };
    let mut bar = [0.0; N];
    for d in 0..N {
        bar[d] = lam[d];
    }
    let (_, _, _, mut bar_p) = m.vjp(t, &steady.x, p, &bar);
    bar_p.scale(-1.0);
    match crate::flatten(&bar_p).iter().position(|v| !v.is_finite()) {
        Some(c) => Err(Error::NotFinite {
            what: "steady-state gradient",
            t,
            component: c,
        }),
        None => Ok(bar_p),
    }
}
