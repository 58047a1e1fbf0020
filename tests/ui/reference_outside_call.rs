#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: f64) -> f64 {
    let r = *(&x) * 2.0;
    x
}

fn main() {}
