#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn grip(x: f64) -> f64 {
    x.sin()
}

#[differentiable]
fn f(x: f64) -> f64 {
    // `v` would be `grip(x)` with no derivative: refused.
    match grip(x) {
        v if v > 0.0 => v,
        _ => 0.0,
    }
}

fn main() {}
