#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: [f64; 3]) -> f64 {
    let stop = |v: f64| {
        if v > 1.0 {
            break;
        }
        v
    };
    let mut s = 0.0;
    for v in x {
        s += stop(v);
    }
    s
}

fn main() {}
