#[adrift::differentiable]
mod tyre;

#[adrift::differentiable(check(x = -1.0..1.0))]
mod other {
    pub fn f(x: f64) -> f64 {
        x
    }
}

fn main() {}
