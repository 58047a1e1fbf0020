//! The seed study through `adrift-vehicle`'s API: the notebook's figures,
//! every reference case (tests/fixtures/handling_cases.json, copied from
//! the independent JAX implementation) through `step_steer` and its
//! steady state, the exercises, and vehicle files.

use adrift_vehicle::design::{critical_speed, linear_limit, sensitivity_map, target_gain};
use adrift_vehicle::linear::Linear;
use adrift_vehicle::manoeuvre::{Settings, StepSteer, metrics, speed_sweep, step_steer};
use adrift_vehicle::single_track::Vehicle;
use adrift_vehicle::study::Study;
use adrift_vehicle::tyre::Tyre;
use adrift_vehicle::{Error, GRAVITY};

fn deg(d: f64) -> f64 {
    d.to_radians()
}

fn sedan_study() -> Study {
    Study::run(&Vehicle::sedan(), &Settings::default()).unwrap()
}

/// The notebook's printed figures, to the digits it prints.
#[test]
fn notebook_figures() {
    let s = sedan_study();
    assert!(s.skipped.is_empty(), "{:?}", s.skipped);
    // 3° step steer at 25 m/s over 4 s.
    let close = |got: f64, want: f64, half_digit: f64| (got - want).abs() <= half_digit;
    assert!(close(s.step.yaw_rate.to_degrees(), 13.90, 0.005));
    assert!(close(s.step.sideslip().to_degrees(), -2.17, 0.005));
    assert!(close(s.step.lateral_accel() / GRAVITY, 0.62, 0.005));
    // The 1° linear gate: 1.32 % in the notebook, < 3 % to pass.
    assert!(s.gate.pass && s.gate.error < 0.03);
    assert!(close(100.0 * s.gate.error, 1.32, 0.005));
    // d r(4 s)/d rear_scale three ways.
    let g = &s.gradient;
    assert!(g.pass);
    for v in [g.forward, g.reverse] {
        assert!(v < 0.0 && close(v, -8.2360e-2, 5e-7), "{v}");
        assert!((v - g.central).abs() <= 5e-3 * g.central.abs());
    }
    assert!(g.forward_vs_reverse < 1e-12, "{}", g.forward_vs_reverse);
    // The oversteer cases: K_us < 0 and a yaw rate that runs away over 6 s.
    let case = |k: f64| s.oversteer.iter().find(|c| c.rear_scale == k).unwrap();
    assert!(case(1.0).understeer_gradient > 0.0 && !case(1.0).diverged);
    let at = |k: f64, t: f64| case(k).trace.iter().find(|p| p.0 >= t).unwrap().1;
    // The understeering car has settled by 3 s; the oversteering ones are
    // still running away at 6 s, past the yaw rate the tyres can hold.
    assert!((at(1.0, 6.0) - at(1.0, 3.0)).abs() < 1e-3 * at(1.0, 3.0));
    for k in [0.5, 0.35] {
        let c = case(k);
        assert!(c.understeer_gradient < 0.0 && c.diverged, "k_r = {k}");
        assert!(at(k, 6.0) > 1.5 * at(k, 3.0), "k_r = {k}: no divergence");
    }
    // The softer rear diverges harder.
    assert!(case(0.35).final_yaw_rate > case(0.5).final_yaw_rate);
}

/// The report prints those figures in the notebook's order.
#[test]
fn report_in_notebook_order() {
    let text = sedan_study().report("the built-in sedan");
    let sections = [
        "understeer gradient",
        "steady yaw rate 13.90 deg/s, sideslip -2.17 deg, lateral accel 0.62 g",
        "error 1.32 %",
        "PASS",
        "forward mode",
        "reverse mode",
        "central difference",
        "Rear-scale sweep",
        "OVERSTEER",
        "Critical speed",
        "Design loop",
        "Sensitivity map",
        "Limit handling",
        "Standard tests",
        "ISO 4138",
        "ISO 7401",
        "FMVSS 126",
    ];
    let mut from = 0;
    for s in sections {
        let at = text[from..]
            .find(s)
            .unwrap_or_else(|| panic!("`{s}` missing or out of order in\n{text}"));
        from += at + s.len();
    }
}

fn fixture() -> serde_json::Value {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/handling_cases.json"
    ))
    .unwrap();
    serde_json::from_str(&text).unwrap()
}

fn case_params(case: &serde_json::Value) -> StepSteer {
    let names = StepSteer::names();
    let values: Vec<f64> = names
        .iter()
        .map(|n| case["params"][n].as_f64().unwrap_or_else(|| panic!("{n}")))
        .collect();
    adrift::Tangent::read_flat(&values)
}

