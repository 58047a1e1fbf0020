#![allow(unused, unreachable_code)]
use adrift::differentiable;

// A `Vec` inside a tuple result.
#[differentiable]
fn paired(x: &[f64]) -> (Vec<f64>, f64) {
    (x.to_vec(), x[0])
}

// Second order over a `Vec` local.
#[differentiable(order = 2)]
fn second(x: &[f64], k: f64) -> f64 {
    let v: Vec<f64> = x.iter().map(|a| a * k).collect();
    v[0]
}

// An early return from a function returning a `Vec`.
#[differentiable]
fn early(x: &[f64]) -> Vec<f64> {
    if x.is_empty() {
        return Vec::new();
    }
    x.to_vec()
}

// A method of `Vec` other than those supported.
#[differentiable]
fn sorted(x: &[f64]) -> Vec<f64> {
    let mut v = x.to_vec();
    v.reverse();
    v
}

// Pushing a point into a `Vec` whose element type is not written.
#[differentiable]
fn points(x: &[f64]) -> Vec<[f64; 2]> {
    let mut v = Vec::new();
    for &a in x {
        v.push([a, a * a]);
    }
    v
}

// A `Vec` returned by a call, bound without its type.
#[differentiable]
fn doubled(x: &[f64]) -> Vec<f64> {
    x.iter().map(|a| 2.0 * a).collect()
}

#[differentiable]
fn untyped(x: &[f64]) -> f64 {
    let v = doubled(x);
    v[0]
}

#[derive(Clone, Copy, adrift::Tangent)]
struct Load {
    fz: f64,
}

// Pushing a struct into a `Vec` whose element type is not written.
#[differentiable]
fn loads(x: &[f64]) -> Vec<Load> {
    let mut v = Vec::new();
    for &a in x {
        v.push(Load { fz: a });
    }
    v
}

fn main() {}
