#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f<T>(x: f64) -> f64 {
    x
}

fn main() {}
