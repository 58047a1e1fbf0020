#![allow(unused, unreachable_code)]
use adrift::{Tangent, differentiable};

#[differentiable]
pub trait Grip {
    fn fy(&self, alpha: f64) -> f64;
}

#[derive(Clone, Copy, Tangent)]
pub struct Lin {
    pub k: f64,
}

#[differentiable]
impl Grip for Lin {
    fn fy(&self, alpha: f64) -> f64 {
        self.k * alpha
    }
}

#[differentiable]
impl Lin {
    // `order = 2` on a method takes `&self`.
    #[differentiable(order = 2)]
    pub fn by_value(self, a: f64) -> f64 {
        self.k * a
    }
}

// Calls a method that is differentiated once.
#[differentiable(order = 2)]
pub fn axle<T: Grip>(t: &T, alpha: f64) -> f64 {
    t.fy(alpha) * alpha
}

fn main() {}
