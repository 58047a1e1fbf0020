//! `#[differentiable(check(..))]`: one line gives a function its property
//! test (finite differences, the dot-product identity, bit-equal primals
//! at points drawn from the given ranges), and the runner behind it fails,
//! naming the point, the direction and the component, where a derivative
//! is wrong.

use adrift::check::Property;
use adrift::{Tangent, differentiable};
use std::panic::{AssertUnwindSafe, catch_unwind};

/// A magic-formula tyre whose coefficients declare the ranges they are
/// checked over.
#[derive(Clone, Copy, Debug, Tangent)]
pub struct Tyre {
    #[tangent(range = 4.0..16.0)]
    pub b: f64,
    #[tangent(range = 1.2..1.8)]
    pub c: f64,
    #[tangent(range = 0.8..1.2)]
    pub mu: f64,
    pub e: f64,
    /// A passive flag, kept as the given value.
    pub mirrored: bool,
}

pub const NOMINAL: Tyre = Tyre {
    b: 10.0,
    c: 1.5,
    mu: 1.0,
    e: 0.2,
    mirrored: false,
};

#[differentiable(check(slip = -0.3..0.3, fz = 2000.0..6000.0, tyre = NOMINAL))]
pub fn fy(slip: f64, fz: f64, tyre: &Tyre) -> f64 {
    let bx = tyre.b * slip;
    let s = if tyre.mirrored { -1.0 } else { 1.0 };
    s * tyre.mu * fz * (tyre.c * (bx - tyre.e * (bx - bx.atan())).atan()).sin()
}

/// Every scalar from its field's range: no value given for the struct.
#[derive(Clone, Copy, Debug, Tangent)]
pub struct Axle {
    #[tangent(range = 0.5..2.0)]
    pub track: f64,
    #[tangent(range = 0.2..0.8)]
    pub cg: [f64; 2],
}

#[differentiable(check(ay = -8.0..8.0, n = 2, cases = 64))]
pub fn transfer(ay: f64, axle: Axle, n: usize) -> [f64; 2] {
    let mut out = [0.0; 2];
    for (i, o) in out.iter_mut().enumerate().take(n) {
        *o = ay * axle.cg[i] / axle.track;
    }
    out
}

/// A constant argument is drawn but not differentiated.
#[differentiable(wrt(v), check(v = 1.0..60.0, cd = 0.25..0.4))]
pub fn drag(v: f64, cd: f64) -> f64 {
    0.5 * 1.2 * cd * v * v
}

/// A hand-written rule is checked the same way.
pub fn softplus_jvp(x: f64, dx: f64) -> (f64, f64) {
    (softplus(x), dx / (1.0 + (-x).exp()))
}
pub fn softplus_vjp(x: f64, w: f64) -> (f64, (f64,)) {
    (softplus(x), (w / (1.0 + (-x).exp()),))
}
#[differentiable(custom(jvp = softplus_jvp, vjp = softplus_vjp), check(x = -20.0..20.0))]
pub fn softplus(x: f64) -> f64 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

/// Runs a hand-driven property like the one `check(..)` writes for
/// `f(x) = sin(x)·y` with the given (possibly wrong) companions, and
/// returns its panic message.
fn failure(
    jvp: impl Fn(&(f64, f64), &(f64, f64)) -> (f64, f64),
    vjp: impl Fn(&(f64, f64), &f64) -> (f64, (f64, f64)),
) -> Option<String> {
    let r = catch_unwind(AssertUnwindSafe(|| {
        let mut p = Property::new("sin_times", 32);
        while p.next_case() {
            let x: f64 = p.uniform("x", -2.0..2.0, true);
            let y: f64 = p.uniform("y", 0.5..3.0, true);
            p.gradient((x, y), |a: &(f64, f64)| a.0.sin() * a.1, &jvp, &vjp);
        }
    }));
    r.err().map(|e| {
        e.downcast_ref::<String>()
            .cloned()
            .unwrap_or_else(|| "(no message)".into())
    })
}

fn good_jvp(a: &(f64, f64), v: &(f64, f64)) -> (f64, f64) {
    (a.0.sin() * a.1, a.0.cos() * a.1 * v.0 + a.0.sin() * v.1)
}
fn good_vjp(a: &(f64, f64), w: &f64) -> (f64, (f64, f64)) {
    (a.0.sin() * a.1, (a.0.cos() * a.1 * w, a.0.sin() * w))
}

