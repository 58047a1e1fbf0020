//! The handling study, end to end: what its reference computes, in its
//! order, plus every exercise it leaves to the reader (the figures it
//! prints are pinned in `tests/tests/vehicle_study.rs`). [`Study::run`]
//! computes it for any vehicle, [`Study::report`] writes the readable
//! report, and `plots` (with the `plots` feature) draws its figures.

use crate::GRAVITY;
use crate::design::{
    Design, Divergence, Limit, Sensitivity, critical_speed, grip_yaw_rate, linear_limit,
    sensitivity_map, target_gain,
};
use crate::error::Error;
use crate::linear::Linear;
use crate::manoeuvre::{
    GainPoint, Metrics, Settings, StepResponse, StepSteer, StepSteerModel, metrics,
    rear_scale_sweep, speed_sweep, step_steer,
};
use crate::single_track::Vehicle;
use adrift::Tangent;
use adrift::ode::Problem;
use std::fmt::Write;

/// The linear validation gate: a small steer, nonlinear vs linear yaw rate.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Gate {
    pub steer: f64,
    pub yaw_rate: f64,
    pub linear_yaw_rate: f64,
    /// `|r − r_lin| / r_lin`.
    pub error: f64,
    pub lateral_accel_g: f64,
    /// `error < 3 %`.
    pub pass: bool,
}

/// `d r(t_end) / d rear_scale` three ways.
#[derive(Clone, Debug, serde::Serialize)]
pub struct GradientCheck {
    pub forward: f64,
    pub reverse: f64,
    /// A second-order difference with step `h`: central (two more
    /// simulations), or one-sided at an end of the valid range.
    pub central: f64,
    pub h: f64,
    /// `|forward − reverse| / |reverse|`.
    pub forward_vs_reverse: f64,
    /// The larger of the two AD values' relative distance to the central difference.
    pub ad_vs_fd: f64,
    /// `ad_vs_fd < 5e-3` and the derivative is negative (a stiffer rear understeers more).
    pub pass: bool,
}

/// One of the handling study's oversteer cases.
#[derive(Clone, Debug, serde::Serialize)]
pub struct OversteerCase {
    pub rear_scale: f64,
    pub understeer_gradient: f64,
    /// `r(t_end)`, rad/s.
    pub final_yaw_rate: f64,
    /// `|r(t_end)|` beyond `μ·g/U`, the largest yaw rate the tyres can hold.
    pub diverged: bool,
    pub trace: Vec<(f64, f64)>,
}

