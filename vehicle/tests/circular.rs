//! ISO 4138 constant-speed circle: the understeer gradient in the linear
//! range against the textbook formula, and the steer's and understeer
//! gradient's gradients (the latter through second derivatives) against
//! central differences of whole recomputations.

use adrift_vehicle::circular::{at_lateral_accel, at_radius, characteristic_speed};
use adrift_vehicle::linear::Linear;
use adrift_vehicle::single_track::Vehicle;

#[test]
fn the_linear_range_is_the_textbook() {
    for car in [
        Vehicle::sedan(),
        Vehicle {
            speed: 12.0,
            ..Vehicle::sedan()
        },
    ] {
        let k = Linear::of(&car).unwrap().understeer_gradient;
        let p = at_lateral_accel(&car, 0.01).unwrap();
        assert!(
            (p.understeer_gradient / k - 1.0).abs() < 1e-4,
            "{} vs {k}",
            p.understeer_gradient
        );
        // Towards the limit the tyres saturate: more understeer.
        let hard = at_lateral_accel(&car, 6.0).unwrap();
        assert!(
            hard.understeer_gradient > 1.2 * k,
            "{} vs {k}",
            hard.understeer_gradient
        );
    }
}

#[test]
fn gradients_match_central_differences() {
    let car = Vehicle::sedan();
    let ay = 4.0;
    let p = at_lateral_accel(&car, ay).unwrap();
    let flat = adrift::flatten(&car);
    let (ds, dk) = (
        adrift::flatten(&p.d_steer),
        adrift::flatten(&p.d_understeer_gradient),
    );
    for (j, name) in adrift::names::<Vehicle>("").iter().enumerate() {
        let h = 1e-5 * flat[j].abs();
        let at = |e: f64| {
            let mut v = flat.clone();
            v[j] += e;
            at_lateral_accel(&Vehicle::read_flat(&v), ay).unwrap()
        };
        let (a, b) = (at(h), at(-h));
        let fd_s = (a.steer - b.steer) / (2.0 * h);
        let fd_k = (a.understeer_gradient - b.understeer_gradient) / (2.0 * h);
        let tol = |x: f64, scale: f64| 1e-5 * x.abs() + 1e-9 * scale / flat[j].abs();
        assert!(
            (fd_s - ds[j]).abs() <= tol(ds[j], p.steer.abs()),
            "{name}: d steer fd {fd_s} vs {}",
            ds[j]
        );
        assert!(
            (fd_k - dk[j]).abs() <= tol(dk[j], p.understeer_gradient.abs()),
            "{name}: d K_us fd {fd_k} vs {}",
            dk[j]
        );
    }
    let mut ranked: Vec<(String, f64)> = adrift::names::<Vehicle>("")
        .into_iter()
        .zip(dk.iter().zip(&flat).map(|(g, v)| g * v))
        .collect();
    ranked.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
    eprintln!(
        "sedan at 4 m/s²: K_us {:.5e} rad/(m/s²); largest elasticities {:?}",
        p.understeer_gradient,
        &ranked[..3]
    );
}

/// Central differences of `m(car)` in each parameter against `grad`
/// (entries named in `skip` are not the car's to change: 0 expected).
fn check_gradient(
    what: &str,
    car: &Vehicle,
    grad: &Vehicle,
    skip: &[&str],
    m: impl Fn(&Vehicle) -> f64,
) {
    let flat = adrift::flatten(car);
    let g = adrift::flatten(grad);
    let value = m(car);
    for (j, name) in adrift::names::<Vehicle>("").iter().enumerate() {
        if skip.contains(&name.as_str()) {
            assert_eq!(g[j], 0.0, "{what}: {name}");
            continue;
        }
        let h = 1e-5 * flat[j].abs();
        let at = |e: f64| {
            let mut v = flat.clone();
            v[j] += e;
            m(&Vehicle::read_flat(&v))
        };
        let fd = (at(h) - at(-h)) / (2.0 * h);
        let tol = 1e-5 * g[j].abs() + 1e-9 * value.abs() / flat[j].abs();
        assert!(
            (fd - g[j]).abs() <= tol,
            "{what}, {name}: fd {fd} vs {}",
            g[j]
        );
    }
}

