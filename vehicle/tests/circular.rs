//! ISO 4138 constant-speed circle: the understeer gradient in the linear
//! range against the textbook formula, and the steer's and understeer
//! gradient's gradients (the latter through second derivatives) against
//! central differences of whole recomputations.

use adrift::Tangent;
use adrift_vehicle::circular::at_lateral_accel;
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
