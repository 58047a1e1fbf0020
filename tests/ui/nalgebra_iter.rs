#![allow(unused)]
use adrift::differentiable;
use adrift::nalgebra::Vector3;

#[differentiable]
fn sum(v: Vector3<f64>) -> f64 {
    v.iter().map(|x| x * x).sum()
}

#[differentiable]
fn looped(v: Vector3<f64>) -> f64 {
    let mut s = 0.0;
    for x in v.iter() {
        s += x;
    }
    s
}

fn main() {}
