//! The single-track car's handling metrics by name, each with its exact
//! gradient with respect to every vehicle parameter: what design
//! optimisation ([`crate::optimise`]) minimises, maximises and constrains.
//!
//! Metrics that share a computation share one run: the step-steer metrics
//! one step response (and one event pass for its times), the circle metrics
//! one steady circle, the frequency-response metrics one linearisation.

use crate::circular::at_lateral_accel;
use crate::error::{Error, num};
use crate::linear;
use crate::manoeuvre::{Settings, check_gain_steer, metrics, step_steer};
use crate::sine_dwell::series;
use crate::single_track::Vehicle;
use crate::transfer::Linearised;
use adrift::Tangent;

/// A handling metric of the single-track car.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    /// The linear understeer gradient `K_us`, rad/(m/s²).
    KUs,
    /// The linear steady yaw-rate gain `U/(L + K_us U²)`, 1/s (an error
    /// past an oversteerer's critical speed, where it has none).
    LinearGain,
    /// The step-steer yaw-rate gain `r(t_end)/δ`, 1/s (an error for a car
    /// with no stable steady state: a spinning car's yaw rate is no gain).
    Gain,
    /// The step response's 90 % yaw-rate response time, s (ISO 7401).
    ResponseTime,
    /// The time of the step response's yaw-rate peak, s.
    PeakTime,
    /// The step response's yaw-rate overshoot `(r_peak − r_ss)/r_ss`
    /// (0 for a response that does not overshoot within `t_end`).
    Overshoot,
    /// ISO 4138's understeer gradient on the steady circle at
    /// [`Conditions::lateral_accel`], rad/(m/s²).
    CircleKUs,
    /// ISO 4138's sideslip gradient there, rad/(m/s²).
    SideslipGradient,
    /// ISO 7401's yaw-rate resonance frequency, Hz.
    Resonance,
    /// ISO 7401's peak-to-steady yaw-rate gain ratio.
    PeakRatio,
    /// ISO 7401's yaw-rate phase lag at 1 Hz, degrees.
    PhaseLag1Hz,
    /// FMVSS 126's worst margin over the sine-with-dwell series (≥ 0
    /// passes; a minimum over runs and criteria, so its gradient jumps
    /// where the worst one changes).
    DwellMargin,
}

/// What `handling optimise` may spend on evaluations, s: the count it
/// allows is this over the metrics' cost ([`evaluations_within`]). An
/// infeasible overshoot limit on a design pinned to a bound otherwise ran
/// the default 20 000 evaluations, 20–35 s, before its verdict.
pub const OPTIMISE_BUDGET: f64 = 10.0;

/// How many evaluations of `metrics` fit in `seconds` (at least 100), at
/// each run's measured cost with its gradients inside the optimiser
/// (2-core machine: a step steer 4 ms — 2 ms on the sedan, 3.8 ms with
/// its rear on the upper bound of its scale —, the gain's longer one 0.6 ms, the
/// linearised frequency response 0.16 ms, the circle 6 µs, the linear
/// theory 1 µs, the sine-with-dwell series 65 ms); metrics from the same
/// run share it.
///
/// ```
/// use adrift_vehicle::metric::{Metric, evaluations_within};
/// let n = evaluations_within(&[Metric::ResponseTime, Metric::Overshoot], 10.0);
/// assert_eq!(n, evaluations_within(&[Metric::ResponseTime], 10.0)); // one run
/// assert!((2_000..10_000).contains(&n));
/// ```
pub fn evaluations_within(metrics: &[Metric], seconds: f64) -> usize {
    let run = |m: &Metric| match m {
        Metric::KUs | Metric::LinearGain => (0, 1e-6),
        Metric::Gain => (1, 0.6e-3),
        Metric::ResponseTime | Metric::PeakTime | Metric::Overshoot => (2, 4e-3),
        Metric::CircleKUs | Metric::SideslipGradient => (3, 6e-6),
        Metric::Resonance | Metric::PeakRatio | Metric::PhaseLag1Hz => (4, 0.16e-3),
        Metric::DwellMargin => (5, 65e-3),
    };
    let mut cost = [0.0; 6];
    for m in metrics {
        let (k, c) = run(m);
        cost[k] = c;
    }
    let total: f64 = cost.iter().sum();
    if total > 0.0 && seconds.is_finite() {
        ((seconds / total) as usize).max(100)
    } else {
        100
    }
}

impl Metric {
    /// Every metric, in the order [`Metric::name`] lists them.
    pub const ALL: [Metric; 12] = [
        Metric::KUs,
        Metric::LinearGain,
        Metric::Gain,
        Metric::ResponseTime,
        Metric::PeakTime,
        Metric::Overshoot,
        Metric::CircleKUs,
        Metric::SideslipGradient,
        Metric::Resonance,
        Metric::PeakRatio,
        Metric::PhaseLag1Hz,
        Metric::DwellMargin,
    ];

