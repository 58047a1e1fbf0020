#![allow(unused, unreachable_code)]
use adrift::{differentiable, Tangent};

#[derive(Clone, Copy, Tangent)]
struct S {
    a: f64,
}
impl S {
    #[differentiable]
    fn f(&mut self, x: f64) -> f64 {
        x
    }
}

trait Force {
    fn force(&self, x: f64) -> f64;
}

#[differentiable]
impl Force for S {
    fn force(&self, x: f64) -> f64 {
        self.a * x
    }
}

fn main() {}
