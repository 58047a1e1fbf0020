#![allow(unused, unreachable_code)]
use adrift::differentiable;

fn peak(x: f64) -> Option<f64> {
    if x > 0.0 { Some(x * x) } else { None }
}

#[differentiable]
fn f(x: f64) -> f64 {
    // An unannotated helper: its value function (`peak::some`) does not
    // exist, and rustc says so at the call. Annotate `peak`.
    match peak(x) {
        Some(v) => v,
        None => 0.0,
    }
}

fn main() {}
