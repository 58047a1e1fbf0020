//! ISO 4138 steady-state circular driving on the single-track car, both
//! methods: constant speed (steer raised slowly, [`at_lateral_accel`]) and
//! constant radius (speed raised in steps, [`at_radius`]); at a given `a_y`
//! the steer, the sideslip, the understeer gradient and the sideslip
//! gradient, and the characteristic (or critical) speed
//! ([`characteristic_speed`]) — each with its exact gradient with respect to
//! every vehicle parameter.
//!
//! At `a_y*` the steady state `f(x*, δ*, p) = 0` with `U r* = a_y*` fixes
//! `δ*(p)`. The gradients are derivatives of the state's own derivatives
//! `x_s = −J⁻¹ f_s` (`J = f_x`) along the steer (`s = δ`) or the speed
//! (`s = U`): `∇(cᵀ x_s) = −∇(λᵀ (f_x x_s + f_s))` with `λ = J⁻ᵀ c`, one
//! Hessian-vector product of the order-2 `single_track::rhs` (`rhs_hvp`),
//! chained through `x*(p)` and `δ*(p)` by the implicit function theorem
//! (one more transposed solve).
//!
//! The understeer gradient is `K_us = dδ/da_y − L/U²` at constant speed and
//! `K_R = dδ/da_y` at constant radius (where the Ackermann angle `L/R` is
//! fixed): with `U² = a_y R`, `K_R = (1 − R r_U) / (2 U r_δ)` (a left turn);
//! in the linear range both are the textbook's. [`circle`] takes any
//! [`Model`]: the single-track car ([`SingleTrack`]) or the double-track
//! car with roll ([`FourWheel`]), whose points carry the roll gradient.

// The cars, re-exported for the callers that name them with the circle tests.
pub use crate::car::{FourWheel, Model, SingleTrack, double_track_road};
use crate::error::{Error, num};
use crate::single_track::Vehicle;
use adrift::Tangent;
use nalgebra::{DMatrix, DVector};

/// The steady state at lateral acceleration `a_y` (m/s²) and its gradients
/// (a `P` of parameter derivatives: a [`Vehicle`] for the single-track car).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CircularPoint<P = Vehicle> {
    pub lateral_accel: f64,
    /// Road-wheel steer δ (rad), lateral velocity (m/s), yaw rate (rad/s).
    pub steer: f64,
    pub lateral_velocity: f64,
    pub yaw_rate: f64,
    /// The forward speed, m/s: the car's at constant speed, `√(a_y R)` at
    /// constant radius.
    pub speed: f64,
    /// `K_us = dδ/da_y − L/U²` at constant speed, `dδ/da_y` at constant
    /// radius; rad/(m/s²).
    pub understeer_gradient: f64,
    /// The sideslip gradient `dβ/da_y` (`β = atan(v/U)`, the method's path),
    /// rad/(m/s²).
    pub sideslip_gradient: f64,
    /// Their gradients with respect to the vehicle's parameters, at fixed
    /// `a_y` (and radius: there the `speed` entries are 0, the speed is
    /// the test's).
    pub d_steer: P,
    pub d_understeer_gradient: P,
    pub d_sideslip_gradient: P,
    /// Whether the steady state is stable (every eigenvalue of `f_x` in the
    /// open left half-plane). Past an oversteering car's steer maximum it is
    /// not: the test's driver holds it by steering, the car alone would not.
    pub stable: bool,
    /// A rolling car's roll angle (rad, positive to the outside of a left
    /// turn) and roll gradient `dφ/da_y` (rad/(m/s²)) along the path, with
    /// the latter's gradient; `None` for a car without roll.
    pub roll: Option<(f64, f64, P)>,
}

impl<P> CircularPoint<P> {
    /// The sideslip angle `atan(v/U)`, rad.
    pub fn sideslip(&self) -> f64 {
        (self.lateral_velocity / self.speed).atan()
    }
}

/// The Jacobian `f_x` at `(x, δ)`.
pub(crate) fn jacobian<M: Model<N>, const N: usize>(x: [f64; N], d: f64, p: &M::P) -> DMatrix<f64> {
    let zero = M::P::zero();
    let mut j = DMatrix::zeros(N, N);
    for k in 0..N {
        let mut e = [0.0; N];
        e[k] = 1.0;
        let c = M::jvp(x, d, p, e, 0.0, &zero);
        for i in 0..N {
            j[(i, k)] = c[i];
        }
    }
    j
}

