#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: [f64; 3]) -> f64 {
    let mut s = 0.0;
    for p in x.iter().enumerate() {
        s += 1.0;
    }
    s
}

fn main() {}
