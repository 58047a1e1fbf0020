#![allow(unused, unreachable_code)]
use adrift::{Tangent, differentiable};

// A `Vec` field cannot be in a `Copy` tangent.
#[derive(Clone, Tangent)]
pub struct Curve {
    pub torque: Vec<f64>,
    pub scale: f64,
}

// `?` on an iterator's `Option`.
#[differentiable]
fn lift_off(loads: [f64; 4]) -> Option<f64> {
    let i = loads.iter().position(|&l| l < 0.0)?;
    Some(loads[i])
}

fn main() {}