/// The eigenvalues of `j`, `None` for a matrix with a non-finite entry
/// (nalgebra's QR iteration would not end on one) or one the iteration does
/// not converge on within its cap.
pub(crate) fn eigenvalues(j: &DMatrix<f64>) -> Option<Vec<nalgebra::Complex<f64>>> {
    if !j.iter().all(|v| v.is_finite()) {
        return None;
    }
    let schur = nalgebra::linalg::Schur::try_new(j.clone(), f64::EPSILON, 10_000)?;
    Some(schur.complex_eigenvalues().iter().copied().collect())
}

/// `m⁻¹ b` (or `m⁻ᵀ b`), `None` where `m` is singular or the solution
/// not finite.
pub(crate) fn solve<const N: usize>(
    m: &DMatrix<f64>,
    b: [f64; N],
    transposed: bool,
) -> Option<[f64; N]> {
    let lu = if transposed {
        m.transpose().lu()
    } else {
        m.clone().lu()
    };
    let x = lu.solve(&DVector::from_column_slice(&b))?;
    let mut out = [0.0; N];
    out.copy_from_slice(x.as_slice());
    out.iter().all(|v| v.is_finite()).then_some(out)
}

/// Newton on the steady state `f(x, δ) = 0` at fixed δ, from `x`.
pub(crate) fn steady<M: Model<N>, const N: usize>(
    mut x: [f64; N],
    d: f64,
    p: &M::P,
) -> Result<[f64; N], Error> {
    let norm = |f: &[f64; N]| f.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut f = M::f(x, d, p);
    for _ in 0..100 {
        let dx = solve(&jacobian::<M, N>(x, d, p), f.map(|v| -v), false).ok_or_else(singular)?;
        if (0..N).all(|i| dx[i].abs() <= 1e-14 * (1.0 + (x[i] + dx[i]).abs())) {
            for i in 0..N {
                x[i] += dx[i];
            }
            return Ok(x);
        }
        // Damped: a step that does not lower the residual is halved (far
        // from the solution, at a crawl or near the grip limit, the full
        // Newton step overshoots into the tyres' flat region).
        let mut lambda = 1.0;
        let (next, fn_) = loop {
            let mut y = x;
            for i in 0..N {
                y[i] += lambda * dx[i];
            }
            let fy = M::f(y, d, p);
            if norm(&fy) < norm(&f) || lambda < 1e-6 || norm(&f) == 0.0 {
                break (y, fy);
            }
            lambda *= 0.5;
        };
        x = next;
        f = fn_;
        if !f.iter().all(|v| v.is_finite()) {
            break;
        }
    }
    Err(Error::Argument(
        "the steady state did not converge (the car may have no steady state at this lateral acceleration)".into(),
    ))
}

fn singular() -> Error {
    Error::Argument(
        "the steady state's Jacobian is singular (a neutral car at its critical speed?)".into(),
    )
}

/// `(x_δ, r_δ)` at a steady state: the state's derivative in the steer.
fn by_steer<M: Model<N>, const N: usize>(
    x: [f64; N],
    d: f64,
    p: &M::P,
) -> Result<([f64; N], f64), Error> {
    let fd = M::jvp(x, d, p, [0.0; N], 1.0, &M::P::zero());
    let xd = solve(&jacobian::<M, N>(x, d, p), fd.map(|v| -v), false).ok_or_else(singular)?;
    Ok((xd, xd[1]))
}

/// The steady state of `car` at lateral acceleration `ay` (m/s², the sign
/// of a left turn positive) on the constant-speed circle test.
///
/// ```
/// use adrift_vehicle::{circular::at_lateral_accel, linear::Linear, single_track::Vehicle};
/// let car = Vehicle::sedan();
/// let p = at_lateral_accel(&car, 0.01).unwrap();
/// // In the linear range, the textbook K_us = (m/L)(l_r/C_f − l_f/C_r):
/// let k = Linear::of(&car).unwrap().understeer_gradient;
/// assert!((p.understeer_gradient / k - 1.0).abs() < 1e-4);
/// // A stiffer rear tyre understeers more:
/// assert!(p.d_understeer_gradient.rear_tyre.b > 0.0);
/// ```
pub fn at_lateral_accel(car: &Vehicle, ay: f64) -> Result<CircularPoint, Error> {
    circle::<SingleTrack, 2>(car, ay, None)
}

