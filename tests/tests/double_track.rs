//! The double-track model (adrift_vehicle::double_track): with its
//! four-wheel effects off it is the single-track model, states and
//! gradients; with roll, load transfer, tracks and MF 6.1 tyres on, its
//! gradients are exact (forward ≡ adjoint, central differences of the
//! frozen map).

use adrift::ode::{Audit, Method, Options, Problem, Seed};
use adrift::{Tangent, differentiable, rhs};
use adrift_tests::models::{StepSteer, StepSteerModel};
use adrift_vehicle::double_track::{self, DoubleTrack};
use adrift_vehicle::single_track::Vehicle;
use adrift_vehicle::tir;

#[derive(Clone, Copy, Debug, Tangent)]
struct Held {
    car: DoubleTrack,
    steer: f64,
}

#[differentiable]
fn held(_t: f64, x: [f64; 4], p: &Held) -> [f64; 4] {
    double_track::rhs(x, p.steer, &p.car)
}
rhs!(HeldModel = held; 4, Held);

fn opts() -> Options {
    Options {
        rtol: 1e-10,
        atol: 1e-12,
        ..Options::default()
    }
}

#[test]
fn with_every_four_wheel_effect_off_it_is_the_single_track_model() {
    let car = Vehicle::sedan();
    let steer = 2f64.to_radians();
    let p4 = Held {
        car: DoubleTrack::from_single(&car),
        steer,
    };
    let p2 = StepSteer { car, steer };
    // The same steps for both (an error norm over 4 states would choose
    // others): the same map, compared to round-off.
    let fixed = Options {
        step: 1e-3,
        ..opts()
    };
    let s4 = Problem::new(&HeldModel, (0.0, 3.0), [0.0; 4], p4)
        .method(Method::Rk4)
        .options(&fixed)
        .solve()
        .unwrap();
    let s2 = Problem::new(&StepSteerModel, (0.0, 3.0), [0.0; 2], p2)
        .method(Method::Rk4)
        .options(&fixed)
        .solve()
        .unwrap();
    for d in 0..2 {
        assert!((s4.final_state[d] - s2.final_state[d]).abs() <= 1e-13 * s2.final_state[d].abs());
    }
    assert_eq!((s4.final_state[2], s4.final_state[3]), (0.0, 0.0));
    let g4 = s4
        .adjoint(Seed::final_state([0.0, 1.0, 0.0, 0.0]))
        .unwrap()
        .p;
    let g2 = s2.adjoint(Seed::final_state([0.0, 1.0])).unwrap().p;
    let pairs = [
        (g4.car.mass, g2.car.mass),
        (g4.car.yaw_inertia, g2.car.yaw_inertia),
        (g4.car.lf, g2.car.lf),
        (g4.car.lr, g2.car.lr),
        (g4.car.speed, g2.car.speed),
        (g4.car.front.simple.b, g2.car.front_tyre.b),
        (g4.car.front.simple.mu, g2.car.front_tyre.mu),
        (g4.car.rear.simple.c, g2.car.rear_tyre.c),
        (g4.car.rear.simple.e, g2.car.rear_tyre.e),
        (g4.steer, g2.steer),
    ];
    // As elasticities (g·p): d r/d mass, for one, is a near-cancellation
    // (forces scale with the mass), compared on the scale of the others.
    let values = [
        car.mass,
        car.yaw_inertia,
        car.lf,
        car.lr,
        car.speed,
        car.front_tyre.b,
        car.front_tyre.mu,
        car.rear_tyre.c,
        car.rear_tyre.e,
        steer,
    ];
    let largest = (pairs.iter().zip(&values))
        .map(|((_, b), v)| (b * v).abs())
        .fold(0.0, f64::max);
    for (i, ((a, b), v)) in pairs.iter().zip(&values).enumerate() {
        assert!(
            (a - b).abs() * v.abs() <= 1e-13 * largest,
            "{i}: {a} vs {b}"
        );
    }
    // The switched-off effects have no derivative.
    assert_eq!((g4.car.roll_stiffness_f, g4.car.cg_height), (0.0, 0.0));
}

