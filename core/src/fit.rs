//! Fitting a simulation's parameters to sampled outputs: Levenberg–Marquardt
//! (MINPACK's, from the `levenberg-marquardt` crate) fed by exact
//! Jacobians of the residuals.
//!
//! Each evaluation is one run with forward sensitivities in every free
//! parameter ([`simulate_jvp`], the directions in
//! one pass): the outputs `y_c(t_i, x(t_i), p)` at the sample times come
//! from the dense output, and `∂y/∂θ = ∂y/∂x · ∂x/∂θ + ∂y/∂p · ∂p/∂θ`.
//! The derivatives are those of the discrete solution — what the solver
//! computed — so the Jacobian is exact, not a finite difference.
//!
//! Why forward mode and not the adjoint: Levenberg–Marquardt needs the
//! whole `m × n` Jacobian. Forward sensitivities give it a column per
//! parameter, all in one run, each adding about 0.26 of a plain run; the
//! discrete adjoint gives a row per backward sweep, about 1.29 of a plain
//! run each (the guide's cost table). A fit has more residuals than
//! parameters (`m > n`, or there are no standard errors), so columns are
//! always the cheaper way to `J`, by about `5m/n`. The adjoint's place is
//! the gradient of one scalar in every parameter at once, which is what
//! [`crate::optimise`] consumes.
//!
//! Bounds are a change of variable (as in [`crate::optimise`]: a parameter in
//! `[lo, hi]` is `lo + (hi − lo)(1 + sin z)/2` of an unbounded `z`; a bound
//! is reached, never crossed, and a start on one is moved 1e-6 of the range
//! inside; a fit that ends within 1e-4 of the range from one says so). At the solution, with `r` the weighted residuals, `J` their
//! Jacobian in the parameters themselves, `m` residuals and `n` parameters,
//! the standard errors are the square roots of the diagonal of
//! `s² (JᵀJ)⁻¹`, `s² = rᵀr/(m − n)`, and a pair whose correlation passes
//! 0.95 in magnitude is not identifiable from these data.

use crate::Tangent;
use crate::bounds::{inverse, on_bound, transform};
use crate::ode::{Method, Options, RhsJvp, simulate_jvp};
use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt, TerminationReason};
use nalgebra::{DMatrix, DVector, Dyn, Owned};

/// A channel's output `y(t, x, p)` with its gradient `(∂y/∂x, ∂y/∂p)` —
/// from a `#[differentiable]` function's `_vjp` with weight 1.
pub type Output<'a, const N: usize, P> = &'a dyn Fn(f64, &[f64; N], &P) -> (f64, [f64; N], P);

/// One measured channel: a model output and its samples.
pub struct Channel<'a, const N: usize, P> {
    pub name: String,
    pub output: Output<'a, N, P>,
    /// One measured value per sample time.
    pub data: Vec<f64>,
    /// The residuals' weight (`1/σ` of the channel's noise: the channels'
    /// units then cancel).
    pub weight: f64,
}

/// A parameter to fit, by the name [`crate::names`] gives it, with optional
/// bounds.
#[derive(Clone, Debug, PartialEq)]
pub struct Free {
    pub name: String,
    pub bounds: Option<(f64, f64)>,
}

/// What to fit: the model's run, the sample times, the channels and the
/// free parameters; the rest of the parameters stay as `start` has them.
pub struct Problem<'a, M: RhsJvp<N>, const N: usize> {
    pub model: &'a M,
    pub span: (f64, f64),
    pub x0: [f64; N],
    /// The sample times, increasing, inside `span`.
    pub times: Vec<f64>,
    pub channels: Vec<Channel<'a, N, M::P>>,
    pub free: Vec<Free>,
    pub method: Method,
    pub options: Options,
}

/// The fit and what it says about the data.
#[derive(Clone, Debug)]
pub struct Fitted<P> {
    /// The parameters with the fitted values in place.
    pub params: P,
    /// The free parameters' fitted values and standard errors, in order.
    pub values: Vec<f64>,
    pub standard_errors: Vec<f64>,
    /// Their correlation matrix.
    pub correlation: Vec<Vec<f64>>,
    /// Pairs `(i, j, ρ)` with `|ρ| > 0.95`: not identifiable from these data.
    pub unidentifiable: Vec<(usize, usize, f64)>,
    /// Parameters the data carry no information on (`JᵀJ` singular in
    /// them: their standard error is infinite).
    pub uninformed: Vec<usize>,
    /// Parameters that ended on a bound (their standard error assumes them
    /// free, which they are not).
    pub at_bound: Vec<usize>,
    /// The unweighted residuals' RMS per channel.
    pub rms: Vec<f64>,
    /// `½ Σ r²` of the weighted residuals.
    pub cost: f64,
    /// Residual evaluations (each one run with sensitivities).
    pub evaluations: usize,
    /// Why Levenberg–Marquardt stopped.
    pub termination: String,
}

