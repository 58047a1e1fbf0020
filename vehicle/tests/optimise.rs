//! Constrained design optimisation of the single-track car: the optimum
//! meets the KKT conditions checked with finite-difference gradients, its
//! multipliers are the optimum's slopes in the limits (re-solved), every
//! metric's gradient matches central differences, and a closed-form case.

use adrift::optimise::{Limit, Sense, Settings};
use adrift_vehicle::metric::{Conditions, Metric, evaluate};
use adrift_vehicle::optimise::{Design, Parameter, optimise};
use adrift_vehicle::single_track::Vehicle;

fn param(name: &str, bounds: Option<(f64, f64)>) -> Parameter {
    Parameter {
        name: name.into(),
        bounds,
    }
}

/// The quickest 90 % yaw response over the tyres' stiffness factors and
/// the yaw inertia, staying understeering (K_us ≥ 0.003) with at most 5 %
/// overshoot.
fn quickest(overshoot: f64) -> Design {
    optimise(
        &Vehicle::sedan(),
        &[
            param("front_tyre.b", None),
            param("rear_tyre.b", None),
            param("yaw_inertia", Some((2000.0, 2500.0))),
        ],
        Metric::ResponseTime,
        Sense::Minimise,
        &[
            (Metric::KUs, Limit::AtLeast(0.003)),
            (Metric::Overshoot, Limit::AtMost(overshoot)),
        ],
        &Conditions::default(),
        &Settings::default(),
    )
    .unwrap()
}

fn at(car: &Vehicle, name: &str, v: f64) -> Vehicle {
    let mut c = *car;
    adrift::set(&mut c, name, v).unwrap();
    c
}

/// Central differences of the metrics in one parameter.
fn fd(car: &Vehicle, name: &str, metrics: &[Metric], c: &Conditions) -> Vec<f64> {
    let v = adrift::get(car, name).unwrap();
    let h = 1e-5 * v.abs();
    let up = evaluate(&at(car, name, v + h), metrics, c).unwrap();
    let down = evaluate(&at(car, name, v - h), metrics, c).unwrap();
    (up.iter().zip(&down))
        .map(|(u, d)| (u.0 - d.0) / (2.0 * h))
        .collect()
}

#[test]
fn the_quickest_response_meets_the_kkt_conditions() {
    let d = quickest(0.05);
    let o = &d.optimum;
    // Both constraints hold the design; the rear tyre's B is on its bound.
    let (k, os) = (&o.constraints[0], &o.constraints[1]);
    assert!(k.active && os.active, "{o:?}");
    assert!((k.value - 0.003).abs() < 1e-9 && (os.value - 0.05).abs() < 1e-8);
    assert_eq!(o.at_bound, vec![(1, 24.0)]);
    assert!(o.objective < 0.8 * o.start_objective);
    // Stationarity in the free parameters, with gradients by central
    // differences rather than the ones the optimiser used:
    // ∇t − λ_k ∇K + λ_o ∇overshoot = 0, with λ = ∓ d t*/d limit.
    let c = Conditions::default();
    let metrics = [Metric::ResponseTime, Metric::KUs, Metric::Overshoot];
    let (lk, lo) = (
        k.d_objective_d_limit.unwrap(),
        -os.d_objective_d_limit.unwrap(),
    );
    assert!(lk > 0.0 && lo > 0.0);
    for name in ["front_tyre.b", "yaw_inertia"] {
        let g = fd(&d.car, name, &metrics, &c);
        let residual = g[0] - lk * g[1] + lo * g[2];
        let scale = g[0].abs() + (lk * g[1]).abs() + (lo * g[2]).abs();
        assert!(
            residual.abs() < 1e-5 * scale,
            "{name}: {residual} of {scale}"
        );
    }
    // On its upper bound, rear B would lower the Lagrangian further up.
    let g = fd(&d.car, "rear_tyre.b", &metrics, &c);
    assert!(g[0] - lk * g[1] + lo * g[2] < 0.0);
    // The overshoot limit's multiplier is the optimum's slope in it.
    let h = 2e-4;
    let slope =
        (quickest(0.05 + h).optimum.objective - quickest(0.05 - h).optimum.objective) / (2.0 * h);
    assert!(
        (slope - os.d_objective_d_limit.unwrap()).abs() < 1e-3 * slope.abs(),
        "{slope} vs {}",
        os.d_objective_d_limit.unwrap()
    );
    // Costs as counts.
    assert!(o.outer_iterations <= 8, "{}", o.outer_iterations);
    assert!(o.evaluations < 800, "{}", o.evaluations);
    assert!(o.gradient_norm <= 1e-6 && o.max_violation <= 1e-6);
}

