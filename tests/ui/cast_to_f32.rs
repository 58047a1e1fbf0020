#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: f64) -> f64 {
    let n = x as f32;
    x
}

fn main() {}
