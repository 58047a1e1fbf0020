//! The documented one-sided choices at non-smooth points (rules.rs), in
//! both modes, and checked against one-sided finite differences where the
//! choice is a one-sided derivative.

// Some functions are only reached through their companions.
#![allow(dead_code)]

use adrift::differentiable;

#[differentiable]
fn abs(x: f64) -> f64 {
    x.abs()
}

#[differentiable]
fn signum(x: f64) -> f64 {
    x.signum()
}

#[differentiable]
fn min(a: f64, b: f64) -> f64 {
    a.min(b)
}

#[differentiable]
fn max(a: f64, b: f64) -> f64 {
    f64::max(a, b)
}

#[differentiable]
fn hypot(a: f64, b: f64) -> f64 {
    a.hypot(b)
}

/// The right-sided difference quotient at `x`.
fn right_fd(f: impl Fn(f64) -> f64, x: f64) -> f64 {
    let h = 1e-8;
    (f(x + h) - f(x)) / h
}

#[test]
fn abs_at_zero_is_the_right_derivative() {
    for zero in [0.0, -0.0] {
        assert_eq!(abs_jvp(zero, 1.0).1, 1.0);
        assert_eq!(abs_vjp(zero, 1.0).1, (1.0,));
        assert_eq!(right_fd(abs, zero), 1.0);
    }
    assert_eq!(abs_jvp(-2.0, 1.0).1, -1.0);
    assert_eq!(abs_jvp(2.0, 1.0).1, 1.0);
}

#[test]
fn signum_has_zero_derivative_also_at_zero() {
    for x in [-1.5, -0.0, 0.0, 2.0] {
        assert_eq!(signum_jvp(x, 1.0).1, 0.0);
        assert_eq!(signum_vjp(x, 1.0).1, (0.0,));
    }
    assert_eq!(right_fd(signum, 0.0), 0.0);
}

#[test]
fn min_and_max_ties_flow_to_the_receiver() {
    // A tie: the derivative flows to `a` only.
    assert_eq!(min_jvp(1.0, 1.0, 3.0, 5.0).1, 3.0);
    assert_eq!(min_vjp(1.0, 1.0, 1.0).1, (1.0, 0.0));
    assert_eq!(max_jvp(1.0, 1.0, 3.0, 5.0).1, 3.0);
    assert_eq!(max_vjp(1.0, 1.0, 1.0).1, (1.0, 0.0));
    // Away from ties, to the selected argument.
    assert_eq!(min_vjp(2.0, 1.0, 1.0).1, (0.0, 1.0));
    assert_eq!(max_vjp(2.0, 1.0, 1.0).1, (1.0, 0.0));
    // With the receiver's tangent the smaller one, the tie choice is the
    // right derivative of min along that direction.
    let d = right_fd(|t| min(1.0 + 3.0 * t, 1.0 + 5.0 * t), 0.0);
    assert!((d - 3.0).abs() < 1e-6);
    // A NaN argument is ignored by min/max, and so is its tangent.
    assert_eq!(min_jvp(f64::NAN, 1.0, 3.0, 5.0).1, 5.0);
    assert_eq!(max_vjp(1.0, f64::NAN, 1.0).1, (1.0, 0.0));
}

#[test]
fn hypot_at_the_origin_is_zero() {
    assert_eq!(hypot_jvp(0.0, 0.0, 1.0, 1.0).1, 0.0);
    assert_eq!(hypot_vjp(0.0, 0.0, 1.0).1, (0.0, 0.0));
    let (_, d) = hypot_jvp(3.0, 4.0, 1.0, 0.0);
    assert_eq!(d, 0.6);
}

/// An infinite tangent on the side `min` does not select stays out of the
/// result: the select form never multiplies it by zero.
#[test]
fn unselected_infinite_tangent_makes_no_nan() {
    assert_eq!(min_jvp(1.0, 2.0, 1.0, f64::INFINITY).1, 1.0);
}

/// A value kept only where it is finite: `a / b` used for `b ≠ 0`. At
/// `b = 0` its cotangent is zero and its partials infinite; the reverse
/// sweep gives the derivative of the arm that ran, as the forward sweep does.
#[adrift::differentiable]
pub fn guarded_ratio(a: f64, b: f64) -> f64 {
    let r = a / b;
    if b != 0.0 { r } else { a }
}

/// The distance to the nearest point of a path's segments: a repeated
/// waypoint makes a degenerate segment whose projection is 0/0, a value
/// the chosen segment does not use.
#[adrift::differentiable]
pub fn nearest_segment(path: &[[f64; 2]], p: [f64; 2]) -> f64 {
    let mut best = f64::INFINITY;
    for i in 1..path.len() {
        let (ax, ay) = (path[i - 1][0], path[i - 1][1]);
        let (dx, dy) = (path[i][0] - ax, path[i][1] - ay);
        let t = ((p[0] - ax) * dx + (p[1] - ay) * dy) / (dx * dx + dy * dy);
        let t = t.clamp(0.0, 1.0);
        let d = (ax + t * dx - p[0]).hypot(ay + t * dy - p[1]);
        if d < best {
            best = d;
        }
    }
    best
}

#[test]
fn a_value_unused_where_it_is_not_finite_leaves_the_gradient_finite() {
    let (y, (da, db)) = guarded_ratio_vjp(2.0, 0.0, 1.0);
    assert_eq!((y, da, db), (2.0, 1.0, 0.0));
    assert_eq!(guarded_ratio_jvp(2.0, 0.0, 1.0, 0.0).1, 1.0);
    // Elsewhere the quotient's derivative, unchanged.
    let (_, (da, db)) = guarded_ratio_vjp(2.0, 4.0, 1.0);
    assert_eq!((da, db), (0.25, -0.125));
    // A repeated waypoint: the nearest point is on the second segment.
    let path = [[1.0, 1.0], [1.0, 1.0], [3.0, 1.0]];
    let (d, (bp, bq)) = nearest_segment_vjp(&path, [2.0, 0.0], 1.0);
    assert_eq!(d, 1.0);
    assert_eq!(bq, [0.0, -1.0]);
    assert!(bp.iter().flatten().all(|v| v.is_finite()), "{bp:?}");
    let (_, dd) = nearest_segment_jvp(&path, [2.0, 0.0], &[[0.0; 2]; 3], [0.0, 1.0]);
    assert_eq!(dd, -1.0);
}
