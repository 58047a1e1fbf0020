#![allow(unused, unreachable_code)]
use adrift::differentiable;

struct Vector3<T>(T, T, T);

#[differentiable]
fn nalgebra_like(v: Vector3<f64>) -> f64 {
    v.0
}

#[differentiable]
fn trait_object(f: &dyn Fn(f64) -> f64, x: f64) -> f64 {
    x
}

fn main() {}
