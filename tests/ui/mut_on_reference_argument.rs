#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(mut x: &f64) -> f64 {
    *x
}

fn main() {}
