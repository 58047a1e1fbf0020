#![allow(unused, unreachable_code)]
use adrift::differentiable;

fn apply(g: impl Fn(f64) -> f64, x: f64) -> f64 {
    g(x)
}

#[differentiable]
fn f(x: f64) -> f64 {
    let g = |v: f64| v * 2.0;
    apply(g, x)
}

fn main() {}
