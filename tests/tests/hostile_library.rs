//! Hostile input through every public entry point of `adrift` and
//! `adrift-vehicle`: non-finite, zero, negative, huge and mismatched
//! arguments give a typed error or a correct finite result.
//!
//! Each case is a named test (`hostile::design_optimisation`) that runs in
//! a child process (this test binary re-run with `ADRIFT_HOSTILE_CASE`
//! naming it), so a panic, an abort, a stack overflow or a hang fails the
//! case by name instead of taking the suite down or passing unseen.

use adrift::Error as CoreError;
use adrift::Tangent;
use adrift::ode::{
    MAX_NEWTON_ITERATIONS, MAX_STEPS_LIMIT, Method, NewtonOptions, Options, Problem, Seed,
    steady_gradient, steady_state,
};
use adrift_tests::models::{StepSteer, StepSteerModel};
use adrift_vehicle::Error;
use adrift_vehicle::design::{
    critical_speed, grip_yaw_rate, linear_limit, sensitivity_map, target_gain,
};
use adrift_vehicle::linear::Linear;
use adrift_vehicle::manoeuvre::{
    Settings, cornering, metrics, rear_scale_sweep, speed_sweep, steer_sweep, step_steer,
};
use adrift_vehicle::single_track::Vehicle;
use adrift_vehicle::study::Study;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use adrift_tests::BAD_NUMBERS as BAD;

fn seed() -> StepSteer {
    StepSteer {
        car: Vehicle::sedan(),
        steer: 1f64.to_radians(),
    }
}

fn opts() -> Options {
    Options {
        rtol: 1e-8,
        atol: 1e-10,
        max_steps: 20_000,
        ..Options::default()
    }
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// A result is a typed error or finite.
fn ok_or_typed<T>(r: Result<T, Error>, values: impl Fn(&T) -> Vec<f64>, what: &str) {
    match r {
        Ok(t) => assert!(finite(&values(&t)), "{what}: a non-finite result"),
        Err(e) => {
            let m = e.to_string();
            // One line, and no dump: the audit's refusal, with its cause
            // and four ways on, is the longest at about 1 000 characters.
            assert!(
                !m.is_empty() && !m.contains('\n') && m.len() < 1200,
                "{what}: {m}"
            );
        }
    }
}

fn options_that_cannot_be_meant() {
    let p = seed();
    let run = |o: &Options| {
        Problem::new(&StepSteerModel, (0.0, 1.0), [0.0; 2], p)
            .method(Method::Dopri5)
            .options(o)
            .solve()
    };
    let bad = [
        Options {
            rtol: 1e300,
            atol: 1e300,
            ..opts()
        },
        Options {
            rtol: 1.0,
            ..opts()
        },
        Options {
            atol: 1e7,
            ..opts()
        },
        Options {
            rtol: 0.0,
            atol: 0.0,
            ..opts()
        },
        Options {
            rtol: f64::NAN,
            ..opts()
        },
        Options {
            atol: -1.0,
            ..opts()
        },
        Options {
            step: 0.0,
            ..opts()
        },
        Options {
            h0: Some(f64::INFINITY),
            ..opts()
        },
        Options {
            max_step: f64::NAN,
            ..opts()
        },
        Options {
            min_step: 2.0,
            max_step: 1.0,
            ..opts()
        },
        Options {
            safety: 0.0,
            ..opts()
        },
        Options {
            max_factor: f64::INFINITY,
            ..opts()
        },
        Options {
            max_steps: 0,
            ..opts()
        },
        Options {
            max_steps: usize::MAX,
            ..opts()
        },
        Options {
            max_steps: MAX_STEPS_LIMIT + 1,
            ..opts()
        },
        Options {
            max_checkpoints: Some(1),
            ..opts()
        },
    ];
    for o in &bad {
        assert!(
            matches!(run(o), Err(CoreError::InvalidOption(_))),
            "{o:?} was accepted"
        );
    }
    // The edges themselves are accepted.
    for o in [
        Options {
            rtol: 0.5,
            atol: 1e6,
            ..opts()
        },
        Options {
            max_steps: MAX_STEPS_LIMIT,
            ..opts()
        },
    ] {
        let s = run(&o).unwrap();
        assert!(finite(&s.final_state));
    }
    // max_steps = 1 is an error saying so.
    let one = Options {
        max_steps: 1,
        ..opts()
    };
    assert!(matches!(
        run(&one),
        Err(CoreError::MaxSteps { max_steps: 1, .. })
    ));
}

fn atol_zero_from_rest() {
    let p = seed();
    let o = Options {
        rtol: 1e-9,
        atol: 0.0,
        ..opts()
    };
    let zero = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(&o)
        .solve()
        .unwrap();
    let tight = Options {
        rtol: 1e-12,
        atol: 1e-14,
        max_steps: 100_000,
        ..opts()
    };
    let want = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(&tight)
        .solve()
        .unwrap();
    for d in 0..2 {
        let (a, b) = (zero.final_state[d], want.final_state[d]);
        assert!((a - b).abs() <= 1e-7 * b.abs(), "{a} vs {b}");
    }
    // A component that stays exactly 0 (no steer) is no obstacle either.
    let straight = StepSteer { steer: 0.0, ..p };
    let s = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], straight)
        .method(Method::Dopri5)
        .options(&o)
        .solve()
        .unwrap();
    assert_eq!(s.final_state, [0.0; 2]);
    // The adjoint of the atol = 0 run equals forward mode.
    let g = zero.adjoint(Seed::final_state([0.0, 1.0])).unwrap();
    let dir = {
        let mut d = adrift::zero_like(&p);
        d.car.rear_scale = 1.0;
        d
    };
    let (_, tan) = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(&o)
        .solve_jvp(&[([0.0; 2], dir)])
        .unwrap();
    let f = tan.final_state[0][1];
    assert!((g.p.car.rear_scale - f).abs() <= 1e-12 * f.abs());
}

