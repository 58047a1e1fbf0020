#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: f64) -> f64 {
    let mut y = x;
    let z = x.clamp(0.0, 1.0);
    if x > 0.0 { y } else { z }
}

fn main() {}