#[test]
fn right_companions_pass() {
    assert_eq!(failure(good_jvp, good_vjp), None);
}

#[test]
fn a_wrong_jvp_names_the_point_direction_and_component() {
    let bad = |a: &(f64, f64), v: &(f64, f64)| {
        let (y, d) = good_jvp(a, v);
        (y, d * (1.0 + 1e-5))
    };
    let msg = failure(bad, good_vjp).expect("a JVP wrong by 1e-5 fails");
    println!("{msg}");
    // Every point fails; the message gives the worst, past its tolerance
    // by the most.
    assert!(
        msg.contains("derivative check of `sin_times` failed at 32 of 32 points"),
        "{msg}"
    );
    assert!(msg.contains("the worst is point "), "{msg}");
    assert!(msg.contains("finite differences"), "{msg}");
    assert!(msg.contains("worst component: `sin_times`: JVP"), "{msg}");
    assert!(
        msg.contains("point: x = ") && msg.contains(", y = "),
        "{msg}"
    );
    assert!(msg.contains("direction: x = "), "{msg}");
    assert!(msg.contains("ADRIFT_CHECK_SEED="), "{msg}");
}

#[test]
fn a_wrong_vjp_names_the_cotangent_that_is_off() {
    let bad = |a: &(f64, f64), w: &f64| {
        let (y, (bx, by)) = good_vjp(a, w);
        (y, (bx, 1.5 * by))
    };
    let msg = failure(good_jvp, bad).expect("a wrong cotangent fails");
    println!("{msg}");
    assert!(msg.contains("dot-product identity"), "{msg}");
    assert!(msg.contains("the cotangent of `y`"), "{msg}");
}

#[test]
fn a_primal_off_in_its_last_bit_is_named() {
    let bad = |a: &(f64, f64), v: &(f64, f64)| {
        let (y, d) = good_jvp(a, v);
        (f64::from_bits(y.to_bits() ^ 1), d)
    };
    let msg = failure(bad, good_vjp).expect("a primal one bit off fails");
    assert!(msg.contains("JVP's primal"), "{msg}");
}

#[test]
fn a_range_outside_the_domain_is_reported_as_such() {
    let r = catch_unwind(|| {
        let mut p = Property::new("ln", 16);
        while p.next_case() {
            let x: f64 = p.uniform("x", -1.0..1.0, true);
            p.gradient(
                (x,),
                |a: &(f64,)| a.0.ln(),
                |a: &(f64,), v: &(f64,)| (a.0.ln(), v.0 / a.0),
                |a: &(f64,), w: &f64| (a.0.ln(), (w / a.0,)),
            );
        }
    });
    let msg = r.unwrap_err().downcast_ref::<String>().cloned().unwrap();
    assert!(msg.contains("outside the function's domain"), "{msg}");
}

#[test]
fn a_check_that_never_compares_fails() {
    // |x − ½| at points where every stencil straddles the kink (the
    // direction is scaled to x ≈ ½): finite differences are skipped
    // everywhere, so the check saw nothing.
    let r = catch_unwind(|| {
        let mut p = Property::new("abs", 16);
        while p.next_case() {
            let x: f64 = p.uniform("x", 0.5 - 1e-7..0.5 + 1e-7, true);
            p.gradient(
                (x,),
                |a: &(f64,)| (a.0 - 0.5).abs(),
                |a: &(f64,), v: &(f64,)| ((a.0 - 0.5).abs(), (a.0 - 0.5).signum() * v.0),
                |a: &(f64,), w: &f64| ((a.0 - 0.5).abs(), ((a.0 - 0.5).signum() * w,)),
            );
        }
    });
    let msg = r.unwrap_err().downcast_ref::<String>().cloned().unwrap();
    assert!(msg.contains("compared at only 0 of 16 points"), "{msg}");
}

#[test]
fn an_argument_without_a_value_or_ranges_is_named() {
    #[derive(Clone, Copy, Tangent)]
    struct Half {
        #[tangent(range = 0.0..1.0)]
        a: f64,
        b: f64,
    }
    let r = catch_unwind(|| {
        let mut p = Property::new("g", 4);
        p.next_case();
        let _: Half = p.declared("h", true);
    });
    let msg = r.unwrap_err().downcast_ref::<String>().cloned().unwrap();
    assert!(msg.contains("`h.b` declares no range"), "{msg}");
}

