//! `max_by` / `min_by` ends of iterator chains: the derivative is that of
//! the element chosen, and the choice among equals is std's (the last
//! maximum, the first minimum), so the primal is the user's bit for bit.

use adrift::differentiable;

/// The peak lateral force over a slip sweep.
#[differentiable(check(slips = -0.3..0.3, stiffness = 5.0..15.0))]
pub fn peak_force(slips: [f64; 6], stiffness: f64) -> f64 {
    let f = slips
        .iter()
        .map(|s| (stiffness * s).atan() * 4000.0)
        .max_by(|a, b| a.partial_cmp(b).unwrap())
        .unwrap();
    // The way it is written over the items by reference: `.copied()` of
    // the `Option<&f64>`, or a deref.
    let s = slips.iter().max_by(|a, b| a.total_cmp(b)).copied().unwrap();
    let t = *slips.iter().min_by(|a, b| a.total_cmp(b)).unwrap();
    f + s * t
}

/// The smallest clearance, and the largest by `total_cmp` written the other
/// way round (`b` against `a`: a minimum).
#[differentiable(check(h = 0.05..0.3, roll = -0.1..0.1))]
pub fn clearances(h: [f64; 4], roll: f64) -> [f64; 3] {
    let lo = h
        .iter()
        .copied()
        .map(|x| x - 0.7 * roll)
        .min_by(|a, b| a.total_cmp(b))
        .expect("four wheels");
    let hi = h.iter().copied().max_by(|a, b| b.total_cmp(a)).unwrap();
    let any = h
        .iter()
        .filter(|&&x| x > 10.0)
        .copied()
        .max_by(f64::total_cmp)
        .unwrap_or(roll * roll);
    [lo, hi, any]
}

#[test]
fn ties_pick_the_element_std_picks() {
    // Equal maxima: `max_by` returns the last, `min_by` the first, and so
    // the derivative flows to that element only.
    let x = [1.0, 3.0, 3.0, 2.0];
    let (_, (bar,)) = last_max_vjp(x, 1.0);
    assert_eq!(bar, [0.0, 0.0, 1.0, 0.0]);
    let (_, (bar,)) = first_min_vjp([2.0, 1.0, 1.0, 5.0], 1.0);
    assert_eq!(bar, [0.0, 1.0, 0.0, 0.0]);
    assert_eq!(last_max(x), 3.0);
}

#[differentiable]
pub fn last_max(x: [f64; 4]) -> f64 {
    x.iter().copied().max_by(|a, b| a.total_cmp(b)).unwrap()
}

#[differentiable]
pub fn first_min(x: [f64; 4]) -> f64 {
    x.iter().copied().min_by(|a, b| a.total_cmp(b)).unwrap()
}

#[test]
#[should_panic(expected = "empty iterator")]
fn an_empty_max_panics_as_the_primal_does() {
    empty_max_jvp([1.0, 2.0], [1.0, 0.0]);
}

#[differentiable]
pub fn empty_max(x: [f64; 2]) -> f64 {
    x.iter()
        .copied()
        .filter(|&v| v > 5.0)
        .max_by(f64::total_cmp)
        .unwrap()
}

/// A sum of nothing, or of negative zeros, is `-0.0` as std's is: the
/// heading of a braking car going straight is π, not −π.
#[differentiable]
pub fn force_heading(alpha: [f64; 4], fx: [f64; 4], c_alpha: f64) -> f64 {
    let fy: f64 = alpha.iter().map(|a| -c_alpha * a).sum();
    let fx_total: f64 = fx.iter().sum();
    fy.atan2(fx_total)
}

#[differentiable]
pub fn saturated_sum(forces: [f64; 4], limit: f64) -> f64 {
    forces
        .iter()
        .filter(|f| f.abs() > limit)
        .map(|f| f.abs() - limit)
        .sum()
}

#[test]
fn sums_keep_the_sign_of_zero() {
    let fx = [-3000.0, -3000.0, -2000.0, -2000.0];
    let plain = force_heading([0.0; 4], fx, 80_000.0);
    let (y, _) = force_heading_jvp([0.0; 4], fx, 80_000.0, [0.0; 4], [0.0; 4], 0.0);
    let (z, _) = force_heading_vjp([0.0; 4], fx, 80_000.0, 1.0);
    assert_eq!(plain.to_bits(), y.to_bits());
    assert_eq!(plain.to_bits(), z.to_bits());
    let f = [36.9, 390.3, 1563.4, 193.3];
    let plain = saturated_sum(f, 1845.9);
    assert_eq!(plain.to_bits(), (-0.0f64).to_bits());
    assert_eq!(
        saturated_sum_jvp(f, 1845.9, [0.0; 4], 0.0).0.to_bits(),
        plain.to_bits()
    );
    assert_eq!(
        saturated_sum_vjp(f, 1845.9, 1.0).0.to_bits(),
        plain.to_bits()
    );
}

/// Loops over a `const` table and over an array literal.
const SPEEDS: [f64; 3] = [10.0, 20.0, 30.0];

#[differentiable(check(cd = 0.2..0.5, k = 0.5..2.0))]
pub fn drag_over_speeds(cd: f64, k: f64) -> f64 {
    let mut s = 0.0;
    for v in SPEEDS {
        s += cd * v * v;
    }
    for w in [0.5, 1.5] {
        s += k * w;
    }
    s
}