#[test]
fn every_metric_gradient_matches_central_differences() {
    let car = Vehicle::sedan();
    let c = Conditions::default();
    let metrics = Metric::ALL;
    let exact = evaluate(&car, &metrics, &c).unwrap();
    for name in ["rear_scale", "front_tyre.b", "yaw_inertia", "lf"] {
        let g = fd(&car, name, &metrics, &c);
        for (k, m) in metrics.iter().enumerate() {
            let e = adrift::get(&exact[k].1, name).unwrap();
            let tol = 1e-5
                * e.abs()
                    .max(1e-3 * exact[k].0.abs() / adrift::get(&car, name).unwrap());
            assert!((e - g[k]).abs() < tol, "d {m}/d {name}: {e} vs {}", g[k]);
        }
    }
}

#[test]
fn the_linear_gain_optimum_in_closed_form() {
    // max U/(L + K U²) over rear_scale with K ≥ K_min: K = K_min, so the
    // rear stiffness solves K_min = (m/L)(l_r/C_f − l_f/C_r), and the gain's
    // slope in the limit is dG/dK = −U³/(L + K U²)².
    let car = Vehicle::sedan();
    let k_min = 0.002;
    let d = optimise(
        &car,
        &[param("rear_scale", Some((0.5, 2.0)))],
        Metric::LinearGain,
        Sense::Maximise,
        &[(Metric::KUs, Limit::AtLeast(k_min))],
        &Conditions::default(),
        &Settings::default(),
    )
    .unwrap();
    let l = car.lf + car.lr;
    let cf = adrift_vehicle::linear::front_stiffness(&car);
    let cr = car.lf / (car.lr / cf - k_min * l / car.mass);
    let scale = cr / adrift_vehicle::linear::rear_stiffness(&car);
    assert!(
        (d.car.rear_scale - scale).abs() < 1e-8 * scale,
        "{} vs {scale}",
        d.car.rear_scale
    );
    let u = car.speed;
    let slope = -u.powi(3) / (l + k_min * u * u).powi(2);
    let m = d.optimum.constraints[0].d_objective_d_limit.unwrap();
    assert!((m - slope).abs() < 1e-6 * slope.abs(), "{m} vs {slope}");
}

#[test]
fn what_cannot_be_optimised_says_why() {
    let car = Vehicle::sedan();
    let s = Settings::default();
    let c = Conditions::default();
    let bad_name = optimise(
        &car,
        &[param("rear_scal", None)],
        Metric::KUs,
        Sense::Minimise,
        &[],
        &c,
        &s,
    );
    assert!(
        bad_name
            .unwrap_err()
            .to_string()
            .contains("no parameter `rear_scal`; the names are")
    );
    // The gain of a 1° step rises as the rear softens, until the car has no
    // stable steady state: the optimiser reaches the edge of the designs
    // the model can run and says so, with where.
    let e = optimise(
        &car,
        &[param("rear_scale", Some((0.3, 2.0)))],
        Metric::Gain,
        Sense::Maximise,
        &[(Metric::Overshoot, Limit::AtMost(0.5))],
        &c,
        &s,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("without leaving the designs the model can run") && e.contains("rear_scale = "),
        "{e}"
    );
}

