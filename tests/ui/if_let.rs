#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: f64, n: usize) -> f64 {
    if let 0 = n {
        x
    } else {
        -x
    }
}

fn main() {}
