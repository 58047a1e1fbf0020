#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: [f64; 3]) -> f64 {
    let mut s = 0.0;
    for (i, v) in x.iter().enumerate() {
        s += *v;
    }
    s
}

fn main() {}
