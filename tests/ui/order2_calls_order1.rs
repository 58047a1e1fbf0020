#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn inner(x: f64, k: f64) -> f64 {
    x.sin() * k
}

#[differentiable(order = 2)]
fn outer(x: f64) -> f64 {
    inner(x, 2.0) * x
}

#[differentiable(order = 2)]
fn with_while(x: f64) -> f64 {
    let mut y = x;
    let mut i = 0;
    while i < 3 {
        y = y.sin();
        i += 1;
    }
    y
}

fn main() {}