/// Cases a newcomer's review found answered wrongly, each now right.
#[test]
fn reviewed_cases() {
    let car = Vehicle::sedan();
    let c = Conditions::default();
    let s = Settings::default();
    // Once "no design within the bounds may meet it": the first subproblem
    // ran onto rear_scale's upper bound, where the change of variable hid
    // the constraint's pull back.
    let d = optimise(
        &car,
        &[param("rear_scale", None)],
        Metric::ResponseTime,
        Sense::Minimise,
        &[(Metric::Overshoot, Limit::AtMost(0.05))],
        &c,
        &s,
    )
    .unwrap();
    assert!(
        (d.car.rear_scale - 0.838792).abs() < 1e-5,
        "{}",
        d.car.rear_scale
    );
    assert!(d.optimum.constraints[0].active);
    // With 0.045 the first subproblems still ran over the overshoot's hump
    // (it peaks near rear_scale 1.5 and falls again towards 2) into the
    // corner, a local minimum of the violation; a restoration from the
    // start finds the feasible side.
    let d = optimise(
        &car,
        &[param("rear_scale", None)],
        Metric::ResponseTime,
        Sense::Minimise,
        &[(Metric::Overshoot, Limit::AtMost(0.045))],
        &c,
        &s,
    )
    .unwrap();
    assert!(
        (d.car.rear_scale - 0.830554).abs() < 1e-5,
        "{}",
        d.car.rear_scale
    );
    assert!((d.optimum.constraints[0].value - 0.045).abs() < 1e-8);
    // Once refused as infeasible: K_us ≥ 0, whose optimum is the neutral
    // car, U/L, with dG/dK = −U³/L² there.
    let d = optimise(
        &car,
        &[param("rear_scale", None)],
        Metric::LinearGain,
        Sense::Maximise,
        &[(Metric::KUs, Limit::AtLeast(0.0))],
        &c,
        &s,
    )
    .unwrap();
    let l = car.lf + car.lr;
    assert!((d.optimum.objective - car.speed / l).abs() < 1e-6);
    let slope = -car.speed.powi(3) / (l * l);
    assert!(
        (d.optimum.constraints[0].d_objective_d_limit.unwrap() - slope).abs() < 1e-5 * slope.abs()
    );
    // Once "converged" at 579 1/s: a spinning car's r(t_end)/δ is no gain.
    let e = optimise(
        &car,
        &[param("rear_scale", Some((0.3, 2.0)))],
        Metric::Gain,
        Sense::Maximise,
        &[],
        &c,
        &s,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("no stable steady state"), "{e}");
    // Once "still violated" from a feasible start: in five parameters the
    // search crossed the linear gain's pole (past the critical speed),
    // where U/(L + K U²) is no gain. Every subset gives U/(L + K_min U²).
    let d = optimise(
        &car,
        &[
            param("rear_scale", None),
            param("front_tyre.b", None),
            param("rear_tyre.b", None),
            param("front_tyre.c", Some((1.0, 2.0))),
            param("rear_tyre.c", Some((1.0, 2.0))),
        ],
        Metric::LinearGain,
        Sense::Maximise,
        &[(Metric::KUs, Limit::AtLeast(0.002))],
        &c,
        &s,
    )
    .unwrap();
    let l = car.lf + car.lr;
    let best = car.speed / (l + 0.002 * car.speed * car.speed);
    assert!(
        (d.optimum.objective - best).abs() < 1e-6 * best,
        "{}",
        d.optimum.objective
    );
    // Default bounds that leave the physical range (E ≤ 1) are refused up
    // front, and bad conditions are named as such.
    let e = optimise(
        &car,
        &[param("front_tyre.e", None)],
        Metric::KUs,
        Sense::Minimise,
        &[],
        &c,
        &s,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("default bounds") && e.contains("give bounds inside it"),
        "{e}"
    );
    let zero_steer = Conditions {
        steer: 0.0,
        ..Conditions::default()
    };
    let e = optimise(
        &car,
        &[param("rear_scale", None)],
        Metric::Gain,
        Sense::Maximise,
        &[],
        &zero_steer,
        &s,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("non-zero steer") && !e.contains("narrow the bounds"),
        "{e}"
    );
}

/// A wide box once let the constraint's scale drown its violation: over
/// yaw_inertia in [0.1, 1e7] the overshoot's scale was its slope over the
/// whole range (0.41), so `overshoot ≤ 0.01` at a tolerance of 1e-2 was
/// "converged" at 0.010274, 2.7 % over the limit. Now each constraint is
/// met to the tolerance of its own limit, whatever the box.
#[test]
fn a_wide_box_meets_the_limit_to_the_tolerance() {
    let run = |tolerance: f64| {
        optimise(
            &Vehicle::sedan(),
            &[param("yaw_inertia", Some((0.1, 1e7)))],
            Metric::ResponseTime,
            Sense::Minimise,
            &[(Metric::Overshoot, Limit::AtMost(0.01))],
            &Conditions::default(),
            &Settings {
                tolerance,
                ..Settings::default()
            },
        )
        .unwrap_or_else(|e| panic!("tolerance {tolerance}: {e}"))
    };
    let coarse = run(1e-2);
    let fine = run(1e-6);
    for (d, tolerance) in [(&coarse, 1e-2), (&fine, 1e-6)] {
        let os = &d.optimum.constraints[0];
        assert!(
            os.active && os.value <= 0.01 * (1.0 + tolerance),
            "tolerance {tolerance}: overshoot {}",
            os.value
        );
        // The sedan starts at 10 % overshoot: meeting 1 % costs response.
        assert!(d.start_constraints[0] > 0.1 && d.optimum.objective > d.optimum.start_objective);
    }
    assert!((fine.optimum.constraints[0].value - 0.01).abs() < 1e-8);
    // The design is where the overshoot is 0.01, well inside the box.
    let inertia = |d: &Design| d.car.yaw_inertia;
    assert!(
        (inertia(&coarse) - inertia(&fine)).abs() < 1e-2 * inertia(&fine),
        "{} vs {}",
        inertia(&coarse),
        inertia(&fine)
    );
}
