#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: &mut f64) -> f64 {
    2.0
}

fn main() {}
