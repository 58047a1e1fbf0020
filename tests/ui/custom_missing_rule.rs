#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable(custom(jvp = f_fwd))]
fn f(x: f64) -> f64 {
    x
}

fn main() {}