/// The steady state of `car` on a circle of `radius` m at lateral
/// acceleration `ay` (m/s², left positive): ISO 4138's constant-radius
/// method, at the speed `√(|a_y| R)` (the car's own speed is not used).
///
/// ```
/// use adrift_vehicle::{circular::at_radius, linear::Linear, single_track::Vehicle};
/// let car = Vehicle::sedan();
/// let p = at_radius(&car, 500.0, 0.05).unwrap();
/// // The Ackermann angle L/R plus K a_y, K the textbook's in the linear range:
/// let k = Linear::of(&car).unwrap().understeer_gradient;
/// assert!((p.understeer_gradient / k - 1.0).abs() < 1e-3);
/// assert!((p.steer - (2.7 / 500.0 + k * 0.05)).abs() < 1e-6);
/// assert_eq!(p.d_steer.speed, 0.0); // the speed is the test's
/// ```
pub fn at_radius(car: &Vehicle, radius: f64, ay: f64) -> Result<CircularPoint, Error> {
    circle::<SingleTrack, 2>(car, ay, Some(radius))
}

/// The steady circle of any [`Model`] at lateral acceleration `ay`: at the
/// car's speed (`radius` `None`) or on a circle of `radius` m at `√(|a_y| R)`.
///
/// ```
/// use adrift_vehicle::circular::{FourWheel, circle};
/// use adrift_vehicle::double_track::DoubleTrack;
/// use adrift_vehicle::single_track::Vehicle;
/// let car = DoubleTrack::with_roll(&Vehicle::sedan());
/// let p = circle::<FourWheel, 4>(&car, 4.0, None).unwrap();
/// let (phi, roll_gradient, d_roll_gradient) = p.roll.unwrap();
/// assert!(phi > 0.0 && roll_gradient > 0.0); // it leans out of the turn
/// assert!(d_roll_gradient.roll_stiffness_r < 0.0); // a stiffer rear rolls less
/// ```
pub fn circle<M: Model<N>, const N: usize>(
    car: &M::P,
    ay: f64,
    radius: Option<f64>,
) -> Result<CircularPoint<M::P>, Error> {
    check_lateral_accel(ay)?;
    let at = match radius {
        None => *car,
        Some(radius) => {
            if !(radius.is_finite() && (5.0..=10_000.0).contains(&radius)) {
                return Err(Error::Argument(format!(
                    "the radius must be in [5, 10000] m (got {})",
                    crate::error::exact(radius)
                )));
            }
            let speed = (ay.abs() * radius).sqrt();
            let at = M::with_speed(car, speed);
            M::validate(&at).map_err(|e| {
                Error::Argument(format!(
                    "{} m/s² on a {} m circle is {} m/s: {e}",
                    num(ay),
                    num(radius),
                    num(speed)
                ))
            })?;
            at
        }
    };
    let (x, d) = steady_circle::<M, N>(&at, ay)?;
    Derivative::<M, N>::at(&at, x, d, ay)?.point(radius.is_some())
}

/// The largest lateral acceleration a steady circle is asked for, m/s²:
/// three times what a road tyre holds, so a car that cannot hold it is
/// told so by the circle itself, not by this bound.
pub const MAX_LATERAL_ACCEL: f64 = 30.0;

pub(crate) fn check_lateral_accel(ay: f64) -> Result<(), Error> {
    if !(ay.is_finite() && ay != 0.0 && ay.abs() <= MAX_LATERAL_ACCEL) {
        return Err(Error::Argument(format!(
            "the lateral acceleration must be non-zero and at most {MAX_LATERAL_ACCEL} m/s² in \
             magnitude (got {})",
            crate::error::exact(ay)
        )));
    }
    Ok(())
}

