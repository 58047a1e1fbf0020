#![allow(unused, unreachable_code)]
use adrift::{differentiable, Tangent};

#[derive(Clone, Copy, Tangent)]
pub struct Tyre {
    pub mu: f64,
    pub c: f64,
}

// One error, at the `let`: no follow-on error at the assignment below it.
#[differentiable]
fn f(t: &Tyre) -> f64 {
    let mut w = *t;
    w.mu *= 0.9;
    w.mu * w.c
}

fn main() {}
