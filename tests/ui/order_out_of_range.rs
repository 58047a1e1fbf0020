#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable(order = 3)]
fn f(x: f64) -> f64 {
    x
}

fn main() {}
