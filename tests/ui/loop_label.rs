#![allow(unused, unreachable_code)]
use adrift::differentiable;

// A value carried out of an inner loop by a labelled `break`.
#[differentiable]
fn value_to_outer(x: [f64; 3]) -> f64 {
    let mut s = 0.0;
    let r = 'outer: loop {
        for v in x {
            s += v;
            if s > 1.0 {
                break 'outer s;
            }
        }
        break 0.0;
    };
    r
}

// A labelled block.
#[differentiable]
fn block(x: [f64; 3]) -> f64 {
    let mut s = x[0];
    'a: {
        if s > 1.0 {
            break 'a;
        }
        s *= 2.0;
    }
    s
}

fn main() {}
