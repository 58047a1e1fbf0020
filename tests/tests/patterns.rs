//! Patterns: names bound in `match` arms, `if let`, and guards that compute
//! active values. Bound names are passive values (integers, an enum's
//! payload); the derivative flows through the arm the primal takes. Each
//! under finite differences, the dot-product identity and bit-equal primals.

use adrift::{check, differentiable};
use adrift_tests::corpus;
use proptest::prelude::*;

corpus! {
    // A guard that computes from active values: only evaluated when its
    // pattern matches (`x[k]` would be out of range for k = 3).
    computing_guard(x: [f64; 3] = [-1.0..1.0, -1.0..1.0, -1.0..1.0], s: f64 = 0.0..3.99) -> f64 {
        let k = s.floor() as usize;
        match k {
            3 => x[0] * s,
            1 if x[1].sin() < 0.0 => x[2] - x[1],
            j if x[j] * 2.0 > 0.5 => x[1] * x[j],
            _ => x[2] * s,
        }
    }
    // A name bound by the pattern, read as an index and as a number.
    bound_index(x: [f64; 4] = [-1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0], s: f64 = 0.0..5.0) -> f64 {
        let k = s.floor() as usize;
        match k {
            0 => x[0] * s,
            m @ 1..=3 => x[m] * m as f64 + s,
            m => x[3] / (m as f64),
        }
    }
    // `if let` on an integer, with an `else if let`.
    if_let_chain(x: f64 = -2.0..2.0, s: f64 = 0.0..3.0) -> f64 {
        let k = s.floor() as usize;
        let mut y = x;
        if let 0 = k {
            y *= 2.0;
        } else if let 1 | 2 = k {
            y = y.sin() * s;
        }
        y + x
    }
}

/// A tyre model chosen by an enum whose variants carry their constants.
/// The choice is a decision; the payloads are constants (the enum has no
/// tangent slot): differentiate with respect to the inputs.
#[derive(Clone, Copy, Debug)]
pub enum Model {
    Linear { c: f64 },
    Magic(f64, f64),
    Saturated { c: f64, limit: f64 },
    Coefficients(Coeffs),
}

#[derive(Clone, Copy, Debug)]
pub struct Coeffs {
    pub b: f64,
    pub d: f64,
}

#[differentiable]
pub fn lateral(model: Model, alpha: f64, fz: f64) -> f64 {
    match model {
        Model::Linear { c } => c * alpha * fz,
        Model::Magic(b, c) => fz * (c * (b * alpha).atan()).sin(),
        Model::Saturated { c, limit } if (c * alpha).abs() > limit => limit * fz * alpha.signum(),
        Model::Saturated { c, .. } => c * alpha * fz,
        Model::Coefficients(k) => k.d * fz * (k.b * alpha).tanh(),
    }
}

#[differentiable]
pub fn magic_only(model: Model, alpha: f64) -> f64 {
    if let Model::Magic(b, c) = model {
        (c * (b * alpha).atan()).sin()
    } else {
        alpha
    }
}

fn model() -> impl Strategy<Value = Model> {
    prop_oneof![
        (5.0..20.0f64).prop_map(|c| Model::Linear { c }),
        (4.0..12.0f64, 1.2..1.9f64).prop_map(|(b, c)| Model::Magic(b, c)),
        (5.0..20.0f64, 0.5..2.0f64).prop_map(|(c, limit)| Model::Saturated { c, limit }),
        (5.0..20.0f64, 0.5..2.0f64).prop_map(|(b, d)| Model::Coefficients(Coeffs { b, d })),
    ]
}

proptest! {
    #[test]
    fn enum_payloads_as_constants(m in model(), a in -0.3..0.3f64, fz in 0.5..2.0f64, seed in any::<u64>()) {
        let x = (a, fz);
        let v = adrift_tests::direction(&x, seed);
        let r = check::gradient(
            |x: &(f64, f64)| lateral(m, x.0, x.1),
            |x: &(f64, f64), v: &(f64, f64)| lateral_jvp(m, x.0, x.1, v.0, v.1),
            |x: &(f64, f64), w: &f64| {
                let (y, (ba, bf)) = lateral_vjp(m, x.0, x.1, *w);
                (y, (ba, bf))
            },
            &x,
            &v,
            &0.7,
        );
        prop_assert!(r.result().is_ok(), "{:?}: {:#?}", m, r);
        let r = check::gradient(
            |x: &f64| magic_only(m, *x),
            |x: &f64, v: &f64| magic_only_jvp(m, *x, *v),
            |x: &f64, w: &f64| {
                let (y, (b,)) = magic_only_vjp(m, *x, *w);
                (y, b)
            },
            &a,
            &1.0,
            &1.3,
        );
        prop_assert!(r.result().is_ok(), "{:?}: {:#?}", m, r);
    }
}
