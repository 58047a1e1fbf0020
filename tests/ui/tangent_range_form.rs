use adrift::Tangent;

#[derive(Clone, Copy, Tangent)]
pub struct Tyre {
    #[tangent(range = 4.0)]
    pub b: f64,
    #[tangent(min = 1.0)]
    pub c: f64,
}

fn main() {}
