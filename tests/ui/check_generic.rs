use adrift::differentiable;

#[differentiable(check(x = -1.0..1.0))]
pub fn total<const N: usize>(x: [f64; N]) -> f64 {
    let mut s = 0.0;
    for i in 0..N {
        s += x[i];
    }
    s
}

fn main() {}
