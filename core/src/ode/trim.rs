//! Trims: a steady state with chosen unknowns. Some states are held at
//! their value (a speed), as many parameters are free instead (a drive
//! torque), and ignorable coordinates (a distance, a heading, whose
//! derivative never vanishes and feeds nothing back) are left out of the
//! equations. With `z` the free states and parameters, Newton solves the
//! remaining rows `G(z) = 0` of `f`; the stability verdict is the
//! eigenvalues of `∂f/∂x` over the states that are not ignorable (the
//! held ones included: a speed's mode is the car's), and the gradient of
//! a trimmed quantity is the implicit function theorem's — one transposed
//! solve with `∂G/∂z` and one VJP of the model, whatever the parameters.
//!
//! Newton's steps are measured as the integrator measures its errors, each
//! unknown in its own units (`|Δzⱼ| ≤ rtol·|zⱼ| + atol`), not by one
//! absolute residual across mixed units (N against rad/s); it stops when
//! they are that small, or when they stop shrinking at round-off.

use super::validate::check_params;
use super::{RhsJvp, RhsVjp, first_non_finite};
use crate::Tangent;
use crate::error::{Error, num};
use nalgebra::{Complex, DMatrix, DVector, Schur};

/// What a trim solves for: the states held at their start value, the
/// parameters free in their stead (by the names [`crate::names`] gives),
/// and the ignorable states, whose equations are dropped and values held.
#[derive(Clone, Copy, Debug, Default)]
pub struct TrimSpec<'a> {
    pub fixed: &'a [usize],
    pub free: &'a [&'a str],
    pub ignorable: &'a [usize],
}

/// Newton's options for a trim: the step tolerances in each unknown's own
/// units, and the iteration cap (at most
/// [`MAX_NEWTON_ITERATIONS`](super::MAX_NEWTON_ITERATIONS)).
#[derive(Clone, Debug)]
pub struct TrimOptions {
    pub rtol: f64,
    pub atol: f64,
    pub max_iterations: usize,
}

impl Default for TrimOptions {
    fn default() -> Self {
        TrimOptions {
            rtol: 1e-10,
            atol: 1e-12,
            max_iterations: 50,
        }
    }
}

/// A trimmed state, the parameters with the free ones solved, and its
/// stability.
#[derive(Clone, Debug)]
pub struct Trim<const N: usize, P> {
    pub x: [f64; N],
    /// The parameters, the free ones at their trimmed values.
    pub p: P,
    /// The free parameters' values, in [`TrimSpec::free`]'s order.
    pub free: Vec<f64>,
    /// `max |fᵢ|` over the trim's equations.
    pub residual: f64,
    pub iterations: usize,
    /// The eigenvalues of `∂f/∂x` over the states that are not ignorable.
    pub eigenvalues: Vec<Complex<f64>>,
    /// Every one of them has a negative real part.
    pub stable: bool,
    t: f64,
    /// The unknown states, the free parameters' flat indices, the
    /// equations' rows, and `∂G/∂z` at the trim.
    states: Vec<usize>,
    params: Vec<usize>,
    rows: Vec<usize>,
    gz: DMatrix<f64>,
}

/// The gradient of `w·x* + w_free·p_free*` at a trim: in the parameters
/// (0 in the free ones, which the trim solves for) and in the held states'
/// values (0 in the unknown ones).
#[derive(Clone, Debug)]
pub struct TrimGradient<const N: usize, P> {
    pub p: P,
    pub x: [f64; N],
}

fn invalid(what: String) -> Error {
    Error::InvalidOption(what)
}

