#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: f64) -> f64 {
    let y = if x > 0.0 { return x; } else { x * 2.0 };
    y
}

fn main() {}