/// Checks `got` against the reference gradient `want` entry by entry, to
/// `tol` relative to the entry — or, where the entry is near zero (below
/// 1e-6 of the case's largest: mass and inertia barely move a settled yaw
/// rate), relative to the largest.
fn check_gradient(got: &StepSteer, want: &serde_json::Value, what: &str, tol: f64) {
    let names = StepSteer::names();
    let largest = names
        .iter()
        .map(|n| want[n].as_f64().unwrap().abs())
        .fold(0.0, f64::max);
    for (n, g) in names.iter().zip(adrift::flatten(got)) {
        let w = want[n].as_f64().unwrap();
        let scale = if w.abs() >= 1e-6 * largest {
            w.abs()
        } else {
            largest
        };
        assert!(
            (g - w).abs() <= tol * scale,
            "{what}/{n}: {g} vs {w} (largest {largest})"
        );
    }
}

/// Every reference case through the vehicle API at rtol 1e-10, atol 1e-12:
/// final state to 1e-6, gradients to 1e-5, and the steady state Newton
/// finds from the final state, its stability, eigenvalues and gradient.
#[test]
fn every_reference_case() {
    let all = fixture();
    let cases = all["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 8);
    assert_eq!(all["gravity"].as_f64(), Some(GRAVITY));
    // The JSON's parameter names are the library's.
    let mut keys: Vec<&String> = cases[0]["params"].as_object().unwrap().keys().collect();
    let mut names = StepSteer::names();
    keys.sort();
    names.sort();
    assert_eq!(keys, names.iter().collect::<Vec<_>>());
    let settings = Settings {
        rtol: 1e-10,
        atol: 1e-12,
        samples: 2,
        ..Settings::default()
    };
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs();
    let mut steady_seen = 0;
    for (i, case) in cases.iter().enumerate() {
        let p = case_params(case);
        let t_end = case["t_end"].as_f64().unwrap();
        let r = step_steer(&p.car, p.steer, t_end, &settings).unwrap();
        let num = |k: &str| case[k].as_f64().unwrap();
        assert!(rel(r.yaw_rate, num("yaw_rate")) < 1e-6, "case {i}");
        assert!(
            rel(r.lateral_velocity, num("lateral_velocity")) < 1e-6,
            "case {i}"
        );
        check_gradient(&r.d_yaw_rate, &case["d_yaw_rate"], "d_yaw_rate", 1e-5);
        check_gradient(
            &r.d_lateral_velocity,
            &case["d_lateral_velocity"],
            "d_lateral_velocity",
            1e-5,
        );
        let want = &case["steady"];
        match (&r.steady, want.is_null()) {
            (Some(s), false) => {
                steady_seen += 1;
                assert!(rel(s.yaw_rate, want["yaw_rate"].as_f64().unwrap()) < 1e-8);
                assert!(
                    rel(
                        s.lateral_velocity,
                        want["lateral_velocity"].as_f64().unwrap()
                    ) < 1e-8
                );
                assert_eq!(s.stable, want["stable"].as_bool().unwrap(), "case {i}");
                let mut got: Vec<(f64, f64)> = s.eigenvalues.clone();
                let mut exp: Vec<(f64, f64)> = want["eigenvalues"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|e| (e[0].as_f64().unwrap(), e[1].as_f64().unwrap()))
                    .collect();
                let key = |e: &(f64, f64)| (e.0, e.1);
                got.sort_by(|a, b| key(a).partial_cmp(&key(b)).unwrap());
                exp.sort_by(|a, b| key(a).partial_cmp(&key(b)).unwrap());
                for (g, e) in got.iter().zip(&exp) {
                    let scale = e.0.hypot(e.1);
                    assert!(
                        (g.0 - e.0).hypot(g.1 - e.1) < 1e-8 * scale,
                        "case {i}: {g:?} vs {e:?}"
                    );
                }
                check_gradient(&s.d_yaw_rate, &want["d_yaw_rate"], "steady", 1e-5);
            }
            (None, true) => {}
            (got, _) => panic!("case {i}: steady state {got:?} vs reference {want}"),
        }
    }
    assert!(
        steady_seen >= 6,
        "only {steady_seen} steady states compared"
    );
}

/// The design loop reaches its target to 1e-8 in a handful of Newton steps.
#[test]
fn design_loop_converges_quickly() {
    let car = Vehicle::sedan();
    let s = Settings::default();
    for target in [4.0, 4.6, 5.5] {
        let d = target_gain(&car, deg(1.0), 4.0, target, &s).unwrap();
        assert!(
            (d.gain - target).abs() < 1e-8 * target,
            "{target}: {}",
            d.gain
        );
        // At most three Newton steps after the first evaluation.
        assert!(
            d.steps.len() <= 4,
            "{target}: {} evaluations",
            d.steps.len()
        );
        // The result is what a fresh simulation at that rear scale gives.
        let check = Vehicle {
            rear_scale: d.rear_scale,
            ..car
        };
        let r = step_steer(&check, deg(1.0), 4.0, &s).unwrap();
        assert!((r.gain() - target).abs() < 1e-8 * target);
    }
    // An unreachable target is an error, not a loop.
    assert!(matches!(
        target_gain(&car, deg(1.0), 4.0, -1.0, &s),
        Err(Error::Argument(_))
    ));
}

/// Critical speed: the linear theory's √(−L/K_us), and the nonlinear model
/// settling below it and diverging above.
#[test]
fn critical_speed_and_divergence() {
    let car = Vehicle {
        rear_scale: 0.5,
        ..Vehicle::sedan()
    };
    let lin = Linear::of(&car).unwrap();
    let l = car.lf + car.lr;
    let d = critical_speed(&car, deg(0.02), 0.1, 10.0, &Settings::default()).unwrap();
    assert!((d.critical_speed - (-l / lin.understeer_gradient).sqrt()).abs() < 1e-12);
    assert!(d.below.settles && !d.above.settles);
    assert!(d.above.linear_eigenvalues.iter().any(|e| e.0 > 0.0));
    assert!(d.below.linear_eigenvalues.iter().all(|e| e.0 < 0.0));
    // An understeering car has no critical speed: a typed error.
    assert!(
        critical_speed(
            &Vehicle::sedan(),
            deg(0.02),
            0.1,
            10.0,
            &Settings::default()
        )
        .is_err()
    );
}

/// The sensitivity map comes from the one reverse pass of the step steer:
/// its raw derivatives are the adjoint gradient, agreeing with central
/// differences of the gain.
#[test]
fn sensitivity_map_matches_finite_differences() {
    let s = Settings::default();
    let car = Vehicle::sedan();
    let r = step_steer(&car, deg(1.0), 4.0, &s).unwrap();
    let map = sensitivity_map(&r).unwrap();
    assert_eq!(map.len(), StepSteer::names().len());
    let base = r.params;
    let gain_at = |p: &StepSteer| step_steer(&p.car, p.steer, 4.0, &s).unwrap().gain();
    for e in &map {
        let i = StepSteer::names()
            .iter()
            .position(|n| *n == e.name)
            .unwrap();
        let h = 1e-4 * e.value.abs();
        let mut v = adrift::flatten(&base);
        v[i] += h;
        let up: StepSteer = adrift::Tangent::read_flat(&v);
        v[i] -= 2.0 * h;
        let down: StepSteer = adrift::Tangent::read_flat(&v);
        let fd = (gain_at(&up) - gain_at(&down)) / (2.0 * h);
        let scale = map.iter().map(|m| m.elasticity.abs()).fold(0.0, f64::max);
        // Compare as elasticities, where all parameters are on one scale.
        let fd_el = fd * e.value / r.gain();
        assert!(
            (fd_el - e.elasticity).abs() < 1e-5 * scale,
            "{}: {} vs {fd_el}",
            e.name,
            e.elasticity
        );
    }
}

/// The 5 % departure steer, and the metrics of a step response.
#[test]
fn limit_and_metrics() {
    let car = Vehicle::sedan();
    let l = linear_limit(&car, 0.05).unwrap();
    assert!(((l.gain / l.linear_gain - 1.0).abs() - 0.05).abs() < 1e-9);
    // Half that steer is still within 5 %.
    let half = step_steer(&car, 0.5 * l.steer, 6.0, &Settings::default()).unwrap();
    let s = half.steady.unwrap();
    assert!((s.yaw_rate / (0.5 * l.steer) / l.linear_gain - 1.0).abs() < 0.05);
    // Metrics: t90 within the samples, overshoot positive for this car.
    let s = Settings::default();
    let r = step_steer(&car, deg(1.0), 4.0, &s).unwrap();
    let m = metrics(&r, &s).unwrap();
    let p = m.peak.unwrap();
    assert!(m.response_time < p.time && p.overshoot > 0.0);
    // The response-time gradient against central differences in the inertia.
    let h = 1.0;
    let t90 = |iz: f64| {
        let c = Vehicle {
            yaw_inertia: iz,
            ..car
        };
        let r = step_steer(&c, deg(1.0), 4.0, &s).unwrap();
        metrics(&r, &s).unwrap().response_time
    };
    let fd = (t90(car.yaw_inertia + h) - t90(car.yaw_inertia - h)) / (2.0 * h);
    let ad = m.d_response_time.car.yaw_inertia;
    assert!((fd - ad).abs() < 1e-5 * ad.abs(), "{ad} vs {fd}");
    // The peak's time, value and overshoot against central differences in
    // the inertia and the rear scale (the envelope and implicit-function
    // gradients of metrics()).
    let peak_at = |c: Vehicle| {
        let r = step_steer(&c, deg(1.0), 4.0, &s).unwrap();
        metrics(&r, &s).unwrap().peak.unwrap()
    };
    type Field = fn(&mut Vehicle) -> &mut f64;
    let checks: [(&str, f64, Field); 2] = [
        ("yaw_inertia", 1.0, |c| &mut c.yaw_inertia),
        ("rear_scale", 1e-4, |c| &mut c.rear_scale),
    ];
    for (name, h, field) in checks {
        let (mut up, mut down) = (car, car);
        *field(&mut up) += h;
        *field(&mut down) -= h;
        let (a, b) = (peak_at(up), peak_at(down));
        let grads = [
            (a.time, b.time, &p.d_time, "time"),
            (a.yaw_rate, b.yaw_rate, &p.d_yaw_rate, "yaw rate"),
            (a.overshoot, b.overshoot, &p.d_overshoot, "overshoot"),
        ];
        for (hi, lo, g, what) in grads {
            let fd = (hi - lo) / (2.0 * h);
            let ad = {
                let names = StepSteer::names();
                let i = names.iter().position(|n| n == name).unwrap();
                adrift::flatten(g)[i]
            };
            assert!(
                (fd - ad).abs() < 1e-4 * ad.abs().max(1e-12),
                "peak {what} / {name}: {ad} vs {fd}"
            );
        }
    }
}

/// The speed sweep peaks near the characteristic speed, and its slope is
/// the implicit-function derivative.
#[test]
fn speed_sweep_peaks_at_characteristic_speed() {
    let car = Vehicle::sedan();
    let u_char = Linear::of(&car).unwrap().characteristic_speed.unwrap();
    let speeds: Vec<f64> = (0..=40).map(|k| 10.0 + k as f64).collect();
    let pts = speed_sweep(&car, deg(0.5), &speeds).unwrap();
    assert_eq!(pts.len(), speeds.len());
    let best = pts.iter().max_by(|a, b| a.gain.total_cmp(&b.gain)).unwrap();
    assert!((best.x - u_char).abs() < 2.0, "{} vs {u_char}", best.x);
    for w in pts.windows(3) {
        let fd = (w[2].gain - w[0].gain) / (w[2].x - w[0].x);
        assert!(
            (fd - w[1].d_gain).abs() < 2e-3 * w[1].gain,
            "{fd} vs {}",
            w[1].d_gain
        );
    }
}

const SCHEMA: &str = "\
mass = 1500.0          # kg
yaw_inertia = 2250.0   # kg m^2
lf = 1.2               # m, CG to front axle
lr = 1.5               # m, CG to rear axle
speed = 25.0           # m/s, held constant
rear_scale = 1.0       # scale on the rear lateral force, k_r
[front_tyre]
b = 8.0
c = 1.3
e = 0.97
mu = 1.0
[rear_tyre]
b = 12.0
c = 1.3
e = 0.97
mu = 1.0
";

/// The file is the sedan; files round-trip bit for bit.
#[test]
fn vehicle_files_round_trip() {
    assert_eq!(Vehicle::from_toml(SCHEMA, "x").unwrap(), Vehicle::sedan());
    let odd = Vehicle {
        mass: 1_234.567_890_123,
        lf: 0.1 + 0.2,
        front_tyre: Tyre {
            e: -0.5,
            ..Vehicle::sedan().front_tyre
        },
        ..Vehicle::sedan()
    };
    assert_eq!(Vehicle::from_toml(&odd.to_toml(), "x").unwrap(), odd);
    let dir = std::env::temp_dir().join(format!("adrift-files-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("odd.toml");
    odd.save(&path).unwrap();
    assert_eq!(Vehicle::load(&path).unwrap(), odd);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Each bad file is an error that names the key and the reason.
#[test]
fn bad_vehicle_files() {
    let bad = |text: String| {
        Vehicle::from_toml(&text, "car.toml")
            .unwrap_err()
            .to_string()
    };
    let e = bad(SCHEMA.replace("mass = 1500.0", "mass = 1500.0\nmas = 1.0"));
    assert!(
        e.contains("car.toml line 2") && e.contains("unknown field `mas`"),
        "{e}"
    );
    let e = bad(SCHEMA.replace("[rear_tyre]\n", "[rear_tyre]\ngrip = 2.0\n"));
    assert!(e.contains("unknown field `grip`"), "{e}");
    let e = bad(SCHEMA.replace("lr = 1.5               # m, CG to rear axle\n", ""));
    assert!(e.contains("missing field `lr`"), "{e}");
    let e = bad(SCHEMA.replace("mu = 1.0\n[rear_tyre]", "[rear_tyre]"));
    assert!(e.contains("missing field `mu`"), "{e}");
    let e = bad(SCHEMA.replace("speed = 25.0", "speed = \"fast\""));
    assert!(e.contains("line 5") && e.contains("invalid type"), "{e}");
    let e = bad(SCHEMA.replace("yaw_inertia = 2250.0", "yaw_inertia = 0.0"));
    assert_eq!(e, "`yaw_inertia` must be in [0.1, 1e7] kg m² (got 0)");
    let e = bad(SCHEMA.replace("b = 12.0", "b = -12.0"));
    assert_eq!(e, "`rear_tyre.b` must be in [0.01, 100] (got -12)");
    let e = bad(SCHEMA.replace("lf = 1.2", "lf = nan"));
    assert_eq!(e, "`lf` must be in [0.01, 20] m (got NaN)");
    let e = bad(SCHEMA.replace("e = 0.97", "e = inf"));
    assert_eq!(e, "`front_tyre.e` must be in [-10, 1] (got inf)");
    let e = bad("mass = [".into());
    assert!(e.starts_with("car.toml line 1: "), "{e}");
    for e in [
        bad(SCHEMA.replace("mass = 1500.0", "mas = 1.0")),
        bad("".into()),
    ] {
        assert!(!e.contains('\n'), "one line: {e}");
    }
    let missing = Vehicle::load(std::path::Path::new("/nonexistent/car.toml")).unwrap_err();
    assert!(matches!(missing, Error::Io { .. }));
    assert!(missing.to_string().starts_with("/nonexistent/car.toml: "));
    // A non-physical vehicle built in code is refused by every entry point.
    let car = Vehicle {
        speed: -1.0,
        ..Vehicle::sedan()
    };
    assert!(matches!(
        step_steer(&car, deg(1.0), 4.0, &Settings::default()),
        Err(Error::Invalid { .. })
    ));
    assert!(Study::run(&car, &Settings::default()).is_err());
    assert!(
        car.save(std::path::Path::new("/tmp/never-written.toml"))
            .is_err()
    );
}

/// Manoeuvre arguments out of range are typed errors, not panics or NaN.
#[test]
fn bad_manoeuvre_arguments() {
    let car = Vehicle::sedan();
    let s = Settings::default();
    for (steer, t_end) in [
        (f64::NAN, 4.0),
        (deg(95.0), 4.0),
        (deg(1.0), 0.0),
        (deg(1.0), -1.0),
        (deg(1.0), f64::INFINITY),
    ] {
        assert!(matches!(
            step_steer(&car, steer, t_end, &s),
            Err(Error::Argument(_))
        ));
    }
    for bad in [
        Settings {
            rtol: -1.0,
            ..s.clone()
        },
        Settings {
            rtol: 1.0,
            ..s.clone()
        },
        Settings {
            atol: f64::NAN,
            ..s.clone()
        },
        Settings {
            samples: 1,
            ..s.clone()
        },
    ] {
        assert!(matches!(
            step_steer(&car, deg(1.0), 4.0, &bad),
            Err(Error::Argument(_))
        ));
    }
    // Gains need a steer: zero is an error, not a NaN.
    assert!(step_steer(&car, 0.0, 4.0, &s).is_err());
    let mut zero = step_steer(&car, deg(1.0), 4.0, &s).unwrap();
    zero.params.steer = 0.0;
    assert!(sensitivity_map(&zero).is_err() && metrics(&zero, &s).is_err());
    assert!(target_gain(&car, 0.0, 4.0, 4.5, &s).is_err());
    assert!(linear_limit(&car, 1.5).is_err());
    assert!(speed_sweep(&car, 0.0, &[10.0]).is_err());
}

/// A study with every optional section empty (a vehicle for which they
/// were skipped) still draws all its files, never panics.
#[test]
fn plots_of_a_study_with_empty_sections() {
    let mut s = sedan_study();
    s.sensitivity.clear();
    s.speed_sweep.clear();
    s.oversteer.clear();
    s.rear_scale_sweep.clear();
    s.critical = None;
    s.metrics = None;
    s.design = None;
    s.limit = None;
    let dir = std::env::temp_dir().join(format!("adrift-empty-plots-{}", std::process::id()));
    let files = adrift_vehicle::plots::write_all(&s, "a report", &dir).unwrap();
    assert_eq!(files.len(), adrift_vehicle::plots::FILES.len());
    assert!(files.iter().all(|f| f.exists()));
    let text = s.report("a car with nothing to show");
    assert!(text.contains("steady yaw rate"));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The study's standard tests on the sedan are the standalone functions'
/// results, each with its full gradient by name in the JSON; a car one
/// test cannot run skips that test alone.
#[test]
fn standard_tests_in_the_study_and_its_json() {
    let study = sedan_study();
    let st = &study.standard;
    let c = st.circular.as_ref().expect("ISO 4138 runs on the sedan");
    let direct = adrift_vehicle::circular::at_lateral_accel(&Vehicle::sedan(), 4.0).unwrap();
    assert_eq!(c.understeer_gradient, direct.understeer_gradient);
    assert!(
        st.frequency.is_some() && st.dwell.is_some(),
        "{:?}",
        study.skipped
    );
    let json = adrift_vehicle::json::study(&study);
    let d = &json["standard"]["iso4138_d_understeer_gradient"];
    let g = adrift_vehicle::json::vehicle_by_name(&direct.d_understeer_gradient);
    assert_eq!(d.as_object().unwrap().len(), g.len());
    for (name, v) in &g {
        assert_eq!(d[name].as_f64(), Some(*v), "{name}");
    }
    // The 1° sine run lags the linearisation a little (-34.10° vs -33.69°:
    // at 2.4 m/s² the tyres soften); at 0.02° the two agree to 1e-4
    // (vehicle/tests/frequency.rs).
    let (t, f) = (
        st.transfer.as_ref().unwrap(),
        st.frequency.as_ref().unwrap(),
    );
    let gap = t.at_1hz.yaw_rate.phase - f.yaw_rate.phase;
    assert!(
        gap > 0.0 && gap < 1e-2,
        "linearised vs sine run at 1 Hz: {gap} rad"
    );
    let speed = adrift_vehicle::circular::characteristic_speed(&Vehicle::sedan(), 4.0).unwrap();
    assert_eq!(st.characteristic.unwrap().speed, speed.speed);
    assert_eq!(
        json["standard"]["iso4138_characteristic_speed_at_4"].as_f64(),
        Some(speed.speed)
    );
    for key in [
        "iso4138_d_sideslip_gradient",
        "iso4138_d_speed",
        "iso7401_d_resonance_hz",
        "iso7401_d_yaw_phase_1hz_rad",
        "iso7401_d_peak_ratio",
        "fmvss126_d_worst_margin",
    ] {
        let obj = json["standard"][key]
            .as_object()
            .unwrap_or_else(|| panic!("{key}"));
        assert!(
            obj.values().all(|v| v.as_f64().is_some_and(f64::is_finite)),
            "{key}"
        );
        assert!(obj.values().any(|v| v.as_f64() != Some(0.0)), "{key}");
    }
    // Steered at 4 m/s² needs a grip this car lacks, yet the sine tests run.
    let slippery = Vehicle {
        front_tyre: Tyre {
            mu: 0.35,
            ..Vehicle::sedan().front_tyre
        },
        rear_tyre: Tyre {
            mu: 0.35,
            ..Vehicle::sedan().rear_tyre
        },
        ..Vehicle::sedan()
    };
    let study = Study::run(&slippery, &Settings::default()).unwrap();
    assert!(study.standard.circular.is_none());
    assert!(
        study.skipped.iter().any(|(s, _)| s.contains("ISO 4138")),
        "{:?}",
        study.skipped
    );
    assert!(study.standard.frequency.is_some(), "{:?}", study.skipped);
    assert!(study.standard.transfer.is_some(), "{:?}", study.skipped);
}
