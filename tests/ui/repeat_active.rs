#![allow(unused)]
use adrift::differentiable;

#[differentiable]
fn f(x: f64) -> [f64; 3] {
    [x; 3]
}

fn main() {}