/// Checks the spec against `N` and `P`: indices in range and distinct, no
/// state both held and ignorable, known parameter names, and as many free
/// parameters as held states (the equations and unknowns must match).
fn resolve<P: Tangent, const N: usize>(
    spec: &TrimSpec,
) -> Result<(Vec<usize>, Vec<usize>, Vec<usize>), Error> {
    let mut seen = [false; N];
    for (what, list) in [("fixed", spec.fixed), ("ignorable", spec.ignorable)] {
        for &i in list {
            if i >= N {
                return Err(invalid(format!(
                    "trim: {what} state {i} does not exist (the model has {N} states, 0 to {})",
                    N.saturating_sub(1)
                )));
            }
            if seen[i] {
                return Err(invalid(format!(
                    "trim: state {i} is listed twice among the fixed and ignorable states: \
                     a state is one or the other"
                )));
            }
            seen[i] = true;
        }
    }
    let mut params = Vec::with_capacity(spec.free.len());
    for name in spec.free {
        let k = crate::tangent::index::<P>(name)?;
        if params.contains(&k) {
            return Err(invalid(format!("trim: parameter `{name}` is freed twice")));
        }
        params.push(k);
    }
    if params.len() != spec.fixed.len() {
        return Err(invalid(format!(
            "trim: {} held state(s) need as many free parameters (got {}): each held state \
             takes one equation's unknown, which a free parameter gives back",
            spec.fixed.len(),
            params.len()
        )));
    }
    let states: Vec<usize> = (0..N).filter(|&i| !seen[i]).collect();
    let rows: Vec<usize> = (0..N).filter(|i| !spec.ignorable.contains(i)).collect();
    if rows.is_empty() {
        return Err(invalid(
            "trim: every state is ignorable: nothing to solve".into(),
        ));
    }
    Ok((states, params, rows))
}

/// `f` at `(x, q)` and `∂G/∂z` (the trim's rows, against the unknown
/// states and the free parameters), by one JVP a column.
fn residual_and_jacobian<M: RhsJvp<N>, const N: usize>(
    m: &M,
    t: f64,
    x: &[f64; N],
    q: &M::P,
    (states, params, rows): (&[usize], &[usize], &[usize]),
) -> ([f64; N], DMatrix<f64>) {
    let n = rows.len();
    let mut g = DMatrix::zeros(n, n);
    let mut f = [0.0; N];
    let zero = M::P::zero();
    for (c, &j) in states.iter().enumerate() {
        let mut e = [0.0; N];
        e[j] = 1.0;
        let (fx, col) = m.jvp(t, x, q, &e, &zero);
        f = fx;
        for (r, &i) in rows.iter().enumerate() {
            g[(r, c)] = col[i];
        }
    }
    for (c, &k) in params.iter().enumerate() {
        let mut v = vec![0.0; M::P::DIM];
        v[k] = 1.0;
        let (fx, col) = m.jvp(t, x, q, &[0.0; N], &M::P::read_flat(&v));
        f = fx;
        for (r, &i) in rows.iter().enumerate() {
            g[(r, states.len() + c)] = col[i];
        }
    }
    (f, g)
}

