#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable(fast = true)]
fn f(x: f64) -> f64 {
    x
}

fn main() {}
