#![allow(unused)]
use adrift::differentiable;

#[differentiable]
fn first_slip(x: [f64; 4], t: f64) -> f64 {
    match x.iter().position(|&v| v > t) {
        Some(i) => x[i],
        None => 0.0,
    }
}

fn main() {}
