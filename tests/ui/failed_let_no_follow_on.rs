#![allow(unused, unreachable_code)]
use adrift::differentiable;

// One error, at the `let`: none at the assignment below it.
#[differentiable]
fn f(x: f64) -> f64 {
    let mut w = x.next_up();
    w *= 0.9;
    w
}

fn main() {}
