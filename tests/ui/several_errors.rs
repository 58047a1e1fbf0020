#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: f64) -> f64 {
    let y = x.midpoint(1.0);
    let g = |v: f64| v * x;
    loop {}
}

fn main() {}
