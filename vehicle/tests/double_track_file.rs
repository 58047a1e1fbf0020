//! The version-2 vehicle file and its presets: the published figures they
//! cite are reproduced, files round-trip bit for bit, an MF 6.1 tyre is read
//! from a `.tir` path beside the file, and what is not a valid car is
//! refused by name.

use adrift_vehicle::GRAVITY;
use adrift_vehicle::double_track::DoubleTrack;
use adrift_vehicle::double_track_file::{acura_tsx, civic_si};
use std::path::Path;

/// Axle cornering stiffnesses of a Pacejka double-track car (two wheels of
/// half the static axle load each), N/rad.
fn stiffness(car: &DoubleTrack) -> (f64, f64) {
    let l = car.lf + car.lr;
    let (fz_f, fz_r) = (
        car.mass * GRAVITY * car.lr / l,
        car.mass * GRAVITY * car.lf / l,
    );
    let c = |t: &adrift_vehicle::tyre::Tyre, fz: f64| t.b * t.c * t.mu * fz;
    (c(&car.front.simple, fz_f), c(&car.rear.simple, fz_r))
}

#[test]
fn the_presets_reproduce_their_published_figures() {
    for (car, cf, cr, k_deg_per_g) in [
        (civic_si(), 52_623.0, 75_567.0, 5.50),
        (acura_tsx(), 82_865.0, 114_450.0, 3.6),
    ] {
        let (f, r) = stiffness(&car);
        assert!(
            (f / cf - 1.0).abs() < 1e-3 && (r / cr - 1.0).abs() < 1e-3,
            "{f} {r}"
        );
        // Gillespie's K = W_f/C_f − W_r/C_r, in deg/g.
        let l = car.lf + car.lr;
        let (wf, wr) = (
            car.mass * GRAVITY * car.lr / l,
            car.mass * GRAVITY * car.lf / l,
        );
        let k = (wf / f - wr / r).to_degrees();
        assert!((k - k_deg_per_g).abs() < 0.05, "{k} vs {k_deg_per_g}");
        assert!(car.roll && car.validate().is_ok());
    }
}

#[test]
fn files_round_trip_and_read_mf61_tyres_beside_them() {
    let car = civic_si();
    let text = car.to_toml().unwrap();
    assert_eq!(
        DoubleTrack::from_toml(&text, "t", Path::new(".")).unwrap(),
        car
    );
    let dir = std::env::temp_dir().join(format!("adrift-dt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/fixtures/mf61/MagicFormula61_Parameters.tir"
        ),
        dir.join("rear.tir"),
    )
    .unwrap();
    let with_mf = text.replacen(
        "[rear_tyre]\nmodel = \"pacejka\"\nb = 10.7496\nc = 1.3\ne = 0.97\nmu = 1.0",
        "[rear_tyre]\nmodel = \"mf61\"\ntir = \"rear.tir\"",
        1,
    );
    assert_ne!(with_mf, text);
    std::fs::write(dir.join("car.toml"), &with_mf).unwrap();
    let mf = DoubleTrack::load(&dir.join("car.toml")).unwrap();
    assert!(mf.rear.mf && !mf.front.mf);
    assert_eq!((mf.rear.mf61.fnomin, mf.rear.pressure), (6752.0, 260000.0));
    assert!(mf.to_toml().is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn what_is_no_double_track_car_is_refused_by_name() {
    let text = civic_si().to_toml().unwrap();
    let cases = [
        (text.replace("version = 2", "version = 3"), "version 3"),
        (
            text.replace("model = \"double_track\"", "model = \"tank\""),
            "model \"tank\"",
        ),
        (
            text.replace("mass = 1450.0", "mass = -1.0"),
            "`mass` must be in [1, 1e5] kg",
        ),
        (
            text.replace("track_f = 1.5", "track_f = 0.0"),
            "positive track widths",
        ),
        (
            text.replace("roll_stiffness_f = 50000.0", "roll_stiffness_f = 10.0")
                .replace("roll_stiffness_r = 35000.0", "roll_stiffness_r = 10.0"),
            "does not hold the body up",
        ),
        (
            text.replace("ackermann = 0.0", "ackermann = 2.0"),
            "`ackermann` must be in [0, 1]",
        ),
        (
            text.replace("mass = 1450.0", "mass = 1450.0\nwings = 2.0"),
            "unknown field `wings`",
        ),
        (
            text.replacen("b = 4.591", "b = 500.0", 1),
            "`front_tyre.b` must be in [0.01, 100]",
        ),
        (
            text.replacen(
                "[front_tyre]\nmodel = \"pacejka\"\nb = 4.591\nc = 1.3\ne = 0.97\nmu = 1.0",
                "[front_tyre]\nmodel = \"mf61\"\ntir = \"/no/such.tir\"",
                1,
            ),
            "/no/such.tir",
        ),
    ];
    for (bad, needle) in cases {
        let e = DoubleTrack::from_toml(&bad, "car.toml", Path::new("."))
            .unwrap_err()
            .to_string();
        assert!(e.contains(needle), "`{needle}` not in {e}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }
    // The version-less single-track files keep working as they are.
    let single = adrift_vehicle::single_track::Vehicle::sedan().to_toml();
    assert!(adrift_vehicle::single_track::Vehicle::from_toml(&single, "s").is_ok());
    assert!(DoubleTrack::from_toml(&single, "s", Path::new(".")).is_err());
}

/// The presets' yaw planes against the reference notes' computed cases
/// (handling_procedures.md §4.4, from the published parameters): yaw-rate
/// gain, natural frequency and damping at several speeds, and the
/// characteristic speed.
#[test]
fn the_presets_linear_theory_matches_the_published_cases() {
    use adrift_vehicle::linear::Linear;
    let kmh = |v: f64| v / 3.6;
    let civic = civic_si().yaw_plane().unwrap();
    for (v, gain, wn, zeta) in [
        (40.0, 2.903, 9.75, 0.903),
        (80.0, 2.982, 6.80, 0.647),
        (120.0, 2.471, 6.10, 0.481),
    ] {
        let lin = Linear::of(&adrift_vehicle::single_track::Vehicle {
            speed: kmh(v),
            ..civic
        })
        .unwrap();
        assert!(
            (lin.yaw_rate_gain - gain).abs() < 2e-3 * gain,
            "{v} km/h: gain {}",
            lin.yaw_rate_gain
        );
        assert!(
            (lin.natural_frequency.unwrap() - wn).abs() < 1e-2 * wn,
            "{v}: wn {:?}",
            lin.natural_frequency
        );
        assert!(
            (lin.damping_ratio.unwrap() - zeta).abs() < 2e-3,
            "{v}: zeta {:?}",
            lin.damping_ratio
        );
    }
    let lin = Linear::of(&civic).unwrap();
    assert!((lin.characteristic_speed.unwrap() * 3.6 - 58.9).abs() < 0.3);
    let tsx = acura_tsx().yaw_plane().unwrap();
    let lin = Linear::of(&adrift_vehicle::single_track::Vehicle {
        speed: kmh(80.0),
        ..tsx
    })
    .unwrap();
    assert!(
        (lin.yaw_rate_gain - 3.810).abs() < 2e-3 * 3.810,
        "{}",
        lin.yaw_rate_gain
    );
    assert!((lin.natural_frequency.unwrap() - 8.20).abs() < 0.02);
    assert!((lin.damping_ratio.unwrap() - 0.727).abs() < 2e-3);
    assert!((lin.characteristic_speed.unwrap() * 3.6 - 73.5).abs() < 0.3);
}
