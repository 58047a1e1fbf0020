#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: [f64; 3]) -> f64 {
    let m = x.first();
    x[0]
}

fn main() {}
