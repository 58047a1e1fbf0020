#![allow(unused, unreachable_code)]
use adrift::differentiable;

fn peak(x: f64) -> Option<f64> {
    if x > 0.0 { Some(x * x) } else { None }
}

#[differentiable]
fn f(x: f64) -> f64 {
    // The payload would be held constant: refused.
    match peak(x) {
        Some(v) => v,
        None => 0.0,
    }
}

fn main() {}
