//! FMVSS 126 sine with dwell: a run's margins against central differences
//! of re-runs, and the series on the sedan.

use adrift_vehicle::manoeuvre::Settings;
use adrift_vehicle::sine_dwell::{run, series};
use adrift_vehicle::single_track::Vehicle;

fn settings() -> Settings {
    Settings {
        rtol: 1e-11,
        atol: 1e-13,
        ..Settings::default()
    }
}

#[test]
fn margin_gradients_match_central_differences_of_re_runs() {
    let car = Vehicle::sedan();
    let amp = 120f64.to_radians();
    let r = run(&car, amp, 16.0, &settings()).unwrap();
    assert!(r.peak_yaw_rate < 0.0 && r.displacement > 0.0, "{r:?}");
    let flat = adrift::flatten(&car);
    for (j, name) in adrift::names::<Vehicle>("").iter().enumerate() {
        if name == "speed" {
            continue; // the test sets its own speed
        }
        let h = 1e-5 * flat[j].abs();
        let at = |e: f64| {
            let mut v = flat.clone();
            v[j] += e;
            run(&Vehicle::read_flat(&v), amp, 16.0, &settings())
                .unwrap()
                .margins
        };
        let (a, b) = (at(h), at(-h));
        for c in 0..3 {
            let fd = (a[c] - b[c]) / (2.0 * h);
            let ad = adrift::flatten(&r.d_margins[c])[j];
            let tol = 1e-5 * ad.abs() + 1e-8 / flat[j].abs();
            assert!(
                (fd - ad).abs() <= tol,
                "{name}, margin {c}: fd {fd} vs {ad}"
            );
        }
    }
}

/// The vehicle guide's claims: the series steps 0.5 A from 1.5 A, and its
/// final run is at max(6.5 A, 270°) exactly (300° if 6.5 A passes it: FMVSS
/// 126 S7.9.4); the sedan (no ESC) passes the small runs and fails the
/// largest, its worst margin most sensitive to the rear grip.
#[test]
fn the_series_on_the_sedan() {
    let car = Vehicle::sedan();
    let s = series(&car, 16.0, &Settings::default()).unwrap();
    let a = s.amplitude_03g;
    assert!(a > 0.0 && s.runs.len() >= 6);
    let end = (6.5 * a).max(270f64.to_radians()).min(300f64.to_radians());
    let n_runs = s.runs.len();
    for (n, r) in s.runs.iter().enumerate() {
        let want = if n + 1 == n_runs {
            end
        } else {
            (1.5 + 0.5 * n as f64) * a
        };
        assert!((r.amplitude - want).abs() <= 1e-12 * want, "run {n}");
        assert!(r.amplitude <= end);
        assert_eq!(
            r.applies[2],
            r.amplitude >= 5.0 * a * (1.0 - 1e-12),
            "run {n}"
        );
    }
    // The run before the final is the last 0.5 A step below it.
    assert!(s.runs[n_runs - 2].amplitude + 0.5 * a >= end * (1.0 - 1e-12));
    assert!(s.runs[0].passes() && !s.runs.last().unwrap().passes());
    let (i, c, m, g) = s.worst().unwrap();
    assert!(m < 0.0 && i >= s.runs.len() / 2, "worst {m} in run {i}");
    let ranked = adrift_vehicle::study::largest_scaled(&g, &car);
    assert!(
        ["rear_tyre.mu", "rear_scale"].contains(&ranked[0].0.as_str()),
        "{ranked:?}"
    );
    eprintln!(
        "sedan: A = {:.1}°, {} runs; worst margin {m:.4} (run {i} at {:.0}°, criterion {c}); {ranked:?}",
        a.to_degrees(),
        s.runs.len(),
        s.runs[i].amplitude.to_degrees(),
    );
}

