use adrift::{Tangent, differentiable};

#[derive(Clone, Copy, Tangent)]
pub struct Tyre {
    pub b: f64,
}

impl Tyre {
    #[differentiable]
    pub fn peak(&self) -> Option<f64> {
        Some(self.b)
    }
}

#[differentiable]
pub fn best(t: Tyre) -> Option<Tyre> {
    Some(t)
}

#[differentiable]
pub fn with_default(x: Option<f64>) -> f64 {
    x.unwrap_or(1.0)
}

#[differentiable(order = 2)]
pub fn twice(x: f64) -> Option<f64> {
    Some(x * x)
}

fn main() {}
