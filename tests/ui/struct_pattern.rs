#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[derive(Clone, Copy, adrift::Tangent)]
struct P { a: f64, b: f64 }
#[differentiable]
fn f(p: P) -> f64 {
    let P { a, b } = p;
    a * b
}

fn main() {}
