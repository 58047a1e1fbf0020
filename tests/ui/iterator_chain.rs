#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: [f64; 3]) -> f64 {
    x.iter().scan(0.0, |s, v| Some(*s + v)).sum::<f64>()
}

fn main() {}
