#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: f32) -> f64 {
    1.0
}

fn main() {}
