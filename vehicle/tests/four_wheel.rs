//! The double-track step steer: switched off it is the single-track step
//! steer, and its adjoint gradients match central differences of whole
//! re-runs.

use adrift_vehicle::double_track::DoubleTrack;
use adrift_vehicle::four_wheel::{HeldSteer, step_steer};
use adrift_vehicle::manoeuvre::{self, Settings};
use adrift_vehicle::single_track::Vehicle;

mod common;

fn settings() -> Settings {
    Settings {
        rtol: 1e-11,
        atol: 1e-13,
        ..Settings::default()
    }
}

#[test]
fn switched_off_it_is_the_single_track_step_steer() {
    let car = Vehicle::sedan();
    let steer = 2f64.to_radians();
    let d = step_steer(&DoubleTrack::from_single(&car), steer, 3.0, &settings()).unwrap();
    let s = manoeuvre::step_steer(&car, steer, 3.0, &settings()).unwrap();
    assert!((d.final_state[1] / s.yaw_rate - 1.0).abs() < 1e-8);
    assert!((d.final_state[0] / s.lateral_velocity - 1.0).abs() < 1e-8);
    for (dn, sn) in [
        ("car.mass", "car.mass"),
        ("car.front.simple.b", "car.front_tyre.b"),
        ("car.lf", "car.lf"),
    ] {
        let (a, b) = (
            common::entry(&d.d_yaw_rate, dn),
            common::entry(&s.d_yaw_rate, sn),
        );
        assert!((a / b - 1.0).abs() < 1e-6, "{dn}: {a} vs {b}");
    }
    assert_eq!(d.final_state[2], 0.0);
}

#[test]
fn gradients_match_central_differences_of_re_runs() {
    let car = DoubleTrack {
        ackermann: 0.5,
        ..adrift_vehicle::double_track_file::civic_si()
    };
    let steer_sw = 30f64.to_radians();
    let r = step_steer(&car, steer_sw, 2.0, &settings()).unwrap();
    for name in [
        "car.mass",
        "car.cg_height",
        "car.roll_stiffness_f",
        "car.roll_damping_r",
        "car.track_f",
        "car.front.simple.b",
        "car.ackermann",
        "steer_sw",
    ] {
        let p = HeldSteer { car, steer_sw };
        let flat = adrift::flatten(&p);
        let j = adrift::names::<HeldSteer>("")
            .iter()
            .position(|n| n == name)
            .unwrap();
        let h = 1e-5 * flat[j].abs().max(1e-2);
        let at = |e: f64| {
            let mut v = vec![0.0; flat.len()];
            v[j] = e;
            let mut q = p;
            adrift::Tangent::accumulate(&mut q, &<HeldSteer as adrift::Tangent>::read_flat(&v));
            step_steer(&q.car, q.steer_sw, 2.0, &settings())
                .unwrap()
                .final_state
        };
        let (a, b) = (at(h), at(-h));
        for (k, g, what) in [(1, &r.d_yaw_rate, "yaw rate"), (2, &r.d_roll, "roll")] {
            let fd = (a[k] - b[k]) / (2.0 * h);
            let ad = common::entry(g, name);
            assert!(
                (fd - ad).abs() <= 1e-5 * ad.abs() + 1e-9,
                "{what}, {name}: fd {fd} vs {ad}"
            );
        }
    }
}

/// A car whose MF 6.1 tyre gives no finite force (all-zero coefficients,
/// built in code past the .tir reader) is refused by its validation, and
/// a Jacobian with a NaN never reaches the eigenvalue iteration (which
/// would not end on it): the step steer answers at once.
#[test]
fn a_tyre_without_a_finite_force_is_refused_not_spun_on() {
    let mut car = DoubleTrack::with_roll(&Vehicle::sedan());
    car.front.mf = true;
    car.front.mf61 = <adrift_vehicle::mf61::Mf61 as adrift::Tangent>::zero();
    car.front.pressure = 2.0e5;
    let start = std::time::Instant::now();
    let err = step_steer(&car, 0.02, 1.0, &settings())
        .unwrap_err()
        .to_string();
    assert!(err.contains("no finite force"), "{err}");
    assert!(start.elapsed().as_secs() < 5);
}

/// A tiny steer is resolved as well as a large one (the absolute tolerance
/// scales with the response): the response is linear there, so its ratio
/// to the steer is the same at 1e-9° as at 1e-3°; a steer whose response
/// f64 cannot resolve is refused.
#[test]
fn a_tiny_steer_is_resolved_and_a_vanishing_one_refused() {
    let car = adrift_vehicle::double_track_file::civic_si();
    let ratio = |deg: f64| {
        let s = deg.to_radians();
        let r = step_steer(&car, s, 0.3, &Settings::default()).unwrap();
        (r.final_state[1] / s, r.final_state[2] / s)
    };
    let (big, tiny) = (ratio(1e-3), ratio(1e-9));
    assert!((tiny.0 / big.0 - 1.0).abs() < 1e-6, "{tiny:?} vs {big:?}");
    assert!((tiny.1 / big.1 - 1.0).abs() < 1e-6, "{tiny:?} vs {big:?}");
    let err = step_steer(&car, 1e-300, 0.3, &Settings::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("too small to resolve"), "{err}");
}