fn spans_states_and_outputs() {
    let p = seed();
    let run = |span, x0, outs: &[f64]| {
        Problem::new(&StepSteerModel, span, x0, p)
            .method(Method::Dopri5)
            .options(opts())
            .outputs(outs)
            .solve()
    };
    for v in BAD {
        for span in [(0.0, v), (v, 1.0), (v, v)] {
            if let Ok(s) = run(span, [0.0; 2], &[]) {
                assert!(finite(&s.final_state), "{span:?}");
            }
        }
        for x0 in [[v, 0.0], [0.0, v]] {
            if let Ok(s) = run((0.0, 1.0), x0, &[]) {
                assert!(finite(&s.final_state), "{x0:?}");
            }
        }
        if let Ok(s) = run((0.0, 1.0), [0.0; 2], &[v]) {
            assert!(s.outputs.iter().all(|y| finite(y)), "{v}");
        }
    }
    assert!(run((0.0, 1.0), [0.0; 2], &[0.5, 0.25]).is_err());
    assert!(run((1.0, 1.0), [0.0; 2], &[]).is_err());
    assert!(run((2.0, 1.0), [0.0; 2], &[]).is_err());
}

fn huge_checkpoint_budget() {
    let p = seed();
    let full = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(opts())
        .solve()
        .unwrap();
    let want = full.adjoint(Seed::final_state([0.0, 1.0])).unwrap();
    for b in [2, 3, 1000, usize::MAX / 2, usize::MAX] {
        let o = Options {
            max_checkpoints: Some(b),
            ..opts()
        };
        let sol = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
            .method(Method::Dopri5)
            .options(&o)
            .solve()
            .unwrap();
        let got = sol.adjoint(Seed::final_state([0.0, 1.0])).unwrap();
        assert_eq!(
            adrift::flatten(&got.p),
            adrift::flatten(&want.p),
            "budget {b}"
        );
        assert_eq!(
            sol.d_final_d_t_end().unwrap(),
            full.d_final_d_t_end().unwrap(),
            "budget {b}"
        );
    }
}

fn d_t_end_checkpointed_equals_full() {
    let p = seed();
    for (t1, budgets) in [(3.0, vec![2, 3, 5]), (30.0, vec![2, 10, 10_000, 50_000])] {
        let full = Problem::new(&StepSteerModel, (0.0, t1), [0.0; 2], p)
            .method(Method::Dopri5)
            .options(opts())
            .solve()
            .unwrap();
        let want = full.d_final_d_t_end().unwrap();
        for b in budgets {
            let o = Options {
                max_checkpoints: Some(b),
                ..opts()
            };
            let sol = Problem::new(&StepSteerModel, (0.0, t1), [0.0; 2], p)
                .method(Method::Dopri5)
                .options(&o)
                .solve()
                .unwrap();
            assert_eq!(sol.d_final_d_t_end().unwrap(), want, "t1 {t1}, budget {b}");
        }
    }
}

/// A run's derivative passes read its problem's parameters, so they
/// cannot be given others; replay exists to run other parameters, and
/// must accept them.
fn replay_accepts_other_parameters() {
    let p = seed();
    let mut other = p;
    other.car.rear_tyre.b *= 1.0 + 1e-12;
    let sol = Problem::new(&StepSteerModel, (0.0, 2.0), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(opts())
        .solve()
        .unwrap();
    assert!(finite(&sol.replay([0.0; 2], &other).map(|r| r.0).unwrap()));
}

fn steady_states_hostile() {
    let p = seed();
    let n = NewtonOptions::default();
    let start = [-0.2, 0.09];
    for t in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        assert!(matches!(
            steady_state(&StepSteerModel, t, start, &p, &n),
            Err(CoreError::InvalidOption(_))
        ));
    }
    for v in BAD {
        for s0 in [[v, 0.0], [0.0, v]] {
            if let Ok(s) = steady_state(&StepSteerModel, 0.0, s0, &p, &n) {
                assert!(finite(&s.x) && s.residual <= n.tol);
            }
        }
        let no = NewtonOptions {
            tol: v,
            ..n.clone()
        };
        if let Ok(s) = steady_state(&StepSteerModel, 0.0, start, &p, &no) {
            assert!(finite(&s.x) && s.residual <= v);
        }
    }
    let forever = NewtonOptions {
        max_iterations: usize::MAX,
        ..n.clone()
    };
    assert!(steady_state(&StepSteerModel, 0.0, start, &p, &forever).is_err());
    let most = NewtonOptions {
        max_iterations: MAX_NEWTON_ITERATIONS,
        ..n.clone()
    };
    let s = steady_state(&StepSteerModel, 0.0, start, &p, &most).unwrap();
    // The gradient is taken at the steady state's own time and parameters.
    assert!(steady_gradient(&StepSteerModel, 0.0, &s, &p, [0.0, 1.0]).is_ok());
    let mut other = p;
    other.car.mass += 1.0;
    assert!(matches!(
        steady_gradient(&StepSteerModel, 0.0, &s, &other, [0.0, 1.0]),
        Err(CoreError::Mismatch {
            what: "parameter",
            component: 0,
            ..
        })
    ));
    assert!(matches!(
        steady_gradient(&StepSteerModel, 1.0, &s, &p, [0.0, 1.0]),
        Err(CoreError::Mismatch { what: "time", .. })
    ));
    assert!(steady_gradient(&StepSteerModel, f64::NAN, &s, &p, [0.0, 1.0]).is_err());
    assert!(steady_gradient(&StepSteerModel, 0.0, &s, &p, [f64::NAN, 1.0]).is_err());
}

