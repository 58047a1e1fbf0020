#![allow(unused, unreachable_code)]
use adrift::differentiable;

#[differentiable]
fn f(x: f64) -> f64 {
    let y = x.total_cmp(&1.0);
    let g = x.next_up();
    loop {}
}

fn main() {}
