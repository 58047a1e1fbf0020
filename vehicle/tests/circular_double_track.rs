//! ISO 4138 on the double-track car: with its four-wheel effects off it is
//! the single-track circle (values and gradients); with roll on, the roll
//! gradient is the roll equation's, and every metric's gradient matches
//! central differences of whole recomputations.

use adrift::Tangent;
use adrift_vehicle::GRAVITY;
use adrift_vehicle::circular::{FourWheel, at_lateral_accel, characteristic, circle};
use adrift_vehicle::double_track::DoubleTrack;
use adrift_vehicle::single_track::Vehicle;

/// The single-track gradient `g` as the double-track car's entries.
fn as_double(g: &Vehicle) -> Vec<(String, f64)> {
    adrift::names::<Vehicle>("")
        .into_iter()
        .zip(adrift::flatten(g))
        .filter(|(n, _)| n != "rear_scale")
        .map(|(n, v)| {
            let n = n
                .replace("front_tyre.", "front.simple.")
                .replace("rear_tyre.", "rear.simple.");
            (n, v)
        })
        .collect()
}

fn entry(g: &DoubleTrack, name: &str) -> f64 {
    let i = adrift::names::<DoubleTrack>("")
        .iter()
        .position(|n| n == name)
        .unwrap_or_else(|| panic!("{name}"));
    adrift::flatten(g)[i]
}

#[test]
fn switched_off_it_is_the_single_track_circle() {
    let car = Vehicle::sedan();
    let dt = DoubleTrack::from_single(&car);
    for (ay, radius) in [(2.0, None), (5.0, None), (-4.0, None), (3.0, Some(90.0))] {
        let s = match radius {
            None => at_lateral_accel(&car, ay).unwrap(),
            Some(r) => adrift_vehicle::circular::at_radius(&car, r, ay).unwrap(),
        };
        let d = circle::<FourWheel, 4>(&dt, ay, radius).unwrap();
        assert!(d.roll.is_none());
        for (a, b, what) in [
            (d.steer, s.steer, "steer"),
            (d.understeer_gradient, s.understeer_gradient, "K"),
            (
                d.sideslip_gradient,
                s.sideslip_gradient,
                "sideslip gradient",
            ),
        ] {
            assert!((a - b).abs() <= 1e-10 * b.abs(), "{ay}: {what} {a} vs {b}");
        }
        for (gd, gs, what) in [
            (&d.d_understeer_gradient, &s.d_understeer_gradient, "d K"),
            (
                &d.d_sideslip_gradient,
                &s.d_sideslip_gradient,
                "d sideslip gradient",
            ),
            (&d.d_steer, &s.d_steer, "d steer"),
        ] {
            let scale = adrift::flatten(gs)
                .iter()
                .fold(0.0f64, |m, v| m.max(v.abs()));
            for (name, v) in as_double(gs) {
                let x = entry(gd, &name);
                assert!(
                    (x - v).abs() <= 1e-9 * scale,
                    "{ay}: {what} {name}: {x} vs {v}"
                );
            }
        }
    }
}

/// Central differences of `m(car)` in every parameter against `grad`.
fn check(
    what: &str,
    car: &DoubleTrack,
    grad: &DoubleTrack,
    skip: &[&str],
    m: impl Fn(&DoubleTrack) -> f64,
) {
    let flat = adrift::flatten(car);
    let g = adrift::flatten(grad);
    let value = m(car);
    let scale = g
        .iter()
        .zip(&flat)
        .fold(0.0f64, |a, (g, p)| a.max((g * p).abs()));
    for (j, name) in adrift::names::<DoubleTrack>("").iter().enumerate() {
        if skip.contains(&name.as_str()) {
            assert_eq!(g[j], 0.0, "{what}: {name}");
            continue;
        }
        if flat[j] == 0.0 {
            // An MF 6.1 coefficient of a car on simple tyres: unused.
            assert_eq!(g[j], 0.0, "{what}: {name}");
            continue;
        }
        let h = 1e-5 * flat[j].abs();
        // car + e·unit (read_flat alone would lose the passive flags).
        let at = |e: f64| {
            let mut v = vec![0.0; flat.len()];
            v[j] = e;
            let mut c = *car;
            c.accumulate(&DoubleTrack::read_flat(&v));
            m(&c)
        };
        let fd = (at(h) - at(-h)) / (2.0 * h);
        let tol =
            1e-5 * g[j].abs() + 1e-7 * scale / flat[j].abs() + 1e-12 * value.abs() / flat[j].abs();
        assert!(
            (fd - g[j]).abs() <= tol,
            "{what}, {name}: fd {fd} vs {}",
            g[j]
        );
    }
}

#[test]
fn with_roll_the_gradients_match_central_differences() {
    let car = DoubleTrack {
        ackermann: 0.5,
        ..adrift_vehicle::double_track_file::civic_si()
    };
    assert!(car.roll);
    for radius in [None, Some(80.0)] {
        let ay = 4.0;
        let p = circle::<FourWheel, 4>(&car, ay, radius).unwrap();
        let at = |c: &DoubleTrack| circle::<FourWheel, 4>(c, ay, radius).unwrap();
        let skip: &[&str] = if radius.is_some() { &["speed"] } else { &[] };
        check("steer", &car, &p.d_steer, skip, |c| at(c).steer);
        check("K", &car, &p.d_understeer_gradient, skip, |c| {
            at(c).understeer_gradient
        });
        check(
            "sideslip gradient",
            &car,
            &p.d_sideslip_gradient,
            skip,
            |c| at(c).sideslip_gradient,
        );
        let (_, _, d_roll) = p.roll.unwrap();
        check("roll gradient", &car, &d_roll, skip, |c| {
            at(c).roll.unwrap().1
        });
    }
}

/// The steady roll is the roll equation's at `a_y = U r`:
/// `φ = m a_y (h − h_ra) / (k_f + k_r − m g (h − h_ra))`, so the roll
/// gradient is its coefficient, by either method.
#[test]
fn the_roll_gradient_is_the_roll_equations() {
    let car = adrift_vehicle::double_track_file::acura_tsx();
    let l = car.lf + car.lr;
    let h_ra = (car.rc_height_f * car.lr + car.rc_height_r * car.lf) / l;
    let arm = car.cg_height - h_ra;
    let k =
        car.mass * arm / (car.roll_stiffness_f + car.roll_stiffness_r - car.mass * GRAVITY * arm);
    for (ay, radius) in [(1.0, None), (5.0, None), (3.0, Some(60.0))] {
        let p = circle::<FourWheel, 4>(&car, ay, radius).unwrap();
        let (phi, slope, _) = p.roll.unwrap();
        assert!((phi - k * ay).abs() < 1e-12, "{phi} vs {}", k * ay);
        assert!((slope / k - 1.0).abs() < 1e-9, "{slope} vs {k}");
    }
    let c = characteristic::<FourWheel, 4>(&car, 1.0).unwrap();
    let at = circle::<FourWheel, 4>(
        &DoubleTrack {
            speed: c.speed,
            ..car
        },
        1.0,
        None,
    )
    .unwrap();
    assert!((at.understeer_gradient * c.speed * c.speed / l - 1.0).abs() < 1e-10);
    eprintln!(
        "TSX: roll gradient {:.4} deg/g, characteristic speed {:.2} m/s at 1 m/s²",
        (k * GRAVITY).to_degrees(),
        c.speed
    );
}