    /// The metric's name on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            Metric::KUs => "k_us",
            Metric::LinearGain => "linear_gain",
            Metric::Gain => "gain",
            Metric::ResponseTime => "response_time",
            Metric::PeakTime => "peak_time",
            Metric::Overshoot => "overshoot",
            Metric::CircleKUs => "circle_k_us",
            Metric::SideslipGradient => "sideslip_gradient",
            Metric::Resonance => "resonance",
            Metric::PeakRatio => "peak_ratio",
            Metric::PhaseLag1Hz => "phase_lag_1hz",
            Metric::DwellMargin => "dwell_margin",
        }
    }

    /// Its unit.
    pub fn unit(self) -> &'static str {
        match self {
            Metric::KUs | Metric::CircleKUs | Metric::SideslipGradient => "rad/(m/s²)",
            Metric::LinearGain | Metric::Gain => "1/s",
            Metric::ResponseTime | Metric::PeakTime => "s",
            Metric::Resonance => "Hz",
            Metric::PhaseLag1Hz => "deg",
            Metric::Overshoot | Metric::PeakRatio | Metric::DwellMargin => "",
        }
    }

    /// The metric by name.
    ///
    /// ```
    /// use adrift_vehicle::metric::Metric;
    /// assert_eq!(Metric::parse("overshoot").unwrap(), Metric::Overshoot);
    /// assert!(Metric::parse("overshot").unwrap_err().to_string().contains("response_time"));
    /// ```
    pub fn parse(name: &str) -> Result<Metric, Error> {
        let name = name.trim();
        Metric::ALL
            .into_iter()
            .find(|m| m.name() == name)
            .ok_or_else(|| {
                Error::Argument(format!(
                    "no metric `{}`; the metrics are {}",
                    crate::error::clip_to(name, 40),
                    Metric::ALL.map(Metric::name).join(", ")
                ))
            })
    }
}

