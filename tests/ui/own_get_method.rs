#![allow(unused)]
use adrift::{Tangent, differentiable};

#[derive(Clone, Copy, Tangent)]
struct Table {
    y: [f64; 4],
}

impl Table {
    fn get(&self, i: usize) -> Option<f64> {
        self.y.get(i).copied()
    }
}

// A type's own `get` is its own method, not a slice's: the plain method
// returning `Option` is called as it is, and refused as a value.
#[differentiable]
fn lookup(t: &Table, x: f64) -> f64 {
    x * t.get(1).unwrap()
}

fn main() {}
