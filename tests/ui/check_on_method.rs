use adrift::{Tangent, differentiable};

#[derive(Clone, Copy, Tangent)]
pub struct Tyre {
    pub b: f64,
}

impl Tyre {
    #[differentiable(check(x = -1.0..1.0))]
    pub fn fy(&self, x: f64) -> f64 {
        self.b * x
    }
}

fn main() {}
