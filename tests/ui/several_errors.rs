#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: f64) -> f64 {
    let y = x.clamp(0.0, 1.0);
    let z = x % 2.0;
    loop {}
}

fn main() {}