/// Solves for a trim from `start` (the held and ignorable states keep
/// their values there) and `p` (the free parameters start from theirs).
///
/// ```
/// use adrift::{differentiable, rhs, Tangent};
/// use adrift::ode::{trim, trim_gradient, TrimOptions, TrimSpec};
///
/// #[derive(Clone, Copy, Debug, Tangent)]
/// struct Cart { drag: f64, push: f64 }
/// /// Speed u against quadratic drag, and the distance s it covers.
/// #[differentiable]
/// fn cart(t: f64, x: [f64; 2], p: &Cart) -> [f64; 2] {
///     [p.push - p.drag * x[0] * x[0], x[0]]
/// }
/// rhs!(CartModel = cart; 2, Cart);
///
/// // Hold the speed at 20 m/s, free the push, leave the distance out.
/// let spec = TrimSpec { fixed: &[0], free: &["push"], ignorable: &[1] };
/// let p = Cart { drag: 0.01, push: 0.0 };
/// let tr = trim(&CartModel, 0.0, [20.0, 0.0], &p, &spec, &TrimOptions::default()).unwrap();
/// assert!((tr.p.push - 4.0).abs() < 1e-12 && tr.stable); // drag · u²
/// // d push*/d drag = u², d push*/d u = 2 drag u.
/// let g = trim_gradient(&CartModel, &tr, [0.0; 2], &[1.0]).unwrap();
/// assert!((g.p.drag - 400.0).abs() < 1e-9 && (g.x[0] - 0.4).abs() < 1e-12);
/// ```
pub fn trim<M: RhsJvp<N>, const N: usize>(
    m: &M,
    t: f64,
    start: [f64; N],
    p: &M::P,
    spec: &TrimSpec,
    opts: &TrimOptions,
) -> Result<Trim<N, M::P>, Error> {
    if let Some(c) = first_non_finite(&start) {
        return Err(Error::NotFinite {
            what: "trim start",
            t,
            component: c,
        });
    }
    if !t.is_finite() {
        return Err(invalid(format!(
            "trim: the time must be finite (got {})",
            num(t)
        )));
    }
    check_params(p)?;
    let tol_ok = |v: f64| v >= 0.0 && v.is_finite();
    if !(tol_ok(opts.rtol) && tol_ok(opts.atol) && opts.rtol + opts.atol > 0.0) {
        return Err(invalid(format!(
            "trim: rtol and atol must be finite, non-negative and not both 0 (got {}, {})",
            num(opts.rtol),
            num(opts.atol)
        )));
    }
    if !(1..=super::MAX_NEWTON_ITERATIONS).contains(&opts.max_iterations) {
        return Err(invalid(format!(
            "trim: max_iterations must be 1 to {} (got {})",
            super::MAX_NEWTON_ITERATIONS,
            opts.max_iterations
        )));
    }
    if opts.rtol >= 1.0 {
        return Err(invalid(format!(
            "trim: rtol is a relative step tolerance and must be below 1 (got {}; 1e-10 is usual)",
            num(opts.rtol)
        )));
    }
    let (states, params, rows) = resolve::<M::P, N>(spec)?;
    let at = (&states[..], &params[..], &rows[..]);
    let (mut x, mut q) = (start, *p);
    let mut flat = crate::flatten(&q);
    let mut last = f64::INFINITY;
    let mut last_step: Vec<(f64, f64)> = Vec::new();
    let mut it = 0;
    loop {
        let (f, g) = residual_and_jacobian(m, t, &x, &q, at);
        if let Some(c) = first_non_finite(&f) {
            return Err(Error::NotFinite {
                what: "trim residual",
                t,
                component: c,
            });
        }
        let residual = rows.iter().fold(0.0_f64, |a, &i| a.max(f[i].abs()));
        if let Some(c) = g.iter().position(|v| !v.is_finite()) {
            return Err(Error::NotFinite {
                what: "trim Jacobian",
                t,
                component: rows[c % rows.len()],
            });
        }
        if it == 0 {
            check_ignorable::<M, N>(m, t, &x, &q, spec.ignorable, &rows)?;
        }
        if it == opts.max_iterations {
            return Err(drifting::<M::P>(&states, &params, &last_step, it, residual));
        }
        let rhs = DVector::from_iterator(rows.len(), rows.iter().map(|&i| -f[i]));
        let Some(delta) = g.clone().lu().solve(&rhs) else {
            return Err(singular::<M::P>(&g, &states, &params, &rows, it));
        };
        // The step, each unknown in its own units, and relative to itself.
        let (mut size, mut rel) = (0.0_f64, 0.0_f64);
        last_step.clear();
        // (Against the larger of the value before and after the step, as
        // the integrator's error norm: a root exactly at 0 with atol = 0
        // is then a step of 1/rtol, not of ∞.)
        let measure = |from: f64, d: f64, size: &mut f64, rel: &mut f64| {
            if d != 0.0 {
                let big = from.abs().max((from + d).abs());
                *size = size.max(d.abs() / (opts.rtol * big + opts.atol));
                *rel = rel.max(d.abs() / big.max(f64::MIN_POSITIVE));
            }
        };
        for (c, &j) in states.iter().enumerate() {
            last_step.push((x[j], x[j] + delta[c]));
            measure(x[j], delta[c], &mut size, &mut rel);
            x[j] += delta[c];
        }
        for (c, &k) in params.iter().enumerate() {
            let d = delta[states.len() + c];
            last_step.push((flat[k], flat[k] + d));
            measure(flat[k], d, &mut size, &mut rel);
            flat[k] += d;
        }
        q.assign_flat(&flat);
        it += 1;
        if !size.is_finite() {
            return Err(drifting::<M::P>(&states, &params, &last_step, it, residual));
        }
        // Converged, or stagnant at round-off: steps no longer shrinking
        // and at the last digits of the unknowns (a Newton that converges
        // slowly, at a multiple root, is not stagnant: it goes on).
        let stagnant = it >= 3 && size >= 0.5 * last && rel <= 1e3 * f64::EPSILON;
        if size <= 1.0 || stagnant {
            // At the trim too: a dependence that vanished at the start
            // (through a state that was 0 there) is still one.
            check_ignorable::<M, N>(m, t, &x, &q, spec.ignorable, &rows)?;
            return finish(m, t, x, q, (states, params, rows), it);
        }
        last = size;
    }
}

