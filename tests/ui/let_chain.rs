#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: f64, n: usize) -> f64 {
    if let 0 = n && x > 1.0 {
        x
    } else {
        -x
    }
}

fn main() {}