#[test]
fn with_roll_load_transfer_and_mf61_tyres_the_gradients_are_exact() {
    let text = include_str!("../../vehicle/tests/fixtures/mf61/MagicFormula61_Parameters.tir");
    let mf = tir::parse(text, "MagicFormula61_Parameters.tir").unwrap();
    let mut car = DoubleTrack::with_roll(&Vehicle::sedan());
    for axle in [&mut car.front, &mut car.rear] {
        axle.mf = true;
        axle.mf61 = mf.mf61;
        axle.pressure = mf.pressure();
    }
    car.speed = 20.0;
    car.steer_ratio = 16.0;
    car.ackermann = 1.0;
    let p = Held {
        car,
        steer: 40f64.to_radians(),
    };
    // The derivatives of the steps taken, against central differences of
    // their replay: the discrete map's, which the audit does not judge (at
    // rtol 1e-8 one direction's tangent peaks 159× its end in the audit's
    // terms, and the audit refuses it, moved 1e-5 of its size).
    let o = Options {
        rtol: 1e-8,
        atol: 1e-10,
        audit: Audit::Off,
        ..Options::default()
    };
    let sol = Problem::new(&HeldModel, (0.0, 2.0), [0.0; 4], p)
        .method(Method::Dopri5)
        .options(&o)
        .solve()
        .unwrap();
    // It rolls outwards and carries more load outside.
    let x = sol.final_state;
    assert!(x[1] > 0.0 && x[2] > 0.0, "{x:?}");
    let loads = double_track::wheel_loads(x[1], x[2], x[3], &p.car);
    assert!(loads[1] > loads[0] && loads[3] > loads[2]);
    let names = adrift::names::<Held>("");
    let pick = [
        "car.mass",
        "car.roll_stiffness_f",
        "car.cg_height",
        "car.track_r",
        "car.front.mf61.lat.pky1",
        "car.rear.mf61.lat.pdy2",
        "steer",
    ];
    let flat = adrift::flatten(&p);
    let g = adrift::flatten(
        &sol.adjoint(Seed::final_state([0.0, 1.0, 0.0, 0.0]))
            .unwrap()
            .p,
    );
    for name in pick {
        let j = names
            .iter()
            .position(|n| n == name)
            .unwrap_or_else(|| panic!("{name}"));
        let mut e = vec![0.0; Held::DIM];
        e[j] = 1.0;
        let (_, tan) = Problem::new(&HeldModel, (0.0, 2.0), [0.0; 4], p)
            .method(Method::Dopri5)
            .options(&o)
            .solve_jvp(&[([0.0; 4], Held::read_flat(&e))])
            .unwrap();
        let fwd = tan.final_state[0][1];
        assert!(
            (fwd - g[j]).abs() <= 1e-12 * fwd.abs().max(1e-12),
            "{name}: {fwd} vs {}",
            g[j]
        );
        let h = 1e-6 * flat[j].abs().max(1e-3);
        // Perturbed by accumulating a tangent: `read_flat` of the values
        // would reset the passive flags (`roll`, `mf`) to false.
        let at = |s: f64| {
            let mut q = p;
            let mut d = Held::read_flat(&e);
            d.scale(s);
            q.accumulate(&d);
            sol.replay([0.0; 4], &q).map(|r| r.0).unwrap()[1]
        };
        let fd = (at(h) - at(-h)) / (2.0 * h);
        assert!(
            (fd - fwd).abs() <= 1e-6 * fwd.abs().max(1e-9),
            "{name}: fd {fd} vs {fwd}"
        );
    }
}

/// A wheel the load transfer would pull below zero has lifted: no load on
/// it, the axle's whole load on the other wheel, the total kept; below lift
/// the loads are the linear transfer and sum to the weight.
#[test]
fn a_lifted_wheel_carries_no_load() {
    let p = DoubleTrack::with_roll(&Vehicle::sedan());
    let weight = p.mass * adrift_vehicle::GRAVITY;
    let mild = double_track::wheel_loads(0.1, 0.01, 0.0, &p);
    assert!(
        mild.iter().all(|&f| f > 0.0) && mild[0] < mild[1],
        "{mild:?}"
    );
    assert!((mild.iter().sum::<f64>() - weight).abs() <= 1e-9 * weight);
    let hard = double_track::wheel_loads(5.0, 0.3, 0.0, &p);
    let axle_f = 2.0 * double_track::wheel_loads(0.0, 0.0, 0.0, &p)[0];
    assert_eq!(hard[0], 0.0, "{hard:?}");
    assert_eq!(hard[1], axle_f, "{hard:?}");
    assert!((hard.iter().sum::<f64>() - weight).abs() <= 1e-9 * weight);
}
