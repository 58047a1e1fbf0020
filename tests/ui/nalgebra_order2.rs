#![allow(unused)]
use adrift::differentiable;
use adrift::nalgebra::Vector3;

#[differentiable(order = 2)]
fn f(v: Vector3<f64>) -> f64 {
    v.dot(&v) * 2.0
}

fn main() {}