fn messages_print_few_digits() {
    let e = CoreError::MaxSteps {
        max_steps: 3,
        t: 5e-324,
    };
    assert!(e.to_string().contains("t = 4.94066e-324"), "{e}");
    let e = CoreError::StepSizeTooSmall {
        t: 0.1 + 0.2,
        h: 1e-300,
    };
    assert!(
        e.to_string()
            .contains("step size 1e-300 underflow at t = 0.3;"),
        "{e}"
    );
    for v in BAD.iter().chain(&[1.0 / 3.0, -123456.789, 1e-5, 9999999.0]) {
        let s = adrift::num(*v);
        assert!(s.len() <= 12, "{v}: {s}");
        if v.is_finite() {
            let back: f64 = s.parse().unwrap();
            assert!((back - v).abs() <= 1e-5 * v.abs(), "{v}: {s}");
        }
    }
}

fn vehicle_values_outside_their_ranges() {
    for (k, (key, lo, hi, _)) in adrift_vehicle::file::RANGES.iter().enumerate() {
        let mut flat = adrift::flatten(&Vehicle::sedan());
        let bad = [
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            lo - lo.abs().max(1.0) * 1e-3,
            hi + hi.abs() * 1e-3,
            1e300,
            5e-324,
            -1e300,
        ];
        for v in bad {
            if (lo..=hi).contains(&&v) {
                continue;
            }
            flat[k] = v;
            let car = Vehicle::read_flat(&flat);
            let msg = car.validate().unwrap_err().to_string();
            assert!(msg.starts_with(&format!("`{key}` must be in [")), "{msg}");
            // Every entry point refuses it the same way, before any solve.
            let s = Settings::default();
            let p = adrift_vehicle::manoeuvre::StepSteer { car, steer: 0.01 };
            for e in [
                Linear::of(&car).map(|_| ()).unwrap_err(),
                step_steer(&car, 0.01, 1.0, &s).map(|_| ()).unwrap_err(),
                cornering(&p, [0.0; 2]).map(|_| ()).unwrap_err(),
                speed_sweep(&car, 0.01, &[20.0]).map(|_| ()).unwrap_err(),
                steer_sweep(&car, &[0.01]).map(|_| ()).unwrap_err(),
                target_gain(&car, 0.01, 1.0, 4.0, &s)
                    .map(|_| ())
                    .unwrap_err(),
                linear_limit(&car, 0.05).map(|_| ()).unwrap_err(),
                grip_yaw_rate(&car).map(|_| ()).unwrap_err(),
                Study::run(&car, &s).map(|_| ()).unwrap_err(),
            ] {
                assert!(matches!(e, Error::Invalid { .. }), "{key} = {v}: {e}");
            }
            // The edges are in range (a car there may still be too stiff
            // for the integrator: that is said by name).
            for edge in [*lo, *hi] {
                flat[k] = edge;
                let r = Vehicle::read_flat(&flat).validate();
                assert!(
                    matches!(r, Ok(()) | Err(Error::TooStiff { .. })),
                    "{key} = {edge}: {r:?}"
                );
            }
        }
    }
    // Linear theory of a car with no wheelbase: an error, not NaN.
    let car = Vehicle {
        lf: 0.0,
        lr: 0.0,
        ..Vehicle::sedan()
    };
    assert!(Linear::of(&car).is_err());
    let heavy = Vehicle {
        mass: -1500.0,
        ..Vehicle::sedan()
    };
    let p = adrift_vehicle::manoeuvre::StepSteer {
        car: heavy,
        steer: 0.01,
    };
    assert!(matches!(
        cornering(&p, [0.0; 2]),
        Err(Error::Invalid { .. })
    ));
}

