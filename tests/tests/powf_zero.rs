//! `x.powf(n)` with an active exponent at the singular points of the rule
//! (rules.rs, `powf`): a zero base with n > 1, n = 1, 0 < n < 1, n = 0 and
//! n < 0, in forward and reverse mode and at second order.
//!
//! At `x = 0` the exponent's partial `y·ln x` is `0·(−∞)`; it is 0 where
//! `y = 0` (n > 0: the limit from x > 0, and exactly 0 along x = 0). A
//! partial that is infinite or NaN there contributes exactly 0 for a zero
//! tangent (or cotangent), so an unperturbed exponent cannot poison a
//! sensitivity. A lifted wheel, `(fz.max(0.0) / fz0).powf(p)` at fz < 0,
//! had NaN sensitivities in every direction before.

use adrift::{check, differentiable};
use adrift_tests::direction;

#[differentiable(order = 2)]
pub fn power(x: f64, n: f64) -> f64 {
    x.powf(n)
}

/// The load-sensitivity form of a tyre model: a wheel off the ground
/// (fz < 0) has no load, and its load ratio is raised to an active power.
#[differentiable(order = 2)]
pub fn lifted_wheel(fz: f64, fz0: f64, p: f64) -> f64 {
    (fz.max(0.0) / fz0).powf(p)
}

/// A zero numerator under an infinite cotangent: `√(a / b)` at a = 0 is
/// 0 for every b (∂/∂b exactly 0), and infinitely steep in a.
#[differentiable(order = 2)]
pub fn root_of_ratio(a: f64, b: f64) -> f64 {
    (a / b).sqrt()
}

/// A constant exponent below 1: `∂x = ∞` at 0, so only a zero tangent is safe.
#[differentiable]
pub fn root(x: f64) -> f64 {
    f64::powf(x, 0.5)
}

const POSITIVE: [f64; 6] = [0.25, 0.5, 1.0, 1.5, 2.0, 3.0];
const ALL: [f64; 9] = [-2.0, -1.5, -0.5, 0.0, 0.25, 0.5, 1.0, 1.5, 3.0];

#[test]
fn exponent_direction_at_zero_base_is_zero() {
    for n in POSITIVE {
        for zero in [0.0, -0.0] {
            let (y, dy) = power_jvp(zero, n, 0.0, 1.0);
            assert_eq!(y, 0.0, "0^{n}");
            assert_eq!(dy, 0.0, "d/dn 0^n at n = {n}");
            // Along x = 0 the function is 0 for every n > 0: the difference is 0.
            let fd =
                check::directional_fd(|p: &(f64, f64)| power(p.0, p.1), &(zero, n), &(0.0, 1.0));
            assert_eq!(fd, vec![0.0]);
        }
    }
}

#[test]
fn zero_tangent_gives_exactly_zero() {
    // Every base and exponent, the singular ones included (0^-1 = inf,
    // (-2)^0.5 = NaN): an unperturbed input contributes nothing.
    for x in [0.0, -0.0, 1e-300, 0.5, 2.0, -2.0, f64::INFINITY] {
        for n in ALL {
            assert_eq!(power_jvp(x, n, 0.0, 0.0).1, 0.0, "x = {x}, n = {n}");
            let (_, (bar_x, bar_n)) = power_vjp(x, n, 0.0);
            assert_eq!((bar_x, bar_n), (0.0, 0.0), "x = {x}, n = {n}");
        }
        assert_eq!(root_jvp(x.abs(), 0.0).1, 0.0, "x = {x}");
    }
}

#[test]
fn exponent_gradient_at_zero_base_is_zero() {
    for n in POSITIVE {
        let (y, (_, bar_n)) = power_vjp(0.0, n, 1.0);
        assert_eq!((y, bar_n), (0.0, 0.0), "n = {n}");
    }
}