/// The test steers left first with a positive amplitude: a negative or zero
/// one, a bad steering ratio or bad settings get a clear error, not a run.
#[test]
fn bad_arguments_are_refused() {
    let car = Vehicle::sedan();
    for (amp, ratio) in [(-0.5, 16.0), (0.0, 16.0), (0.5, 0.0), (0.5, f64::NAN)] {
        let err = run(&car, amp, ratio, &settings()).unwrap_err();
        assert!(err.to_string().contains("positive amplitude"), "{err}");
    }
    let bad = Settings {
        rtol: -1.0,
        ..settings()
    };
    assert!(run(&car, 0.5, 16.0, &bad).is_err());
    // At a 1:1 ratio 270 deg of handwheel is 270 deg at the road: hundreds
    // of runs, refused by count rather than cut short.
    let err = series(&car, 1.0, &settings()).unwrap_err();
    assert!(err.to_string().contains("runs"), "{err}");
    assert!(series(&car, 0.0, &settings()).is_err());
}

/// The displacement limit is 1.83 m up to 3 500 kg and 1.52 m above.
/// An oversteerer past its critical speed at 80 km/h holds 0.3 g with the
/// wheel turned right: A < 0. The series once planned runs at 1.5A, 2A, …
/// up to +270° — forever, until the memory ran out.
#[test]
fn a_car_past_its_critical_speed_has_no_series() {
    let car = Vehicle {
        rear_scale: 0.5,
        front_tyre: adrift_vehicle::tyre::Tyre {
            b: 11.6,
            ..Vehicle::sedan().front_tyre
        },
        lf: 1.08,
        ..Vehicle::sedan()
    };
    let m = series(&car, 16.0, &settings()).unwrap_err().to_string();
    assert!(m.contains("past its critical speed"), "{m}");
}

#[test]
fn a_heavy_car_is_held_to_the_heavy_displacement_limit() {
    let car = Vehicle::sedan();
    let heavy = Vehicle {
        mass: 4000.0,
        yaw_inertia: car.yaw_inertia * 4000.0 / car.mass,
        ..car
    };
    for (c, limit) in [(car, 1.83), (heavy, 1.52)] {
        let r = run(&c, 1.5, 16.0, &settings()).unwrap();
        assert_eq!(r.margins[2], r.displacement - limit);
    }
}

/// The margins' gradients are those of the whole procedure: `A` moves with
/// the car, and every run at a multiple of it; central differences of
/// whole series re-runs agree (a newcomer found the fixed-amplitude
/// gradients 16–54 % off these, with a sign flipped).
#[test]
fn margins_gradients_are_the_whole_series_derivatives() {
    let car = Vehicle::sedan();
    let tight = Settings {
        rtol: 1e-11,
        atol: 1e-13,
        ..Settings::default()
    };
    let s = series(&car, 16.0, &tight).unwrap();
    assert!(
        s.runs
            .iter()
            .all(|r| r.d_margins.iter().all(|g| g.speed == 0.0))
    );
    for name in ["rear_tyre.mu", "front_tyre.b", "yaw_inertia", "lf"] {
        let p0 = adrift::get(&car, name).unwrap();
        let h = 1e-5 * p0.abs();
        let at = |e: f64| {
            let mut c = car;
            adrift::set(&mut c, name, p0 + e).unwrap();
            series(&c, 16.0, &tight).unwrap()
        };
        let (a, b) = (at(h), at(-h));
        assert_eq!(a.runs.len(), s.runs.len());
        for (k, r) in s.runs.iter().enumerate() {
            for c in 0..3 {
                let fd = (a.runs[k].margins[c] - b.runs[k].margins[c]) / (2.0 * h);
                let ad = adrift::get(&r.d_margins[c], name).unwrap();
                assert!(
                    (fd - ad).abs() <= 1e-4 * ad.abs() + 1e-9 / h,
                    "{name}, run {k}, criterion {c}: fd {fd} vs {ad}"
                );
            }
        }
    }
}
