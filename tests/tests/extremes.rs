//! `max_by` / `min_by` ends of iterator chains: the derivative is that of
//! the element chosen, and the choice among equals is std's (the last
//! maximum, the first minimum), so the primal is the user's bit for bit.

use adrift::differentiable;

/// The peak lateral force over a slip sweep.
#[differentiable(check(slips = -0.3..0.3, stiffness = 5.0..15.0))]
pub fn peak_force(slips: [f64; 6], stiffness: f64) -> f64 {
    slips
        .iter()
        .map(|s| (stiffness * s).atan() * 4000.0)
        .max_by(|a, b| a.partial_cmp(b).unwrap())
        .unwrap()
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
