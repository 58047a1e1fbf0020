//! ISO 4138 on the double-track car: with its four-wheel effects off it is
//! the single-track circle (values and gradients); with roll on, the roll
//! gradient is the roll equation's, and every metric's gradient matches
//! central differences of whole recomputations.

use adrift::Tangent;
use adrift_vehicle::GRAVITY;

mod common;
use adrift_vehicle::circular::{FourWheel, at_lateral_accel, characteristic, circle};
use adrift_vehicle::double_track::DoubleTrack;
use adrift_vehicle::single_track::Vehicle;
use common::check;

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
                let x = common::entry(gd, &name);
                assert!(
                    (x - v).abs() <= 1e-9 * scale,
                    "{ay}: {what} {name}: {x} vs {v}"
                );
            }
        }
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

/// The load-transfer understeer check, against a predictor derived to
/// leading order in `a_y` (the reference is the same car with roll, load
/// transfer and tracks off, at the same `a_y` and speed; both axles must
/// give the same forces `m a_y l_r/L`, `m a_y l_f/L` in either):
///
/// - each wheel pair `g(α + ε, F_z − Δ) + g(α − ε, F_z + Δ)` (the inner,
///   less loaded wheel at the larger slip) gives the axle force of the
///   reference's `2 g(α_ref, F_z)` when its mean slip moves by
///   `Δα = −(g_FzFz Δ² − 2 g_αFz ε Δ) / (2 g_α)`: the load transfer
///   `Δ = (k φ + m_axle a_y h_rc)/t` (with the steady roll
///   `φ = m a_y (h − h_ra)/(k_f + k_r − m g (h − h_ra))`) and the wheels'
///   slip split `ε = θ h r/U` (θ the axle's kinematic angle, `h` half the
///   track) couple at the same order, so both are in it;
///   (the first term is the textbook's load-transfer understeer, Gillespie's
///   `2 b ΔF_z² α / C_α` for a cornering stiffness `a F_z − b F_z²`);
/// - the wheels' mean kinematic angle is `θ (1 + (h r/U)²)`;
/// - so `Δδ = Δα_r − Δα_f + θ_f (h_f r/U)² − θ_r (h_r r/U)²`.
///
/// Every term is `O(a_y³)` (for a tyre odd in the slip: ply-steer,
/// conicity and the sign-dependent curvature set to 0), the remainder `O(a_y⁵)`: the prediction's
/// relative error falls as `a_y²`. And with it the understeer gradient:
/// `K − K_ref = dΔδ/da_y ≈ 3 Δδ/a_y`. With load-linear tyres (the simple
/// Pacejka, `g_FzFz = 0`) only the split-coupled part remains.
#[test]
fn load_transfer_understeer_is_the_derived_formula() {
    use adrift_vehicle::double_track::{AxleTyre, wheel_force_hvp, wheel_force_jvp};
    let text = include_str!("fixtures/mf61/MagicFormula61_Parameters.tir");
    let mf = adrift_vehicle::tir::parse(text, "MagicFormula61_Parameters.tir").unwrap();
    let mut sym = mf.mf61;
    // An odd tyre: no ply-steer or conicity shifts, and no curvature that
    // depends on the slip's sign (PEY3), so that both sides' wheels (one
    // mirrored) run the same curve.
    (
        sym.lat.phy1,
        sym.lat.phy2,
        sym.lat.pvy1,
        sym.lat.pvy2,
        sym.lat.pey3,
    ) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut mf_car = DoubleTrack::with_roll(&Vehicle::sedan());
    for axle in [&mut mf_car.front, &mut mf_car.rear] {
        axle.mf = true;
        axle.mf61 = sym;
        axle.pressure = mf.pressure();
    }
    mf_car.speed = 20.0;
    let simple_car = DoubleTrack {
        speed: 20.0,
        ..DoubleTrack::with_roll(&Vehicle::sedan())
    };
    for (name, car) in [("MF 6.1", mf_car), ("simple Pacejka", simple_car)] {
        let reference = DoubleTrack {
            roll: false,
            track_f: 0.0,
            track_r: 0.0,
            ..car
        };
        let (u, l, m) = (car.speed, car.lf + car.lr, car.mass);
        let h_ra = (car.rc_height_f * car.lr + car.rc_height_r * car.lf) / l;
        let arm = car.cg_height - h_ra;
        let k_roll = car.roll_stiffness_f + car.roll_stiffness_r;
        let mut errors = Vec::new();
        for ay in [0.5, 1.0, 2.0] {
            let d = circle::<FourWheel, 4>(&car, ay, None).unwrap();
            let s = circle::<FourWheel, 4>(&reference, ay, None).unwrap();
            let r = ay / u;
            let phi = m * ay * arm / (k_roll - m * GRAVITY * arm);
            let v = s.lateral_velocity;
            // One axle's slip shift and kinematic term.
            let axle = |t: &AxleTyre,
                        fz: f64,
                        theta: f64,
                        alpha: f64,
                        half: f64,
                        k: f64,
                        m_axle: f64,
                        h_rc: f64| {
                let zero = AxleTyre::zero();
                let delta_fz = (k * phi + m_axle * ay * h_rc) / (2.0 * half);
                let eps = theta * half * r / u;
                let g_a = wheel_force_jvp(alpha, fz, t, u, 1.0, 0.0, &zero, 0.0).1;
                let (_, (g_a_fz, g_fz_fz, ..)) =
                    wheel_force_hvp(alpha, fz, t, u, 0.0, 1.0, &zero, 0.0, 1.0);
                let transfer = -g_fz_fz * delta_fz * delta_fz / (2.0 * g_a);
                let coupled = g_a_fz * eps * delta_fz / g_a;
                (transfer, coupled, theta * (half * r / u).powi(2))
            };
            let theta_f = (v + car.lf * r).atan2(u);
            let theta_r = (v - car.lr * r).atan2(u);
            let fz_f = 0.5 * m * GRAVITY * car.lr / l;
            let fz_r = 0.5 * m * GRAVITY * car.lf / l;
            let (tf, cf, kf) = axle(
                &car.front,
                fz_f,
                theta_f,
                theta_f - s.steer,
                0.5 * car.track_f,
                car.roll_stiffness_f,
                m * car.lr / l,
                car.rc_height_f,
            );
            let (tr, cr, kr) = axle(
                &car.rear,
                fz_r,
                theta_r,
                theta_r,
                0.5 * car.track_r,
                car.roll_stiffness_r,
                m * car.lf / l,
                car.rc_height_r,
            );
            let predicted = (tr - tf) + (cr - cf) + (kf - kr);
            let model = d.steer - s.steer;
            let error = (model - predicted).abs() / predicted.abs();
            let k_gap = d.understeer_gradient - s.understeer_gradient;
            eprintln!(
                "{name}, a_y {ay}: Δδ model {model:.6e}, predicted {predicted:.6e} (load transfer {:.3e}, \
                 transfer × split {:.3e}, mean kinematic angle {:.3e}; relative error {error:.1e}); \
                 ΔK model {k_gap:.4e}, 3Δδ/a_y {:.4e}",
                tr - tf,
                cr - cf,
                kf - kr,
                3.0 * predicted / ay
            );
            errors.push(error);
            assert!(
                (k_gap - 3.0 * predicted / ay).abs() <= 0.05 * k_gap.abs(),
                "{name}, {ay}: ΔK {k_gap} vs {}",
                3.0 * predicted / ay
            );
        }
        // The remainder is O(a_y⁵): halving a_y cuts the relative error
        // about fourfold (at least threefold), and it is small.
        assert!(errors[2] < 0.05, "{name}: {errors:?}");
        assert!(
            errors[0] * 3.0 < errors[1] && errors[1] * 3.0 < errors[2],
            "{name}: {errors:?}"
        );
    }
}

