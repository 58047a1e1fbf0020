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
//! in the linear range both are the textbook's. Roll gradients need the
//! double-track model, which these functions do not take.

use crate::error::{Error, num};
use crate::single_track::{Vehicle, rhs, rhs_hvp, rhs_jvp, rhs_vjp};
use adrift::Tangent;

/// The steady state at lateral acceleration `a_y` (m/s²) and its gradients.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CircularPoint {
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
    pub d_steer: Vehicle,
    pub d_understeer_gradient: Vehicle,
    pub d_sideslip_gradient: Vehicle,
}

impl CircularPoint {
    /// The sideslip angle `atan(v/U)`, rad.
    pub fn sideslip(&self) -> f64 {
        (self.lateral_velocity / self.speed).atan()
    }
}

type Mat = [[f64; 2]; 2];

fn jacobian(x: [f64; 2], d: f64, car: &Vehicle) -> Mat {
    let zero = Vehicle::zero();
    let c0 = rhs_jvp(x, d, car, [1.0, 0.0], 0.0, &zero).1;
    let c1 = rhs_jvp(x, d, car, [0.0, 1.0], 0.0, &zero).1;
    [[c0[0], c1[0]], [c0[1], c1[1]]]
}

fn solve(m: &Mat, b: [f64; 2]) -> Option<[f64; 2]> {
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    Some([
        (b[0] * m[1][1] - m[0][1] * b[1]) / det,
        (m[0][0] * b[1] - m[1][0] * b[0]) / det,
    ])
}

fn transpose(m: &Mat) -> Mat {
    [[m[0][0], m[1][0]], [m[0][1], m[1][1]]]
}