/// The steady circle's state and steer: Newton on δ for `U r*(δ) = a_y`,
/// from the linear theory's steer; where that fails (at a crawl on a tight
/// circle, or past an oversteering car's steer maximum), by continuation
/// along `a_y` from straight running, each point starting from the last, so
/// that the branch found is the one the car reaches from going straight.
fn steady_circle<M: Model<N>, const N: usize>(
    car: &M::P,
    ay: f64,
) -> Result<([f64; N], f64), Error> {
    M::validate(car)?;
    let u = M::speed(car);
    let l = M::wheelbase(car);
    if l * ay.abs() / (u * u) > 0.5 {
        return Err(Error::Argument(format!(
            "{} m/s² at {} m/s is a circle of radius {} m, tighter than the car steers \
             (its Ackermann angle alone would pass 0.5 rad)",
            num(ay),
            num(u),
            num(u * u / ay.abs())
        )));
    }
    let first = |a: f64| {
        let d = (l / (u * u) + M::linear_understeer(car)) * a;
        let mut x0 = [0.0; N];
        x0[1] = a / u;
        steady::<M, N>(x0, d, car).map(|x| (x, d))
    };
    let direct = first(ay).and_then(|(x, d)| circle_newton::<M, N>(car, ay, x, d));
    if direct.is_ok() {
        return direct;
    }
    for n in [8, 64] {
        let mut at =
            first(ay / n as f64).and_then(|(x, d)| circle_newton::<M, N>(car, ay / n as f64, x, d));
        for k in 2..=n {
            at = at.and_then(|(x, d)| circle_newton::<M, N>(car, ay * k as f64 / n as f64, x, d));
        }
        if at.is_ok() {
            return at;
        }
    }
    // Most often the car cannot hold that much: its steady states end at a
    // grip limit below `a_y` (the sedan's near 9.7 m/s²). The limit, by
    // continuation along `a_y` from straight running (the branch the car
    // reaches) and bisection of the last step, names what it can hold.
    let lo = grip_limit::<M, N>(car, ay, &first);
    if lo != 0.0 {
        return Err(Error::CannotHold(format!(
            "the car cannot hold a lateral acceleration of {} m/s² at {} m/s: following its \
             steady states from straight running, it has no steady state beyond about {} m/s² \
             ({} g), where its tyres' grip runs out; ask for less",
            crate::error::exact(ay),
            num(u),
            num(lo),
            num(lo / crate::GRAVITY)
        )));
    }
    direct.map_err(|e| {
        Error::Argument(format!(
            "found no steady state at a lateral acceleration of {} m/s² (nor by continuation from \
             straight running): {e}",
            num(ay)
        ))
    })
}

/// The largest `|a_y|` up to `|ay|` (in its sign) that the branch of steady
/// circles from straight running reaches (0 if none): 64 continuation
/// steps, then 40 bisections of the step that failed, each from the last
/// state found.
fn grip_limit<M: Model<N>, const N: usize>(
    car: &M::P,
    ay: f64,
    first: &dyn Fn(f64) -> Result<([f64; N], f64), Error>,
) -> f64 {
    let steps = 64;
    let Ok(mut at) = first(ay / steps as f64)
        .and_then(|(x, d)| circle_newton::<M, N>(car, ay / steps as f64, x, d))
    else {
        return 0.0;
    };
    let mut lo = ay / steps as f64;
    for k in 2..=steps {
        let a = ay * k as f64 / steps as f64;
        match circle_newton::<M, N>(car, a, at.0, at.1) {
            Ok(next) => (at, lo) = (next, a),
            Err(_) => {
                let mut hi = a;
                for _ in 0..40 {
                    let mid = 0.5 * (lo + hi);
                    match circle_newton::<M, N>(car, mid, at.0, at.1) {
                        Ok(next) => (at, lo) = (next, mid),
                        Err(_) => hi = mid,
                    }
                }
                return lo;
            }
        }
    }
    lo
}

