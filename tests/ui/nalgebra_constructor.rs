#![allow(unused)]
use adrift::differentiable;
use adrift::nalgebra::Vector3;

#[differentiable]
fn f(x: f64) -> f64 {
    let v = Vector3::from_element(x);
    v.x
}

fn main() {}