/// Why Levenberg–Marquardt stopped, in words.
fn termination(t: &TerminationReason) -> String {
    use TerminationReason as T;
    match t {
        T::ResidualsZero => "the residuals are zero (the model reproduces the data exactly)".into(),
        T::Orthogonal => "the residuals are orthogonal to every parameter direction (gtol)".into(),
        T::Converged { ftol, xtol } => match (ftol, xtol) {
            (true, true) => "the cost and the step both stopped changing (ftol and xtol)".into(),
            (true, false) => "the cost stopped changing (ftol)".into(),
            _ => "the step stopped changing the parameters (xtol)".into(),
        },
        T::NoImprovementPossible(what) => {
            format!("no further improvement is possible in f64 ({what})")
        }
        T::LostPatience => "the evaluation limit was reached before convergence".into(),
        T::Numerical(what) => format!("a residual or its Jacobian became not finite ({what})"),
        T::User(what) => format!("the model could not be evaluated ({what})"),
        T::NoParameters => "there is no parameter to fit".into(),
        T::NoResiduals => "there is no residual".into(),
        T::WrongDimensions(what) => format!("the Jacobian has the wrong shape ({what})"),
    }
}

/// The weighted residuals and their Jacobian in the parameters `θ`.
struct Evaluated {
    r: DVector<f64>,
    j: DMatrix<f64>,
}

struct Lsq<'p, 'a, M: RhsJvp<N>, const N: usize> {
    problem: &'p Problem<'a, M, N>,
    start: M::P,
    z: DVector<f64>,
    at: Option<Evaluated>,
    error: Option<crate::Error>,
    evaluations: usize,
}

impl<M: RhsJvp<N>, const N: usize> Lsq<'_, '_, M, N> {
    fn params_at(&self, theta: &[f64]) -> Result<M::P, crate::Error> {
        let mut p = self.start;
        for (f, &v) in self.problem.free.iter().zip(theta) {
            crate::set(&mut p, &f.name, v)?;
        }
        Ok(p)
    }

    /// One run with sensitivities at the parameters `θ`.
    fn evaluate(&self, theta: &[f64]) -> Result<Evaluated, crate::Error> {
        let pr = self.problem;
        let p = self.params_at(theta)?;
        let units: Vec<M::P> = (pr.free.iter())
            .map(|f| crate::unit::<M::P>(&f.name))
            .collect::<Result<_, _>>()?;
        let dirs: Vec<([f64; N], M::P)> = units.iter().map(|u| ([0.0; N], *u)).collect();
        let (sol, tan) = simulate_jvp(
            pr.model,
            pr.span,
            pr.x0,
            &p,
            &dirs,
            pr.method,
            &pr.options,
            &pr.times,
        )?;
        let m = pr.times.len() * pr.channels.len();
        let mut r = DVector::zeros(m);
        let mut j = DMatrix::zeros(m, pr.free.len());
        for (c, ch) in pr.channels.iter().enumerate() {
            for (i, &t) in pr.times.iter().enumerate() {
                let row = c * pr.times.len() + i;
                let x = sol.outputs[i];
                let (y, gx, gp) = (ch.output)(t, &x, &p);
                r[row] = ch.weight * (y - ch.data[i]);
                for (k, u) in units.iter().enumerate() {
                    let dx = tan.outputs[k][i];
                    let d: f64 = gx.iter().zip(&dx).map(|(a, b)| a * b).sum::<f64>() + gp.dot(u);
                    j[(row, k)] = ch.weight * d;
                }
            }
        }
        if !(r.iter().chain(j.iter()).all(|v| v.is_finite())) {
            return Err(crate::Error::InvalidArgument(
                "a residual or its derivative is not finite at these parameters".into(),
            ));
        }
        Ok(Evaluated { r, j })
    }

    fn theta(&self, z: &DVector<f64>) -> (Vec<f64>, Vec<f64>) {
        (self.problem.free.iter())
            .zip(z.iter())
            .map(|(f, &z)| transform(z, f.bounds))
            .unzip()
    }
}