/// Newton on the steady circle `f(x, δ) = 0`, `U r = a_y` in `(x, δ)`
/// together, from `(x, d)`. The bordered Jacobian `[[f_x, f_δ], [U e_rᵀ, 0]]`
/// stays regular where `f_x` alone is singular (an oversteering car's steer
/// maximum, where `δ(a_y)` turns), so the branch is followed through it.
fn circle_newton<M: Model<N>, const N: usize>(
    car: &M::P,
    ay: f64,
    mut x: [f64; N],
    mut d: f64,
) -> Result<([f64; N], f64), Error> {
    let u = M::speed(car);
    let residual = |x: &[f64; N], d: f64| {
        let f = M::f(*x, d, car);
        let mut r = DVector::zeros(N + 1);
        for i in 0..N {
            r[i] = f[i];
        }
        r[N] = u * x[1] - ay;
        r
    };
    let norm = |r: &DVector<f64>| r.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut r = residual(&x, d);
    // Converged when the step is at round-off (the residual alone would
    // stall there near the grip limit).
    for _ in 0..200 {
        let j = jacobian::<M, N>(x, d, car);
        let fd = M::jvp(x, d, car, [0.0; N], 1.0, &M::P::zero());
        let mut b = DMatrix::zeros(N + 1, N + 1);
        b.view_mut((0, 0), (N, N)).copy_from(&j);
        for i in 0..N {
            b[(i, N)] = fd[i];
        }
        b[(N, 1)] = u;
        let Some(step) = b.lu().solve(&(-&r)) else {
            return Err(singular());
        };
        if !step.iter().all(|v| v.is_finite()) {
            return Err(singular());
        }
        let tiny = (0..N).all(|i| step[i].abs() <= 1e-14 * (1.0 + x[i].abs()))
            && step[N].abs() <= 1e-14 * (1.0 + d.abs());
        let mut lambda = 1.0;
        loop {
            let mut y = x;
            for i in 0..N {
                y[i] += lambda * step[i];
            }
            let e = d + lambda * step[N];
            let ry = residual(&y, e);
            if tiny || norm(&ry) < norm(&r) {
                (x, d, r) = (y, e, ry);
                break;
            }
            lambda *= 0.5;
            if lambda < 1e-8 {
                return Err(Error::Argument(format!(
                    "Newton on the steady circle stalled at {} m/s² (the car may be beyond its grip \
                     limit there)",
                    num(ay)
                )));
            }
        }
        if tiny {
            if d.abs() > 1.5 {
                break;
            }
            return Ok((x, d));
        }
    }
    Err(Error::Argument(format!(
        "found no steady state within |δ| ≤ 1.5 rad at {} m/s² (the car may be beyond its grip \
         limit there)",
        num(ay)
    )))
}

/// A steady circle and what its gradients need: the Jacobian, the steer's
/// gradient `δ_p` along the constant-speed path, and the state's derivative
/// in the steer.
struct Derivative<M: Model<N>, const N: usize> {
    car: M::P,
    x: [f64; N],
    d: f64,
    ay: f64,
    j: DMatrix<f64>,
    xd: [f64; N],
    d_steer: M::P,
}

fn dot<const N: usize>(a: [f64; N], b: [f64; N]) -> f64 {
    a.iter().zip(&b).map(|(x, y)| x * y).sum()
}

/// `g + s·t`.
pub(crate) fn add<P: Tangent>(g: &mut P, s: f64, t: &P) {
    let mut t = *t;
    t.scale(s);
    g.accumulate(&t);
}

/// `g` with its speed entry set to 0 (the speed is the test's, not a
/// parameter of the car's).
fn without_speed<M: Model<N>, const N: usize>(g: &mut M::P) {
    let e = M::unit_speed();
    add(g, -g.dot(&e) / e.dot(&e), &e);
}

/// `[0, …, 1 at k, …, 0]`.
fn unit<const N: usize>(k: usize) -> [f64; N] {
    let mut e = [0.0; N];
    e[k] = 1.0;
    e
}

impl<M: Model<N>, const N: usize> Derivative<M, N> {
    fn at(car: &M::P, x: [f64; N], d: f64, ay: f64) -> Result<Self, Error> {
        let j = jacobian::<M, N>(x, d, car);
        let (xd, rd) = by_steer::<M, N>(x, d, car)?;
        // δ*(p): r*(δ*, p) = a_y/U(p), so U r_δ dδ = −(U ∂r*/∂p + r* ∂U/∂p)·dp,
        // with ∂r*/∂p = −λᵀ f_p at fixed δ, λ = J⁻ᵀ e_r.
        let u = M::speed(car);
        let mut d_steer = Self::fp_solve(car, x, d, &j, unit(1))?;
        d_steer.scale(u);
        add(&mut d_steer, -x[1], &M::unit_speed());
        d_steer.scale(1.0 / (u * rd));
        Ok(Derivative {
            car: *car,
            x,
            d,
            ay,
            j,
            xd,
            d_steer,
        })
    }

