//! The notebook's exercises as API: the critical speed of an oversteering
//! balance and the divergence above it, a design loop on the rear scale, a
//! sensitivity map with elasticities, and where the nonlinear yaw-rate
//! gain departs from the linear theory.

use crate::GRAVITY;
use crate::error::{Error, num};
use crate::linear::Linear;
use crate::manoeuvre::{
    Settings, StepResponse, StepSteer, check_finite, check_gain_steer, cornering, steer_sweep,
    step_steer,
};
use crate::single_track::Vehicle;

/// One run of the critical-speed exercise.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SpeedRun {
    pub speed: f64,
    /// The yaw-rate trace, `(t, r)`.
    pub trace: Vec<(f64, f64)>,
    pub final_yaw_rate: f64,
    /// The linear model's eigenvalues at this speed, `(re, im)`.
    pub linear_eigenvalues: [(f64, f64); 2],
    /// A stable equilibrium exists near the final state (Newton).
    pub settles: bool,
}

/// The critical speed of an oversteering car and step steers just below
/// and just above it.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Divergence {
    pub understeer_gradient: f64,
    pub critical_speed: f64,
    pub below: SpeedRun,
    pub above: SpeedRun,
}

/// For an oversteering car (`K_us < 0`): `U_crit = √(−L/K_us)`, and step
/// steers of `steer` at `(1 ∓ margin)·U_crit` over `t_end`. Below, the yaw
/// rate settles (to within 5 % of a stable equilibrium); above, the linear
/// model has a positive real eigenvalue and the yaw rate diverges. The
/// steer must be small (a few hundredths of a degree) for the linear
/// theory to be the one deciding: near `U_crit` the linear gain is huge,
/// and a larger steer drives the tyres out of their linear range, where
/// the car diverges below `U_crit` too.
///
/// ```
/// use adrift_vehicle::{design::critical_speed, manoeuvre::Settings, single_track::Vehicle};
/// let car = Vehicle { rear_scale: 0.5, ..Vehicle::sedan() };
/// let d = critical_speed(&car, 0.02_f64.to_radians(), 0.1, 10.0, &Settings::default()).unwrap();
/// assert!((d.critical_speed - 28.7).abs() < 0.1);
/// assert!(d.below.settles && !d.above.settles);
/// assert!(d.above.final_yaw_rate.abs() > 10.0 * d.below.final_yaw_rate.abs());
/// ```
pub fn critical_speed(
    car: &Vehicle,
    steer: f64,
    margin: f64,
    t_end: f64,
    settings: &Settings,
) -> Result<Divergence, Error> {
    car.validate()?;
    check_gain_steer(steer)?;
    if !(margin > 0.0 && margin < 1.0) {
        return Err(Error::Argument(format!(
            "the speed margin must be in (0, 1) (got {})",
            num(margin)
        )));
    }
    let lin = Linear::of(car);
    let Some(u_crit) = lin.critical_speed else {
        return Err(Error::Argument(format!(
            "the car understeers (K_us = {:.5} rad s²/m): only an oversteering balance has a \
             critical speed; lower rear_scale",
            lin.understeer_gradient
        )));
    };
    let run = |u: f64| -> Result<SpeedRun, Error> {
        let c = Vehicle { speed: u, ..*car };
        let r = step_steer(&c, steer, t_end, settings)?;
        let settles = cornering(&r.params, [r.lateral_velocity, r.yaw_rate])
            .is_ok_and(|s| s.stable && (s.yaw_rate - r.yaw_rate).abs() <= 0.05 * s.yaw_rate.abs());
        Ok(SpeedRun {
            speed: u,
            trace: r
                .times
                .iter()
                .zip(&r.states)
                .map(|(t, x)| (*t, x[1]))
                .collect(),
            final_yaw_rate: r.yaw_rate,
            linear_eigenvalues: Linear::of(&c).eigenvalues,
            settles,
        })
    };
    Ok(Divergence {
        understeer_gradient: lin.understeer_gradient,
        critical_speed: u_crit,
        below: run((1.0 - margin) * u_crit)?,
        above: run((1.0 + margin) * u_crit)?,
    })
}

/// One Newton step of the design loop.
#[derive(Clone, Debug, serde::Serialize)]
pub struct DesignStep {
    pub rear_scale: f64,
    pub gain: f64,
    /// `d gain / d rear_scale` from the adjoint.
    pub d_gain: f64,
}

/// The result of the design loop.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Design {
    pub target_gain: f64,
    pub rear_scale: f64,
    pub gain: f64,
    /// Every iterate, the last one converged.
    pub steps: Vec<DesignStep>,
}

