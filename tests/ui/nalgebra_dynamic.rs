#![allow(unused)]
use adrift::differentiable;
use adrift::nalgebra::DVector;

#[differentiable]
fn f(v: DVector<f64>) -> f64 {
    0.0
}

fn main() {}