    /// `μᵀ f_p` with `μ = J⁻ᵀ c`: `−∂(cᵀ x*)/∂p` at fixed steer.
    fn fp_solve(
        car: &M::P,
        x: [f64; N],
        d: f64,
        j: &DMatrix<f64>,
        c: [f64; N],
    ) -> Result<M::P, Error> {
        let mu = solve(j, c, true).ok_or_else(singular)?;
        Ok(M::vjp(x, d, car, mu).2)
    }

    /// The total gradient of a state component `cᵀ x*` along the path.
    fn state(&self, c: [f64; N]) -> Result<M::P, Error> {
        let mut g = Self::fp_solve(&self.car, self.x, self.d, &self.j, c)?;
        g.scale(-1.0);
        add(&mut g, dot(c, self.xd), &self.d_steer);
        Ok(g)
    }

    /// `cᵀ x_s`, the state's derivative along the steer (`ds`) and the
    /// parameters (`dp`) at fixed `a_y`'s steady state, and its total
    /// gradient along the path: `x_s = −J⁻¹ (f_δ ds + f_p dp)`, and
    /// `∇(cᵀ x_s) = −∇(λᵀ (f_x x_s + f_δ ds + f_p dp))` at fixed `λ = J⁻ᵀ c`
    /// and `x_s` — one HVP — chained through `x*(p)` and `δ*(p)`.
    fn along(&self, c: [f64; N], ds: f64, dp: &M::P) -> Result<(f64, M::P), Error> {
        let (x, d, car) = (self.x, self.d, &self.car);
        let fs = M::jvp(x, d, car, [0.0; N], ds, dp);
        let xs = solve(&self.j, fs.map(|v| -v), false).ok_or_else(singular)?;
        let lam = solve(&self.j, c, true).ok_or_else(singular)?;
        let (qx, qd, mut qp) = M::hvp(x, d, car, xs, ds, dp, lam);
        let (qx, qd) = (qx.map(|v| -v), -qd);
        qp.scale(-1.0);
        // Total: q_x·(x_p + x_δ δ_p) + q_δ δ_p + q_p, with x_p = −J⁻¹ f_p
        // (so q_x·x_p = −μᵀ f_p, μ = J⁻ᵀ q_x).
        let mut g = qp;
        add(&mut g, -1.0, &Self::fp_solve(car, x, d, &self.j, qx)?);
        add(&mut g, dot(qx, self.xd) + qd, &self.d_steer);
        Ok((dot(c, xs), g))
    }