impl std::fmt::Display for Metric {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The test conditions the metrics are measured at.
#[derive(Clone, Debug, PartialEq)]
pub struct Conditions {
    /// The step steer of the step-response metrics, road wheel, rad.
    pub steer: f64,
    /// The step response's end, s.
    pub t_end: f64,
    /// The circle's lateral acceleration for the ISO 4138 metrics, m/s².
    pub lateral_accel: f64,
    /// The steering ratio for FMVSS 126 (steering wheel over road wheel).
    pub steer_ratio: f64,
    pub settings: Settings,
}

impl Default for Conditions {
    /// A 1° step over 4 s, the circle at 4 m/s², a 16:1 steering ratio.
    fn default() -> Self {
        Conditions {
            steer: 1f64.to_radians(),
            t_end: 4.0,
            lateral_accel: 4.0,
            steer_ratio: 16.0,
            settings: Settings::default(),
        }
    }
}

impl Conditions {
    /// Every condition in range, whether or not the metrics asked for use
    /// it (a bad flag is refused, not ignored).
    pub fn validate(&self) -> Result<(), Error> {
        check_gain_steer(self.steer)?;
        if !(self.t_end > 0.0 && self.t_end <= crate::manoeuvre::MAX_T_END) {
            return Err(Error::Argument(format!(
                "the step response's end time must be in (0, {}] s (got {})",
                num(crate::manoeuvre::MAX_T_END),
                num(self.t_end)
            )));
        }
        // Checked whether or not a metric uses it, as the circle checks it.
        crate::circular::check_lateral_accel(self.lateral_accel)?;
        if !(self.steer_ratio > 0.0 && self.steer_ratio.is_finite()) {
            return Err(Error::Argument(format!(
                "the steering ratio must be positive and finite (got {})",
                num(self.steer_ratio)
            )));
        }
        self.settings.validate()
    }
}

/// The metrics of `car`, in order, each as `(value, gradient)` with the
/// gradient a [`Vehicle`] of partial derivatives.
///
/// ```
/// use adrift_vehicle::metric::{evaluate, Conditions, Metric};
/// use adrift_vehicle::single_track::Vehicle;
/// let m = evaluate(&Vehicle::sedan(), &[Metric::KUs, Metric::ResponseTime], &Conditions::default()).unwrap();
/// let (k_us, d_k_us) = m[0];
/// assert!(k_us > 0.0 && d_k_us.rear_scale > 0.0); // a stiffer rear understeers more
/// let (t90, d_t90) = m[1];
/// assert!(t90 > 0.05 && d_t90.yaw_inertia > 0.0); // more inertia responds later
/// ```
pub fn evaluate(
    car: &Vehicle,
    metrics_wanted: &[Metric],
    c: &Conditions,
) -> Result<Vec<(f64, Vehicle)>, Error> {
    car.validate()?;
    c.validate()?;
    let wants = |group: &[Metric]| metrics_wanted.iter().any(|m| group.contains(m));
    let mut out = Vec::with_capacity(metrics_wanted.len());
    // Each group's computation, run once if any of its metrics is wanted.
    let step = if wants(&[
        Metric::Gain,
        Metric::ResponseTime,
        Metric::PeakTime,
        Metric::Overshoot,
    ]) {
        check_gain_steer(c.steer)?;
        let r = step_steer(car, c.steer, c.t_end, &c.settings)?;
        let times = if wants(&[Metric::ResponseTime, Metric::PeakTime, Metric::Overshoot]) {
            Some(metrics(&r, &c.settings)?)
        } else {
            None
        };
        Some((r, times))
    } else {
        None
    };
    let circle = if wants(&[Metric::CircleKUs, Metric::SideslipGradient]) {
        Some(at_lateral_accel(car, c.lateral_accel)?)
    } else {
        None
    };
    let frequency = if wants(&[Metric::Resonance, Metric::PeakRatio, Metric::PhaseLag1Hz]) {
        Some(Linearised::of(car)?.summary()?)
    } else {
        None
    };
    let dwell = if wants(&[Metric::DwellMargin]) {
        let s = series(car, c.steer_ratio, &c.settings)?;
        Some(s.worst().ok_or_else(|| {
            Error::Argument("the sine-with-dwell series has no run to judge".into())
        })?)
    } else {
        None
    };
    for &m in metrics_wanted {
        let (value, d): (f64, Vehicle) = match m {
            Metric::KUs => {
                let (k, (d,)) = linear::understeer_gradient_vjp(car, 1.0);
                (k, d)
            }
            Metric::LinearGain => {
                // Past an oversteerer's critical speed L + K_us U² < 0: the
                // linear car diverges, and U/(L + K_us U²) is no gain.
                let k = linear::understeer_gradient(car);
                if car.lf + car.lr + k * car.speed * car.speed <= 0.0 {
                    return Err(Error::Argument(format!(
                        "the linear car is past its critical speed (K_us = {} rad/(m/s²) at {} \
                         m/s): it diverges and has no steady yaw-rate gain",
                        num(k),
                        num(car.speed)
                    )));
                }
                let (g, (d,)) = linear::yaw_rate_gain_vjp(car, 1.0);
                (g, d)
            }
            Metric::Gain => {
                let (r, _) = step.as_ref().expect("the step group ran");
                // A car that has not settled (a spin) has a yaw rate at
                // t_end but no gain.
                if !r.steady.as_ref().is_some_and(|s| s.stable) {
                    return Err(Error::Argument(format!(
                        "the step response has no stable steady state to settle to by t_end = {} \
                         s: r(t_end)/δ is a transient (a spin, or not yet settled), not a gain",
                        num(c.t_end)
                    )));
                }
                (r.gain(), scaled(r.d_yaw_rate.car, 1.0 / c.steer))
            }
            Metric::ResponseTime | Metric::PeakTime | Metric::Overshoot => {
                let t = (step.as_ref().and_then(|s| s.1.as_ref())).expect("the step metrics ran");
                match (m, &t.peak) {
                    (Metric::ResponseTime, _) => (t.response_time, t.d_response_time.car),
                    (Metric::PeakTime, Some(p)) => (p.time, p.d_time.car),
                    (Metric::Overshoot, Some(p)) => (p.overshoot, p.d_overshoot.car),
                    (Metric::Overshoot, None) => (0.0, Vehicle::zero()),
                    _ => {
                        return Err(Error::Argument(format!(
                            "the step response does not overshoot within t_end = {} s: it has no \
                             peak time (use response_time, or a longer t_end)",
                            num(c.t_end)
                        )));
                    }
                }
            }
            Metric::CircleKUs => {
                let p = circle.as_ref().expect("the circle ran");
                (p.understeer_gradient, p.d_understeer_gradient)
            }
            Metric::SideslipGradient => {
                let p = circle.as_ref().expect("the circle ran");
                (p.sideslip_gradient, p.d_sideslip_gradient)
            }
            Metric::Resonance => {
                let s = frequency.as_ref().expect("the linearisation ran");
                let r = s.resonance.as_ref().ok_or_else(|| {
                    Error::Argument(
                        "the yaw-rate gain has no resonance (it only falls with frequency to \
                         5 Hz): use peak_ratio, which is 1 there"
                            .into(),
                    )
                })?;
                (r.frequency, r.d_frequency)
            }
            Metric::PeakRatio => {
                let s = frequency.as_ref().expect("the linearisation ran");
                (s.peak_ratio, s.d_peak_ratio)
            }
            Metric::PhaseLag1Hz => {
                let s = frequency.as_ref().expect("the linearisation ran");
                let deg = 180.0 / std::f64::consts::PI;
                let y = &s.at_1hz.yaw_rate;
                (-y.phase * deg, scaled(y.d_phase, -deg))
            }
            Metric::DwellMargin => {
                let (_, _, margin, d) = dwell.expect("the series ran");
                (margin, d)
            }
        };
        out.push((value, d));
    }
    Ok(out)
}

fn scaled(mut v: Vehicle, s: f64) -> Vehicle {
    v.scale(s);
    v
}
