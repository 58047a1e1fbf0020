#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: f64) -> f64 {
    let y: f64;
    x
}

fn main() {}
