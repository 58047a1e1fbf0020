#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: f64, n: usize) -> f64 {
    let mut k = n;
    while let 1..=9 = k {
        k -= 1;
    }
    x
}

fn main() {}
