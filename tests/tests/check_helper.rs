//! The checks themselves can fail: `adrift::check::gradient` rejects a wrong
//! JVP, a wrong VJP and a wrong primal, skips finite differences only where
//! the stencil straddles a kink, and on the smooth composites it compares
//! against finite differences almost everywhere.

use adrift::check::{self, CheckError};
use adrift_tests::{direction, random_like};
use adrift_vehicle::single_track::{self, Vehicle};

fn f(x: &[f64; 2]) -> f64 {
    x[0].sin() * x[1].exp()
}

fn good_jvp(x: &[f64; 2], v: &[f64; 2]) -> (f64, f64) {
    (f(x), x[0].cos() * x[1].exp() * v[0] + f(x) * v[1])
}

fn good_vjp(x: &[f64; 2], w: &f64) -> (f64, [f64; 2]) {
    (f(x), [x[0].cos() * x[1].exp() * w, f(x) * w])
}

#[test]
fn correct_derivatives_pass() {
    check::gradient(f, good_jvp, good_vjp, &[0.3, -0.2], &[1.0, 0.5], &1.0).assert_ok();
}

#[test]
fn a_jvp_wrong_by_a_part_in_a_million_fails() {
    let bad = |x: &[f64; 2], v: &[f64; 2]| {
        let (y, d) = good_jvp(x, v);
        (y, d * (1.0 + 1e-6))
    };
    let r = check::gradient(f, bad, good_vjp, &[0.3, -0.2], &[1.0, 0.5], &1.0);
    assert!(
        matches!(r.result(), Err(CheckError::FiniteDifference { .. })),
        "{r:#?}"
    );
}

#[test]
fn a_vjp_that_is_not_the_transpose_fails() {
    let bad = |x: &[f64; 2], w: &f64| {
        let (y, mut g) = good_vjp(x, w);
        g.swap(0, 1);
        (y, g)
    };
    let r = check::gradient(f, good_jvp, bad, &[0.3, -0.2], &[1.0, 0.5], &1.0);
    assert!(
        matches!(r.result(), Err(CheckError::DotProduct { .. })),
        "{r:#?}"
    );
}

#[test]
fn a_primal_that_differs_in_its_last_bit_fails() {
    let bad = |x: &[f64; 2], v: &[f64; 2]| {
        let (y, d) = good_jvp(x, v);
        (f64::from_bits(y.to_bits() + 1), d)
    };
    let r = check::gradient(f, bad, good_vjp, &[0.3, -0.2], &[1.0, 0.5], &1.0);
    assert_eq!(r.result(), Err(CheckError::Primal));
}

#[test]
fn a_kink_inside_the_stencil_is_not_compared() {
    let abs = |x: &f64| x.abs();
    let jvp = |x: &f64, v: &f64| (x.abs(), x.signum() * v);
    let vjp = |x: &f64, w: &f64| (x.abs(), x.signum() * w);
    let r = check::gradient(abs, jvp, vjp, &1e-4, &1.0, &1.0);
    assert!(!r.fd_smooth);
    r.assert_ok();
    let r = check::gradient(abs, jvp, vjp, &0.5, &1.0, &1.0);
    assert!(r.fd_smooth);
}

/// On the smooth right-hand side, the finite-difference comparison runs at
/// (nearly) every random point: the skip is not a loophole.
#[test]
fn smooth_functions_are_compared_almost_everywhere() {
    type S = ([f64; 2], f64, Vehicle);
    let car = Vehicle::sedan();
    let mut compared = 0;
    for seed in 0..500u64 {
        let mut u = adrift_tests::uniform_stream(seed);
        let s: S = ([2.0 * u(), 0.5 * u()], 0.1 * u(), car);
        let r = check::gradient(
            |s: &S| single_track::rhs(s.0, s.1, &s.2),
            |s: &S, d: &S| single_track::rhs_jvp(s.0, s.1, &s.2, d.0, d.1, &d.2),
            |s: &S, w: &[f64; 2]| single_track::rhs_vjp(s.0, s.1, &s.2, *w),
            &s,
            &direction(&s, seed),
            &random_like(&[0.0; 2], seed),
        );
        r.assert_ok();
        compared += usize::from(r.fd_smooth);
    }
    assert!(
        compared >= 495,
        "finite differences compared at only {compared} of 500 points"
    );
}

