#![allow(unused, unreachable_code)]
use adrift::differentiable;

pub struct Tyre;

impl Tyre {
    // An associated function that names neither `self` nor `Self` looks like a
    // free function to the macro: annotate the whole `impl` block instead.
    #[differentiable]
    pub fn assoc_alone(b: f64) -> f64 {
        b * 2.0
    }
}

fn main() {}
