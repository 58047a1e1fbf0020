//! `Option` in differentiable code: a function returning `Option<R>` is
//! differentiated through its value (`None` is a decision), and callers
//! take values out with `?`, `unwrap_or`, `if let`, `match` and `let ..
//! else`. Each derivative is checked against central differences of the
//! functions themselves, and the primals against the plain functions bit
//! for bit.

use adrift::{Tangent, differentiable};

#[derive(Clone, Copy, Debug, Tangent)]
pub struct Arm {
    pub a: [f64; 2],
    pub b: [f64; 2],
}

/// Where the lines of a double wishbone's arms meet: the instantaneous
/// centre, or `None` for parallel arms.
#[differentiable]
pub fn centre(upper: &Arm, lower: &Arm) -> Option<[f64; 2]> {
    let d1 = [upper.b[0] - upper.a[0], upper.b[1] - upper.a[1]];
    let d2 = [lower.b[0] - lower.a[0], lower.b[1] - lower.a[1]];
    let den = d1[0] * d2[1] - d1[1] * d2[0];
    if den.abs() < 1e-12 {
        return None;
    }
    let t = ((lower.a[0] - upper.a[0]) * d2[1] - (lower.a[1] - upper.a[1]) * d2[0]) / den;
    Some([upper.a[0] + t * d1[0], upper.a[1] + t * d1[1]])
}

/// The slip of a magic-formula curve's peak by Newton, `None` if it does
/// not converge (`check(..)` checks its value function).
#[differentiable(check(b = 4.0..16.0, c = 1.2..1.8))]
pub fn peak_slip(b: f64, c: f64) -> Option<f64> {
    let mut s = 0.1;
    for _ in 0..50 {
        let x = b * s;
        let r = c * x.atan() - std::f64::consts::FRAC_PI_2;
        if r.abs() < 1e-13 {
            return Some(s);
        }
        s -= r / (c * b / (1.0 + x * x));
    }
    None
}

/// The roll-centre height from the contact patch through the centre: `?`.
#[differentiable]
pub fn roll_centre(upper: &Arm, lower: &Arm, contact: [f64; 2]) -> Option<f64> {
    let ic = centre(upper, lower)?;
    let slope = (ic[1] - contact[1]) / (ic[0] - contact[0]);
    if slope.abs() > 1e3 {
        return None;
    }
    Some(contact[1] - slope * contact[0])
}

/// Plain values from `Option`s, in each form.
#[differentiable]
pub fn grip(b: f64, c: f64, mu: f64) -> f64 {
    let s = peak_slip(b, c).unwrap_or(0.2);
    let bonus = if let Some(p) = peak_slip(b * 1.1, c) {
        p * 10.0
    } else {
        0.0
    };
    let m = match peak_slip(b, c * 0.9) {
        Some(q) => q.sqrt(),
        None => 1.0,
    };
    let Some(r) = peak_slip(b, c) else {
        return 0.0;
    };
    mu * (s + bonus + m + r)
}

