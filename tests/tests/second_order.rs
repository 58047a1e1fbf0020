//! Second order (`#[differentiable(order = 2)]`): the generated `f_jvp` is
//! differentiated again. Hessian-vector products of the Pacejka force and
//! of the yaw-plane right-hand side are checked against central differences
//! of their `f_vjp`, and the Hessian's symmetry is checked.

use adrift::{Tangent, check};
use adrift_tests::{direction, random_like, strategies};
use adrift_vehicle::single_track::{self, Vehicle};
use adrift_vehicle::tyre::{self, Tyre};
use proptest::prelude::*;

fn inf(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m: f64, x| m.max(x.abs()))
}

/// `‖a − b‖∞ ≤ 1e-7·‖b‖∞ + 1e-9·scale`, the tolerance of `adrift::check`.
fn close(a: &[f64], b: &[f64], scale: f64) -> bool {
    let err = inf(&a.iter().zip(b).map(|(x, y)| x - y).collect::<Vec<_>>());
    err <= 1e-7 * inf(b) + 1e-9 * scale
}

type P = (f64, f64, Tyre);

fn pacejka_grad(p: &P) -> P {
    let (_, g) = tyre::pacejka_vjp(p.0, p.1, &p.2, 1.0);
    g
}

fn pacejka_hv(p: &P, v: &P) -> P {
    tyre::pacejka_hvp(p.0, p.1, &p.2, v.0, v.1, &v.2, 1.0).1
}

type S = ([f64; 2], f64, Vehicle);

proptest! {
    #[test]
    fn pacejka_hessian_vector_products(alpha in -0.5..0.5f64, fz in 1000.0..10000.0f64, t in strategies::tyre(), seed in any::<u64>()) {
        let p: P = (alpha, fz, t);
        let v = direction(&p, seed);
        let hv = adrift::flatten(&pacejka_hv(&p, &v));
        let fd = check::directional_fd(pacejka_grad, &p, &v);
        let scale = inf(&adrift::flatten(&pacejka_grad(&p)));
        prop_assert!(close(&hv, &fd, scale), "H·v {hv:?} vs FD of the VJP {fd:?}");
        // Symmetry: ⟨u, H v⟩ = ⟨v, H u⟩, from two different second-order
        // sweeps; to 1e-10 of the magnitude of the terms of both sums.
        let u = direction(&p, seed ^ 77);
        let (hv, hu) = (pacejka_hv(&p, &v), pacejka_hv(&p, &u));
        let (a, b) = (u.dot(&hv), v.dot(&hu));
        let terms = |x: &P, y: &P| -> f64 {
            adrift::flatten(x).iter().zip(adrift::flatten(y)).map(|(p, q)| (p * q).abs()).sum()
        };
        let mag = terms(&u, &hv) + terms(&v, &hu);
        prop_assert!((a - b).abs() <= 1e-10 * mag, "{a} vs {b}");
    }

    #[test]
    fn single_track_hessian_vector_products(
        vel in -3.0..3.0f64, r in -1.0..1.0f64, steer in -0.15..0.15f64,
        car in strategies::vehicle(), seed in any::<u64>(),
    ) {
        let s: S = ([vel, r], steer, car);
        let v = direction(&s, seed);
        let w = random_like(&[0.0; 2], seed ^ 3);
        let grad = |s: &S| single_track::rhs_vjp(s.0, s.1, &s.2, w).1;
        let hv = adrift::flatten(&single_track::rhs_hvp(s.0, s.1, &s.2, v.0, v.1, &v.2, w).1);
        let fd = check::directional_fd(grad, &s, &v);
        let scale = inf(&adrift::flatten(&grad(&s)));
        prop_assert!(close(&hv, &fd, scale), "H_w·v {hv:?} vs FD of the VJP {fd:?}");
    }
}