fn manoeuvre_arguments() {
    let car = Vehicle::sedan();
    let s = Settings::default();
    for v in BAD {
        ok_or_typed(
            step_steer(&car, v, 1.0, &s),
            |r| vec![r.yaw_rate, r.lateral_velocity],
            "steer",
        );
        ok_or_typed(
            step_steer(&car, 0.01, v, &s),
            |r| vec![r.yaw_rate, r.lateral_velocity],
            "t_end",
        );
        let p = adrift_vehicle::manoeuvre::StepSteer { car, steer: v };
        ok_or_typed(
            cornering(&p, [0.0; 2]),
            |c| vec![c.yaw_rate],
            "cornering steer",
        );
        let p = adrift_vehicle::manoeuvre::StepSteer { car, steer: 0.01 };
        ok_or_typed(
            cornering(&p, [v, 0.0]),
            |c| vec![c.yaw_rate],
            "cornering start",
        );
        ok_or_typed(
            speed_sweep(&car, 0.01, &[v]),
            |p| p.iter().map(|g| g.gain).collect(),
            "speeds",
        );
        ok_or_typed(
            speed_sweep(&car, v, &[20.0]),
            |p| p.iter().map(|g| g.gain).collect(),
            "sweep steer",
        );
        ok_or_typed(
            steer_sweep(&car, &[v]),
            |p| p.iter().map(|g| g.gain).collect(),
            "steers",
        );
        ok_or_typed(
            rear_scale_sweep(&car, 0.01, 1.0, &[v], &s),
            |p| p.iter().map(|g| g.gain).collect(),
            "scales",
        );
        ok_or_typed(
            target_gain(&car, 0.01, 1.0, v, &s),
            |d| vec![d.rear_scale, d.gain],
            "target",
        );
        ok_or_typed(linear_limit(&car, v), |l| vec![l.steer], "departure");
        let over = Vehicle {
            rear_scale: 0.5,
            ..car
        };
        ok_or_typed(
            critical_speed(&over, 0.0003, v, 10.0, &s),
            |d| vec![d.critical_speed],
            "margin",
        );
        ok_or_typed(
            critical_speed(&over, 0.0003, 0.1, v, &s),
            |d| vec![d.critical_speed],
            "t_end",
        );
        ok_or_typed(
            critical_speed(&over, v, 0.1, 10.0, &s),
            |d| vec![d.critical_speed],
            "steer",
        );
        for bad in [
            Settings {
                rtol: v,
                ..s.clone()
            },
            Settings {
                atol: v,
                ..s.clone()
            },
        ] {
            ok_or_typed(
                step_steer(&car, 0.01, 1.0, &bad),
                |r| vec![r.yaw_rate],
                "settings",
            );
        }
    }
    for bad in [
        Settings {
            samples: 0,
            ..s.clone()
        },
        Settings {
            samples: 1,
            ..s.clone()
        },
        Settings {
            samples: usize::MAX,
            ..s.clone()
        },
        Settings {
            max_steps: 0,
            ..s.clone()
        },
        Settings {
            max_steps: usize::MAX,
            ..s.clone()
        },
    ] {
        assert!(
            matches!(step_steer(&car, 0.01, 1.0, &bad), Err(Error::Argument(_))),
            "{bad:?}"
        );
    }
    // A hand-made response with no samples is refused, not indexed.
    let mut r = step_steer(&car, 0.01, 1.0, &s).unwrap();
    r.times.clear();
    r.states.clear();
    assert!(metrics(&r, &s).is_err());
    r.params.car.mass = f64::NAN;
    assert!(sensitivity_map(&r).is_err());
}

