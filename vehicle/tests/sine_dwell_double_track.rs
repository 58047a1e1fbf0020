//! FMVSS 126 on the double-track car: switched off it is the single-track
//! series, and with roll its margins' gradients match central differences
//! of whole re-runs.

use adrift::Tangent;
use adrift_vehicle::double_track::DoubleTrack;
use adrift_vehicle::manoeuvre::Settings;
use adrift_vehicle::sine_dwell::{run, run_four, series, series_four};
use adrift_vehicle::single_track::Vehicle;

mod common;

fn settings() -> Settings {
    Settings {
        rtol: 1e-10,
        atol: 1e-12,
        ..Settings::default()
    }
}

#[test]
fn switched_off_it_is_the_single_track_series() {
    let car = Vehicle::sedan();
    let dt = DoubleTrack {
        steer_ratio: 16.0,
        ..DoubleTrack::from_single(&car)
    };
    let (s, d) = (
        series(&car, 16.0, &settings()).unwrap(),
        series_four(&dt, &settings()).unwrap(),
    );
    assert!((s.amplitude_03g / d.amplitude_03g - 1.0).abs() < 1e-10);
    assert_eq!(s.runs.len(), d.runs.len());
    for (a, b) in s.runs.iter().zip(&d.runs) {
        for c in 0..3 {
            assert!(
                (a.margins[c] - b.margins[c]).abs() < 1e-6,
                "{c}: {:?} vs {:?}",
                a.margins,
                b.margins
            );
            let (x, y) = (
                common::entry(&a.d_margins[c], "rear_tyre.mu"),
                common::entry(&b.d_margins[c], "rear.simple.mu"),
            );
            assert!((x - y).abs() <= 1e-4 * x.abs().max(1e-3), "{c}: {x} vs {y}");
        }
    }
}

#[test]
fn with_roll_the_margins_gradients_match_central_differences() {
    let car = adrift_vehicle::double_track_file::civic_si();
    // Below where an inner wheel lifts (the load clamp is a kink).
    let amplitude = 80f64.to_radians();
    // Tight tolerances: each re-run takes its own steps, whose noise
    // (about rtol) central differences divide by h.
    let tight = Settings {
        rtol: 1e-12,
        atol: 1e-14,
        ..Settings::default()
    };
    let r = run_four(&car, amplitude, &tight).unwrap();
    for name in [
        "mass",
        "cg_height",
        "roll_stiffness_f",
        "track_r",
        "rear.simple.mu",
        "yaw_inertia",
    ] {
        let flat = adrift::flatten(&car);
        let j = adrift::names::<DoubleTrack>("")
            .iter()
            .position(|n| n == name)
            .unwrap();
        let h = 1e-4 * flat[j].abs();
        let at = |e: f64| {
            let mut v = vec![0.0; flat.len()];
            v[j] = e;
            let mut c = car;
            c.accumulate(&DoubleTrack::read_flat(&v));
            run_four(&c, amplitude, &tight).unwrap().margins
        };
        let (a, b) = (at(h), at(-h));
        for c in 0..3 {
            let fd = (a[c] - b[c]) / (2.0 * h);
            let ad = common::entry(&r.d_margins[c], name);
            assert!(
                (fd - ad).abs() <= 1e-5 * ad.abs() + 1e-8 / flat[j].abs(),
                "{name}, criterion {c}: fd {fd} vs {ad}"
            );
        }
    }
    let plane = run(
        &car.yaw_plane().unwrap(),
        amplitude,
        car.steer_ratio,
        &settings(),
    )
    .unwrap();
    eprintln!(
        "Civic Si at 80°: ratios {:.4}, {:.4} (yaw plane {:.4}, {:.4}), displacement {:.3} m",
        r.ratio_1s, r.ratio_175s, plane.ratio_1s, plane.ratio_175s, r.displacement
    );
}
