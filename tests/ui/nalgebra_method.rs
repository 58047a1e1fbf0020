#![allow(unused)]
use adrift::differentiable;
use adrift::nalgebra::Vector3;

#[differentiable]
fn f(v: Vector3<f64>) -> f64 {
    v.amax()
}

fn main() {}