fn bad_files() {
    let dir = std::env::temp_dir().join(format!("adrift-hostile-files-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let load = |p: &std::path::Path| Vehicle::load(p).map(|_| ()).unwrap_err().to_string();
    // A device, a directory, a FIFO with no writer (refused before it is
    // opened, so it cannot block), a large file, binary junk.
    assert_eq!(load("/dev/zero".as_ref()), "/dev/zero: not a regular file");
    assert!(load(&dir).ends_with("not a regular file"));
    let fifo = dir.join("fifo.toml");
    let made = Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .is_ok_and(|s| s.success());
    if made {
        assert!(load(&fifo).ends_with("not a regular file"));
    }
    let big = dir.join("big.toml");
    std::fs::write(&big, "# ".repeat(40_000)).unwrap();
    assert!(load(&big).ends_with("larger than 64 KiB: not a vehicle file"));
    let junk = dir.join("junk.toml");
    std::fs::write(&junk, [0xff, 0xfe, 0x00, 0x80]).unwrap();
    assert!(load(&junk).ends_with("not UTF-8 text"));
    // A 50 MB string inside the TOML: the message stays short.
    let text = Vehicle::sedan().to_toml().replace(
        "mass = 1500.0",
        &format!("mass = \"{}\"", "x".repeat(50_000_000)),
    );
    let m = Vehicle::from_toml(&text, "car.toml")
        .unwrap_err()
        .to_string();
    assert!(m.len() < 400 && !m.contains('\n'), "{} bytes", m.len());
    // A path with a newline: one line.
    let odd = dir.join("a\nb.toml");
    let m = load(&odd);
    assert!(!m.contains('\n') && m.contains("a\\nb.toml"), "{m}");
    std::fs::remove_dir_all(&dir).unwrap();
}

fn extreme_valid_cars() {
    // Corners of the valid ranges: a typed error or a finite study.
    let s = Settings {
        rtol: 1e-8,
        atol: 1e-10,
        ..Settings::default()
    };
    let sedan = Vehicle::sedan();
    let cars = [
        Vehicle {
            rear_scale: 1e-3,
            ..sedan
        },
        Vehicle {
            rear_scale: 1e-4,
            ..sedan
        },
        Vehicle {
            rear_scale: 1e3,
            ..sedan
        },
        Vehicle { mass: 1.0, ..sedan },
        Vehicle { mass: 1e5, ..sedan },
        Vehicle {
            yaw_inertia: 0.1,
            ..sedan
        },
        Vehicle {
            speed: 150.0,
            ..sedan
        },
        Vehicle {
            lf: 0.01,
            lr: 20.0,
            ..sedan
        },
    ];
    for car in cars {
        match Study::run(&car, &s) {
            Ok(st) => {
                let j = adrift_vehicle::json::study(&st).to_string();
                assert!(!j.contains("NaN") && !j.contains("inf"), "{car:?}");
            }
            Err(e) => assert!(!e.to_string().contains('\n'), "{e}"),
        }
    }
    // rear_scale 0.001 runs the study: no internal perturbation leaves the range.
    let st = Study::run(
        &Vehicle {
            rear_scale: 1e-3,
            ..sedan
        },
        &s,
    )
    .unwrap();
    assert!(st.gradient.h > 0.0 && st.gradient.h < 1e-3);
}

/// The cases, by name.
/// The standard tests, the four-wheel car and the fit, given numbers no
/// caller means: a value or a one-line typed error, never a panic, a hang
/// or a NaN.
fn standard_tests_and_fits() {
    use adrift_vehicle::circular::{
        FourWheel, at_lateral_accel, at_radius, characteristic_speed, circle,
    };
    use adrift_vehicle::double_track::DoubleTrack;
    use adrift_vehicle::transfer::{Linearised, LinearisedModel};
    let car = Vehicle::sedan();
    let dt = DoubleTrack::with_roll(&car);
    let s = Settings::default();
    let point = |p: &adrift_vehicle::circular::CircularPoint| vec![p.steer, p.understeer_gradient];
    for v in BAD {
        ok_or_typed(at_lateral_accel(&car, v), point, "circle a_y");
        ok_or_typed(at_radius(&car, v, 4.0), point, "circle radius");
        ok_or_typed(at_radius(&car, 50.0, v), point, "circle radius a_y");
        ok_or_typed(
            characteristic_speed(&car, v),
            |c| vec![c.speed],
            "characteristic",
        );
        ok_or_typed(
            circle::<FourWheel, 4>(&dt, v, None),
            |p| vec![p.steer],
            "four-wheel circle",
        );
        let lin = Linearised::of(&car).unwrap();
        ok_or_typed(lin.at(v), |p| vec![p.yaw_rate.gain], "frequency");
        ok_or_typed(
            adrift_vehicle::four_wheel::step_steer(&dt, v, 1.0, &s),
            |r| r.final_state.to_vec(),
            "four-wheel step steer",
        );
        ok_or_typed(
            adrift_vehicle::four_wheel::step_steer(&dt, 0.02, v, &s),
            |r| r.final_state.to_vec(),
            "four-wheel step-steer t_end",
        );
        ok_or_typed(
            adrift_vehicle::sine_dwell::run_four(&dt, v, &s),
            |r| r.margins.to_vec(),
            "four-wheel dwell run",
        );
        let mut odd = car;
        odd.speed = v;
        ok_or_typed(
            Linearised::of(&odd).map(|_| ()),
            |_| vec![],
            "linearise a bad car",
        );
        let mut odd = dt;
        odd.roll_stiffness_f = v;
        ok_or_typed(
            LinearisedModel::<FourWheel, 4>::of(&odd).and_then(|l| l.summary()),
            |s| vec![s.peak_ratio],
            "four-wheel summary",
        );
        // A measurement with the bad number in each place.
        use adrift_vehicle::identify::{Measurement, Parameter, identify};
        for row in [format!("{v},0,0"), format!("1,{v},0"), format!("1,0,{v}")] {
            let text = format!("time,steer,yaw_rate\n0,0,0\n{row}\n2,0.01,0.01\n3,0.01,0.02\n");
            ok_or_typed(
                Measurement::parse(&text, "m.csv"),
                |_| vec![],
                "measurement",
            );
        }
        let m = adrift_vehicle::identify::synthetic(&car, 0.02, 2.0, 30).unwrap();
        let free = [Parameter {
            name: "rear_tyre.b".into(),
            bounds: Some((v, 20.0)),
        }];
        ok_or_typed(
            identify(
                &car,
                &m,
                &[Parameter {
                    name: "rear_tyre.b".into(),
                    bounds: Some((-1e308, 1e308)),
                }],
                &[],
                &s,
            ),
            |f| f.values.clone(),
            "fit bounds of an infinite range",
        );
        ok_or_typed(
            identify(&car, &m, &free, &[], &s),
            |f| f.values.clone(),
            "fit bounds",
        );
        let free = [Parameter {
            name: "rear_tyre.b".into(),
            bounds: None,
        }];
        ok_or_typed(
            identify(&car, &m, &free, &[("yaw_rate".into(), v)], &s),
            |f| f.values.clone(),
            "fit weight",
        );
    }
}

/// Design optimisation with a bad number in every place: the metrics'
/// conditions, the bounds, the limits, the tolerance, and a model that
/// returns it.
fn design_optimisation() {
    use adrift::optimise::{self as opt, Limit, Outputs, Problem, Sense, Variable};
    use adrift_vehicle::metric::{Conditions, Metric, evaluate};
    use adrift_vehicle::optimise::{Parameter, optimise};
    let car = Vehicle::sedan();
    let s = opt::Settings::default();
    let values = |d: &adrift_vehicle::optimise::Design| d.optimum.values.clone();
    for v in BAD {
        for c in [
            Conditions {
                steer: v,
                ..Conditions::default()
            },
            Conditions {
                t_end: v,
                ..Conditions::default()
            },
            Conditions {
                lateral_accel: v,
                ..Conditions::default()
            },
            Conditions {
                steer_ratio: v,
                ..Conditions::default()
            },
        ] {
            ok_or_typed(
                evaluate(&car, &Metric::ALL, &c),
                |m| m.iter().map(|x| x.0).collect(),
                "metrics at bad conditions",
            );
        }
        let mut odd = car;
        odd.rear_scale = v;
        ok_or_typed(
            evaluate(
                &odd,
                &[Metric::KUs, Metric::Resonance],
                &Conditions::default(),
            ),
            |m| m.iter().map(|x| x.0).collect(),
            "metrics of a bad car",
        );
        let c = Conditions::default();
        for bounds in [(v, 2.0), (0.5, v), (v, v)] {
            let p = [Parameter {
                name: "rear_scale".into(),
                bounds: Some(bounds),
            }];
            ok_or_typed(
                optimise(&car, &p, Metric::KUs, Sense::Minimise, &[], &c, &s),
                values,
                "optimise bounds",
            );
        }
        let p = [Parameter {
            name: "rear_scale".into(),
            bounds: Some((0.8, 1.5)),
        }];
        for limit in [Limit::AtMost(v), Limit::AtLeast(v)] {
            ok_or_typed(
                optimise(
                    &car,
                    &p,
                    Metric::LinearGain,
                    Sense::Maximise,
                    &[(Metric::KUs, limit)],
                    &c,
                    &s,
                ),
                values,
                "optimise limit",
            );
        }
        let tol = opt::Settings {
            tolerance: v,
            ..opt::Settings::default()
        };
        ok_or_typed(
            optimise(&car, &p, Metric::KUs, Sense::Minimise, &[], &c, &tol),
            values,
            "optimise tolerance",
        );
        // A model that returns the bad number, in the value or the gradient.
        let problem = Problem {
            objective: "f".into(),
            sense: Sense::Minimise,
            variables: vec![Variable {
                name: "x".into(),
                start: 0.5,
                bounds: (0.0, 1.0),
            }],
            constraints: vec![],
        };
        for (f, g) in [(v, 1.0), (1.0, v)] {
            let r = opt::optimise(
                &problem,
                |x: &[f64]| {
                    Ok(Outputs {
                        objective: f * x[0],
                        d_objective: vec![g],
                        constraints: vec![],
                        d_constraints: vec![],
                    })
                },
                &s,
            );
            ok_or_typed(
                r.map_err(|e| Error::Argument(e.to_string())),
                |o| o.values.clone(),
                "optimise a bad model",
            );
        }
    }
}

/// `adrift::fit`'s residuals and fit, in both Jacobian modes, with a bad
/// number in the parameters, the data, the weights and the sample times:
/// a typed error or a finite result, and the two modes refuse alike.
fn fit_jacobian_modes() {
    use adrift::fit::{Channel, Free, Jacobian, Problem, fit, residuals};
    let yaw = |_t: f64, x: &[f64; 2], _p: &StepSteer| (x[1], [0.0, 1.0], StepSteer::zero());
    let build = |v: f64, place: usize, jacobian: Jacobian| {
        let mut times: Vec<f64> = (1..=10).map(|i| 0.1 * i as f64).collect();
        let mut data = vec![0.01; 10];
        let mut weight = 1.0;
        match place {
            0 => times[3] = v,
            1 => data[4] = v,
            2 => weight = v,
            _ => {}
        }
        Problem {
            model: &StepSteerModel,
            span: (0.0, 1.0),
            x0: [0.0; 2],
            events: vec![],
            marks: vec![],
            times,
            channels: vec![Channel {
                name: "yaw_rate".into(),
                output: &yaw,
                data,
                weight,
            }],
            free: vec![Free {
                name: "car.rear_tyre.b".into(),
                bounds: None,
            }],
            method: Method::Dopri5,
            options: opts(),
            jacobian,
        }
    };
    let check = |r: Result<Vec<f64>, CoreError>, what: &str| match r {
        Ok(v) => assert!(finite(&v), "{what}: a non-finite result"),
        Err(e) => {
            let m = e.to_string();
            // One line, and no dump: the audit's refusal, with its cause
            // and four ways on, is the longest at about 1 000 characters.
            assert!(
                !m.is_empty() && !m.contains('\n') && m.len() < 1200,
                "{what}: {m}"
            );
        }
    };
    for v in BAD {
        for place in 0..4 {
            let mut p = seed();
            if place == 3 {
                p.car.rear_tyre.b = v;
            }
            let [fwd, adj] = [Jacobian::Forward, Jacobian::Adjoint].map(|j| {
                residuals(&build(v, place, j), &p).map(|r| {
                    let mut all = r.r;
                    all.extend(r.jacobian.concat());
                    all
                })
            });
            assert_eq!(
                fwd.is_ok(),
                adj.is_ok(),
                "{v} in place {place}: one mode refused"
            );
            check(fwd, "residuals, forward");
            check(adj, "residuals, adjoint");
            check(
                fit(&build(v, place, Jacobian::Adjoint), &p).map(|f| f.values),
                "fit by adjoint rows",
            );
        }
    }
    // Weights whose residuals' squares overflow (JᵀJ's SVD once looped on
    // the NaN forever), and a start that diverges (residuals near 1e171).
    let huge_weight = |w: f64, j: Jacobian| Problem {
        channels: vec![Channel {
            name: "yaw_rate".into(),
            output: &yaw,
            data: vec![0.01; 10],
            weight: w,
        }],
        ..build(1.0, 4, j)
    };
    for w in [1e100, 1e150, 1e160, 1e200, 1e250] {
        for j in [Jacobian::Forward, Jacobian::Adjoint] {
            check(
                fit(&huge_weight(w, j), &seed()).map(|f| {
                    let mut all = f.values.clone();
                    all.extend(&f.standard_errors);
                    all.push(f.cost);
                    all
                }),
                "fit with a huge weight",
            );
        }
    }
}

/// The design optimiser's L-BFGS memory: argmin reserves it up front, so
/// `usize::MAX` pairs overflowed the capacity (a panic) and 2^40 aborted
/// the process on the allocation. Anything above the maximum is refused,
/// naming the field and the maximum; the maximum itself runs.
fn optimisation_memory() {
    use adrift::optimise::{self as opt, Limit, Outputs, Problem, Sense, Variable};
    use adrift_vehicle::metric::{Conditions, Metric};
    use adrift_vehicle::optimise::{Parameter, optimise};
    let problem = Problem {
        objective: "f".into(),
        sense: Sense::Minimise,
        variables: vec![Variable {
            name: "x".into(),
            start: 0.5,
            bounds: (0.0, 1.0),
        }],
        constraints: vec![opt::Constraint {
            name: "x".into(),
            limit: Limit::AtLeast(0.25),
        }],
    };
    let model = |x: &[f64]| {
        Ok(Outputs {
            objective: x[0] * x[0],
            d_objective: vec![2.0 * x[0]],
            constraints: vec![x[0]],
            d_constraints: vec![vec![1.0]],
        })
    };
    let p = [Parameter {
        name: "rear_scale".into(),
        bounds: Some((0.8, 1.5)),
    }];
    let car = Vehicle::sedan();
    let c = Conditions::default();
    for memory in [usize::MAX, 1 << 40, usize::MAX / 24 + 1, 1001, 0] {
        let s = opt::Settings {
            memory,
            ..opt::Settings::default()
        };
        let e = opt::optimise(&problem, model, &s).unwrap_err();
        let m = e.to_string();
        assert!(
            matches!(e, CoreError::InvalidOption(_))
                && m.contains("memory must be in [1, 1000]")
                && m.contains(&format!("got {memory}")),
            "{memory}: {m}"
        );
        let m = optimise(&car, &p, Metric::KUs, Sense::Minimise, &[], &c, &s)
            .unwrap_err()
            .to_string();
        assert!(m.contains("memory must be in [1, 1000]"), "{memory}: {m}");
    }
    for memory in [1, 1000] {
        let s = opt::Settings {
            memory,
            ..opt::Settings::default()
        };
        let o = opt::optimise(&problem, model, &s).unwrap();
        assert!((o.values[0] - 0.25).abs() < 1e-6, "{memory}: {o:?}");
    }
}

// Each case is a named test (`cargo test design_optimisation` runs it)
// that re-runs this test binary for that case alone, so a panic, an abort,
// a crash or a hang fails it by name instead of taking the suite down.
macro_rules! in_own_process {
    ($($case:ident),* $(,)?) => {
        mod hostile {
            $(
                #[test]
                fn $case() {
                    super::in_own_process(concat!("hostile::", stringify!($case)), super::$case);
                }
            )*
        }
    };
}

in_own_process!(
    optimisation_memory,
    fit_jacobian_modes,
    design_optimisation,
    standard_tests_and_fits,
    options_that_cannot_be_meant,
    atol_zero_from_rest,
    spans_states_and_outputs,
    huge_checkpoint_budget,
    d_t_end_checkpointed_equals_full,
    replay_accepts_other_parameters,
    steady_states_hostile,
    messages_print_few_digits,
    vehicle_values_outside_their_ranges,
    manoeuvre_arguments,
    bad_files,
    extreme_valid_cars,
);

const DONE: &str = "hostile case done: ";

/// Runs `case` in a child process (this binary, filtered to `test`) with a
/// time limit; in that child, runs it.
fn in_own_process(test: &str, case: fn()) {
    if std::env::var("ADRIFT_HOSTILE_CASE").is_ok_and(|n| n == test) {
        case();
        // The parent checks for this line: a child that ran nothing cannot pass.
        println!("{DONE}{test}");
        return;
    }
    let exe = std::env::current_exe().unwrap();
    let mut child = Command::new(&exe)
        .args(["--exact", test, "--nocapture", "--test-threads=1"])
        .env("ADRIFT_HOSTILE_CASE", test)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut out_pipe = child.stdout.take().unwrap();
    let out_reader = std::thread::spawn(move || {
        use std::io::Read;
        let mut out = String::new();
        let _ = out_pipe.read_to_string(&mut out);
        out
    });
    // Read stderr as it comes, so a chatty child cannot block on a full pipe.
    let mut pipe = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        use std::io::Read;
        let mut err = String::new();
        let _ = pipe.read_to_string(&mut err);
        err
    });
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break Some(s);
        }
        if start.elapsed() > Duration::from_secs(240) {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let err = reader.join().unwrap_or_default();
    let out = out_reader.join().unwrap_or_default();
    match status {
        Some(s) if s.success() && out.contains(&format!("{DONE}{test}")) => {}
        Some(s) if s.success() => panic!("{test}: ran nothing"),
        Some(s) => panic!("{test}: {s}\n{err}"),
        None => panic!("{test}: still running after 240 s"),
    }
}