/// The documented value of each partial at x = 0, in both modes: the
/// one-sided limit from x > 0, kept infinite where it is infinite.
#[test]
fn singular_points_at_zero_base() {
    let inf = f64::INFINITY;
    // (n, y, ∂y/∂x, ∂y/∂n)
    let table = [
        (3.0, 0.0, 0.0, 0.0),    // n > 1: flat
        (1.5, 0.0, 0.0, 0.0),    // n > 1
        (1.0, 0.0, 1.0, 0.0),    // n = 1: the identity
        (0.5, 0.0, inf, 0.0),    // 0 < n < 1: vertical tangent, as sqrt
        (0.0, 1.0, 0.0, -inf),   // n = 0: y = 1 (0^0); ∂n = ln x → −∞
        (-0.5, inf, -inf, -inf), // n < 0: a pole
        (-2.0, inf, -inf, -inf),
    ];
    for (n, y, dx, dn) in table {
        let (y0, (bar_x, bar_n)) = power_vjp(0.0, n, 1.0);
        assert_eq!(
            (y0, bar_x, bar_n),
            (y, dx, dn),
            "n = {n}: value, ∂x, ∂n (VJP)"
        );
        // The JVP in each unit direction gives the same numbers.
        assert_eq!(power_jvp(0.0, n, 1.0, 0.0), (y, dx), "n = {n}: ∂x (JVP)");
        assert_eq!(power_jvp(0.0, n, 0.0, 1.0), (y, dn), "n = {n}: ∂n (JVP)");
    }
}

#[test]
fn lifted_wheel_sensitivities_are_zero() {
    // (fz = ±0 is the kink of the lift-off, where ∂/∂fz is the slope of the
    // loaded side: +∞ for p < 1.)
    for fz in [-500.0, -1e-9, -1e-300] {
        for p in [0.25, 0.5, 1.0, 1.5, 2.0, 3.0] {
            let x = (fz, 4000.0, p);
            assert_eq!(lifted_wheel(fz, 4000.0, p), 0.0);
            // Each unit direction and random ones: exactly 0, not NaN.
            let mut dirs = vec![(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)];
            dirs.extend((0..8).map(|s| direction(&x, s)));
            for v in dirs {
                let (y, dy) = lifted_wheel_jvp(x.0, x.1, x.2, v.0, v.1, v.2);
                assert_eq!((y, dy), (0.0, 0.0), "fz = {fz}, p = {p}, v = {v:?}");
            }
            // Reverse mode. For p < 1 the base's cotangent is +∞ (∂y/∂base
            // is), and the division's partial in the load, −base/fz0, is
            // exactly 0 (the ratio is 0 for every fz0): 0, not 0·∞ = NaN.
            let (_, g) = lifted_wheel_vjp(x.0, x.1, x.2, 1.0);
            assert_eq!(g, (0.0, 0.0, 0.0), "fz = {fz}, p = {p}");
            if fz == -500.0 {
                // The function is 0 all around: finite differences agree.
                let r = check::gradient(
                    |x: &(f64, f64, f64)| lifted_wheel(x.0, x.1, x.2),
                    |x: &(f64, f64, f64), v: &(f64, f64, f64)| {
                        lifted_wheel_jvp(x.0, x.1, x.2, v.0, v.1, v.2)
                    },
                    |x: &(f64, f64, f64), w: &f64| lifted_wheel_vjp(x.0, x.1, x.2, *w),
                    &(-500.0, 4000.0, p),
                    &(50.0, 300.0, 0.2),
                    &1.0,
                );
                assert!(r.jvp == vec![0.0] && r.fd_smooth, "{r:#?}");
                r.assert_ok();
            }
        }
    }
}

/// Where the function is smooth (x > 0), the rule is the derivative:
/// central differences, the dot-product identity and the primal.
#[test]
fn central_differences_on_the_smooth_side() {
    for x in [1e-3, 0.05, 0.7, 2.5] {
        for n in ALL {
            check::gradient(
                |p: &(f64, f64)| power(p.0, p.1),
                |p: &(f64, f64), v: &(f64, f64)| power_jvp(p.0, p.1, v.0, v.1),
                |p: &(f64, f64), w: &f64| power_vjp(p.0, p.1, *w),
                &(x, n),
                &(0.1 * x, -0.3),
                &1.3,
            )
            .assert_ok();
        }
    }
    for (fz, p) in [(1200.0, 0.5), (4000.0, 1.0), (6500.0, 2.2)] {
        check::gradient(
            |x: &(f64, f64, f64)| lifted_wheel(x.0, x.1, x.2),
            |x: &(f64, f64, f64), v: &(f64, f64, f64)| {
                lifted_wheel_jvp(x.0, x.1, x.2, v.0, v.1, v.2)
            },
            |x: &(f64, f64, f64), w: &f64| lifted_wheel_vjp(x.0, x.1, x.2, *w),
            &(fz, 4000.0, p),
            &(150.0, -80.0, 0.1),
            &0.7,
        )
        .assert_ok();
    }
}

