//! The JSON the `handling` command prints with `--json`: typed, so a
//! consumer can deserialize it back (the tests do), with parameter
//! gradients as objects keyed by the parameter names of
//! [`StepSteer::names`] (`mass`, …, `front_tyre.b`, …, `steer`).

use crate::GRAVITY;
use crate::manoeuvre::{Cornering, Metrics, StepResponse, StepSteer};
use crate::study::Study;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Parameter name → derivative.
pub type Gradient = BTreeMap<String, f64>;

/// A parameter gradient by name.
///
/// ```
/// use adrift::Tangent;
/// use adrift_vehicle::{json::by_name, manoeuvre::StepSteer};
/// let mut g = StepSteer::zero();
/// g.car.front_tyre.b = 2.0;
/// assert_eq!(by_name(&g)["front_tyre.b"], 2.0);
/// ```
pub fn by_name(g: &StepSteer) -> Gradient {
    StepSteer::names()
        .into_iter()
        .zip(adrift::flatten(g))
        .collect()
}

/// A gradient with respect to the vehicle's parameters, by name.
///
/// ```
/// use adrift::Tangent;
/// use adrift_vehicle::{json::vehicle_by_name, single_track::Vehicle};
/// let mut g = Vehicle::zero();
/// g.rear_tyre.c = 0.5;
/// assert_eq!(vehicle_by_name(&g)["rear_tyre.c"], 0.5);
/// ```
pub fn vehicle_by_name(g: &crate::single_track::Vehicle) -> Gradient {
    parameters_by_name(g)
}

/// Any parameters' gradient by the names `adrift::names` gives them
/// (`front.mf61.lat.pky1` for a double-track car).
pub fn parameters_by_name<T: adrift::Tangent>(g: &T) -> Gradient {
    adrift::names::<T>("")
        .into_iter()
        .zip(adrift::flatten(g))
        .collect()
}

/// A steady state in the JSON.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SteadyJson {
    pub yaw_rate: f64,
    pub lateral_velocity: f64,
    pub stable: bool,
    /// `[re, im]` pairs.
    pub eigenvalues: Vec<[f64; 2]>,
    pub d_yaw_rate: Gradient,
}

impl From<&Cornering> for SteadyJson {
    fn from(s: &Cornering) -> Self {
        SteadyJson {
            yaw_rate: s.yaw_rate,
            lateral_velocity: s.lateral_velocity,
            stable: s.stable,
            eigenvalues: s.eigenvalues.iter().map(|e| [e.0, e.1]).collect(),
            d_yaw_rate: by_name(&s.d_yaw_rate),
        }
    }
}

/// ISO 7401-style metrics in the JSON.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MetricsJson {
    pub response_time: f64,
    pub d_response_time: Gradient,
    pub peak_time: Option<f64>,
    pub peak_yaw_rate: Option<f64>,
    pub overshoot: Option<f64>,
    pub d_peak_time: Option<Gradient>,
    pub d_peak_yaw_rate: Option<Gradient>,
    pub d_overshoot: Option<Gradient>,
    /// Derivatives reported as 0 because they cancel below round-off.
    pub unresolved: Vec<String>,
}

impl From<&Metrics> for MetricsJson {
    fn from(m: &Metrics) -> Self {
        MetricsJson {
            response_time: m.response_time,
            d_response_time: by_name(&m.d_response_time),
            peak_time: m.peak.as_ref().map(|p| p.time),
            peak_yaw_rate: m.peak.as_ref().map(|p| p.yaw_rate),
            overshoot: m.peak.as_ref().map(|p| p.overshoot),
            d_peak_time: m.peak.as_ref().map(|p| by_name(&p.d_time)),
            d_peak_yaw_rate: m.peak.as_ref().map(|p| by_name(&p.d_yaw_rate)),
            d_overshoot: m.peak.as_ref().map(|p| by_name(&p.d_overshoot)),
            unresolved: m.unresolved.iter().map(|s| s.to_string()).collect(),
        }
    }
}

/// `handling step-steer --json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepSteerJson {
    /// rad/s at `t_end`.
    pub yaw_rate: f64,
    /// m/s at `t_end`.
    pub lateral_velocity: f64,
    pub sideslip_deg: f64,
    pub lateral_accel_g: f64,
    pub d_yaw_rate: Gradient,
    pub d_lateral_velocity: Gradient,
    /// Newton's equilibrium from the final state, or `null`.
    pub steady: Option<SteadyJson>,
    pub steer_deg: f64,
    pub t_end: f64,
    /// `d r(t_end) / d t_end`.
    pub d_yaw_rate_d_t_end: f64,
    pub metrics: Option<MetricsJson>,
    pub steps: usize,
    /// The integrator that ran: `Dopri5` or `KenCarp4` (under `--solver
    /// auto`, the core's choice for this car and run), and where the run
    /// went on with the other one: `(t, method)`.
    #[serde(default)]
    pub method: String,
    #[serde(default)]
    pub switches: Vec<(f64, String)>,
}

