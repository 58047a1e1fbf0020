//! Hand-written derivative rules: `#[differentiable(custom(jvp = .., vjp = ..))]`
//! for functions the macro does not read, checked with the same public
//! property test users get (`check(..)` in the attribute, which writes
//! `softplus_derivatives` and the others), and chained into by generated
//! code.

use adrift::{check, differentiable};

/// `ln(1 + eˣ)`, computed without overflow; its derivative is the logistic
/// function, which the rules evaluate directly.
#[differentiable(custom(jvp = softplus_fwd, vjp = softplus_rev), check(x = -5.0..5.0))]
pub fn softplus(x: f64) -> f64 {
    if x > 30.0 { x } else { x.exp().ln_1p() }
}

pub fn softplus_fwd(x: f64, dot_x: f64) -> (f64, f64) {
    (softplus(x), dot_x / (1.0 + (-x).exp()))
}

pub fn softplus_rev(x: f64, bar: f64) -> (f64, (f64,)) {
    (softplus(x), (bar / (1.0 + (-x).exp()),))
}

/// A hand-written rule over a slice: the energy of a signal.
#[differentiable(custom(jvp = energy_fwd, vjp = energy_rev), check(xs = -2.0..2.0))]
pub fn energy(xs: &[f64]) -> f64 {
    xs.iter().map(|x| x * x).sum()
}

pub fn energy_fwd(xs: &[f64], dot: &[f64]) -> (f64, f64) {
    (
        energy(xs),
        xs.iter().zip(dot).map(|(x, d)| 2.0 * x * d).sum(),
    )
}

pub fn energy_rev(xs: &[f64], bar: f64) -> (f64, (Vec<f64>,)) {
    (energy(xs), (xs.iter().map(|x| 2.0 * x * bar).collect(),))
}

/// A differentiated caller of it, whose pullback outlives the slice.
#[differentiable]
pub fn scaled_energy(xs: &[f64], k: f64) -> f64 {
    k * energy(xs)
}

#[test]
fn a_slice_rule_chains_and_its_pullback_owns_the_slice() {
    let pb = {
        let xs = vec![1.0, -2.0];
        scaled_energy_pullback(&xs, 3.0).1
    };
    let (bx, bk) = pb(1.0);
    assert_eq!(bx, vec![6.0, -12.0]);
    assert_eq!(bk, 5.0);
}

/// Breakpoints of a lookup table.
const XS: [f64; 5] = [0.0, 0.1, 0.2, 0.4, 0.8];

fn segment(x: f64) -> usize {
    let mut i = 0;
    while i + 2 < XS.len() && x > XS[i + 1] {
        i += 1;
    }
    i
}

/// Piecewise-linear interpolation of `ys` at `x` (linear extrapolation
/// outside): a lookup whose derivative is written by hand.
#[differentiable(custom(jvp = lookup_jvp, vjp = lookup_vjp), check(x = -0.2..1.0, ys = -1.0..1.0))]
pub fn lookup(x: f64, ys: &[f64; 5]) -> f64 {
    let i = segment(x);
    let w = (x - XS[i]) / (XS[i + 1] - XS[i]);
    ys[i] + w * (ys[i + 1] - ys[i])
}

pub fn lookup_jvp(x: f64, ys: &[f64; 5], dot_x: f64, dot_ys: &[f64; 5]) -> (f64, f64) {
    let i = segment(x);
    let h = XS[i + 1] - XS[i];
    let w = (x - XS[i]) / h;
    let slope = (ys[i + 1] - ys[i]) / h;
    (
        lookup(x, ys),
        slope * dot_x + (1.0 - w) * dot_ys[i] + w * dot_ys[i + 1],
    )
}

pub fn lookup_vjp(x: f64, ys: &[f64; 5], bar: f64) -> (f64, (f64, [f64; 5])) {
    let i = segment(x);
    let h = XS[i + 1] - XS[i];
    let w = (x - XS[i]) / h;
    let mut bar_ys = [0.0; 5];
    bar_ys[i] = (1.0 - w) * bar;
    bar_ys[i + 1] = w * bar;
    (lookup(x, ys), ((ys[i + 1] - ys[i]) / h * bar, bar_ys))
}

/// Generated code calling both rules.
#[differentiable(check(x = -0.9..0.9, ys = -1.0..1.0))]
pub fn uses_rules(x: f64, ys: [f64; 5]) -> f64 {
    let s = softplus(x * 3.0);
    s * lookup(x * x * 0.5, &ys) + lookup(0.3, &ys)
}

/// A deliberately wrong rule, to show that the check catches it.
#[differentiable(custom(jvp = wrong_fwd, vjp = wrong_rev))]
pub fn wrong(x: f64) -> f64 {
    x.sin()
}

pub fn wrong_fwd(x: f64, d: f64) -> (f64, f64) {
    (x.sin(), 1.01 * x.cos() * d)
}

pub fn wrong_rev(x: f64, b: f64) -> (f64, (f64,)) {
    (x.sin(), (1.01 * x.cos() * b,))
}

#[test]
fn a_wrong_rule_fails_the_check() {
    let report = check::gradient(
        |x: &f64| wrong(*x),
        |x: &f64, v: &f64| wrong_jvp(*x, *v),
        |x: &f64, w: &f64| {
            let (y, (b,)) = wrong_vjp(*x, *w);
            (y, b)
        },
        &0.4,
        &1.0,
        &1.0,
    );
    assert!(matches!(
        report.result(),
        Err(check::CheckError::FiniteDifference { .. })
    ));
}

#[test]
fn custom_rule_signatures() {
    let _: fn(f64, f64) -> (f64, f64) = softplus_jvp;
    let _: fn(f64, f64) -> (f64, (f64,)) = softplus_vjp;
    let (y, pb) = lookup_pullback(0.3, &[0.0, 1.0, 2.0, 3.0, 4.0]);
    assert_eq!(y, lookup(0.3, &[0.0, 1.0, 2.0, 3.0, 4.0]));
    let (bx, bys) = pb(1.0);
    assert_eq!(bx, 5.0);
    let want = [0.0, 0.0, 0.5, 0.5, 0.0];
    assert!(
        bys.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-15),
        "{bys:?}"
    );
}