#[test]
fn a_kink_exactly_at_the_point_is_not_compared() {
    // Symmetric stencils agree with each other here (both give the mean
    // slope); the second difference shows the kink.
    let f = |x: &f64| x.max(0.5);
    let jvp = |x: &f64, v: &f64| (x.max(0.5), if *x >= 0.5 { *v } else { 0.0 });
    let vjp = |x: &f64, w: &f64| (x.max(0.5), if *x >= 0.5 { *w } else { 0.0 });
    let r = check::gradient(f, jvp, vjp, &0.5, &1.0, &1.0);
    assert!(!r.fd_smooth, "{r:#?}");
    r.assert_ok();
}

/// A stiff tyre curve is smooth but strongly curved: its higher derivatives
/// make the finite-difference stencils' differences large at the base step.
/// The checks still compare it everywhere (the differences shrink like a
/// smooth function's), so a JVP and VJP wrong by 1 % fail at every point
/// (found by a newcomer review: it used to be marked not smooth and pass).
#[test]
fn a_stiff_tyre_curve_is_compared_and_a_one_percent_error_fails() {
    use adrift_vehicle::tyre::{self, Tyre};
    let t = Tyre {
        b: 12.0,
        c: 1.9,
        e: 0.97,
        mu: 1.0,
    };
    let fz = 4000.0;
    let f = |a: &f64| tyre::pacejka(*a, fz, &t);
    let jvp = |a: &f64, v: &f64| {
        let (y, d) = tyre::pacejka_jvp(*a, fz, &t, *v, 0.0, &Tyre::ZERO);
        (y, d)
    };
    let vjp = |a: &f64, w: &f64| {
        let (y, (b, _, _)) = tyre::pacejka_vjp(*a, fz, &t, *w);
        (y, b)
    };
    let wrong_jvp = |a: &f64, v: &f64| {
        let (y, d) = jvp(a, v);
        (y, 1.01 * d)
    };
    let wrong_vjp = |a: &f64, w: &f64| {
        let (y, b) = vjp(a, w);
        (y, 1.01 * b)
    };
    for k in -30..=30 {
        let a = 0.01 * f64::from(k) + 0.0013;
        let good = check::gradient(f, jvp, vjp, &a, &1.0, &1.0);
        good.assert_ok();
        assert!(good.fd_smooth, "α = {a}: {good:#?}");
        let bad = check::gradient(f, wrong_jvp, wrong_vjp, &a, &1.0, &1.0);
        assert!(
            matches!(bad.result(), Err(CheckError::FiniteDifference { .. })),
            "α = {a}: a 1 % error passed: {bad:#?}"
        );
    }
}

/// A kink inside the widest stencil only (the smaller ones are smooth): the
/// differences do not shrink like a smooth function's, so the point is not
/// compared (the right JVP passes) — found when the scaling test first
/// accepted any fast shrinkage.
#[test]
fn a_kink_in_the_widest_stencil_only_is_not_compared() {
    let f = |x: &f64| (x - 0.0008).abs();
    let jvp = |x: &f64, v: &f64| (f(x), if *x > 0.0008 { *v } else { -*v });
    let vjp = |x: &f64, w: &f64| (f(x), if *x > 0.0008 { *w } else { -*w });
    let r = check::gradient(f, jvp, vjp, &0.0, &1.0, &1.0);
    assert!(!r.fd_smooth, "{r:#?}");
    r.assert_ok();
}
