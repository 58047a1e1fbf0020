#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: [f64; 3]) -> f64 {
    x.iter().copied().sum::<f64>()
}

fn main() {}
