//! ISO 4138 steady-state circular driving, constant-speed method (steer
//! raised slowly): the steady states of the single-track car along the
//! lateral acceleration, and at a given `a_y` the steer, sideslip and
//! understeer gradient `K_us = dδ/da_y − L/U²` — each with its exact
//! gradient with respect to every vehicle parameter.
//!
//! At `a_y*` the steady state `f(x*, δ*, p) = 0` with `U r* = a_y*` fixes
//! `δ*(p)`. The understeer gradient involves `r_δ = ∂r*/∂δ = −λᵀ f_δ`
//! (`λ = J⁻ᵀ e_r`, `J = f_x`), so its gradient needs second derivatives
//! of `f`: `∇ r_δ = −∇(λᵀ (f_x x_δ + f_δ))`, one Hessian-vector product of
//! the order-2 `single_track::rhs` (`rhs_hvp`), chained through `x*(p)` and
//! `δ*(p)` by the implicit function theorem (two more transposed solves).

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
    /// `K_us = dδ/da_y − L/U²`, rad/(m/s²).
    pub understeer_gradient: f64,
    /// Their gradients with respect to the vehicle's parameters, at fixed `a_y`.
    pub d_steer: Vehicle,
    pub d_understeer_gradient: Vehicle,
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
    car.validate()?;
    if !(ay.is_finite() && ay != 0.0 && ay.abs() <= 30.0) {
        return Err(Error::Argument(format!(
            "the lateral acceleration must be non-zero and at most 30 m/s² in magnitude (got {})",
            num(ay)
        )));
    }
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
    let j = jacobian(x, d, car);
    let (xd, rd) = by_steer(x, d, car)?;
    let k = 1.0 / (u * rd) - l / (u * u);

    // δ*(p): r*(δ*, p) = a_y/U(p), so U r_δ dδ = −(U ∂r*/∂p + r* ∂U/∂p)·dp.
    // ∂r*/∂p at fixed δ: −λᵀ f_p with λ = J⁻ᵀ e_r.
    let lam = solve(&transpose(&j), [0.0, 1.0]).ok_or_else(singular)?;
    let (_, (_, _, fp_lam)) = rhs_vjp(x, d, car, lam);
    let mut dr_dp = fp_lam; // = λᵀ f_p; ∂r*/∂p = −this
    dr_dp.scale(-1.0);
    let mut d_steer = dr_dp;
    d_steer.scale(-u);
    d_steer.speed -= x[1];
    d_steer.scale(1.0 / (u * rd));

    // ∇ r_δ over (x, δ, p) = −∇(λᵀ (f_x x_δ + f_δ)): an HVP along (x_δ, 1, 0).
    let (_, (qx, qd, qp)) = rhs_hvp(x, d, car, xd, 1.0, &Vehicle::zero(), lam);
    let (qx, qd, mut qp) = ([-qx[0], -qx[1]], -qd, qp);
    qp.scale(-1.0);
    // Total: q_x·(x_p + x_δ δ_p) + q_δ δ_p + q_p, with x_p = −J⁻¹ f_p
    // (so q_x·x_p = −μᵀ f_p, μ = J⁻ᵀ q_x).
    let mu = solve(&transpose(&j), qx).ok_or_else(singular)?;
    let (_, (_, _, fp_mu)) = rhs_vjp(x, d, car, mu);
    let mut dq = qp;
    let mut t = fp_mu;
    t.scale(-1.0);
    dq.accumulate(&t);
    let mut t = d_steer;
    t.scale(qx[0] * xd[0] + qx[1] * xd[1] + qd);
    dq.accumulate(&t);
    // K = 1/(U q) − L/U²: dK = −(q dU + U dq)/(U q)² − dL/U² + 2L dU/U³.
    let mut d_k = dq;
    d_k.scale(-u / (u * rd).powi(2));
    d_k.speed += -rd / (u * rd).powi(2) + 2.0 * l / (u * u * u);
    d_k.lf -= 1.0 / (u * u);
    d_k.lr -= 1.0 / (u * u);
    let all = [d, k]
        .into_iter()
        .chain(adrift::flatten(&d_steer))
        .chain(adrift::flatten(&d_k))
        .collect::<Vec<_>>();
    crate::manoeuvre::check_finite("a steady-state circular result", &all)?;
    Ok(CircularPoint {
        lateral_accel: ay,
        steer: d,
        lateral_velocity: x[0],
        yaw_rate: x[1],
        understeer_gradient: k,
        d_steer,
        d_understeer_gradient: d_k,
    })
}
