//! The handling study's exercises as API: the critical speed of an oversteering
//! balance and the divergence above it, a design loop on the rear scale, a
//! sensitivity map with elasticities, and where the nonlinear yaw-rate
//! gain departs from the linear theory.

use crate::GRAVITY;
use crate::error::{Error, num};
use crate::linear::Linear;
use crate::manoeuvre::{
    Settings, StepResponse, StepSteer, check_finite, check_gain_steer, cornering, steer_derivative,
    steer_sweep, step_steer,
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
    let lin = Linear::of(car)?;
    let Some(u_crit) = lin.critical_speed else {
        return Err(Error::Argument(format!(
            "the car understeers (K_us = {:.5} rad s²/m): only an oversteering balance has a \
             critical speed; lower rear_scale",
            lin.understeer_gradient
        )));
    };
    let (u_below, u_above) = ((1.0 - margin) * u_crit, (1.0 + margin) * u_crit);
    for u in [u_below, u_above] {
        match (Vehicle { speed: u, ..*car }).validate() {
            Ok(()) => {}
            Err(Error::Invalid { key, range, .. }) if key == "speed" => {
                return Err(Error::Argument(format!(
                    "the runs at (1 ∓ margin)·U_crit = {:.4} and {:.4} m/s (U_crit = {:.4} m/s) \
                     need speeds {range}: choose a smaller margin, or a car with a lower critical speed",
                    u_below, u_above, u_crit
                )));
            }
            Err(e) => return Err(e),
        }
    }
    let needed = verdict_time(car, u_below, u_above)?;
    if !(needed.is_finite() && needed > 0.0) {
        return Err(Error::Argument(format!(
            "the linear theory has no decaying mode at {u_below:.3} m/s or no growing one at \
             {u_above:.3} m/s: settling cannot be told from divergence; choose another margin"
        )));
    }
    if t_end.is_nan() || t_end < needed {
        return Err(Error::Argument(format!(
            "t_end = {} s is too short to tell settling from divergence: the slowest linear mode \
             at {:.3} m/s or the divergence at {:.3} m/s needs {} time constants, {} s",
            num(t_end),
            u_below,
            u_above,
            VERDICT_TIME_CONSTANTS,
            num(needed)
        )));
    }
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
            linear_eigenvalues: Linear::of(&c)?.eigenvalues,
            settles,
        })
    };
    Ok(Divergence {
        understeer_gradient: lin.understeer_gradient,
        critical_speed: u_crit,
        below: run(u_below)?,
        above: run(u_above)?,
    })
}

/// How many time constants a verdict needs: after 3 a settling mode is
/// within 5 % of its end, and a diverging one has grown 20-fold.
pub const VERDICT_TIME_CONSTANTS: f64 = 3.0;

/// The shortest run that can tell settling below `U_crit` from divergence
/// above it: [`VERDICT_TIME_CONSTANTS`] of the slower of the slowest decay
/// at `u_below` and the growth at `u_above` (linear theory).
fn verdict_time(car: &Vehicle, u_below: f64, u_above: f64) -> Result<f64, Error> {
    let rates = |u: f64| Linear::of(&Vehicle { speed: u, ..*car }).map(|l| l.eigenvalues);
    let decay = rates(u_below)?
        .iter()
        .map(|e| -e.0)
        .fold(f64::INFINITY, f64::min);
    let growth = rates(u_above)?
        .iter()
        .map(|e| e.0)
        .fold(f64::NEG_INFINITY, f64::max);
    Ok(VERDICT_TIME_CONSTANTS / decay.min(growth))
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
    /// The car at `rear_scale` has a stable steady state near `r(t_end)`
    /// (Newton); if not, the gain is a transient's.
    pub settles: bool,
    /// Every car simulated, in order.
    pub steps: Vec<DesignStep>,
}