/// Review of misleading messages: each is refused by its own check, with a
/// typed error that names the cause (appended; runs in this process, none
/// of it can hang).
#[test]
fn misleading_inputs_are_refused_by_their_own_check() {
    use adrift::ode::input::Sine;
    use adrift_vehicle::identify::{Measurement, Parameter, identify};
    // A frequency whose period overflows: check() says so (it passed, and
    // simulate refused "breakpoint 1 is inf … its check() says which").
    let s = Sine {
        t0: 0.0,
        amplitude: 1.0,
        frequency: 1e-310,
        cycles: 1.0,
    };
    let e = s.check().unwrap_err().to_string();
    assert!(e.contains("ends at") && e.contains("inf"), "{e}");
    assert!(Sine::new(0.0, 1.0, 1e-310, 1.0).is_err());
    assert!(Sine::new(0.0, 1.0, 1.0, 1.0).is_ok());
    // The same for a sine with dwell: 0.75/1e-310 is infinite.
    use adrift::ode::input::SineWithDwell;
    let e = SineWithDwell::new(0.0, 1.0, 1e-310, 0.5)
        .unwrap_err()
        .to_string();
    assert!(e.contains("completed at") && e.contains("inf"), "{e}");
    assert!(SineWithDwell::new(0.0, 1.0, 0.7, 0.5).is_ok());
    // A fit's data: one cell of 1e308 overflows the sum of squares.
    let mut csv = String::from("time,steer,yaw_rate\n");
    for i in 0..20 {
        let y = if i == 5 { 1e308 } else { 0.01 * i as f64 };
        csv += &format!("{},{},{y}\n", 0.1 * i as f64, 0.01 * (i > 0) as u8 as f64);
    }
    let m = Measurement::parse(&csv, "m.csv").unwrap();
    let b = |bounds| {
        [Parameter {
            name: "rear_tyre.b".into(),
            bounds,
        }]
    };
    let e = identify(&Vehicle::sedan(), &m, &b(None), &[], &Settings::default()).unwrap_err();
    assert!(
        matches!(e, Error::DataOverflow { ref channel, sample: 6, .. } if channel == "yaw_rate"),
        "{e}"
    );
    // Bounds whose range overflows.
    let small = Measurement::parse(
        "time,steer,yaw_rate\n0,0,0\n0.1,0.01,0.01\n0.2,0.01,0.02\n",
        "s.csv",
    )
    .unwrap();
    let e = identify(
        &Vehicle::sedan(),
        &small,
        &b(Some((-1e308, 1e308))),
        &[],
        &Settings::default(),
    )
    .unwrap_err();
    assert!(matches!(e, Error::BoundsOverflow { .. }), "{e}");
    assert!(e.to_string().contains("overflows"), "{e}");
    // A steer of zero throughout: the model's outputs are 0 whatever the
    // parameters.
    let zero = Measurement::parse(
        "time,steer,yaw_rate\n0,0,0.1\n0.1,0,0.1\n0.2,0,0.1\n",
        "z.csv",
    )
    .unwrap();
    let e = identify(
        &Vehicle::sedan(),
        &zero,
        &b(None),
        &[],
        &Settings::default(),
    )
    .unwrap_err();
    assert!(matches!(e, Error::NoInformation { .. }), "{e}");
    // A byte-order mark before the header is not part of `time`.
    let bom = "\u{feff}time,steer,yaw_rate\n0,0,0\n0.1,0.01,0.01\n0.2,0.01,0.02\n";
    assert_eq!(
        Measurement::parse(bom, "b.csv").unwrap().trace.times.len(),
        3
    );
}

