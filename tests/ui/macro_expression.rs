#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: f64) -> f64 {
    let y = format!("{x}").len() as f64;
    y
}

fn main() {}