/// Newton on the steady state `f(x, δ) = 0` at fixed δ, from `x`.
fn steady(mut x: [f64; 2], d: f64, car: &Vehicle) -> Result<[f64; 2], Error> {
    for _ in 0..100 {
        let f = rhs(x, d, car);
        let dx = solve(&jacobian(x, d, car), [-f[0], -f[1]]).ok_or_else(singular)?;
        x = [x[0] + dx[0], x[1] + dx[1]];
        if dx[0].abs() <= 1e-14 * (1.0 + x[0].abs()) && dx[1].abs() <= 1e-14 * (1.0 + x[1].abs()) {
            return Ok(x);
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
fn by_steer(x: [f64; 2], d: f64, car: &Vehicle) -> Result<([f64; 2], f64), Error> {
    let fd = rhs_jvp(x, d, car, [0.0; 2], 1.0, &Vehicle::zero()).1;
    let xd = solve(&jacobian(x, d, car), [-fd[0], -fd[1]]).ok_or_else(singular)?;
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
    let (x, d) = steady_circle(car, ay)?;
    Derivative::at(car, x, d, ay)?.point(None)
}

/// The steady state of `car` on a circle of `radius` m at lateral
/// acceleration `ay` (m/s², left positive): ISO 4138's constant-radius
/// method, at the speed `√(|a_y| R)` (the car's own speed is not used).
///
/// ```
/// use adrift_vehicle::{circular::at_radius, linear::Linear, single_track::Vehicle};
/// let car = Vehicle::sedan();
/// let p = at_radius(&car, 100.0, 0.05).unwrap();
/// // The Ackermann angle L/R plus K a_y, K the textbook's in the linear range:
/// let k = Linear::of(&car).unwrap().understeer_gradient;
/// assert!((p.understeer_gradient / k - 1.0).abs() < 1e-3);
/// assert!((p.steer - (2.7 / 100.0 + k * 0.05)).abs() < 1e-6);
/// assert_eq!(p.d_steer.speed, 0.0); // the speed is the test's
/// ```
pub fn at_radius(car: &Vehicle, radius: f64, ay: f64) -> Result<CircularPoint, Error> {
    if !(radius.is_finite() && (5.0..=10_000.0).contains(&radius)) {
        return Err(Error::Argument(format!(
            "the radius must be in [5, 10000] m (got {})",
            num(radius)
        )));
    }
    check_lateral_accel(ay)?;
    let speed = (ay.abs() * radius).sqrt();
    let at = Vehicle { speed, ..*car };
    at.validate().map_err(|e| {
        Error::Argument(format!(
            "{} m/s² on a {} m circle is {} m/s: {e}",
            num(ay),
            num(radius),
            num(speed)
        ))
    })?;
    let (x, d) = steady_circle(&at, ay)?;
    Derivative::at(&at, x, d, ay)?.point(Some(radius))
}

fn check_lateral_accel(ay: f64) -> Result<(), Error> {
    if !(ay.is_finite() && ay != 0.0 && ay.abs() <= 30.0) {
        return Err(Error::Argument(format!(
            "the lateral acceleration must be non-zero and at most 30 m/s² in magnitude (got {})",
            num(ay)
        )));
    }
    Ok(())
}

/// The steady circle's state and steer: Newton on δ for `U r*(δ) = a_y`.
fn steady_circle(car: &Vehicle, ay: f64) -> Result<([f64; 2], f64), Error> {
    car.validate()?;
    check_lateral_accel(ay)?;
    let u = car.speed;
    let l = car.lf + car.lr;
    if l * ay.abs() / (u * u) > 0.5 {
        return Err(Error::Argument(format!(
            "{} m/s² at {} m/s is a circle of radius {} m, tighter than the car steers \
             (its Ackermann angle alone would pass 0.5 rad)",
            num(ay),
            num(u),
            num(u * u / ay.abs())
        )));
    }
    // Newton on δ for U r*(δ) = a_y, from the linear theory.
    let lin = crate::linear::Linear::of(car)?;
    let mut d = (l / (u * u) + lin.understeer_gradient) * ay;
    let mut x = steady([0.0, ay / u], d, car)?;
    let mut done = false;
    // Converged when the yaw rate is the target's to a few ulp (the
    // residual, not the step: near the grip limit r_δ → 0 and the steps
    // stall at round-off). A step that leaves the steady branch (Newton in
    // the state fails beyond the fold) is halved, not taken for an answer.
    for _ in 0..200 {
        let gap = ay / u - x[1];
        if gap.abs() <= 8.0 * f64::EPSILON * (ay / u).abs() {
            done = true;
            break;
        }
        let (_, rd) = by_steer(x, d, car)?;
        let mut step = gap / rd;
        if !step.is_finite() {
            break;
        }
        let mut next = None;
        for _ in 0..40 {
            if (d + step).abs() <= 1.5
                && let Ok(y) = steady(x, d + step, car)
                && (ay / u - y[1]).abs() < gap.abs()
            {
                next = Some(y);
                break;
            }
            step *= 0.5;
        }
        let Some(y) = next else {
            break;
        };
        d += step;
        x = y;
    }
    if !done {
        return Err(Error::Argument(format!(
            "found no steady state at a lateral acceleration of {} m/s²: a damped Newton on the steer, \
             from the linear theory's, could not bring the yaw rate closer within |δ| ≤ 1.5 rad (the \
             car may be beyond its grip limit there)",
            num(ay)
        )));
    }
    Ok((x, d))
}

/// A steady circle and what its gradients need: the Jacobian, the steer's
/// gradient `δ_p` along the constant-speed path, and the state's derivative
/// in the steer.
struct Derivative {
    car: Vehicle,
    x: [f64; 2],
    d: f64,
    ay: f64,
    j: Mat,
    xd: [f64; 2],
    d_steer: Vehicle,
}

impl Derivative {
    fn at(car: &Vehicle, x: [f64; 2], d: f64, ay: f64) -> Result<Self, Error> {
        let j = jacobian(x, d, car);
        let (xd, rd) = by_steer(x, d, car)?;
        // δ*(p): r*(δ*, p) = a_y/U(p), so U r_δ dδ = −(U ∂r*/∂p + r* ∂U/∂p)·dp,
        // with ∂r*/∂p = −λᵀ f_p at fixed δ, λ = J⁻ᵀ e_r.
        let u = car.speed;
        let mut d_steer = Self::fp_solve(car, x, d, &j, [0.0, 1.0])?;
        d_steer.scale(u);
        d_steer.speed -= x[1];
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
        car: &Vehicle,
        x: [f64; 2],
        d: f64,
        j: &Mat,
        c: [f64; 2],
    ) -> Result<Vehicle, Error> {
        let mu = solve(&transpose(j), c).ok_or_else(singular)?;
        Ok(rhs_vjp(x, d, car, mu).1.2)
    }

    /// The total gradient of a state component `cᵀ x*` along the path.
    fn state(&self, c: [f64; 2]) -> Result<Vehicle, Error> {
        let mut g = Self::fp_solve(&self.car, self.x, self.d, &self.j, c)?;
        g.scale(-1.0);
        let mut t = self.d_steer;
        t.scale(c[0] * self.xd[0] + c[1] * self.xd[1]);
        g.accumulate(&t);
        Ok(g)
    }

    /// `cᵀ x_s`, the state's derivative along the steer (`ds`) and the
    /// parameters (`dp`) at fixed `a_y`'s steady state, and its total
    /// gradient along the path: `x_s = −J⁻¹ (f_δ ds + f_p dp)`, and
    /// `∇(cᵀ x_s) = −∇(λᵀ (f_x x_s + f_δ ds + f_p dp))` at fixed `λ = J⁻ᵀ c`
    /// and `x_s` — one HVP — chained through `x*(p)` and `δ*(p)`.
    fn along(&self, c: [f64; 2], ds: f64, dp: &Vehicle) -> Result<(f64, Vehicle), Error> {
        let (x, d, car) = (self.x, self.d, &self.car);
        let fs = rhs_jvp(x, d, car, [0.0; 2], ds, dp).1;
        let xs = solve(&self.j, [-fs[0], -fs[1]]).ok_or_else(singular)?;
        let lam = solve(&transpose(&self.j), c).ok_or_else(singular)?;
        let (_, (qx, qd, mut qp)) = rhs_hvp(x, d, car, xs, ds, dp, lam);
        let (qx, qd) = ([-qx[0], -qx[1]], -qd);
        qp.scale(-1.0);
        // Total: q_x·(x_p + x_δ δ_p) + q_δ δ_p + q_p, with x_p = −J⁻¹ f_p
        // (so q_x·x_p = −μᵀ f_p, μ = J⁻ᵀ q_x).
        let mut g = qp;
        let mut t = Self::fp_solve(car, x, d, &self.j, qx)?;
        t.scale(-1.0);
        g.accumulate(&t);
        let mut t = self.d_steer;
        t.scale(qx[0] * self.xd[0] + qx[1] * self.xd[1] + qd);
        g.accumulate(&t);
        Ok((c[0] * xs[0] + c[1] * xs[1], g))
    }

    /// The point's metrics and gradients: at constant speed (`radius`
    /// `None`) or on a circle of that radius at this speed.
    fn point(&self, radius: Option<f64>) -> Result<CircularPoint, Error> {
        let car = &self.car;
        let (x, ay, u) = (self.x, self.ay, car.speed);
        let l = car.lf + car.lr;
        let zero = Vehicle::zero();
        let mut e_u = zero;
        e_u.speed = 1.0;
        let (rd, d_rd) = self.along([0.0, 1.0], 1.0, &zero)?;
        let (vd, d_vd) = self.along([1.0, 0.0], 1.0, &zero)?;
        let d_v = self.state([1.0, 0.0])?;
        let w = u * u + x[0] * x[0];
        let mut d_steer = self.d_steer;
        let (k, mut d_k, beta, mut d_beta);
        match radius {
            None => {
                // K = 1/(U r_δ) − L/U²: dK = −(r_δ dU + U dr_δ)/(U r_δ)² − dL/U² + 2L dU/U³.
                k = 1.0 / (u * rd) - l / (u * u);
                d_k = d_rd;
                d_k.scale(-u / (u * rd).powi(2));
                d_k.speed += -rd / (u * rd).powi(2) + 2.0 * l / (u * u * u);
                d_k.lf -= 1.0 / (u * u);
                d_k.lr -= 1.0 / (u * u);
                // β_a = v_δ / ((U² + v²) r_δ).
                beta = vd / (w * rd);
                d_beta = d_vd;
                d_beta.scale(1.0 / (w * rd));
                let mut t = d_rd;
                t.scale(-vd / (w * rd * rd));
                d_beta.accumulate(&t);
                let mut t = d_v;
                t.scale(-beta * 2.0 * x[0] / w);
                d_beta.accumulate(&t);
                d_beta.speed -= beta * 2.0 * u / w;
            }
            Some(_) => {
                // K_R = (1 − (U²/a_y) r_U) / (2 U r_δ) at fixed U and R
                // (U²/a_y = ±R, the sign of the turn's).
                let (ru, d_ru) = self.along([0.0, 1.0], 0.0, &e_u)?;
                let (vu, d_vu) = self.along([1.0, 0.0], 0.0, &e_u)?;
                let signed_r = u * u / ay;
                k = (1.0 - signed_r * ru) / (2.0 * u * rd);
                d_k = d_ru;
                d_k.scale(-signed_r / (2.0 * u * rd));
                let mut t = d_rd;
                t.scale(-k / rd);
                d_k.accumulate(&t);
                // β_a = (U dv/da_y − v U')/(U² + v²), dv/da_y = v_δ K_R + v_U U',
                // U' = dU/da_y = U/(2 a_y).
                let du = u / (2.0 * ay);
                let dv = vd * k + vu * du;
                beta = (u * dv - x[0] * du) / w;
                let mut g_dv = d_vd;
                g_dv.scale(k);
                let mut t = d_k;
                t.scale(vd);
                g_dv.accumulate(&t);
                let mut t = d_vu;
                t.scale(du);
                g_dv.accumulate(&t);
                d_beta = g_dv;
                d_beta.scale(u / w);
                let mut t = d_v;
                t.scale(-du / w - beta * 2.0 * x[0] / w);
                d_beta.accumulate(&t);
                for g in [&mut d_steer, &mut d_k, &mut d_beta] {
                    g.speed = 0.0;
                }
            }
        }
        let all = [self.d, k, beta]
            .into_iter()
            .chain([d_steer, d_k, d_beta].iter().flat_map(adrift::flatten))
            .collect::<Vec<_>>();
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
pub struct SpeedPoint {
    /// m/s.
    pub speed: f64,
    /// `true` for the critical speed of an oversteering car.
    pub critical: bool,
    pub lateral_accel: f64,
    /// Its gradient (the `speed` entry is 0: the car's speed is not used).
    pub d_speed: Vehicle,
}

/// [`SpeedPoint`] of `car` at lateral acceleration `ay`: Newton on `U`
/// from the linear theory's `√(L/K_us)`.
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
    let l = car.lf + car.lr;
    let k0 = start.understeer_gradient;
    if k0 <= 0.0 {
        // U = √(−L/K): dU = (L dK/K² − dL/K) / 2U.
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
    let mut u = (l / k0).sqrt();
    for _ in 0..50 {
        let at = Vehicle { speed: u, ..*car };
        let p = at_lateral_accel(&at, ay).map_err(|e| {
            Error::Argument(format!(
                "the characteristic speed is out of reach: at {} m/s, {e}",
                num(u)
            ))
        })?;
        let k = p.understeer_gradient;
        let slope = p.d_understeer_gradient.speed * u * u + 2.0 * k * u;
        let step = -(k * u * u - l) / slope;
        if !step.is_finite() || k <= 0.0 {
            break;
        }
        if step.abs() <= 1e-13 * u {
            let mut d = p.d_understeer_gradient;
            d.speed = 0.0;
            d.scale(u * u);
            d.lf -= 1.0;
            d.lr -= 1.0;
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
