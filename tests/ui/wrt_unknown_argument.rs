#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable(wrt(y))]
fn f(x: f64) -> f64 {
    x
}

fn main() {}
