#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: [f64; 3]) -> f64 {
    let [a, ..] = x;
    a
}

fn main() {}