impl StepSteerJson {
    /// The JSON of a step response and, if computed, its metrics.
    ///
    /// ```
    /// use adrift_vehicle::json::StepSteerJson;
    /// use adrift_vehicle::manoeuvre::{step_steer, Settings};
    /// use adrift_vehicle::single_track::Vehicle;
    /// let r = step_steer(&Vehicle::sedan(), 1f64.to_radians(), 4.0, &Settings::default()).unwrap();
    /// let text = serde_json::to_string(&StepSteerJson::new(&r, None)).unwrap();
    /// let back: StepSteerJson = serde_json::from_str(&text).unwrap();
    /// assert_eq!(back.yaw_rate, r.yaw_rate); // bit for bit
    /// assert!(back.steady.unwrap().stable);
    /// ```
    pub fn new(r: &StepResponse, metrics: Option<&Metrics>) -> Self {
        StepSteerJson {
            yaw_rate: r.yaw_rate,
            lateral_velocity: r.lateral_velocity,
            sideslip_deg: r.sideslip().to_degrees(),
            lateral_accel_g: r.lateral_accel() / GRAVITY,
            d_yaw_rate: by_name(&r.d_yaw_rate),
            d_lateral_velocity: by_name(&r.d_lateral_velocity),
            steady: r.steady.as_ref().map(SteadyJson::from),
            steer_deg: r.params.steer.to_degrees(),
            t_end: r.t_end,
            d_yaw_rate_d_t_end: r.d_t_end[1],
            metrics: metrics.map(MetricsJson::from),
            steps: r.stats.accepted,
            method: format!("{:?}", r.method),
            switches: (r.switches.iter())
                .map(|s| (s.t, format!("{:?}", s.to)))
                .collect(),
        }
    }
}

/// `handling --json`: the study's figures (the time series are in the CSV).
///
/// ```
/// use adrift_vehicle::{json, manoeuvre::Settings, single_track::Vehicle, study::Study};
/// let s = Study::run(&Vehicle::sedan(), &Settings::default()).unwrap();
/// let v = json::study(&s);
/// assert_eq!(v["gate"]["pass"], serde_json::Value::Bool(true));
/// ```
pub fn study(s: &Study) -> serde_json::Value {
    let oversteer: Vec<_> = s
        .oversteer
        .iter()
        .map(|c| {
            serde_json::json!({
                "rear_scale": c.rear_scale,
                "understeer_gradient": c.understeer_gradient,
                "final_yaw_rate": c.final_yaw_rate,
                "diverged": c.diverged,
            })
        })
        .collect();
    let critical = s.critical.as_ref().map(|d| {
        serde_json::json!({
            "understeer_gradient": d.understeer_gradient,
            "critical_speed": d.critical_speed,
            "below": { "speed": d.below.speed, "final_yaw_rate": d.below.final_yaw_rate, "settles": d.below.settles },
            "above": { "speed": d.above.speed, "final_yaw_rate": d.above.final_yaw_rate, "settles": d.above.settles },
        })
    });
    let standard = {
        let (c, f, d) = (
            &s.standard.circular,
            &s.standard.frequency,
            &s.standard.dwell,
        );
        let yaw = f.as_ref().map(|f| &f.yaw_rate);
        let t = s.standard.transfer.as_ref();
        let res = t.and_then(|t| t.resonance);
        serde_json::json!({
            "iso4138_understeer_gradient_at_4": c.as_ref().map(|c| c.understeer_gradient),
            "iso4138_d_understeer_gradient": c.as_ref().map(|c| vehicle_by_name(&c.d_understeer_gradient)),
            "iso4138_sideslip_gradient_at_4": c.as_ref().map(|c| c.sideslip_gradient),
            "iso4138_d_sideslip_gradient": c.as_ref().map(|c| vehicle_by_name(&c.d_sideslip_gradient)),
            "iso4138_characteristic_speed_at_4": s.standard.characteristic.filter(|c| !c.critical).map(|c| c.speed),
            "iso4138_critical_speed": s.standard.characteristic.filter(|c| c.critical).map(|c| c.speed),
            "iso4138_d_speed": s.standard.characteristic.map(|c| vehicle_by_name(&c.d_speed)),
            "iso7401_yaw_phase_1hz_deg": t.map(|t| t.at_1hz.yaw_rate.phase.to_degrees()),
            "iso7401_d_yaw_phase_1hz_rad": t.map(|t| vehicle_by_name(&t.at_1hz.yaw_rate.d_phase)),
            "iso7401_ay_phase_1hz_deg": t.map(|t| t.at_1hz.lateral_accel.phase.to_degrees()),
            "iso7401_resonance_hz": res.map(|r| r.frequency),
            "iso7401_d_resonance_hz": res.map(|r| vehicle_by_name(&r.d_frequency)),
            "iso7401_peak_ratio": t.map(|t| t.peak_ratio),
            "iso7401_d_peak_ratio": t.map(|t| vehicle_by_name(&t.d_peak_ratio)),
            "iso7401_sine_run_yaw_phase_1hz_deg": yaw.map(|y| y.phase.to_degrees()),
            "iso7401_sine_run_yaw_gain_1hz": yaw.map(|y| y.gain),
            "fmvss126_amplitude_deg": d.as_ref().map(|d| d.amplitude_03g.to_degrees()),
            "fmvss126_worst_margin": d.as_ref().and_then(|d| d.worst()).map(|w| w.2),
            "fmvss126_d_worst_margin": d.as_ref().and_then(|d| d.worst()).map(|w| vehicle_by_name(&w.3)),
            "fmvss126_passes": d.as_ref().map(|d| d.runs.iter().all(|r| r.passes())),
        })
    };
    serde_json::json!({
        "vehicle": s.vehicle,
        "linear": s.linear,
        "step_steer": StepSteerJson::new(&s.step, s.metrics.as_ref()),
        "gate": s.gate,
        "gradient": s.gradient,
        "rear_scale_sweep": s.rear_scale_sweep,
        "oversteer": oversteer,
        "speed_sweep": s.speed_sweep,
        "critical_speed": critical,
        "design": s.design,
        "sensitivity": s.sensitivity,
        "limit": s.limit,
        "standard": standard,
        "skipped": s.skipped.iter().map(|(k, v)| serde_json::json!({"section": k, "reason": v})).collect::<Vec<_>>(),
    })
}

