#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[derive(Clone, Copy, adrift::Tangent)]
struct P { a: f64, b: f64 }
#[differentiable]
fn f(x: f64, p: P) -> P {
    P { a: x, ..p }
}

fn main() {}