/// Finds the rear scale whose simulated yaw-rate gain `r(t_end)/δ` is
/// `target` (1/s), by Newton steps on the adjoint gradient from the car's
/// own rear scale (on `1/gain` against `1/rear_scale`, the variables in
/// which the linear theory is linear); converged when
/// `|gain − target| ≤ 1e-10·|target|`.
///
/// ```
/// use adrift_vehicle::{design::target_gain, manoeuvre::Settings, single_track::Vehicle};
/// let d = target_gain(&Vehicle::sedan(), 1.0_f64.to_radians(), 4.0, 4.5, &Settings::default()).unwrap();
/// assert!((d.gain - 4.5).abs() < 1e-8 && d.steps.len() <= 4);
/// assert!(d.rear_scale > 1.0); // a lower gain needs a stiffer rear
/// ```
pub fn target_gain(
    car: &Vehicle,
    steer: f64,
    t_end: f64,
    target: f64,
    settings: &Settings,
) -> Result<Design, Error> {
    check_gain_steer(steer)?;
    if !(target.is_finite() && target > 0.0) {
        return Err(Error::Argument(format!(
            "the target yaw-rate gain must be positive and finite (got {})",
            num(target)
        )));
    }
    let coarse = Settings {
        samples: 2,
        ..settings.clone()
    };
    let mut k = car.rear_scale;
    let mut steps = Vec::new();
    for _ in 0..30 {
        let c = Vehicle {
            rear_scale: k,
            ..*car
        };
        let r = step_steer(&c, steer, t_end, &coarse)?;
        let (gain, d_gain) = (r.gain(), r.d_yaw_rate.car.rear_scale / steer);
        steps.push(DesignStep {
            rear_scale: k,
            gain,
            d_gain,
        });
        if (gain - target).abs() <= 1e-10 * target {
            return Ok(Design {
                target_gain: target,
                rear_scale: k,
                gain,
                steps,
            });
        }
        // Newton on ψ(s) = 1/gain − 1/target in s = 1/k: in the linear
        // theory 1/gain = L/U + K_us·U with K_us affine in 1/k, so ψ is
        // nearly linear in s and the iteration takes a few steps even for
        // far targets (Newton on gain(k) itself needs twice as many).
        // dψ/ds = (dψ/dk)(dk/ds) = (−gain'/gain²)(−k²).
        let psi = 1.0 / gain - 1.0 / target;
        let dpsi = d_gain * k * k / (gain * gain);
        let next = 1.0 / (1.0 / k - psi / dpsi);
        // Keep the rear force positive: halve towards zero instead.
        k = if next.is_finite() && next > 0.0 {
            next
        } else {
            0.5 * k
        };
    }
    Err(Error::Argument(format!(
        "no rear_scale reaches a yaw-rate gain of {} 1/s (last: rear_scale {}, gain {})",
        num(target),
        num(k),
        steps.last().map_or("none".to_string(), |s| num(s.gain))
    )))
}

/// One entry of the sensitivity map.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Sensitivity {
    pub name: String,
    pub value: f64,
    /// `∂ gain / ∂ p`, gain in 1/s.
    pub derivative: f64,
    /// `∂ ln gain / ∂ ln p`: the % change of the gain per % of the parameter.
    pub elasticity: f64,
}

/// The sensitivity of the yaw-rate gain `r(t_end)/δ` to every parameter,
/// from the step response's one reverse pass, ranked by the magnitude of
/// the elasticity.
///
/// ```
/// use adrift_vehicle::{design::sensitivity_map, manoeuvre::{step_steer, Settings}};
/// use adrift_vehicle::single_track::Vehicle;
/// let r = step_steer(&Vehicle::sedan(), 1.0_f64.to_radians(), 4.0, &Settings::default()).unwrap();
/// let map = sensitivity_map(&r).unwrap();
/// assert_eq!(map.len(), 15);
/// assert!(map.windows(2).all(|w| w[0].elasticity.abs() >= w[1].elasticity.abs()));
/// ```
pub fn sensitivity_map(resp: &StepResponse) -> Result<Vec<Sensitivity>, Error> {
    let steer = resp.params.steer;
    check_gain_steer(steer)?;
    let gain = resp.gain();
    if gain == 0.0 {
        return Err(Error::Argument(
            "the yaw-rate gain is zero: elasticities are undefined".into(),
        ));
    }
    let mut out: Vec<Sensitivity> = resp
        .params
        .entries()
        .into_iter()
        .zip(adrift::flatten(&resp.d_yaw_rate))
        .map(|((name, value), dr)| {
            // gain = r/δ: the steer also divides.
            let derivative = if name == "steer" {
                (dr - gain) / steer
            } else {
                dr / steer
            };
            Sensitivity {
                elasticity: value * derivative / gain,
                name,
                value,
                derivative,
            }
        })
        .collect();
    let all: Vec<f64> = out
        .iter()
        .flat_map(|s| [s.derivative, s.elasticity])
        .collect();
    check_finite("a sensitivity", &all)?;
    out.sort_by(|a, b| b.elasticity.abs().total_cmp(&a.elasticity.abs()));
    Ok(out)
}

