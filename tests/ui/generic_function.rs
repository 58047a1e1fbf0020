#![allow(unused, unreachable_code)]
use adrift::differentiable;

// Type parameters are supported (bounded by `Tangent` in the companions);
// lifetime parameters and `where` clauses are not.
#[differentiable]
fn f<'a>(x: &'a f64) -> f64 {
    *x
}

#[differentiable]
fn g<T>(t: &T, x: f64) -> f64
where
    T: Copy,
{
    x
}

fn main() {}