impl<M: RhsJvp<N>, const N: usize> LeastSquaresProblem<f64, Dyn, Dyn> for Lsq<'_, '_, M, N> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, z: &DVector<f64>) {
        self.z = z.clone();
        let (theta, _) = self.theta(z);
        self.evaluations += 1;
        match self.evaluate(&theta) {
            Ok(e) => self.at = Some(e),
            Err(e) => {
                self.at = None;
                self.error = Some(e);
            }
        }
    }

    fn params(&self) -> DVector<f64> {
        self.z.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        self.at.as_ref().map(|e| e.r.clone())
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let (_, dtheta) = self.theta(&self.z);
        self.at.as_ref().map(|e| {
            let mut j = e.j.clone();
            for (k, d) in dtheta.iter().enumerate() {
                j.column_mut(k).scale_mut(*d);
            }
            j
        })
    }
}

/// Fits `problem`'s free parameters from `start`.
///
/// ```
/// use adrift::fit::{fit, Channel, Free, Problem};
/// use adrift::ode::{Method, Options};
/// use adrift::{differentiable, rhs, Tangent};
///
/// #[derive(Clone, Copy, Debug, Tangent)]
/// struct Decay { k: f64, gain: f64 }
/// #[differentiable]
/// fn decay(_t: f64, x: [f64; 1], p: &Decay) -> [f64; 1] {
///     [p.gain - p.k * x[0]]
/// }
/// rhs!(DecayModel = decay; 1, Decay);
///
/// // Samples of x(t) = (g/k)(1 − e^{−kt}) for k = 2, g = 3.
/// let times: Vec<f64> = (1..=20).map(|i| 0.1 * i as f64).collect();
/// let data = times.iter().map(|t| 1.5 * (1.0 - (-2.0 * t).exp())).collect();
/// let state = |_t: f64, x: &[f64; 1], _p: &Decay| (x[0], [1.0], Decay::zero());
/// let problem = Problem {
///     model: &DecayModel,
///     span: (0.0, 2.0),
///     x0: [0.0],
///     times,
///     channels: vec![Channel { name: "x".into(), output: &state, data, weight: 1.0 }],
///     free: vec![
///         Free { name: "k".into(), bounds: Some((0.1, 10.0)) },
///         Free { name: "gain".into(), bounds: None },
///     ],
///     method: Method::Dopri5,
///     options: Options { rtol: 1e-12, atol: 1e-14, ..Options::default() },
/// };
/// let f = fit(&problem, &Decay { k: 1.0, gain: 1.0 }).unwrap();
/// assert!((f.values[0] - 2.0).abs() < 1e-6 && (f.values[1] - 3.0).abs() < 1e-6);
/// ```
pub fn fit<M: RhsJvp<N>, const N: usize>(
    problem: &Problem<'_, M, N>,
    start: &M::P,
) -> Result<Fitted<M::P>, crate::Error> {
    let bad = |m: String| Err(crate::Error::InvalidArgument(m));
    if problem.free.is_empty() {
        return bad("no parameter to fit".into());
    }
    let n_t = problem.times.len();
    if n_t == 0 || problem.channels.is_empty() {
        return bad("no data to fit (no sample time or no channel)".into());
    }
    if problem
        .times
        .windows(2)
        .any(|w| w[0].is_nan() || w[0] >= w[1])
        || problem.times.iter().any(|t| !t.is_finite())
    {
        return bad("the sample times must be finite and increasing".into());
    }
    for ch in &problem.channels {
        if ch.data.len() != n_t {
            return bad(format!(
                "channel `{}` has {} values for {} sample times",
                ch.name,
                ch.data.len(),
                n_t
            ));
        }
        if let Some(i) = ch.data.iter().position(|v| !v.is_finite()) {
            return bad(format!("channel `{}` value {i} is not finite", ch.name));
        }
        if !(ch.weight.is_finite() && ch.weight > 0.0) {
            return bad(format!("channel `{}` needs a positive weight", ch.name));
        }
    }
    let m = n_t * problem.channels.len();
    let n = problem.free.len();
    if m <= n {
        return bad(format!(
            "{m} residuals cannot fit {n} parameters (standard errors need more data than parameters)"
        ));
    }
    for (k, f) in problem.free.iter().enumerate() {
        if problem.free[..k].iter().any(|g| g.name == f.name) {
            return bad(format!("`{}` is a free parameter twice", f.name));
        }
    }
    let mut z0 = DVector::zeros(n);
    for (k, f) in problem.free.iter().enumerate() {
        let v = crate::get(start, &f.name).ok_or_else(|| {
            crate::unit::<M::P>(&f.name)
                .err()
                .unwrap_or(crate::Error::InvalidArgument(f.name.clone()))
        })?;
        if let Some((lo, hi)) = f.bounds
            && !(lo.is_finite()
                && hi.is_finite()
                && lo < hi
                && (hi - lo).is_finite()
                && v >= lo
                && v <= hi)
        {
            return bad(format!(
                "`{}` starts at {}, outside its bounds [{}, {}] (or the bounds are not an interval)",
                f.name,
                crate::num(v),
                crate::num(lo),
                crate::num(hi)
            ));
        }
        // On a bound the change of variable is stationary: `inverse`
        // moves the start just inside.
        z0[k] = inverse(v, f.bounds);
    }
    let mut lsq = Lsq {
        problem,
        start: *start,
        z: z0.clone(),
        at: None,
        error: None,
        evaluations: 0,
    };
    lsq.set_params(&z0);
    if let Some(e) = lsq.error.take() {
        return Err(e);
    }
    let (mut lsq, report) = LevenbergMarquardt::new()
        .with_ftol(1e-14)
        .with_xtol(1e-14)
        .with_gtol(0.0)
        .with_patience(200)
        .minimize(lsq);
    if let Some(e) = lsq.error.take()
        && lsq.at.is_none()
    {
        return Err(e);
    }
    if !report.termination.was_successful() {
        return Err(crate::Error::InvalidArgument(format!(
            "the fit did not converge: {}",
            termination(&report.termination)
        )));
    }
    let (theta, _) = lsq.theta(&lsq.z.clone());
    let at = lsq.evaluate(&theta)?;
    let params = lsq.params_at(&theta)?;
    let ssr = at.r.norm_squared();
    let s2 = ssr / (m - n) as f64;
    let jtj = at.j.transpose() * &at.j;
    // Through the SVD: a parameter the data do not move (a zero or
    // vanishing singular value) has an infinite variance, not a NaN.
    let svd = jtj.clone().svd(true, true);
    let top = svd.singular_values.iter().fold(0.0f64, |m, v| m.max(*v));
    let pinv = svd
        .pseudo_inverse(1e-13 * top)
        .unwrap_or_else(|_| DMatrix::zeros(n, n));
    let cov = &pinv * s2;
    let uninformed: Vec<usize> = (0..n)
        .filter(|&k| {
            let column = at.j.column(k).norm();
            // The component of the parameter's direction outside JᵀJ's
            // range: a direction the data never see.
            let e = DVector::from_fn(n, |i, _| if i == k { 1.0 } else { 0.0 });
            let seen = (&jtj * &pinv * &e - &e).norm();
            column == 0.0 || seen > 1e-6 || !(pinv[(k, k)].is_finite() && pinv[(k, k)] > 0.0)
        })
        .collect();
    let standard_errors: Vec<f64> = (0..n)
        .map(|k| {
            if uninformed.contains(&k) {
                f64::INFINITY
            } else {
                cov[(k, k)].sqrt()
            }
        })
        .collect();
    let mut correlation = vec![vec![0.0; n]; n];
    let mut unidentifiable = Vec::new();
    for i in 0..n {
        for k in 0..n {
            let rho = if i == k {
                1.0
            } else if uninformed.contains(&i) || uninformed.contains(&k) {
                f64::NAN
            } else {
                (cov[(i, k)] / (cov[(i, i)] * cov[(k, k)]).sqrt()).clamp(-1.0, 1.0)
            };
            correlation[i][k] = rho;
            if i < k && !rho.is_nan() && rho.abs() > 0.95 {
                unidentifiable.push((i, k, rho));
            }
        }
    }
    let at_bound: Vec<usize> = (problem.free.iter().enumerate())
        .filter(|(k, f)| on_bound(theta[*k], f.bounds, 1e-4))
        .map(|(k, _)| k)
        .collect();
    let rms = (problem.channels.iter().enumerate())
        .map(|(c, ch)| {
            let s: f64 = (0..n_t)
                .map(|i| (at.r[c * n_t + i] / ch.weight).powi(2))
                .sum();
            (s / n_t as f64).sqrt()
        })
        .collect();
    Ok(Fitted {
        params,
        values: theta,
        standard_errors,
        correlation,
        unidentifiable,
        uninformed,
        at_bound,
        rms,
        cost: 0.5 * ssr,
        evaluations: lsq.evaluations,
        termination: termination(&report.termination),
    })
}
