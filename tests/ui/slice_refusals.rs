#![allow(unused, unreachable_code)]
use adrift::differentiable;

// A slice is an argument only: returned, it is refused.
#[differentiable]
fn ret(x: &[f64]) -> &[f64] {
    x
}

// A slice chosen by a branch.
#[differentiable]
fn chosen(a: &[f64], b: &[f64], c: bool) -> f64 {
    let s = if c { a } else { b };
    s[0]
}

// A sub-slice.
#[differentiable]
fn tail(x: &[f64]) -> f64 {
    let t = &x[1..];
    t[0]
}

// A slice bound `mut`.
#[differentiable]
fn rebound(x: &[f64]) -> f64 {
    let mut y = x;
    y[0]
}

fn main() {}