fn upper() -> Arm {
    Arm {
        a: [0.25, 0.45],
        b: [0.6, 0.5],
    }
}
fn lower() -> Arm {
    Arm {
        a: [0.2, 0.15],
        b: [0.65, 0.12],
    }
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

#[test]
fn an_optional_result_differentiates_through_its_value() {
    let (u, l) = (upper(), lower());
    let y = centre(&u, &l).expect("the arms meet");
    // Forward: d centre / d upper.b[1], against central differences.
    let mut du = Arm::zero();
    du.b[1] = 1.0;
    let (y1, d) = centre_jvp(&u, &l, &du, &Arm::zero());
    assert_eq!(y1, Some(y));
    let h = 1e-6;
    let at = |e: f64| {
        let mut v = u;
        v.b[1] += e;
        centre(&v, &l).unwrap()
    };
    let (p, m) = (at(h), at(-h));
    let d = d.expect("a tangent where there is a result");
    for k in 0..2 {
        let fd = (p[k] - m[k]) / (2.0 * h);
        assert!(rel(d[k], fd) < 1e-6, "{k}: {} vs {fd}", d[k]);
    }
    // Reverse: the dot-product identity with the forward tangent.
    let w = [0.3, -0.7];
    let (y2, (bu, _bl)) = centre_vjp(&u, &l, w);
    assert_eq!(y2, Some(y));
    assert!(rel(bu.b[1], w[0] * d[0] + w[1] * d[1]) < 1e-12);
    // And through `?` in a caller.
    let contact = [0.7, 0.0];
    let h_rc = roll_centre(&u, &l, contact).expect("a roll centre");
    let (h2, (bu, _, _)) = roll_centre_vjp(&u, &l, contact, 1.0);
    assert_eq!(h2, Some(h_rc));
    let at = |e: f64| {
        let mut v = u;
        v.b[1] += e;
        roll_centre(&v, &l, contact).unwrap()
    };
    let fd = (at(h) - at(-h)) / (2.0 * h);
    assert!(rel(bu.b[1], fd) < 1e-6, "{} vs {fd}", bu.b[1]);
}

#[test]
fn none_gives_no_tangent_and_zero_cotangents() {
    let u = upper();
    let parallel = Arm {
        a: [0.2, 0.15],
        b: [0.55, 0.2],
    };
    assert_eq!(centre(&u, &parallel), None);
    let (y, d) = centre_jvp(&u, &parallel, &u, &parallel);
    assert_eq!((y, d), (None, None));
    let (y, (bu, bl)) = centre_vjp(&u, &parallel, [1.0, 1.0]);
    assert_eq!(y, None);
    assert!(
        adrift::flatten(&bu)
            .iter()
            .chain(&adrift::flatten(&bl))
            .all(|v| *v == 0.0)
    );
    let (y, pb) = centre_pullback(&u, &parallel);
    assert_eq!(y, None);
    assert_eq!(adrift::flatten(&pb([1.0, 1.0]).0), [0.0; 4]);
    // `?` passes the `None` on.
    assert_eq!(roll_centre_vjp(&u, &parallel, [0.7, 0.0], 1.0).0, None);
}

#[test]
fn values_taken_out_of_options_differentiate() {
    let (b, c, mu) = (10.0, 1.5, 0.9);
    let (g, (db, dc, dmu)) = grip_vjp(b, c, mu, 1.0);
    assert_eq!(g, grip(b, c, mu));
    let h = 1e-6;
    let fd_b = (grip(b + h, c, mu) - grip(b - h, c, mu)) / (2.0 * h);
    let fd_c = (grip(b, c + h, mu) - grip(b, c - h, mu)) / (2.0 * h);
    assert!(rel(db, fd_b) < 1e-6, "{db} vs {fd_b}");
    assert!(rel(dc, fd_c) < 1e-6, "{dc} vs {fd_c}");
    assert!(rel(dmu, g / mu) < 1e-12);
    let (_, dg) = grip_jvp(b, c, mu, 1.0, 0.0, 0.0);
    assert!(rel(dg, db) < 1e-12);
    // The peak slip of `B·C·atan`: tan(π/2C)/B, so d/dB = −s/B.
    let (s, (ds_db, _)) = peak_slip_vjp(b, c, 1.0);
    let s = s.unwrap();
    assert!(rel(s, (std::f64::consts::FRAC_PI_2 / c).tan() / b) < 1e-12);
    assert!(rel(ds_db, -s / b) < 1e-9, "{ds_db} vs {}", -s / b);
}

/// A plain helper returning `Option<usize>`: a decision, left alone in a
/// `let` typed as an integer and in an index.
fn segment(x: f64) -> Option<usize> {
    (0.0..3.0).contains(&x).then_some(x as usize)
}

const TABLE: [f64; 4] = [0.0, 1.0, 4.0, 9.0];

#[differentiable]
pub fn lookup(x: f64) -> f64 {
    let i: usize = segment(x).unwrap_or(0);
    let w = x - i as f64;
    TABLE[i] + w * (TABLE[segment(x).unwrap_or(0) + 1] - TABLE[i])
}

#[test]
fn a_plain_helpers_option_of_an_index_is_a_decision() {
    let (y, d) = lookup_jvp(1.5, 1.0);
    assert_eq!((y, d), (lookup(1.5), 3.0));
}

/// `map_or` and `map(..).unwrap_or(..)` on a call's `Option`, and a
/// `for_each` statement (the loop it means).
#[differentiable]
pub fn mapped(b: f64, c: f64, loads: [f64; 3]) -> f64 {
    let a = peak_slip(b, c).map_or(0.0, |s| s * s);
    let k = peak_slip(b, c).map(|s| 1.0 / s).unwrap_or(1.0);
    let mut total = 0.0;
    loads.iter().for_each(|&fz| total += fz * k);
    loads.iter().enumerate().for_each(|(i, fz)| {
        total += (i as f64) * fz.sqrt();
    });
    a + total
}

#[test]
fn map_or_and_for_each() {
    let (b, c, loads) = (10.0, 1.5, [3000.0, 3500.0, 4000.0]);
    let (y, (db, _, dl)) = mapped_vjp(b, c, loads, 1.0);
    assert_eq!(y, mapped(b, c, loads));
    let h = 1e-6;
    let fd = (mapped(b + h, c, loads) - mapped(b - h, c, loads)) / (2.0 * h);
    assert!(rel(db, fd) < 1e-6, "{db} vs {fd}");
    let mut up = loads;
    up[2] += 1e-3;
    let mut down = loads;
    down[2] -= 1e-3;
    let fd = (mapped(b, c, up) - mapped(b, c, down)) / 2e-3;
    assert!(rel(dl[2], fd) < 1e-6, "{} vs {fd}", dl[2]);
}

/// An `Option` function in another module, brought in by `use`, with a
/// parameter named `y`; and one inside an annotated module.
pub mod kinematics {
    use adrift::differentiable;

    #[differentiable]
    pub fn lever(x: f64, y: f64) -> Option<f64> {
        if x <= 0.0 {
            return None;
        }
        Some(y / x)
    }

    #[differentiable]
    pub mod brakes {
        /// The time to lock a wheel, if it locks.
        pub fn time_to_lock(torque: f64, inertia: f64, omega: f64) -> Option<f64> {
            if torque <= 0.0 {
                return None;
            }
            Some(inertia * omega / torque)
        }

        pub fn locks_before(torque: f64, inertia: f64, omega: f64, t: f64) -> f64 {
            let t_lock = time_to_lock(torque, inertia, omega).unwrap_or(1e3);
            (t - t_lock).tanh()
        }
    }
}

use kinematics::brakes::locks_before;
use kinematics::lever;

#[differentiable]
pub fn ratio(a: f64, b: f64) -> Option<f64> {
    let r = lever(a, b)?;
    Some(r * r)
}

#[test]
fn option_functions_across_modules() {
    let (y, (da, db)) = ratio_vjp(2.0, 3.0, 1.0);
    assert_eq!(y, Some(2.25));
    assert!(rel(da, -2.0 * 2.25 / 2.0) < 1e-12 && rel(db, 2.0 * 1.5 / 2.0) < 1e-12);
    assert_eq!(ratio_vjp(-1.0, 3.0, 1.0), (None, (0.0, 0.0)));
    let (v, (dt, _, _, _)) = kinematics::brakes::locks_before_vjp(500.0, 1.2, 80.0, 0.3, 1.0);
    assert_eq!(v, locks_before(500.0, 1.2, 80.0, 0.3));
    let h = 1e-4;
    let fd = (locks_before(500.0 + h, 1.2, 80.0, 0.3) - locks_before(500.0 - h, 1.2, 80.0, 0.3))
        / (2.0 * h);
    assert!(rel(dt, fd) < 1e-6, "{dt} vs {fd}");
}

/// `check(..)` on an `Option` function skips the points without a result;
/// a check that skipped most of its points fails, rather than pass having
/// looked at nothing.
#[test]
fn a_check_where_the_result_is_missing_says_so() {
    peak_slip_derivatives();
    let r = std::panic::catch_unwind(|| {
        let mut p = adrift::check::Property::new("peak_slip", 16);
        while p.next_case() {
            let c: f64 = p.uniform("c", 0.5..0.9, true);
            if peak_slip(10.0, c).is_none() {
                p.skip();
                continue;
            }
            unreachable!("no peak below C = 1");
        }
    });
    let msg = r.unwrap_err().downcast_ref::<String>().cloned().unwrap();
    assert!(msg.contains("16 had no result"), "{msg}");
}

/// A plain helper's `Option<bool>` in a condition: a decision, as written.
fn wet(depth: f64) -> Option<bool> {
    (depth >= 0.0).then_some(depth > 1e-3)
}

#[differentiable]
pub fn surface_grip(depth: f64, mu: f64) -> f64 {
    if wet(depth).unwrap_or(false) {
        0.7 * mu
    } else {
        mu
    }
}

#[test]
fn a_plain_helpers_option_in_a_condition_is_a_decision() {
    assert_eq!(surface_grip_jvp(2e-3, 1.0, 0.0, 1.0), (0.7, 0.7));
    assert_eq!(surface_grip_jvp(0.0, 1.0, 0.0, 1.0), (1.0, 1.0));
}

#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub enum Axle {
    Front,
    Rear,
}

/// An enum the body matches on is a decision, `wrt(..)` holds the others
/// constant: the wrappers' slots are the value function's.
#[differentiable(wrt(load))]
pub fn share(axle: Axle, load: f64, split: f64) -> Option<f64> {
    if load <= 0.0 {
        return None;
    }
    match axle {
        Axle::Front => Some(load * split),
        Axle::Rear => Some(load * (1.0 - split)),
    }
}

#[test]
fn slots_follow_the_value_function() {
    assert_eq!(
        share_jvp(Axle::Rear, 4000.0, 0.6, 1.0),
        (share(Axle::Rear, 4000.0, 0.6), Some(0.4))
    );
    assert_eq!(share_vjp(Axle::Front, 4000.0, 0.6, 1.0).1, (0.6,));
    assert_eq!(share_vjp(Axle::Front, -1.0, 0.6, 1.0), (None, (0.0,)));
}
