#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(mut x: [f64; 3]) -> f64 {
    for v in x.iter_mut() {
        if *v < 0.0 {
            continue;
        }
        *v *= 2.0;
    }
    x[0] + x[1] + x[2]
}

fn main() {}