    /// The point's metrics and gradients: at constant speed, or (`radius`)
    /// on the circle through this steady state.
    fn point(&self, radius: bool) -> Result<CircularPoint<M::P>, Error> {
        let car = &self.car;
        let (x, ay, u) = (self.x, self.ay, M::speed(car));
        let l = M::wheelbase(car);
        let zero = M::P::zero();
        let e_u = M::unit_speed();
        let (rd, d_rd) = self.along(unit(1), 1.0, &zero)?;
        let (vd, d_vd) = self.along(unit(0), 1.0, &zero)?;
        let d_v = self.state(unit(0))?;
        let w = u * u + x[0] * x[0];
        let mut d_steer = self.d_steer;
        let (k, mut d_k, beta, mut d_beta);
        // A state component's slope along the path, `c_a = dc/da_y`, and its
        // gradient, from its slopes along the steer and the speed.
        let du = u / (2.0 * ay);
        let (mut ru, mut d_ru) = (0.0, zero);
        if radius {
            (ru, d_ru) = self.along(unit(1), 0.0, &e_u)?;
        }
        if !radius {
            // K = 1/(U r_δ) − L/U²: dK = −(r_δ dU + U dr_δ)/(U r_δ)² − dL/U² + 2L dU/U³.
            k = 1.0 / (u * rd) - l / (u * u);
            d_k = d_rd;
            d_k.scale(-u / (u * rd).powi(2));
            add(
                &mut d_k,
                -rd / (u * rd).powi(2) + 2.0 * l / (u * u * u),
                &e_u,
            );
            add(&mut d_k, -1.0 / (u * u), &M::unit_wheelbase());
            // β_a = v_δ / ((U² + v²) r_δ).
            beta = vd / (w * rd);
            d_beta = d_vd;
            d_beta.scale(1.0 / (w * rd));
            add(&mut d_beta, -vd / (w * rd * rd), &d_rd);
            add(&mut d_beta, -beta * 2.0 * x[0] / w, &d_v);
            add(&mut d_beta, -beta * 2.0 * u / w, &e_u);
        } else {
            // K_R = (1 − (U²/a_y) r_U) / (2 U r_δ) at fixed U and R
            // (U²/a_y = ±R, the sign of the turn's).
            let (vu, d_vu) = self.along(unit(0), 0.0, &e_u)?;
            let signed_r = u * u / ay;
            k = (1.0 - signed_r * ru) / (2.0 * u * rd);
            d_k = d_ru;
            d_k.scale(-signed_r / (2.0 * u * rd));
            add(&mut d_k, -k / rd, &d_rd);
            // β_a = (U dv/da_y − v U')/(U² + v²), dv/da_y = v_δ K_R + v_U U',
            // U' = dU/da_y = U/(2 a_y).
            let dv = vd * k + vu * du;
            beta = (u * dv - x[0] * du) / w;
            let mut g_dv = d_vd;
            g_dv.scale(k);
            add(&mut g_dv, vd, &d_k);
            add(&mut g_dv, du, &d_vu);
            d_beta = g_dv;
            d_beta.scale(u / w);
            add(&mut d_beta, -du / w - beta * 2.0 * x[0] / w, &d_v);
        }
        // The roll gradient: φ_a = φ_δ δ_a (+ φ_U U' at constant radius),
        // with δ_a = 1/(U r_δ) at constant speed and K_R at constant radius.
        let roll = match M::roll_index(car) {
            None => None,
            Some(i) => {
                let (pd, d_pd) = self.along(unit(i), 1.0, &zero)?;
                let (slope, mut d_slope);
                if !radius {
                    let da = 1.0 / (u * rd);
                    slope = pd * da;
                    d_slope = d_pd;
                    d_slope.scale(da);
                    add(&mut d_slope, -slope / rd, &d_rd);
                    add(&mut d_slope, -slope / u, &e_u);
                } else {
                    let (pu, d_pu) = self.along(unit(i), 0.0, &e_u)?;
                    slope = pd * k + pu * du;
                    d_slope = d_pd;
                    d_slope.scale(k);
                    add(&mut d_slope, pd, &d_k);
                    add(&mut d_slope, du, &d_pu);
                }
                Some((x[i], slope, d_slope))
            }
        };
        let mut roll = roll;
        if radius {
            // The speed is the test's, not the car's.
            for g in [&mut d_steer, &mut d_k, &mut d_beta]
                .into_iter()
                .chain(roll.as_mut().map(|r| &mut r.2))
            {
                without_speed::<M, N>(g);
            }
        }
        let mut all = vec![self.d, k, beta];
        for g in [&d_steer, &d_k, &d_beta]
            .into_iter()
            .chain(roll.as_ref().map(|r| &r.2))
        {
            all.extend(adrift::flatten(g));
        }
        if let Some(r) = &roll {
            all.extend([r.0, r.1]);
        }
        crate::manoeuvre::check_finite("a steady-state circular result", &all)?;
        Ok(CircularPoint {
            lateral_accel: ay,
            steer: self.d,
            lateral_velocity: x[0],
            yaw_rate: x[1],
            speed: u,
            understeer_gradient: k,
            sideslip_gradient: beta,
            d_steer,
            d_understeer_gradient: d_k,
            d_sideslip_gradient: d_beta,
            stable: eigenvalues(&self.j).is_some_and(|e| e.iter().all(|e| e.re < 0.0)),
            roll,
        })
    }
}

/// The characteristic speed `U` at which `K_us(U) U² = L` (ISO 4138: the
/// steer gradient is twice the Ackermann's), `K_us` the constant-speed
/// understeer gradient at `a_y`, with its gradient by the implicit function
/// theorem (`∂K_us/∂U` is the speed entry of `K_us`'s own gradient); or for
/// an oversteering car the critical speed, where straight running loses
/// its stability (`det f_x = 0` at `x = 0`: the linearisation's
/// `√(−L/K_us)`, whatever `a_y` — at a steady turn the Jacobian is
/// singular there, so no steady state can stand in for it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpeedPoint<P = Vehicle> {
    /// m/s.
    pub speed: f64,
    /// `true` for the critical speed of an oversteering car.
    pub critical: bool,
    pub lateral_accel: f64,
    /// Its gradient (the `speed` entry is 0: the car's speed is not used).
    pub d_speed: P,
}

