#![allow(unused, unreachable_code)]
use adrift::{differentiable, Tangent};

#[derive(Clone, Copy, Tangent)]
pub struct Tyre {
    pub b: f64,
}

impl Tyre {
    #[differentiable]
    pub fn fy(&self, a: f64) -> f64 {
        (self.b * a).sin()
    }
}

#[differentiable(order = 2)]
fn outer(t: &Tyre, a: f64) -> f64 {
    t.fy(a) * a
}

fn main() {}
