use adrift::differentiable;

// A name that is not an argument, a range for an integer, and an integer
// given no value.
#[differentiable(check(x = -1.0..1.0, y = 0.0..1.0, n = 1..4))]
pub fn f(x: f64, n: usize, m: usize) -> f64 {
    x * (n + m) as f64
}

fn main() {}
