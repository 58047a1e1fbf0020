//! ISO 7401 on the double-track car, linearised: switched off it is the
//! single-track car's response (values and gradients); with roll on, the
//! gains, phases, resonance and peak ratio have the gradients central
//! differences of whole recomputations give.

use adrift_vehicle::circular::FourWheel;
use adrift_vehicle::double_track::DoubleTrack;
use adrift_vehicle::single_track::Vehicle;
use adrift_vehicle::transfer::{Linearised, LinearisedModel};

mod common;
use common::check;

type FourWheelTransfer = LinearisedModel<FourWheel, 4>;

#[test]
fn switched_off_it_is_the_single_track_response() {
    let car = Vehicle {
        speed: 33.0,
        ..Vehicle::sedan()
    };
    let s = Linearised::of(&car).unwrap();
    let d = FourWheelTransfer::of(&DoubleTrack::from_single(&car)).unwrap();
    for f in [0.0, 0.5, 1.0, 2.0] {
        let (ps, pd) = (s.at(f).unwrap(), d.at(f).unwrap());
        for (a, b) in [
            (pd.yaw_rate.gain, ps.yaw_rate.gain),
            (pd.yaw_rate.phase, ps.yaw_rate.phase),
            (pd.lateral_accel.gain, ps.lateral_accel.gain),
            (pd.lateral_accel.phase, ps.lateral_accel.phase),
        ] {
            assert!(
                (a - b).abs() <= 1e-12 * b.abs().max(1.0),
                "{f} Hz: {a} vs {b}"
            );
        }
        for (name, dn) in [
            ("mass", "mass"),
            ("yaw_inertia", "yaw_inertia"),
            ("front_tyre.b", "front.simple.b"),
            ("speed", "speed"),
        ] {
            let (a, b) = (
                common::entry(&pd.yaw_rate.d_phase, dn),
                common::entry(&ps.yaw_rate.d_phase, name),
            );
            assert!(
                (a - b).abs() <= 1e-9 * b.abs().max(1e-12),
                "{f} Hz, {name}: {a} vs {b}"
            );
        }
    }
    let (ss, sd) = (s.summary().unwrap(), d.summary().unwrap());
    let (rs, rd) = (ss.resonance.unwrap(), sd.resonance.unwrap());
    assert!((rs.frequency - rd.frequency).abs() < 1e-12 * rs.frequency);
    assert!(
        (common::entry(&rd.d_frequency, "yaw_inertia")
            / common::entry(&rs.d_frequency, "yaw_inertia")
            - 1.0)
            .abs()
            < 1e-8
    );
}

#[test]
fn with_roll_the_gradients_match_central_differences() {
    let car = DoubleTrack {
        speed: 33.0,
        ..adrift_vehicle::double_track_file::acura_tsx()
    };
    let lin = FourWheelTransfer::of(&car).unwrap();
    let p = lin.at(1.0).unwrap();
    let at = |c: &DoubleTrack| FourWheelTransfer::of(c).unwrap().at(1.0).unwrap();
    check("yaw gain", &car, &p.yaw_rate.d_gain, &[], |c| {
        at(c).yaw_rate.gain
    });
    check("yaw phase", &car, &p.yaw_rate.d_phase, &[], |c| {
        at(c).yaw_rate.phase
    });
    check("a_y phase", &car, &p.lateral_accel.d_phase, &[], |c| {
        at(c).lateral_accel.phase
    });
    let s = lin.summary().unwrap();
    let r = s
        .resonance
        .expect("the TSX at 120 km/h has a yaw resonance");
    let summary = |c: &DoubleTrack| FourWheelTransfer::of(c).unwrap().summary().unwrap();
    check("resonance", &car, &r.d_frequency, &[], |c| {
        summary(c).resonance.unwrap().frequency
    });
    check("peak ratio", &car, &s.d_peak_ratio, &[], |c| {
        summary(c).peak_ratio
    });
    // At straight running the load transfer enters the tyre forces only at
    // second order (the model has no roll steer or camber), so the roll
    // mode is driven by the yaw but does not act back: the linearised yaw
    // response is the roll-free car's.
    let flat = FourWheelTransfer::of(&DoubleTrack { roll: false, ..car })
        .unwrap()
        .at(1.0)
        .unwrap();
    assert!((flat.yaw_rate.phase - p.yaw_rate.phase).abs() < 1e-12);
    eprintln!(
        "TSX at 33 m/s: resonance {:.4} Hz, peak ratio {:.4}, 1 Hz yaw phase {:.3}° (no roll {:.3}°)",
        r.frequency,
        s.peak_ratio,
        p.yaw_rate.phase.to_degrees(),
        flat.yaw_rate.phase.to_degrees()
    );
}

/// With MF 6.1 tyres (ply-steer and conicity shifts kept: going straight
/// the car drifts, and the linearisation is at that drifting steady
/// state), the 1 Hz phase and the peak ratio have exact gradients in every
/// tyre coefficient too.
#[test]
fn with_mf61_tyres_every_coefficient_has_its_gradient() {
    let text = include_str!("fixtures/mf61/MagicFormula61_Parameters.tir");
    let mf = adrift_vehicle::tir::parse(text, "MagicFormula61_Parameters.tir").unwrap();
    let mut car = DoubleTrack::with_roll(&Vehicle::sedan());
    for axle in [&mut car.front, &mut car.rear] {
        axle.mf = true;
        axle.mf61 = mf.mf61;
        axle.pressure = mf.pressure();
    }
    car.speed = 20.0;
    let lin = FourWheelTransfer::of(&car).unwrap();
    let p = lin.at(1.0).unwrap();
    let at = |c: &DoubleTrack| FourWheelTransfer::of(c).unwrap().at(1.0).unwrap();
    check("yaw phase", &car, &p.yaw_rate.d_phase, &[], |c| {
        at(c).yaw_rate.phase
    });
    assert!(common::entry(&p.yaw_rate.d_phase, "rear.mf61.lat.pky1") != 0.0);
    let s = lin.summary().unwrap();
    let summary = |c: &DoubleTrack| FourWheelTransfer::of(c).unwrap().summary().unwrap();
    check("peak ratio", &car, &s.d_peak_ratio, &[], |c| {
        summary(c).peak_ratio
    });
}

/// A roll mode without damping never settles: named as undamped (its
/// eigenvalues ±iω), while an ordinary car with one fast mode is not.
#[test]
fn an_undamped_roll_is_named() {
    let mut car = adrift_vehicle::double_track_file::acura_tsx();
    (car.roll_damping_f, car.roll_damping_r) = (0.0, 0.0);
    let err = FourWheelTransfer::of(&car).unwrap_err().to_string();
    assert!(err.contains("undamped mode"), "{err}");
    assert!(FourWheelTransfer::of(&adrift_vehicle::double_track_file::acura_tsx()).is_ok());
}