/// Ignorable states must not feed the kept equations: such a state is a
/// real unknown (held, it would be a fixed state; free, a dynamic one).
fn check_ignorable<M: RhsJvp<N>, const N: usize>(
    m: &M,
    t: f64,
    x: &[f64; N],
    q: &M::P,
    ignorable: &[usize],
    rows: &[usize],
) -> Result<(), Error> {
    let zero = M::P::zero();
    for &j in ignorable {
        let mut e = [0.0; N];
        e[j] = 1.0;
        let (_, col) = m.jvp(t, x, q, &e, &zero);
        if let Some(&i) = rows.iter().find(|&&i| col[i] != 0.0) {
            return Err(invalid(format!(
                "trim: state {j} is declared ignorable, but the derivative of state {i} depends \
                 on it (∂f{i}/∂x{j} = {}): an ignorable state (a distance, a heading) feeds \
                 nothing back; hold it (`fixed`, with a free parameter) or leave it free",
                num(col[i])
            )));
        }
    }
    Ok(())
}

/// The names of the unknowns: `state j`, or the parameter's name in
/// backticks (a bare scalar's is empty: "the parameter").
fn unknown_names<P: Tangent>(states: &[usize], params: &[usize]) -> Vec<String> {
    let names = crate::names::<P>("");
    (states.iter().map(|j| format!("state {j}")))
        .chain(params.iter().map(|&k| match names[k].as_str() {
            "" => "the parameter".to_string(),
            name => format!("`{name}`"),
        }))
        .collect()
}

/// Why `∂G/∂z` is singular, when a row or a column of it is zero.
fn singular<P: Tangent>(
    g: &DMatrix<f64>,
    states: &[usize],
    params: &[usize],
    rows: &[usize],
    iteration: usize,
) -> Error {
    let names = unknown_names::<P>(states, params);
    let equations = (0..g.nrows())
        .filter(|&r| g.row(r).iter().all(|v| *v == 0.0))
        .map(|r| rows[r])
        .collect();
    let unknowns = (0..g.ncols())
        .filter(|&c| g.column(c).iter().all(|v| *v == 0.0))
        .map(|c| names[c].clone())
        .collect();
    Error::TrimSingular {
        equations,
        unknowns,
        iteration,
    }
}

/// Newton did not converge: the unknown that moved most in the last step.
fn drifting<P: Tangent>(
    states: &[usize],
    params: &[usize],
    last_step: &[(f64, f64)],
    iterations: usize,
    residual: f64,
) -> Error {
    let names = unknown_names::<P>(states, params);
    let moved = |(a, b): &(f64, f64)| (b - a).abs() / a.abs().max(b.abs()).max(f64::MIN_POSITIVE);
    let (i, &(from, to)) = (last_step.iter().enumerate())
        .max_by(|x, y| moved(x.1).total_cmp(&moved(y.1)))
        .unwrap_or((0, &(f64::NAN, f64::NAN)));
    Error::TrimFailed {
        iterations,
        residual,
        drifting: names.get(i).cloned().unwrap_or_default(),
        from,
        to,
    }
}