/// [`SpeedPoint`] of the single-track `car` at lateral acceleration `ay`:
/// Newton on `U` from the linear theory's `√(L/K_us)`.
///
/// ```
/// use adrift_vehicle::{circular::characteristic_speed, linear::Linear, single_track::Vehicle};
/// let car = Vehicle::sedan();
/// let c = characteristic_speed(&car, 0.05).unwrap();
/// let linear = Linear::of(&car).unwrap().characteristic_speed.unwrap();
/// assert!(!c.critical && (c.speed / linear - 1.0).abs() < 1e-3);
/// assert!(c.d_speed.rear_tyre.b < 0.0); // a stiffer rear understeers more: slower
/// ```
pub fn characteristic_speed(car: &Vehicle, ay: f64) -> Result<SpeedPoint, Error> {
    let start = at_lateral_accel(car, ay)?;
    if start.understeer_gradient <= 0.0 {
        // U = √(−L/K): dU = (L dK/K² − dL/K) / 2U.
        let l = car.lf + car.lr;
        let k = crate::linear::understeer_gradient(car);
        if k >= 0.0 {
            return Err(Error::Argument(format!(
                "the car oversteers at {} m/s² but not in the linear range: it has neither a \
                 characteristic speed there nor a critical speed",
                num(ay)
            )));
        }
        let u = (-l / k).sqrt();
        let (_, (mut d,)) = crate::linear::understeer_gradient_vjp(car, 1.0);
        d.scale(l / (k * k));
        d.lf -= 1.0 / k;
        d.lr -= 1.0 / k;
        d.scale(1.0 / (2.0 * u));
        d.speed = 0.0;
        crate::manoeuvre::check_finite("a critical speed", &adrift::flatten(&d))?;
        return Ok(SpeedPoint {
            speed: u,
            critical: true,
            lateral_accel: ay,
            d_speed: d,
        });
    }
    characteristic::<SingleTrack, 2>(car, ay)
}

/// The characteristic speed of an understeering [`Model`] at `ay` (an
/// error for a car that does not understeer there).
pub fn characteristic<M: Model<N>, const N: usize>(
    car: &M::P,
    ay: f64,
) -> Result<SpeedPoint<M::P>, Error> {
    let start = circle::<M, N>(car, ay, None)?;
    let l = M::wheelbase(car);
    let k0 = start.understeer_gradient;
    if k0 <= 0.0 {
        return Err(Error::Argument(format!(
            "the car does not understeer at {} m/s² (K = {}): it has no characteristic speed there",
            num(ay),
            num(k0)
        )));
    }
    let mut u = (l / k0).sqrt();
    for _ in 0..50 {
        let at = M::with_speed(car, u);
        let p = circle::<M, N>(&at, ay, None).map_err(|e| {
            Error::Argument(format!(
                "the characteristic speed is out of reach: at {} m/s, {e}",
                num(u)
            ))
        })?;
        let k = p.understeer_gradient;
        let k_u = p.d_understeer_gradient.dot(&M::unit_speed());
        let slope = k_u * u * u + 2.0 * k * u;
        let step = -(k * u * u - l) / slope;
        if !step.is_finite() || k <= 0.0 {
            break;
        }
        if step.abs() <= 1e-13 * u {
            let mut d = p.d_understeer_gradient;
            without_speed::<M, N>(&mut d);
            d.scale(u * u);
            add(&mut d, -1.0, &M::unit_wheelbase());
            d.scale(-1.0 / slope);
            crate::manoeuvre::check_finite("a characteristic speed", &adrift::flatten(&d))?;
            return Ok(SpeedPoint {
                speed: u,
                critical: false,
                lateral_accel: ay,
                d_speed: d,
            });
        }
        u = (u + step).clamp(0.5 * u, 2.0 * u);
    }
    Err(Error::Argument(format!(
        "found no characteristic speed at {} m/s²: Newton on the speed did not converge",
        num(ay)
    )))
}