#[test]
fn draws_keep_the_given_value_where_no_range_is_declared() {
    let mut p = Property::new("fy", 8);
    for _ in 0..8 {
        assert!(p.next_case());
        let t: Tyre = p.around(
            "tyre",
            Tyre {
                mirrored: true,
                ..NOMINAL
            },
            true,
        );
        assert!((4.0..16.0).contains(&t.b) && (0.8..1.2).contains(&t.mu));
        assert_eq!((t.e, t.mirrored), (0.2, true));
        p.gradient(
            (0.1, t),
            |a: &(f64, Tyre)| fy(a.0, 3000.0, &a.1),
            |a: &(f64, Tyre), d: &(f64, Tyre)| fy_jvp(a.0, 3000.0, &a.1, d.0, 0.0, &d.1),
            |a: &(f64, Tyre), w: &f64| {
                let (y, (da, _, dt)) = fy_vjp(a.0, 3000.0, &a.1, *w);
                (y, (da, dt))
            },
        );
    }
}

#[test]
fn a_property_left_before_its_last_point_still_gives_its_verdict() {
    // Eight points asked, two checked by a loop of its own, one of them
    // wrong: the failure is reported when the property is dropped.
    let r = catch_unwind(|| {
        let mut p = Property::new("half_done", 8);
        for k in 0..2 {
            assert!(p.next_case());
            let x: f64 = p.uniform("x", 0.5..1.5, true);
            let scale = if k == 1 { 3.0 } else { 2.0 };
            p.gradient(
                (x,),
                |a: &(f64,)| a.0 * a.0,
                |a: &(f64,), v: &(f64,)| (a.0 * a.0, scale * a.0 * v.0),
                |a: &(f64,), w: &f64| (a.0 * a.0, (2.0 * a.0 * w,)),
            );
        }
    });
    let msg = r.unwrap_err().downcast_ref::<String>().cloned().unwrap();
    assert!(msg.contains("failed at 1 of 8 points"), "{msg}");
}

/// The written tests are ordinary functions: calling one runs the whole
/// property (and would panic on a wrong derivative).
#[test]
fn the_written_tests_run() {
    fy_derivatives();
    transfer_derivatives();
    drag_derivatives();
    softplus_derivatives();
}

/// Under `order = 2` the JVP gets its own property test
/// (`load_jvp_derivatives`), over the given points and tangents in -1..1.
#[differentiable(order = 2, check(fz = 1000.0..8000.0, tyre = NOMINAL, cases = 64))]
pub fn load(fz: f64, tyre: Tyre) -> f64 {
    tyre.mu * fz * (1.0 - 0.1 * (fz / 4000.0).powi(2))
}

#[test]
fn second_order_companions_are_checked() {
    load_derivatives();
    load_jvp_derivatives();
}

#[test]
fn the_worst_failing_point_is_reported_with_the_count() {
    // Wrong only where x > 1: a few points fail, the worst (largest x) is named.
    let bad = |a: &(f64, f64), v: &(f64, f64)| {
        let (y, d) = good_jvp(a, v);
        (y, if a.0 > 1.0 { d * (1.0 + 1e-3 * a.0) } else { d })
    };
    let msg = failure(bad, good_vjp).expect("fails where x > 1");
    let failed: usize = msg
        .split("failed at ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .expect("a count");
    assert!(0 < failed && failed < 32, "{msg}");
    let x: f64 = msg
        .split("point: x = ")
        .nth(1)
        .and_then(|r| r.split(',').next())
        .and_then(|n| n.parse().ok())
        .expect("the point");
    assert!(x > 1.0, "{msg}");
}

/// A parameter far smaller than 0.1 (a sensitivity of 3e-5, whose domain
/// ends at 1e-4): its direction is stepped at its own scale, so the
/// stencils stay inside the domain and the check compares every point.
#[differentiable(check(sens = 1e-5..5e-5, x = 1.0..2.0))]
pub fn small_parameter(sens: f64, x: f64) -> f64 {
    x * (1.0 - 1e4 * sens).sqrt()
}