/// The trim's residual, `∂G/∂z` and stability at the solution.
fn finish<M: RhsJvp<N>, const N: usize>(
    m: &M,
    t: f64,
    x: [f64; N],
    q: M::P,
    (states, params, rows): (Vec<usize>, Vec<usize>, Vec<usize>),
    iterations: usize,
) -> Result<Trim<N, M::P>, Error> {
    let (f, gz) = residual_and_jacobian(m, t, &x, &q, (&states, &params, &rows));
    if let Some(c) = first_non_finite(&f) {
        return Err(Error::NotFinite {
            what: "trim residual",
            t,
            component: c,
        });
    }
    let residual = rows.iter().fold(0.0_f64, |a, &i| a.max(f[i].abs()));
    // ∂f/∂x over the dynamic states (the rows kept, as columns too).
    let n = rows.len();
    let mut jx = DMatrix::zeros(n, n);
    let zero = M::P::zero();
    for (c, &j) in rows.iter().enumerate() {
        let mut e = [0.0; N];
        e[j] = 1.0;
        let (_, col) = m.jvp(t, &x, &q, &e, &zero);
        for (r, &i) in rows.iter().enumerate() {
            jx[(r, c)] = col[i];
        }
    }
    if let Some(c) = jx.iter().position(|v| !v.is_finite()) {
        return Err(Error::NotFinite {
            what: "trim Jacobian",
            t,
            component: rows[c % n],
        });
    }
    let Some(schur) = Schur::try_new(jx, f64::EPSILON, 10_000) else {
        return Err(Error::NewtonFailed {
            iterations,
            residual,
        });
    };
    let eigenvalues: Vec<Complex<f64>> = schur.complex_eigenvalues().iter().copied().collect();
    let flat = crate::flatten(&q);
    Ok(Trim {
        x,
        p: q,
        free: params.iter().map(|&k| flat[k]).collect(),
        residual,
        iterations,
        stable: eigenvalues.iter().all(|e| e.re < 0.0),
        eigenvalues,
        t,
        states,
        params,
        rows,
        gz,
    })
}

/// `d(w·x* + w_free·p_free*)` at a trim, by the implicit function theorem:
/// one transposed solve with `∂G/∂z` and one VJP of the model. `w_free`
/// has one weight per free parameter.
pub fn trim_gradient<M: RhsVjp<N>, const N: usize>(
    m: &M,
    trim: &Trim<N, M::P>,
    w: [f64; N],
    w_free: &[f64],
) -> Result<TrimGradient<N, M::P>, Error> {
    if w_free.len() != trim.params.len() {
        return Err(Error::InvalidArgument(format!(
            "trim_gradient: one weight per free parameter ({}), got {}",
            trim.params.len(),
            w_free.len()
        )));
    }
    if let Some(c) = first_non_finite(&w) {
        return Err(Error::NotFinite {
            what: "trim cotangent",
            t: trim.t,
            component: c,
        });
    }
    if let Some(c) = w_free.iter().position(|v| !v.is_finite()) {
        return Err(Error::NotFinite {
            what: "free-parameter cotangent",
            t: trim.t,
            component: c,
        });
    }
    // ∂y/∂z: the unknown states' weights, then the free parameters'.
    let dy = DVector::from_iterator(
        trim.rows.len(),
        (trim.states.iter().map(|&j| w[j])).chain(w_free.iter().copied()),
    );
    let Some(lam) = trim.gz.transpose().lu().solve(&dy) else {
        return Err(Error::SingularJacobian {
            residual: trim.residual,
        });
    };
    let mut bar = [0.0; N];
    for (r, &i) in trim.rows.iter().enumerate() {
        bar[i] = lam[r];
    }
    let (_, _, bar_x, bar_p) = m.vjp(trim.t, &trim.x, &trim.p, &bar);
    let mut gp = crate::flatten(&bar_p);
    for v in &mut gp {
        *v = -*v;
    }
    for &k in &trim.params {
        gp[k] = 0.0;
    }
    let mut gx = [0.0; N];
    for j in 0..N {
        if !trim.states.contains(&j) {
            gx[j] = w[j] - bar_x[j];
        }
    }
    if let Some(c) = gp.iter().position(|v| !v.is_finite()) {
        return Err(Error::NotFinite {
            what: "trim gradient",
            t: trim.t,
            component: c,
        });
    }
    Ok(TrimGradient {
        p: M::P::read_flat(&gp),
        x: gx,
    })
}
