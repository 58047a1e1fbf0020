//! The reverse sweep's cost by how a loop's trip count is known: a literal
//! bound (fixed-size tape), a local bound to a literal (also fixed-size),
//! a run-time count (a `Vec` tape allocated once), and a `break` out of a
//! longer literal loop (a fixed-size tape, partly used).

// Index loops are the form under test.
#![allow(clippy::needless_range_loop, clippy::explicit_counter_loop)]

use adrift::differentiable;

#[differentiable]
pub fn literal(x: [f64; 4], k: f64) -> f64 {
    let mut s = 0.0;
    let mut y = x;
    for _ in 0..20 {
        for j in 0..4 {
            y[j] = (k * y[j]).sin() + 0.1 * s;
        }
        s = 0.9 * s + y[0] * y[3];
    }
    s
}

#[differentiable]
pub fn local_bound(x: [f64; 4], k: f64) -> f64 {
    let n = 20;
    let mut s = 0.0;
    let mut y = x;
    for _ in 0..n {
        for j in 0..4 {
            y[j] = (k * y[j]).sin() + 0.1 * s;
        }
        s = 0.9 * s + y[0] * y[3];
    }
    s
}

#[differentiable]
pub fn runtime(x: [f64; 4], k: f64, n: usize) -> f64 {
    let mut s = 0.0;
    let mut y = x;
    for _ in 0..n {
        for j in 0..4 {
            y[j] = (k * y[j]).sin() + 0.1 * s;
        }
        s = 0.9 * s + y[0] * y[3];
    }
    s
}

#[differentiable]
pub fn with_break(x: [f64; 4], k: f64) -> f64 {
    let mut s = 0.0;
    let mut y = x;
    let mut i = 0;
    for _ in 0..40 {
        if i == 20 {
            break;
        }
        for j in 0..4 {
            y[j] = (k * y[j]).sin() + 0.1 * s;
        }
        s = 0.9 * s + y[0] * y[3];
        i += 1;
    }
    s
}