/// An MF 6.1 file describes one side's tyre (this one `TYRESIDE =
/// 'RIGHT'`); the other side runs it mirrored, so its ply-steer and
/// conicity offsets cancel across each axle: the car runs straight with
/// the wheel straight, and turns left and right alike.
#[test]
fn mf61_tyres_are_mirrored_on_the_other_side() {
    let text = include_str!("fixtures/mf61/MagicFormula61_Parameters.tir");
    let mf = adrift_vehicle::tir::parse(text, "MagicFormula61_Parameters.tir").unwrap();
    assert!(mf.right_side());
    let mut car = DoubleTrack::with_roll(&Vehicle::sedan());
    for axle in [&mut car.front, &mut car.rear] {
        axle.mf = true;
        axle.mf61 = mf.mf61;
        axle.pressure = mf.pressure();
        axle.right_side = mf.right_side();
    }
    car.speed = 20.0;
    let f = adrift_vehicle::double_track::rhs([0.0; 4], 0.0, &car);
    assert_eq!(f, [0.0; 4], "the offsets cancel across the axles");
    // One wheel alone does not: the offsets are there to cancel.
    let zero = adrift_vehicle::double_track::wheel_force(0.0, 4000.0, &car.front, 20.0);
    assert!(zero.abs() > 10.0, "{zero}");
    for ay in [1.0, 4.0] {
        let (l, r) = (
            circle::<FourWheel, 4>(&car, ay, None).unwrap(),
            circle::<FourWheel, 4>(&car, -ay, None).unwrap(),
        );
        assert!(
            (l.steer + r.steer).abs() < 1e-12 * l.steer.abs(),
            "{} vs {}",
            l.steer,
            r.steer
        );
        assert!((l.understeer_gradient / r.understeer_gradient - 1.0).abs() < 1e-9);
    }
}
