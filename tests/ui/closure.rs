#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: f64) -> f64 {
    let g = |y: f64| y * 2.0;
    g(x)
}

fn main() {}
