#![allow(unused, unreachable_code)]
use adrift::differentiable;

// `break` inside an `if` whose value is used.
#[differentiable]
fn in_value(x: [f64; 3]) -> f64 {
    let mut s = 0.0;
    for v in x {
        let a = if v > 1.0 { break } else { v * 2.0 };
        s += a;
    }
    s
}

// A `break` to a label no loop has.
#[differentiable]
fn labelled(x: [f64; 3]) -> f64 {
    let mut s = 0.0;
    for v in x {
        for w in x {
            s += v * w;
            if s > 1.0 {
                break 'outer;
            }
        }
    }
    s
}

fn main() {}