/// Both methods' gradients along the lateral acceleration are what central
/// differences of the steer and sideslip along their paths give: constant
/// speed, and constant radius (the speed rising as √(a_y R)).
#[test]
fn understeer_and_sideslip_gradients_are_the_paths_slopes() {
    let car = Vehicle::sedan();
    let l = car.lf + car.lr;
    let h = 1e-4;
    for ay in [1.0, 4.0, -3.0] {
        let p = at_lateral_accel(&car, ay).unwrap();
        let (a, b) = (
            at_lateral_accel(&car, ay + h).unwrap(),
            at_lateral_accel(&car, ay - h).unwrap(),
        );
        let k = (a.steer - b.steer) / (2.0 * h) - l / (car.speed * car.speed);
        let beta = (a.sideslip() - b.sideslip()) / (2.0 * h);
        assert!(
            (k - p.understeer_gradient).abs() < 1e-7 * k.abs(),
            "{ay}: K {k} vs {}",
            p.understeer_gradient
        );
        assert!(
            (beta - p.sideslip_gradient).abs() < 1e-7 * beta.abs(),
            "{ay}: β' {beta} vs {}",
            p.sideslip_gradient
        );

        let radius = 80.0;
        let p = at_radius(&car, radius, ay).unwrap();
        assert!((p.speed - (ay.abs() * radius).sqrt()).abs() < 1e-12);
        let (a, b) = (
            at_radius(&car, radius, ay + h).unwrap(),
            at_radius(&car, radius, ay - h).unwrap(),
        );
        let k = (a.steer - b.steer) / (2.0 * h);
        let beta = (a.sideslip() - b.sideslip()) / (2.0 * h);
        assert!(
            (k - p.understeer_gradient).abs() < 1e-7 * k.abs(),
            "R {ay}: K {k} vs {}",
            p.understeer_gradient
        );
        assert!(
            (beta - p.sideslip_gradient).abs() < 1e-7 * beta.abs(),
            "R {ay}: β' {beta} vs {}",
            p.sideslip_gradient
        );
    }
    // In the linear range both are the textbook's K_us.
    let k = Linear::of(&car).unwrap().understeer_gradient;
    for p in [
        at_lateral_accel(&car, 0.02).unwrap(),
        at_radius(&car, 200.0, 0.02).unwrap(),
    ] {
        assert!(
            (p.understeer_gradient / k - 1.0).abs() < 1e-3,
            "{} vs {k}",
            p.understeer_gradient
        );
    }
    // At the same speed and a_y, the two methods meet the same steady state.
    let (s, r) = (
        at_lateral_accel(&car, 6.0).unwrap(),
        at_radius(&car, car.speed * car.speed / 6.0, 6.0).unwrap(),
    );
    assert!((s.steer - r.steer).abs() < 1e-9, "the same steady state");
}

/// Every metric of both methods has the gradient central differences of
/// whole recomputations give.
#[test]
fn both_methods_gradients_match_central_differences() {
    let car = Vehicle::sedan();
    let ay = 4.0;
    let p = at_lateral_accel(&car, ay).unwrap();
    let at = |c: &Vehicle| at_lateral_accel(c, ay).unwrap();
    check_gradient(
        "sideslip gradient",
        &car,
        &p.d_sideslip_gradient,
        &[],
        |c| at(c).sideslip_gradient,
    );
    let radius = 70.0;
    let p = at_radius(&car, radius, ay).unwrap();
    let at = |c: &Vehicle| at_radius(c, radius, ay).unwrap();
    let skip = ["speed"];
    check_gradient("R steer", &car, &p.d_steer, &skip, |c| at(c).steer);
    check_gradient(
        "R understeer gradient",
        &car,
        &p.d_understeer_gradient,
        &skip,
        |c| at(c).understeer_gradient,
    );
    check_gradient(
        "R sideslip gradient",
        &car,
        &p.d_sideslip_gradient,
        &skip,
        |c| at(c).sideslip_gradient,
    );
}

