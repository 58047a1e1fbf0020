use adrift::differentiable;

// A range for a bool, component ranges, and no points.
#[differentiable(check(x = (0.3..0.7, 1.0..2.0), on = 0.0..1.0))]
pub fn f(x: (f64, f64), on: bool) -> f64 {
    if on { x.0 } else { x.1 }
}

#[differentiable(check(y = 0.0..1.0, cases = 0))]
pub fn g(y: f64) -> f64 {
    y
}

pub fn sq_fwd(x: f64, dx: f64) -> (f64, f64) {
    (x * x, 2.0 * x * dx)
}
pub fn sq_rev(x: f64, b: f64) -> (f64, (f64,)) {
    (x * x, (2.0 * x * b,))
}

#[differentiable(order = 2, custom(jvp = sq_fwd, vjp = sq_rev))]
pub fn sq(x: f64) -> f64 {
    x * x
}

// `min_len` on a function without slices.
#[differentiable(check(x = -1.0..1.0, min_len = 2))]
fn no_slices(x: f64) -> f64 {
    x * x
}

fn main() {}