/// `handling tyre --json`: one operating point of an MF 6.1 tyre, with the
/// reference table's names.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[allow(non_snake_case)]
pub struct TyreJson {
    pub Fx: f64,
    pub Fy: f64,
    pub Mz: f64,
    pub Fx0: f64,
    pub Fy0: f64,
    pub Mz0: f64,
    pub derivatives: TyreDerivativesJson,
    pub inputs: TyreInputsJson,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[allow(non_snake_case)]
pub struct TyreDerivativesJson {
    pub dFy_dalpha: f64,
    pub dFy_dFz: f64,
    pub dFx_dkappa: f64,
    pub dFy_dPKY1: f64,
    pub dFy_dPDY1: f64,
    pub dFy_dPCY1: f64,
    pub dFy_dPEY1: f64,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[allow(non_snake_case)]
pub struct TyreInputsJson {
    pub Fz: f64,
    pub kappa: f64,
    pub alpha: f64,
    pub gamma: f64,
    pub Vx: f64,
    pub p: f64,
}

impl TyreJson {
    /// The forces and derivatives of `t` at `q`.
    ///
    /// ```
    /// use adrift_vehicle::{json::TyreJson, mf61::Point, tir};
    /// let t = tir::parse(include_str!("../tests/fixtures/mf61/MagicFormula61_Parameters.tir"), "e.tir").unwrap();
    /// let q = Point { fz: 6752.0, kappa: 0.03, alpha: 0.02, gamma: 0.0, vx: 16.7, p: 260000.0 };
    /// let j = serde_json::to_value(TyreJson::new(&t.mf61, &q)).unwrap();
    /// assert!(j["Fy"].is_f64() && j["derivatives"]["dFy_dPKY1"].is_f64());
    /// ```
    pub fn new(t: &crate::mf61::Mf61, q: &crate::mf61::Point) -> Self {
        let f = crate::mf61::forces(t, q);
        let d = crate::mf61::derivatives(t, q);
        TyreJson {
            Fx: f.fx,
            Fy: f.fy,
            Mz: f.mz,
            Fx0: f.fx0,
            Fy0: f.fy0,
            Mz0: f.mz0,
            derivatives: TyreDerivativesJson {
                dFy_dalpha: d.dfy_dalpha,
                dFy_dFz: d.dfy_dfz,
                dFx_dkappa: d.dfx_dkappa,
                dFy_dPKY1: d.dfy_dpky1,
                dFy_dPDY1: d.dfy_dpdy1,
                dFy_dPCY1: d.dfy_dpcy1,
                dFy_dPEY1: d.dfy_dpey1,
            },
            inputs: TyreInputsJson {
                Fz: q.fz,
                kappa: q.kappa,
                alpha: q.alpha,
                gamma: q.gamma,
                Vx: q.vx,
                p: q.p,
            },
        }
    }
}
