#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: [f64; 3]) -> f64 {
    for v in x {
        if v > 1.0 {
            return v;
        }
    }
    0.0
}

fn main() {}