/// The characteristic speed solves `K_us(U) U² = L`, and is the linear
/// theory's in the linear range; the critical speed of an oversteering car
/// is the linearisation's, with gradients that match central differences.
#[test]
fn characteristic_and_critical_speeds() {
    let car = Vehicle::sedan();
    let l = car.lf + car.lr;
    for ay in [0.05, 3.0] {
        let c = characteristic_speed(&car, ay).unwrap();
        assert!(!c.critical);
        let k = at_lateral_accel(
            &Vehicle {
                speed: c.speed,
                ..car
            },
            ay,
        )
        .unwrap()
        .understeer_gradient;
        assert!((k * c.speed * c.speed / l - 1.0).abs() < 1e-10);
        check_gradient("characteristic speed", &car, &c.d_speed, &["speed"], |v| {
            characteristic_speed(v, ay).unwrap().speed
        });
    }
    let lin = Linear::of(&car).unwrap().characteristic_speed.unwrap();
    let c = characteristic_speed(&car, 0.05).unwrap();
    assert!((c.speed / lin - 1.0).abs() < 1e-3, "{} vs {lin}", c.speed);
    // Saturating tyres understeer more: a lower characteristic speed at 3 m/s².
    assert!(characteristic_speed(&car, 3.0).unwrap().speed < c.speed);

    let over = Vehicle {
        rear_scale: 0.6,
        speed: 15.0,
        ..Vehicle::sedan()
    };
    let lin = Linear::of(&over).unwrap().critical_speed.unwrap();
    let c = characteristic_speed(&over, 0.05).unwrap();
    assert!(
        c.critical && (c.speed / lin - 1.0).abs() < 1e-3,
        "{} vs {lin}",
        c.speed
    );
    check_gradient("critical speed", &over, &c.d_speed, &["speed"], |v| {
        characteristic_speed(v, 0.05).unwrap().speed
    });
    eprintln!(
        "sedan: characteristic speed {:.3} m/s (linear {:.3}); oversteering: critical {:.3} m/s (linear {lin:.3})",
        characteristic_speed(&car, 0.05).unwrap().speed,
        Linear::of(&car).unwrap().characteristic_speed.unwrap(),
        c.speed
    );
}

/// Bad radii and circles the car cannot drive are refused by value.
#[test]
fn bad_radii_are_refused() {
    let car = Vehicle::sedan();
    for (r, ay, needle) in [
        (0.0, 4.0, "radius"),
        (f64::NAN, 4.0, "radius"),
        (1e6, 4.0, "radius"),
        (50.0, 0.0, "lateral acceleration"),
        (10_000.0, 30.0, "m/s"),
    ] {
        let err = at_radius(&car, r, ay).unwrap_err().to_string();
        assert!(err.contains(needle), "{r} m, {ay}: {err}");
    }
}

/// A newcomer's cases the circle used to refuse: a crawl on a 20 m circle
/// (steady states an independent continuation found at 7.785° and 8.084°),
/// and an oversteering car through its steer maximum, where `δ(a_y)`
/// turns and `f_x` alone is singular: the bordered Newton follows the
/// branch, and the states past the maximum say they are unstable.
#[test]
fn tight_circles_and_an_oversteerers_turn() {
    let car = Vehicle::sedan();
    for (ay, expected) in [(0.5, 7.785), (2.0, 8.084)] {
        let p = at_radius(&car, 20.0, ay).unwrap();
        assert!(
            (p.steer.to_degrees() - expected).abs() < 1e-3,
            "{ay}: {}",
            p.steer.to_degrees()
        );
        assert!(p.stable);
    }
    let over = Vehicle {
        rear_scale: 0.6,
        ..Vehicle::sedan()
    };
    let mut last = f64::NEG_INFINITY;
    let mut passed_the_maximum = false;
    for ay in [0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.3, 4.0, 5.0] {
        let p = at_lateral_accel(&over, ay).unwrap_or_else(|e| panic!("{ay}: {e}"));
        if p.steer < last {
            passed_the_maximum = true;
        }
        // Past the maximum (dδ/da_y < 0 at constant speed: K < −L/U²) the
        // car alone would leave the circle.
        let falling = p.understeer_gradient < -(over.lf + over.lr) / (over.speed * over.speed);
        assert_eq!(p.stable, !falling, "{ay}: K {}", p.understeer_gradient);
        last = p.steer;
    }
    assert!(passed_the_maximum);
    // Beyond the rear axle's grip (0.6 μ g): no steady state, said so.
    let err = at_lateral_accel(&over, 6.5).unwrap_err().to_string();
    assert!(err.contains("no steady state"), "{err}");
}
