#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: f64) -> f64 {
    let mut y = x;
    y += 1.0;
    y
}

fn main() {}
