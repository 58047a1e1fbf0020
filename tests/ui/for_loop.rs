#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: [f64; 3]) -> f64 {
    let s = 0.0;
    for v in x {}
    s
}

fn main() {}