/// Where the nonlinear steady yaw-rate gain departs from the linear one.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Limit {
    pub departure: f64,
    /// The steer angle, rad.
    pub steer: f64,
    pub gain: f64,
    pub linear_gain: f64,
    /// `U·r` there, m/s².
    pub lateral_accel: f64,
}

/// The smallest steer at which the steady yaw-rate gain differs from the
/// linear theory's by `departure` (e.g. 0.05): bracketed by a steer sweep
/// in 0.25° steps up to 20°, then Newton on `gain(δ)/gain_lin − 1` with
/// `d gain/dδ` from the implicit function theorem.
///
/// ```
/// use adrift_vehicle::{design::linear_limit, single_track::Vehicle};
/// let l = linear_limit(&Vehicle::sedan(), 0.05).unwrap();
/// assert!(((l.gain / l.linear_gain - 1.0).abs() - 0.05).abs() < 1e-9);
/// assert!(l.steer.to_degrees() > 1.0 && l.steer.to_degrees() < 5.0);
/// ```
pub fn linear_limit(car: &Vehicle, departure: f64) -> Result<Limit, Error> {
    if !(departure > 0.0 && departure < 1.0) {
        return Err(Error::Argument(format!(
            "the departure must be in (0, 1) (got {})",
            num(departure)
        )));
    }
    let step = 0.25_f64.to_radians();
    let steers: Vec<f64> = (1..=80).map(|k| k as f64 * step).collect();
    let sweep = steer_sweep(car, &steers)?;
    if sweep.is_empty() {
        return Err(Error::Argument(
            "no steady state at any steer from 0.25° (an oversteering car above its critical \
             speed has none)"
                .into(),
        ));
    }
    let off = |g: f64, lin: f64| (g / lin - 1.0).abs() - departure;
    let Some(k) = sweep.iter().position(|p| off(p.gain, p.linear_gain) >= 0.0) else {
        return Err(Error::Argument(format!(
            "the steady gain stays within {:.1} % of the linear theory up to {:.1}°",
            departure * 100.0,
            sweep.last().map_or(0.0, |p| p.x.to_degrees())
        )));
    };
    let lin = sweep[k].linear_gain;
    let sign = (sweep[k].gain / lin - 1.0).signum();
    let (mut lo, mut hi) = (if k == 0 { 0.0 } else { sweep[k - 1].x }, sweep[k].x);
    let mut d = hi;
    let mut start = [0.0; 2];
    if let Some(s) = Linear::of(car).steady_state(d) {
        start = s;
    }
    for _ in 0..60 {
        let p = StepSteer {
            car: *car,
            steer: d,
        };
        let s = cornering(&p, start)?;
        start = [s.lateral_velocity, s.yaw_rate];
        let gain = s.yaw_rate / d;
        let phi = sign * (gain / lin - 1.0) - departure;
        if phi.abs() <= 1e-12 {
            return Ok(Limit {
                departure,
                steer: d,
                gain,
                linear_gain: lin,
                lateral_accel: car.speed * s.yaw_rate,
            });
        }
        if phi > 0.0 {
            hi = d;
        } else {
            lo = d;
        }
        let dphi = sign * (s.d_yaw_rate.steer - gain) / d / lin;
        let next = d - phi / dphi;
        d = if next > lo && next < hi {
            next
        } else {
            0.5 * (lo + hi)
        };
    }
    Err(Error::Argument(
        "Newton's method did not locate the departure steer".into(),
    ))
}

/// The steady yaw rate above which no tyre can hold the car: `μ_max·g/U`.
///
/// ```
/// use adrift_vehicle::{design::grip_yaw_rate, single_track::Vehicle};
/// assert!((grip_yaw_rate(&Vehicle::sedan()) - 9.81 / 25.0).abs() < 1e-12);
/// ```
pub fn grip_yaw_rate(car: &Vehicle) -> f64 {
    car.front_tyre.mu.max(car.rear_tyre.mu) * GRAVITY / car.speed
}
