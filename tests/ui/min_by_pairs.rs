#![allow(unused, unreachable_code)]
use adrift::differentiable;

// The nearest point's index by `min_by` over `(index, distance)` pairs.
#[differentiable]
fn nearest(path: [[f64; 2]; 4], p: [f64; 2]) -> f64 {
    let (i, d) = path
        .iter()
        .enumerate()
        .map(|(i, q)| (i, (q[0] - p[0]).hypot(q[1] - p[1])))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    d
}

fn main() {}