/// Inputs whose cost grew with their size are refused by count, with a
/// typed error, before the work (appended; runs in this process): a `.tir`
/// text of 2 million keys (30 MB took 2.1 s and 640 MB), a measurement of
/// 150 000 samples given to the fit directly (the CSV holds at most
/// 20 000).
#[test]
fn oversized_inputs_are_refused_by_count() {
    use adrift_vehicle::identify::{Measurement, Parameter, identify};
    let mut text = String::from("[MODEL]\nFITTYP = 61\n[PADDING]\n");
    for i in 0..2_000_000 {
        text.push_str(&format!("K{i}=1\n"));
    }
    match adrift_vehicle::tir::parse(&text, "big.tir") {
        Err(Error::TooLarge { unit, limit, .. }) => {
            assert_eq!((unit, limit), ("bytes", 1 << 20))
        }
        other => panic!("{:?}", other.map(|_| ())),
    }
    text.truncate(900_000);
    match adrift_vehicle::tir::parse(&text, "many.tir") {
        Err(Error::TooLarge { unit, limit, .. }) => assert_eq!((unit, limit), ("keys", 10_000)),
        other => panic!("{:?}", other.map(|_| ())),
    }
    let mut m = Measurement::parse(
        "time,steer,yaw_rate\n0,0,0\n0.1,0.01,0.01\n0.2,0.01,0.02\n",
        "m.csv",
    )
    .unwrap();
    for k in 3..150_000 {
        m.trace.times.push(k as f64 * 0.1);
        m.trace.steer.push(0.01);
        m.channels[0].1.push(0.02);
    }
    let free: Vec<Parameter> = ["rear_tyre.b", "front_tyre.b", "yaw_inertia"]
        .iter()
        .map(|n| Parameter {
            name: (*n).into(),
            bounds: None,
        })
        .collect();
    match identify(&Vehicle::sedan(), &m, &free, &[], &Settings::default()) {
        Err(Error::OverBudget { spent: false, .. }) => {}
        other => panic!("{:?}", other.map(|f| f.values)),
    }
}
