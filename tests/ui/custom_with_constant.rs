#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable(custom(jvp = f_fwd, vjp = f_rev))]
fn f(x: f64, #[constant] k: f64) -> f64 {
    k * x
}

fn main() {}
