#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: [f64; 3], k: usize) -> f64 {
    match k {
        3 => x[0],
        _ if x[k] * 2.0 > 1.0 => x[1],
        _ => x[2],
    }
}

fn main() {}