/// Second order at x = 0, where the Hessian's limits from x > 0 are finite
/// (n ≥ 2: H = [[n(n−1)0^(n−2), 0], [0, 0]]), and in the exponent's
/// direction for every n > 1: the HVP is finite and equals them, and
/// forward-over-forward gives the same vᵀHv.
#[test]
fn second_order_at_zero_base_is_finite() {
    let cases = [
        (2.0, (1.0, 1.0), (2.0, 0.0)),
        (2.0, (-0.5, 2.0), (-1.0, 0.0)),
        (2.5, (1.0, 1.0), (0.0, 0.0)),
        (3.0, (0.7, -1.0), (0.0, 0.0)),
        (1.5, (0.0, 1.0), (0.0, 0.0)),
        (1.2, (0.0, -2.0), (0.0, 0.0)),
    ];
    for (n, v, hv) in cases {
        let (y, h) = power_hvp(0.0, n, v.0, v.1, 1.0);
        assert_eq!((y, h), (0.0, hv), "n = {n}, v = {v:?}");
        let ((_, dy), (_, vhv)) = power_jvp_jvp(0.0, n, v.0, v.1, v.0, v.1, 0.0, 0.0);
        assert_eq!(dy, 0.0);
        assert_eq!(vhv, v.0 * hv.0 + v.1 * hv.1, "n = {n}, v = {v:?}: vᵀHv");
    }
    // At x > 0 and n = 0 (the guard of ∂x at 0⁰ must not hide it):
    // ∂²y/∂n∂x = d/dn (n x^(n−1)) = 1/x.
    assert_eq!(power_hvp(0.5, 0.0, 1.0, 0.0, 1.0).1, (0.0, 2.0));
    // Zero directions at every singular exponent: exactly 0.
    for n in ALL {
        assert_eq!(power_hvp(0.0, n, 0.0, 0.0, 1.0).1, (0.0, 0.0), "n = {n}");
    }
    // The lifted wheel is 0 near fz < 0: its Hessian is 0 in every direction.
    for p in [0.5, 1.0, 1.5, 2.0] {
        let x = (-500.0, 4000.0, p);
        for s in 0..8 {
            let v = direction(&x, s);
            let (_, h) = lifted_wheel_hvp(x.0, x.1, x.2, v.0, v.1, v.2, 1.0);
            assert_eq!(h, (0.0, 0.0, 0.0), "p = {p}, v = {v:?}");
        }
    }
}

/// The HVP against central differences of the VJP, on the smooth side.
#[test]
fn second_order_matches_differences_on_the_smooth_side() {
    for x in [0.05, 0.7, 2.5] {
        for n in ALL {
            let grad = |p: &(f64, f64)| power_vjp(p.0, p.1, 1.0).1;
            let hv =
                |p: &(f64, f64), v: &(f64, f64)| (grad(p), power_hvp(p.0, p.1, v.0, v.1, 1.0).1);
            check::gradient(grad, hv, hv, &(x, n), &(0.1 * x, -0.3), &(0.4, 1.1)).assert_ok();
        }
    }
}

#[test]
fn flat_ratio_under_an_infinite_cotangent() {
    let (y, (bar_a, bar_b)) = root_of_ratio_vjp(0.0, 2.0, 1.0);
    assert_eq!((y, bar_a, bar_b), (0.0, f64::INFINITY, 0.0));
    // A NaN cotangent still propagates: the guard is for 0·∞ only.
    let (_, (_, bar_b)) = root_of_ratio_vjp(0.0, 2.0, f64::NAN);
    assert!(bar_b.is_nan());
    // Off the singular point, the ratio's partial is the plain one, at both
    // orders.
    check::gradient(
        |p: &(f64, f64)| root_of_ratio(p.0, p.1),
        |p: &(f64, f64), v: &(f64, f64)| root_of_ratio_jvp(p.0, p.1, v.0, v.1),
        |p: &(f64, f64), w: &f64| root_of_ratio_vjp(p.0, p.1, *w),
        &(0.3, 2.0),
        &(0.05, -0.4),
        &0.9,
    )
    .assert_ok();
    // vᵀHv at (a, b) = (0.3, 2) in v = (1, 0): d²/da² √(a/b) = −(1/4) a^(-3/2) b^(-1/2).
    let ((_, _), (_, vhv)) = root_of_ratio_jvp_jvp(0.3, 2.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0);
    let exact = -0.25 * 0.3f64.powf(-1.5) / 2.0f64.sqrt();
    assert!(
        (vhv - exact).abs() < 1e-12 * exact.abs(),
        "{vhv} vs {exact}"
    );
}