/// Finds the rear scale whose simulated yaw-rate gain `r(t_end)/δ` is
/// `target` (1/s), within `|gain − target| ≤ 1e-10·|target|`, anywhere in
/// the valid range of `rear_scale` ([`crate::file::RANGES`]).
///
/// From the car's own rear scale, Newton steps on the adjoint gradient (on
/// `1/gain` against `1/rear_scale`, the variables in which the linear
/// theory is linear; each step a factor 1.25 to 2, so the root nearest
/// the car is the one found) walk the way the slope points until two cars
/// bracket the target, and if that side ends without a crossing, the
/// other way; inside a bracket the Newton step is safeguarded by
/// bisection, so the search converges wherever the gain is continuous.
/// An error says the target is out of reach only after both walks ended
/// (at the valid range's ends, where the car becomes too stiff to
/// simulate, or after 40 cars) without crossing it, and gives the gains
/// there. The answer says whether
/// the car there settles ([`Design::settles`]): past the loss of a stable
/// steady state, `r(t_end)` is a transient, and the gain is the one asked
/// for but no steady gain.
///
/// ```
/// use adrift_vehicle::{design::target_gain, manoeuvre::Settings, single_track::Vehicle};
/// let d = target_gain(&Vehicle::sedan(), 1.0_f64.to_radians(), 4.0, 4.5, &Settings::default()).unwrap();
/// assert!((d.gain - 4.5).abs() < 1e-8 && d.steps.len() <= 5);
/// assert!(d.rear_scale > 1.0 && d.settles); // a lower gain needs a stiffer rear
/// ```
pub fn target_gain(
    car: &Vehicle,
    steer: f64,
    t_end: f64,
    target: f64,
    settings: &Settings,
) -> Result<Design, Error> {
    car.validate()?;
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
    let (k_min, k_max) = rear_scale_range();
    let mut steps: Vec<DesignStep> = Vec::new();
    let mut settles = Vec::new();
    let mut eval = |k: f64| -> Result<DesignStep, Error> {
        let c = Vehicle {
            rear_scale: k,
            ..*car
        };
        let r = step_steer(&c, steer, t_end, &coarse)?;
        let s = DesignStep {
            rear_scale: k,
            gain: r.gain(),
            d_gain: r.d_yaw_rate.car.rear_scale / steer,
        };
        steps.push(s.clone());
        settles.push(r.steady.as_ref().is_some_and(|s| s.stable));
        Ok(s)
    };
    let off = |s: &DesignStep| s.gain - target;
    let done = |s: &DesignStep| off(s).abs() <= 1e-10 * target;
    let mut last = eval(car.rear_scale)?;
    let (first_gain, mut walked) = (last.gain, 0usize);
    // Phase 1: walk until two cars bracket the target — first the way the
    // slope points (more gain needs a softer rear wherever the gain falls
    // with it), then, if that side's end passes without a crossing (a
    // gain that is not monotone), the other way from the car itself.
    let start = last.clone();
    let first_down = (off(&start) < 0.0) == (start.d_gain <= 0.0);
    let mut ends = Vec::new();
    let bracket = 'sides: {
        for down in [first_down, !first_down] {
            last = start.clone();
            loop {
                if done(&last) {
                    return Ok(design(target, &last, steps, &settles));
                }
                let k = last.rear_scale;
                // Newton's guess when it points this way, at most a factor
                // 2 away; after three cars at least a factor 1.25, so a
                // gain that levels off cannot stall the walk (a guess that
                // overshoots the root brackets it; the safeguarded Newton
                // below refines).
                let newton = newton_rear_scale(&last, target);
                let least = if walked < 3 { 1.0 } else { 1.25 };
                let trial = if down {
                    newton
                        .filter(|n| *n < k)
                        .unwrap_or(k / 2.0)
                        .clamp(k / 2.0, k / least)
                } else {
                    newton
                        .filter(|n| *n > k)
                        .unwrap_or(2.0 * k)
                        .clamp(least * k, 2.0 * k)
                }
                .clamp(k_min, k_max);
                // A stiffer rear speeds the car's fastest mode up: stay
                // where the integrator can follow it (the range ends there).
                let (mut trial, mut stiff) = (trial, false);
                for _ in 0..60 {
                    let c = Vehicle {
                        rear_scale: trial,
                        ..*car
                    };
                    if !matches!(c.validate(), Err(Error::TooStiff { .. })) {
                        break;
                    }
                    (trial, stiff) = ((k * trial).sqrt(), true);
                }
                let out_of_cars = walked >= MAX_WALK;
                if trial == k || (stiff && (trial / k - 1.0).abs() < 1e-3) || out_of_cars {
                    let why = match (stiff, out_of_cars) {
                        (true, _) => "too stiff to simulate beyond",
                        (false, true) => "the search stopped at",
                        (false, false) => "the range ends at",
                    };
                    ends.push(format!(
                        "{} 1/s at rear_scale {} ({why} it)",
                        num(last.gain),
                        num(k)
                    ));
                    break;
                }
                let s = eval(trial)?;
                walked += 1;
                if off(&s) * off(&last) <= 0.0 {
                    break 'sides Some((last, s));
                }
                last = s;
            }
        }
        None
    };
    let Some((mut a, mut b)) = bracket else {
        return Err(Error::Argument(format!(
            "no valid rear_scale gives a yaw-rate gain of {} 1/s: from {} 1/s at rear_scale {} \
             the gain goes to {} ({} cars simulated, none crossing it)",
            num(target),
            num(first_gain),
            num(car.rear_scale),
            ends.join(" and to "),
            walked + 1
        )));
    };
    // Phase 2: safeguarded Newton inside the bracket [a, b] (bisection in
    // log scale halves it at worst: 60 cars reach 1e-18 of the range).
    for _ in 0..60 {
        let best = if off(&a).abs() <= off(&b).abs() {
            &a
        } else {
            &b
        };
        if done(best) {
            return Ok(design(target, best, steps, &settles));
        }
        let (lo, hi) = (
            a.rear_scale.min(b.rear_scale),
            a.rear_scale.max(b.rear_scale),
        );
        let k = match newton_rear_scale(best, target) {
            Some(n) if n > lo && n < hi => n,
            _ => (lo * hi).sqrt(),
        };
        // The bracket has shrunk to adjacent floats: the gain jumps here.
        if !(k > lo && k < hi) {
            break;
        }
        let s = eval(k)?;
        if off(&s) * off(&a) <= 0.0 {
            b = s;
        } else {
            a = s;
        }
    }
    // Only a bracket shrunk to round-off proves a jump; a wider one means
    // the search ran out of cars.
    let (lo, hi) = (
        a.rear_scale.min(b.rear_scale),
        a.rear_scale.max(b.rear_scale),
    );
    if hi - lo <= 1e-12 * hi {
        Err(Error::Argument(format!(
            "the yaw-rate gain does not pass {} 1/s continuously: it jumps from {} to {} 1/s \
             between rear_scale {} and {}",
            num(target),
            num(a.gain),
            num(b.gain),
            num(a.rear_scale),
            num(b.rear_scale)
        )))
    } else {
        Err(Error::Argument(format!(
            "the rear-scale search did not converge in 60 refinements: a yaw-rate gain of {} \
             1/s lies between rear_scale {} (gain {}) and {} (gain {})",
            num(target),
            num(a.rear_scale),
            num(a.gain),
            num(b.rear_scale),
            num(b.gain)
        )))
    }
}

