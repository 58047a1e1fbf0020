#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: f64) -> f64 {
    x.clamp(0.0, 1.0)
}

fn main() {}