/// Everything the study computes.
#[derive(Clone, Debug)]
pub struct Study {
    pub vehicle: Vehicle,
    pub settings: Settings,
    pub linear: Linear,
    /// The 3° step steer over 4 s and its response metrics.
    pub step: StepResponse,
    pub metrics: Option<Metrics>,
    pub gate: Gate,
    pub gradient: GradientCheck,
    /// The handling study's rear-scale sweep (1° over 4 s) and the AD slope at the car's rear scale.
    pub rear_scale_sweep: Vec<GainPoint>,
    pub oversteer: Vec<OversteerCase>,
    /// Steady yaw-rate gain over speed at 0.5° (nonlinear and linear).
    pub speed_sweep: Vec<GainPoint>,
    /// The critical-speed exercise, on the car or (if it understeers) on
    /// its mirror balance: the rear scale giving `K_us → −K_us`.
    pub critical: Option<Divergence>,
    /// The design loop: the rear scale for 90 % of the car's 1° gain.
    pub design: Option<Design>,
    /// The sensitivity map of the 1° gain at 4 s.
    pub sensitivity: Vec<Sensitivity>,
    /// Where the steady gain departs from the linear theory by 5 %.
    pub limit: Option<Limit>,
    /// The standard tests on the car: ISO 4138 at 4 m/s², ISO 7401 at
    /// 1 Hz, FMVSS 126 (steer ratio 16); one that cannot run is `None` and
    /// in `skipped`, without taking the others with it.
    pub standard: Standard,
    /// Sections that could not be computed for this vehicle, and why.
    pub skipped: Vec<(&'static str, String)>,
}

/// The study's standard-test section.
#[derive(Clone, Debug)]
pub struct Standard {
    pub circular: Option<crate::circular::CircularPoint>,
    /// The characteristic (or critical) speed at the same 4 m/s².
    pub characteristic: Option<crate::circular::SpeedPoint>,
    /// ISO 7401 from the linearisation: resonance, peak ratio, 1 Hz lags.
    pub transfer: Option<crate::transfer::Summary>,
    /// A 1° sine run at 1 Hz: the time-domain check of the linearisation.
    pub frequency: Option<crate::frequency::FrequencyPoint>,
    pub dwell: Option<crate::sine_dwell::Series>,
}

/// The rear scale that mirrors the balance: `K_us(k) = −K_us(car)`.
fn mirror_balance(car: &Vehicle) -> Option<Vehicle> {
    let lin = Linear::of(car).ok()?;
    let (m, l) = (car.mass, car.lf + car.lr);
    let cr_unit = lin.rear_stiffness / car.rear_scale;
    let denom = car.lr / lin.front_stiffness + lin.understeer_gradient * l / m;
    let k = car.lf / (cr_unit * denom);
    (k.is_finite() && k > 0.0).then_some(Vehicle {
        rear_scale: k,
        ..*car
    })
}

impl Study {
    /// Runs the study on `car`.
    ///
    /// ```
    /// use adrift_vehicle::{manoeuvre::Settings, single_track::Vehicle, study::Study};
    /// let s = Study::run(&Vehicle::sedan(), &Settings::default()).unwrap();
    /// assert!(s.gate.pass && s.gradient.pass);
    /// assert!((s.step.yaw_rate.to_degrees() - 13.90).abs() < 0.005);
    /// assert!(s.skipped.is_empty());
    /// ```
    pub fn run(car: &Vehicle, settings: &Settings) -> Result<Study, Error> {
        car.validate()?;
        let mut skipped = Vec::new();
        let linear = Linear::of(car)?;
        let deg = f64::to_radians;
        // 3° step steer and its metrics.
        let step = step_steer(car, deg(3.0), 4.0, settings)?;
        let metrics = match metrics(&step, settings) {
            Ok(m) => Some(m),
            Err(e) => {
                skipped.push(("response metrics", e.to_string()));
                None
            }
        };
        // The 1° gate.
        let one = step_steer(car, deg(1.0), 4.0, settings)?;
        let r_lin = linear.yaw_rate_gain * deg(1.0);
        let error = (one.yaw_rate - r_lin).abs() / r_lin.abs();
        let gate = Gate {
            steer: deg(1.0),
            yaw_rate: one.yaw_rate,
            linear_yaw_rate: r_lin,
            error,
            lateral_accel_g: one.lateral_accel() / GRAVITY,
            pass: error < 0.03,
        };
        let gradient = gradient_check(car, deg(1.0), &one, settings)?;
        let scales: Vec<f64> = (0..8).map(|k| 0.9 + 0.1 * k as f64).collect();
        let rear_scale_sweep = rear_scale_sweep(car, deg(1.0), 4.0, &scales, settings)?;
        let mut oversteer = Vec::new();
        for k in [1.0, 0.5, 0.35] {
            let c = Vehicle {
                rear_scale: k,
                ..*car
            };
            let r = step_steer(&c, deg(2.0), 6.0, settings);
            let (final_yaw_rate, trace) = match r {
                Ok(r) => (
                    r.yaw_rate,
                    r.times
                        .iter()
                        .zip(&r.states)
                        .map(|(t, x)| (*t, x[1]))
                        .collect(),
                ),
                Err(e) => {
                    skipped.push(("oversteer case", e.to_string()));
                    continue;
                }
            };
            oversteer.push(OversteerCase {
                rear_scale: k,
                understeer_gradient: Linear::of(&c)?.understeer_gradient,
                final_yaw_rate,
                diverged: final_yaw_rate.abs() > grip_yaw_rate(&c)?,
                trace,
            });
        }
        let speeds: Vec<f64> = (0..=22).map(|k| 5.0 + 2.5 * k as f64).collect();
        let speed_sweep = speed_sweep(car, deg(0.5), &speeds)?;
        let balance = if linear.understeer_gradient < 0.0 {
            Some(*car)
        } else {
            mirror_balance(car)
        };
        let critical = match balance
            .ok_or_else(|| Error::Argument("no rear scale mirrors this balance".into()))
            .and_then(|c| critical_speed(&c, deg(0.02), 0.1, 10.0, settings))
        {
            Ok(d) => Some(d),
            Err(e) => {
                skipped.push(("critical speed", e.to_string()));
                None
            }
        };
        let design = match target_gain(car, deg(1.0), 4.0, 0.9 * one.gain(), settings) {
            Ok(d) => Some(d),
            Err(e) => {
                skipped.push(("design loop", e.to_string()));
                None
            }
        };
        let sensitivity = match sensitivity_map(&one) {
            Ok(m) => m,
            Err(e) => {
                skipped.push(("sensitivity map", e.to_string()));
                Vec::new()
            }
        };
        let limit = match linear_limit(car, 0.05) {
            Ok(l) => Some(l),
            Err(e) => {
                skipped.push(("limit handling", e.to_string()));
                None
            }
        };
        fn kept<T>(
            r: Result<T, Error>,
            what: &'static str,
            skipped: &mut Vec<(&'static str, String)>,
        ) -> Option<T> {
            r.map_err(|e| skipped.push((what, e.to_string()))).ok()
        }
        let standard = Standard {
            circular: kept(
                crate::circular::at_lateral_accel(car, 4.0),
                "ISO 4138 at 4 m/s²",
                &mut skipped,
            ),
            characteristic: kept(
                crate::circular::characteristic_speed(car, 4.0),
                "ISO 4138 characteristic speed",
                &mut skipped,
            ),
            transfer: kept(
                crate::transfer::Linearised::of(car).and_then(|l| l.summary()),
                "ISO 7401 linearised",
                &mut skipped,
            ),
            frequency: kept(
                crate::frequency::frequency_point(car, deg(1.0), 1.0, settings),
                "ISO 7401 at 1 Hz",
                &mut skipped,
            ),
            dwell: kept(
                crate::sine_dwell::series(car, 16.0, settings),
                "FMVSS 126",
                &mut skipped,
            ),
        };
        Ok(Study {
            standard,
            vehicle: *car,
            settings: settings.clone(),
            linear,
            metrics,
            gate,
            gradient,
            rear_scale_sweep,
            oversteer,
            speed_sweep,
            critical,
            design,
            sensitivity,
            limit,
            skipped,
            step,
        })
    }
}

/// Forward mode, reverse mode and central differences of `r(4 s)` in the
/// rear scale.
fn gradient_check(
    car: &Vehicle,
    steer: f64,
    resp: &StepResponse,
    settings: &Settings,
) -> Result<GradientCheck, Error> {
    let p = StepSteer { car: *car, steer };
    let mut dir = StepSteer::zero();
    dir.car.rear_scale = 1.0;
    let (_, tangents) = Problem::new(&StepSteerModel, (0.0, resp.t_end), [0.0; 2], p)
        .method(resp.method)
        .options(&settings.integrator_for(&p, resp.t_end)?.1)
        .solve_jvp(&[([0.0; 2], dir)])
        .map_err(Error::solver("forward sensitivity"))?;
    let forward = tangents.final_state[0][1];
    let reverse = resp.d_yaw_rate.car.rear_scale;
    // A relative step keeps the perturbed cars inside the valid range.
    let h = 1e-3 * car.rear_scale;
    let coarse = Settings {
        samples: 2,
        ..settings.clone()
    };
    let at = |k: f64| {
        step_steer(
            &Vehicle {
                rear_scale: car.rear_scale + k,
                ..*car
            },
            steer,
            resp.t_end,
            &coarse,
        )
        .map(|r| r.yaw_rate)
    };
    // Second order either way: central inside the valid range, one-sided
    // where a step would leave it.
    let (lo, hi) = crate::design::rear_scale_range();
    let central = if car.rear_scale + h > hi {
        (3.0 * at(0.0)? - 4.0 * at(-h)? + at(-2.0 * h)?) / (2.0 * h)
    } else if car.rear_scale - h < lo {
        (-3.0 * at(0.0)? + 4.0 * at(h)? - at(2.0 * h)?) / (2.0 * h)
    } else {
        (at(h)? - at(-h)?) / (2.0 * h)
    };
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs();
    let ad_vs_fd = rel(forward, central).max(rel(reverse, central));
    Ok(GradientCheck {
        forward,
        reverse,
        central,
        h,
        forward_vs_reverse: rel(forward, reverse),
        ad_vs_fd,
        pass: ad_vs_fd < 5e-3 && central < 0.0,
    })
}

fn eig(e: (f64, f64)) -> String {
    if e.1 == 0.0 {
        format!("{:.3}", e.0)
    } else {
        format!("{:.3} ± {:.3}i", e.0, e.1.abs())
    }
}

impl Study {
    /// The readable report, in the handling study's order.
    ///
    /// ```
    /// use adrift_vehicle::{manoeuvre::Settings, single_track::Vehicle, study::Study};
    /// let s = Study::run(&Vehicle::sedan(), &Settings::default()).unwrap();
    /// let text = s.report("the built-in sedan");
    /// assert!(text.contains("steady yaw rate 13.90 deg/s") && text.contains("PASS"));
    /// ```
    pub fn report(&self, name: &str) -> String {
        let mut o = String::new();
        let c = &self.vehicle;
        let lin = &self.linear;
        let deg = f64::to_degrees;
        let pass = |b: bool| if b { "PASS" } else { "FAIL" };
        let _ = writeln!(o, "adrift handling study: {name}\n");
        let _ = writeln!(o, "1. Vehicle and linear theory");
        let _ = writeln!(
            o,
            "   mass {} kg, yaw inertia {} kg m², lf {} m, lr {} m, speed {} m/s, rear scale {}",
            c.mass, c.yaw_inertia, c.lf, c.lr, c.speed, c.rear_scale
        );
        for (label, t) in [("front", &c.front_tyre), ("rear", &c.rear_tyre)] {
            let _ = writeln!(
                o,
                "   {label} tyre: B {} C {} E {} μ {}",
                t.b, t.c, t.e, t.mu
            );
        }
        let _ = writeln!(
            o,
            "   cornering stiffness: C_f = {:.0} N/rad, C_r = {:.0} N/rad",
            lin.front_stiffness, lin.rear_stiffness
        );
        let balance = match (lin.characteristic_speed, lin.critical_speed) {
            (Some(u), _) => format!("understeer (characteristic speed {u:.1} m/s)"),
            (_, Some(u)) => format!("OVERSTEER (critical speed {u:.1} m/s)"),
            _ => "neutral steer".into(),
        };
        let _ = writeln!(
            o,
            "   understeer gradient K_us = {:.5} rad/(m/s²) -> {balance}",
            lin.understeer_gradient
        );
        let _ = write!(
            o,
            "   linear model: eigenvalues {}",
            eig(lin.eigenvalues[0])
        );
        if lin.eigenvalues[0].1 == 0.0 {
            let _ = write!(o, ", {}", eig(lin.eigenvalues[1]));
        }
        let _ = write!(o, " 1/s");
        if let (Some(w), Some(z)) = (lin.natural_frequency, lin.damping_ratio) {
            let _ = write!(o, ", natural frequency {w:.2} rad/s, damping ratio {z:.3}");
        }
        let _ = writeln!(o, "; yaw-rate gain {:.3} 1/s\n", lin.yaw_rate_gain);

        let s = &self.step;
        let _ = writeln!(
            o,
            "2. Step steer, {:.0}° at {} m/s, 0-{} s ({})",
            deg(s.params.steer),
            c.speed,
            s.t_end,
            match (s.method, s.switches.is_empty(), self.settings.solver) {
                (adrift::ode::Method::KenCarp4, true, crate::manoeuvre::Solver::Auto) => {
                    "KenCarp4: the car is stiff at this speed".into()
                }
                (adrift::ode::Method::KenCarp4, true, _) => "KenCarp4, as the settings ask".into(),
                (_, true, _) => "Dopri5".into(),
                (m, false, _) =>
                    crate::manoeuvre::integrated_by(m, &s.switches) + ": the car is stiff there",
            }
        );
        let _ = writeln!(
            o,
            "   steady yaw rate {:.2} deg/s, sideslip {:.2} deg, lateral accel {:.2} g",
            deg(s.yaw_rate),
            deg(s.sideslip()),
            s.lateral_accel() / GRAVITY
        );
        if let Some(m) = &self.metrics {
            let _ = write!(
                o,
                "   response time to 90 % {:.3} s (d/d yaw_inertia {:+.2e} s/(kg m²))",
                m.response_time, m.d_response_time.car.yaw_inertia
            );
            match &m.peak {
                Some(p) => {
                    let _ = writeln!(
                        o,
                        ", peak {:.2} deg/s at {:.3} s, overshoot {:.1} %",
                        deg(p.yaw_rate),
                        p.time,
                        100.0 * p.overshoot
                    );
                }
                None => {
                    let _ = writeln!(o, ", no overshoot");
                }
            }
        }
        let _ = writeln!(o);

        let g = &self.gate;
        let _ = writeln!(o, "3. Validation gate: the linear understeer model at 1°");
        let _ = writeln!(
            o,
            "   yaw rate nonlinear {:.5} rad/s, linear {:.5} rad/s, error {:.2} % (lateral accel {:.2} g): {} (< 3 %)\n",
            g.yaw_rate,
            g.linear_yaw_rate,
            100.0 * g.error,
            g.lateral_accel_g,
            pass(g.pass)
        );

        let d = &self.gradient;
        let _ = writeln!(o, "4. d(yaw rate at 4 s)/d(rear_scale) at 1°");
        let _ = writeln!(
            o,
            "   forward mode (discrete sensitivities)  {:.6e}",
            d.forward
        );
        let _ = writeln!(
            o,
            "   reverse mode (discrete adjoint)        {:.6e}",
            d.reverse
        );
        let _ = writeln!(
            o,
            "   central difference (h = {:.0e})         {:.6e}",
            d.h, d.central
        );
        let _ = writeln!(
            o,
            "   forward vs reverse {:.1e}, AD vs FD {:.1e}: {} (< 5e-3, negative: a stiffer rear understeers more)\n",
            d.forward_vs_reverse,
            d.ad_vs_fd,
            pass(d.pass)
        );

        let _ = writeln!(
            o,
            "5. Rear-scale sweep at 1°: yaw-rate gain r(4 s)/δ and the AD tangent"
        );
        let k0 = c.rear_scale;
        let slope = d.reverse / self.gate.steer;
        let g0 = self.gate.yaw_rate / self.gate.steer;
        let _ = writeln!(o, "   rear_scale   gain (1/s)   tangent   d gain/d k_r");
        for p in &self.rear_scale_sweep {
            let _ = writeln!(
                o,
                "   {:>10.2}   {:>10.4}   {:>7.4}   {:>+12.4}",
                p.x,
                p.gain,
                g0 + slope * (p.x - k0),
                p.d_gain
            );
        }
        let _ = writeln!(o);

        let _ = writeln!(
            o,
            "6. Too soft a rear: understeer turns into oversteer (2° over 6 s)"
        );
        for case in &self.oversteer {
            let tag = if case.understeer_gradient > 0.0 {
                "understeer"
            } else {
                "OVERSTEER"
            };
            let _ = writeln!(
                o,
                "   k_r = {:.2}: K_us = {:+.5} -> {tag:<10} yaw rate at 6 s {:>7.1} deg/s{}",
                case.rear_scale,
                case.understeer_gradient,
                deg(case.final_yaw_rate),
                if case.diverged {
                    " (diverged: beyond μg/U)"
                } else {
                    ""
                }
            );
        }
        let _ = writeln!(o);

        let _ = writeln!(o, "7. Exercises");
        if let Some(cr) = &self.critical {
            let _ = writeln!(
                o,
                "   a. Critical speed (K_us = {:+.5}{}): U_crit = {:.2} m/s",
                cr.understeer_gradient,
                if self.linear.understeer_gradient < 0.0 {
                    ""
                } else {
                    ", the mirrored balance"
                },
                cr.critical_speed
            );
            for (label, run) in [("below", &cr.below), ("above", &cr.above)] {
                let _ = writeln!(
                    o,
                    "      {label} at {:.2} m/s (0.02° over 10 s): yaw rate {:.4} rad/s, linear eigenvalues {}, {}; {}",
                    run.speed,
                    run.final_yaw_rate,
                    eig(run.linear_eigenvalues[0]),
                    eig(run.linear_eigenvalues[1]),
                    if run.settles { "settles" } else { "DIVERGES" }
                );
            }
        }
        if let Some(ds) = &self.design {
            let _ = writeln!(
                o,
                "   b. Design loop: rear_scale {:.8} gives a 1° gain of {:.10} 1/s (target {:.10}) in {} Newton steps on the adjoint gradient",
                ds.rear_scale,
                ds.gain,
                ds.target_gain,
                ds.steps.len() - 1
            );
        }
        let _ = writeln!(
            o,
            "   c. Sensitivity map of the 1° yaw-rate gain (one reverse pass), ranked by elasticity"
        );
        let _ = writeln!(
            o,
            "      parameter          value    d gain/d p   elasticity"
        );
        for e in &self.sensitivity {
            let _ = writeln!(
                o,
                "      {:<14} {:>9.4} {:>+13.4e} {:>+12.4}",
                e.name, e.value, e.derivative, e.elasticity
            );
        }
        if let Some(l) = &self.limit {
            let _ = writeln!(
                o,
                "   d. Limit handling: the steady gain departs from the linear theory by 5 % at {:.2}° of steer ({:.2} g): {:.3} vs {:.3} 1/s",
                deg(l.steer),
                l.lateral_accel / GRAVITY,
                l.gain,
                l.linear_gain
            );
        }
        if let (Some(first), Some(best)) = (
            self.speed_sweep.first(),
            self.speed_sweep
                .iter()
                .max_by(|a, b| a.gain.total_cmp(&b.gain)),
        ) {
            let _ = writeln!(
                o,
                "   e. Yaw-rate gain over speed (0.5°): {:.3} 1/s at {} m/s, largest {:.3} 1/s at {} m/s",
                first.gain, first.x, best.gain, best.x
            );
        }
        let st = &self.standard;
        let car = &self.vehicle;
        let _ = writeln!(
            o,
            "\n8. Standard tests, with the three largest scaled sensitivities p·∂m/∂p of each metric"
        );
        if let Some(c) = &st.circular {
            let _ = writeln!(
                o,
                "   ISO 4138 circle at 4 m/s²: steer {:.3}°, K_us {:.5} rad/(m/s²); {}",
                c.steer.to_degrees(),
                c.understeer_gradient,
                largest(&c.d_understeer_gradient, car)
            );
            let _ = writeln!(
                o,
                "     sideslip gradient {:.5} rad/(m/s²); {}",
                c.sideslip_gradient,
                largest(&c.d_sideslip_gradient, car)
            );
        }
        if let Some(c) = &st.characteristic {
            let _ = writeln!(
                o,
                "     {} speed at 4 m/s² {:.2} m/s; {}",
                if c.critical {
                    "critical"
                } else {
                    "characteristic"
                },
                c.speed,
                largest(&c.d_speed, car)
            );
        }
        if let Some(t) = &st.transfer {
            let y = &t.at_1hz.yaw_rate;
            let _ = writeln!(
                o,
                "   ISO 7401 frequency response (linearised): yaw phase at 1 Hz {:.2}°; {}",
                y.phase.to_degrees(),
                largest(&y.d_phase, car)
            );
            match &t.resonance {
                Some(r) => {
                    let _ = writeln!(
                        o,
                        "     resonance {:.3} Hz ({}); peak-to-steady yaw gain ratio {:.3} ({})",
                        r.frequency,
                        largest(&r.d_frequency, car),
                        t.peak_ratio,
                        largest(&t.d_peak_ratio, car)
                    );
                }
                None => {
                    let _ = writeln!(
                        o,
                        "     no resonance to 5 Hz: the yaw-rate gain only falls (peak ratio 1)"
                    );
                }
            }
        }
        if let Some(f) = st.frequency.as_ref().map(|f| &f.yaw_rate) {
            let _ = writeln!(
                o,
                "     checked by a 1° sine run at 1 Hz: yaw-rate gain {:.3} 1/s, phase {:.2}°",
                f.gain,
                f.phase.to_degrees(),
            );
        }
        if let Some(d) = &st.dwell {
            let passes = d.runs.iter().filter(|r| r.passes()).count();
            match d.worst() {
                Some((i, c, m, g)) => {
                    let what = ["ratio at 1 s", "ratio at 1.75 s", "displacement"][c];
                    let _ = writeln!(
                        o,
                        "   FMVSS 126 sine with dwell (ratio 16): A = {:.1}°, {passes} of {} runs pass; worst margin {m:+.3} ({what}, {:.0}°); {}",
                        d.amplitude_03g.to_degrees(),
                        d.runs.len(),
                        d.runs[i].amplitude.to_degrees(),
                        largest(&g, car)
                    );
                }
                None => {
                    let _ = writeln!(o, "   FMVSS 126: no run");
                }
            }
        }
        for (section, why) in &self.skipped {
            let _ = writeln!(o, "   skipped {section}: {why}");
        }
        o
    }
}

/// The three parameters with the largest scaled sensitivities `p·∂m/∂p`
/// of a metric's gradient `g` at `car` (the change of the metric for a 100%
/// change of the parameter, in the metric's units: a margin near zero has
/// no useful relative elasticity), largest first.
///
/// ```
/// use adrift::Tangent;
/// use adrift_vehicle::single_track::Vehicle;
/// let car = Vehicle::sedan();
/// let g = Vehicle::read_flat(&vec![1.0; Vehicle::DIM]);
/// let top = adrift_vehicle::study::largest_scaled(&g, &car);
/// assert_eq!(top.len(), 3);
/// assert!(top[0].1.abs() >= top[1].1.abs() && top[1].1.abs() >= top[2].1.abs());
/// ```
pub fn largest_scaled<T: adrift::Tangent>(g: &T, car: &T) -> Vec<(String, f64)> {
    let mut r: Vec<(String, f64)> = (adrift::names::<T>("").into_iter())
        .zip(
            (adrift::flatten(g).iter())
                .zip(adrift::flatten(car))
                .map(|(g, v)| g * v),
        )
        .collect();
    r.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
    r.truncate(3);
    r
}

/// [`largest_scaled`] as text.
fn largest(g: &Vehicle, car: &Vehicle) -> String {
    (largest_scaled(g, car).iter())
        .map(|(n, e)| format!("{n} {e:+.3}"))
        .collect::<Vec<_>>()
        .join(", ")
}
