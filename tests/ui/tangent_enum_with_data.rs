#![allow(unused)]
use adrift::Tangent;

#[derive(Clone, Copy, Tangent)]
enum Model {
    Linear,
    Mf(f64),
}

fn main() {}
