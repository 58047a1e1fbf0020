use adrift::differentiable;

#[differentiable]
pub trait TyreModel {
    fn fy(&self, alpha: f64) -> f64;
    fn nominal() -> f64;
}

fn main() {}