/// The design found at step `s` of `steps` (`settles[i]`: car `i` has a
/// stable steady state).
fn design(target: f64, s: &DesignStep, steps: Vec<DesignStep>, settles: &[bool]) -> Design {
    let at = steps
        .iter()
        .rposition(|t| t.rear_scale == s.rear_scale)
        .unwrap_or(0);
    Design {
        target_gain: target,
        rear_scale: s.rear_scale,
        gain: s.gain,
        settles: settles.get(at).copied().unwrap_or(false),
        steps,
    }
}

/// The most cars the walk simulates before it says the target is out of
/// reach (from 1e-4 to 1e3 takes 24 factors of 2; the rest is room for
/// Newton steps that undershoot).
const MAX_WALK: usize = 40;

/// The valid range of `rear_scale` (see [`crate::file::RANGES`]).
pub(crate) fn rear_scale_range() -> (f64, f64) {
    crate::file::RANGES
        .iter()
        .find(|r| r.0 == "rear_scale")
        .map_or((1e-4, 1e3), |r| (r.1, r.2))
}

/// Newton's next rear scale for the target gain, on ψ(s) = 1/gain − 1/target
/// in s = 1/k: in the linear theory 1/gain = L/U + K_us·U with K_us affine
/// in 1/k, so ψ is nearly linear in s and far targets take a few steps
/// (Newton on gain(k) itself needs twice as many).
/// dψ/ds = (dψ/dk)(dk/ds) = (−gain'/gain²)(−k²).
fn newton_rear_scale(s: &DesignStep, target: f64) -> Option<f64> {
    let k = s.rear_scale;
    let psi = 1.0 / s.gain - 1.0 / target;
    let dpsi = s.d_gain * k * k / (s.gain * s.gain);
    let next = 1.0 / (1.0 / k - psi / dpsi);
    (next.is_finite() && next > 0.0).then_some(next)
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
    /// False where the derivative cancels below round-off (the steer's, at
    /// a tiny steer): it is reported as 0, true to an elasticity of 2e-8.
    pub resolved: bool,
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
    resp.params.car.validate()?;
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
            let (derivative, resolved) = if name == "steer" {
                steer_derivative(dr / steer, -gain / steer)
            } else {
                (dr / steer, true)
            };
            Ok(Sensitivity {
                elasticity: value * derivative / gain,
                name,
                value,
                derivative,
                resolved,
            })
        })
        .collect::<Result<_, Error>>()?;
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
    // Below 1e-6 the departure is as small as the steady solver's own
    // tolerance on the gain (about 1e-12): the steer found would be noise.
    if !(1e-6..1.0).contains(&departure) {
        return Err(Error::Argument(format!(
            "the departure must be in [1e-6, 1) (got {})",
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
    // Only stable equilibria are handling: an oversteering car above its
    // critical speed has unstable ones only, with a negative "gain".
    let stable = sweep.iter().take_while(|p| p.stable).count();
    if stable == 0 {
        return Err(Error::Argument(
            "the car has no stable steady state at 0.25° of steer (an oversteering car above \
             its critical speed has none): the linear range is undefined"
                .into(),
        ));
    }
    let sweep = &sweep[..stable];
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
    if let Some(s) = Linear::of(car)?.steady_state(d) {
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
        if phi.abs() <= 1e-12 && s.stable {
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
/// assert!((grip_yaw_rate(&Vehicle::sedan()).unwrap() - 9.81 / 25.0).abs() < 1e-12);
/// ```
pub fn grip_yaw_rate(car: &Vehicle) -> Result<f64, Error> {
    car.validate()?;
    Ok(car.front_tyre.mu.max(car.rear_tyre.mu) * GRAVITY / car.speed)
}