/// The second-order companions exist with the documented signatures.
#[test]
#[allow(clippy::type_complexity)]
fn second_order_signatures() {
    let _: fn(f64, f64, &Tyre, f64, f64, &Tyre, f64) -> (f64, (f64, f64, Tyre)) = tyre::pacejka_hvp;
    let t = Tyre {
        b: 8.0,
        c: 1.3,
        e: 0.97,
        mu: 1.0,
    };
    // Second derivative in slip by forward-over-forward: d²F/dα² at α = 0 is 0
    // (the force is odd in α).
    let ((_, _), (_, d2)) = tyre::pacejka_jvp_jvp(
        0.0,
        4000.0,
        &t,
        1.0,
        0.0,
        &Tyre::ZERO,
        1.0,
        0.0,
        &Tyre::ZERO,
        0.0,
        0.0,
        &Tyre::ZERO,
    );
    assert!(d2.abs() < 1e-6, "{d2}");
}

/// Second order through a `while` loop with an early exit: the iterations
/// the primal ran, differentiated twice.
#[adrift::differentiable(order = 2)]
pub fn damped_iteration(x: f64, k: f64) -> f64 {
    // Grows geometrically, so the exit is crossed, not crept up to (near the
    // threshold a finite difference straddles it, and the check skips it).
    let mut y = x;
    let mut i = 0;
    while i < 30 {
        y = y * (1.0 + k) + 0.1 * (y * x).sin();
        i += 1;
        if y.abs() > 5.0 {
            break;
        }
    }
    y * k
}

proptest! {
    /// The HVP is the JVP of the gradient and (the Hessian being symmetric)
    /// also its transpose: `check::gradient` compares it with finite
    /// differences of the VJP, skipping points whose stencil straddles the
    /// exit (where no finite difference is a derivative), and checks the
    /// symmetry by the dot-product identity.
    #[test]
    fn hessian_through_a_while_loop(x in 0.2..1.0f64, k in 0.2..0.9f64, seed in any::<u64>()) {
        let p = (x, k);
        let v = direction(&p, seed);
        let grad = |p: &(f64, f64)| damped_iteration_vjp(p.0, p.1, 1.0).1;
        let hv = |p: &(f64, f64), v: &(f64, f64)| (grad(p), damped_iteration_hvp(p.0, p.1, v.0, v.1, 1.0).1);
        let r = check::gradient(grad, hv, hv, &p, &v, &direction(&p, seed ^ 5));
        prop_assert!(r.result().is_ok(), "{:#?}", r);
    }
}

/// The check above compares with finite differences at most points (only
/// those whose stencil straddles the exit are skipped).
#[test]
fn the_while_loop_hessian_is_compared_almost_everywhere() {
    let grad = |p: &(f64, f64)| damped_iteration_vjp(p.0, p.1, 1.0).1;
    let hv =
        |p: &(f64, f64), v: &(f64, f64)| (grad(p), damped_iteration_hvp(p.0, p.1, v.0, v.1, 1.0).1);
    let mut compared = 0;
    for seed in 0..200u64 {
        let mut u = adrift_tests::uniform_stream(seed);
        let p = (0.6 + 0.4 * u(), 0.55 + 0.35 * u());
        let r = check::gradient(
            grad,
            hv,
            hv,
            &p,
            &direction(&p, seed),
            &direction(&p, !seed),
        );
        r.assert_ok();
        compared += usize::from(r.fd_smooth);
    }
    assert!(compared >= 180, "compared at only {compared} of 200 points");
}

/// Second order through early returns (found by a newcomer review: the
/// hidden result's zero was refused when the JVP was differentiated again).
#[adrift::differentiable(order = 2)]
pub fn early_returns(x: f64, k: f64) -> f64 {
    if x > 1.5 {
        return x * k;
    }
    let mut s = x;
    for _ in 0..10 {
        s = s * (1.0 + k) + 0.1 * (s * x).sin();
        if s > 4.0 {
            return s * s * k;
        }
    }
    s * k
}

proptest! {
    #[test]
    fn hessian_through_early_returns(x in 0.2..2.0f64, k in 0.2..0.9f64, seed in any::<u64>()) {
        let p = (x, k);
        let grad = |p: &(f64, f64)| early_returns_vjp(p.0, p.1, 1.0).1;
        let hv = |p: &(f64, f64), v: &(f64, f64)| (grad(p), early_returns_hvp(p.0, p.1, v.0, v.1, 1.0).1);
        let r = check::gradient(grad, hv, hv, &p, &direction(&p, seed), &direction(&p, seed ^ 9));
        prop_assert!(r.result().is_ok(), "{:#?}", r);
    }
}
