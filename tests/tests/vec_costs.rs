//! The reverse sweep of a `Vec` built in a loop moves the `Vec`'s
//! cotangent from iteration to iteration: pinned by allocation counts
//! (a copy per iteration would be one allocation per element, and a time
//! quadratic in the length).

// Written as engineers write them: index loops.
#![allow(clippy::needless_range_loop)]

use adrift::differentiable;
use adrift_tests::alloc::{Counting, measure};

#[global_allocator]
static ALLOC: Counting = Counting;

/// A conditional push: the branch's arms hand the `Vec` on.
#[differentiable]
fn positive(xs: &[f64]) -> Vec<f64> {
    let mut v = Vec::new();
    for i in 0..xs.len() {
        if xs[i] > 0.0 {
            v.push(2.0 * xs[i]);
        }
    }
    v
}

/// A `Vec` filled by index and read back in a second loop.
#[differentiable]
fn lagged(u: &[f64], k: f64) -> f64 {
    let mut y = vec![0.0; u.len()];
    for i in 1..u.len() {
        y[i] = y[i - 1] + k * (u[i] - y[i - 1]);
    }
    let mut s = 0.0;
    for v in &y {
        s += v * v;
    }
    s
}

fn signal(n: usize) -> Vec<f64> {
    (0..n).map(|i| (i as f64 * 0.37).sin()).collect()
}

#[test]
fn a_conditional_push_reverses_in_a_few_allocations() {
    for n in [1_000, 10_000] {
        let x = signal(n);
        let (y, pb) = positive_pullback(&x);
        assert_eq!(y, positive(&x));
        let bar = vec![1.0; y.len()];
        let ((bx,), usage) = measure(move || pb(bar));
        assert_eq!(bx.len(), n);
        assert!(
            usage.allocations <= 4,
            "{n}: {} allocations",
            usage.allocations
        );
    }
}

#[test]
fn a_vec_filled_by_index_reverses_in_a_few_allocations() {
    for n in [1_000, 10_000] {
        let x = signal(n);
        let (s, pb) = lagged_pullback(&x, 0.3);
        assert_eq!(s, lagged(&x, 0.3));
        let ((bx, _), usage) = measure(move || pb(1.0));
        assert_eq!(bx.len(), n);
        assert!(
            usage.allocations <= 4,
            "{n}: {} allocations",
            usage.allocations
        );
    }
}
