//! Run-time-length arguments: `&[f64]`, `&[[f64; 2]]`, `&[T]` of a derived
//! struct, `&Vec<f64>`, read by index, by `first`/`last`/`get`, iterated,
//! and passed on (an array passed as a slice too). Each function's
//! companions are compared with central differences of the function
//! itself, the dot-product identity and its own primal (bit for bit), over
//! random lengths and values: by hand below, and by `check(..)`, which
//! draws each slice at several lengths.

// Written as engineers write them: index loops, and `&Vec` arguments.
#![allow(clippy::needless_range_loop, clippy::ptr_arg)]

use adrift::{Tangent, differentiable};
use proptest::prelude::*;

#[differentiable]
fn weighted(x: &[f64], k: f64) -> f64 {
    let mut s = 0.0;
    for i in 0..x.len() {
        s += k * x[i] * x[i];
    }
    s
}

/// The length of a polyline.
#[differentiable]
fn path_length(path: &[[f64; 2]]) -> f64 {
    let mut s = 0.0;
    for i in 1..path.len() {
        let dx = path[i][0] - path[i - 1][0];
        let dy = path[i][1] - path[i - 1][1];
        s += dx.hypot(dy);
    }
    s
}

#[differentiable]
fn iterated(x: &[f64], k: f64) -> f64 {
    let mut s = 0.0;
    for v in x {
        s += (k * v).sin();
    }
    for (i, &v) in x.iter().enumerate() {
        s += v * i as f64;
    }
    s + x.iter().map(|v| v * v).sum::<f64>()
}

/// The mean and the largest element.
#[differentiable]
fn mean_max(x: &[f64]) -> f64 {
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let top = x.iter().copied().fold(f64::MIN, f64::max);
    mean + 0.5 * top
}

/// Linear interpolation in a breakpoint table, held flat at its ends.
#[differentiable]
fn interp(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    let n = xs.len();
    if x <= xs[0] {
        return ys[0];
    }
    if x >= xs[n - 1] {
        return ys[n - 1];
    }
    let mut i = 0;
    while xs[i + 1] < x {
        i += 1;
    }
    let t = (x - xs[i]) / (xs[i + 1] - xs[i]);
    ys[i] + t * (ys[i + 1] - ys[i])
}

/// A dot product by `zip`, and a roughness by `windows`.
#[differentiable]
fn zipped(a: &[f64], b: &Vec<f64>) -> f64 {
    let d: f64 = a.iter().zip(b.iter()).map(|(x, y)| x * y).sum();
    let r: f64 = a.windows(2).map(|w| (w[1] - w[0]).powi(2)).sum();
    d + r
}

#[derive(Clone, Copy, Debug, Tangent)]
struct Wheel {
    load: f64,
    stiffness: f64,
    driven: bool,
}

/// The total lateral force of a set of wheels at a slip angle.
#[differentiable]
fn axle_force(wheels: &[Wheel], alpha: f64) -> f64 {
    let mut f = 0.0;
    for w in wheels {
        let k = if w.driven { 0.9 } else { 1.0 };
        f += k * w.stiffness * alpha * w.load / (1.0 + w.load);
    }
    f
}

/// Calls between slice functions, and a constant slice (a table).
#[differentiable]
fn calls(x: &[f64], #[constant] table: &[f64], k: f64) -> f64 {
    weighted(x, k) + iterated(x, 2.0 * k) + interp(table, x, k) + mean_max(x)
}

/// Checks `jvp` and `vjp` of a function of one flat vector `x` against
/// central differences of `f`, the dot-product identity and `f` itself.
fn check(
    x: &[f64],
    dir: &[f64],
    w: f64,
    f: impl Fn(&[f64]) -> f64,
    jvp: impl Fn(&[f64], &[f64]) -> (f64, f64),
    vjp: impl Fn(&[f64], f64) -> (f64, Vec<f64>),
) -> Result<(), TestCaseError> {
    let y = f(x);
    let (yj, dy) = jvp(x, dir);
    let (yv, bar) = vjp(x, w);
    prop_assert_eq!(y.to_bits(), yj.to_bits(), "JVP primal");
    prop_assert_eq!(y.to_bits(), yv.to_bits(), "VJP primal");
    prop_assert_eq!(bar.len(), x.len());
    let h = 1e-6;
    let at = |s: f64| -> Vec<f64> { x.iter().zip(dir).map(|(a, d)| a + s * d).collect() };
    let fd = (f(&at(h)) - f(&at(-h))) / (2.0 * h);
    let scale = 1.0 + dy.abs();
    prop_assert!(
        (fd - dy).abs() <= 1e-5 * scale,
        "JVP {dy} against central differences {fd}"
    );
    let lhs: f64 = bar.iter().zip(dir).map(|(b, d)| b * d).sum();
    prop_assert!(
        (lhs - w * dy).abs() <= 1e-12 * (1.0 + lhs.abs()),
        "⟨vjp, v⟩ {lhs} ≠ w·jvp {}",
        w * dy
    );
    Ok(())
}

/// Flat vectors of `1 + k*m` values: a scalar `k` and `m` elements.
fn flat(per: usize, min: usize) -> impl Strategy<Value = (Vec<f64>, Vec<f64>, f64)> {
    (min..7usize).prop_flat_map(move |n| {
        let len = 1 + per * n;
        (
            prop::collection::vec(-2.0..2.0f64, len),
            prop::collection::vec(-1.0..1.0f64, len),
            -1.0..1.0f64,
        )
    })
}

fn pairs(v: &[f64]) -> Vec<[f64; 2]> {
    v.chunks(2).map(|c| [c[0], c[1]]).collect()
}

fn wheels(v: &[f64]) -> Vec<Wheel> {
    v.chunks(2)
        .enumerate()
        .map(|(i, c)| Wheel {
            load: c[0].abs() + 0.5,
            stiffness: c[1],
            driven: i % 2 == 0,
        })
        .collect()
}

proptest! {
    #[test]
    fn weighted_matches((x, d, w) in flat(1, 0)) {
        check(&x, &d, w,
            |x| weighted(&x[1..], x[0]),
            |x, d| weighted_jvp(&x[1..], x[0], &d[1..], d[0]),
            |x, w| { let (y, (bx, bk)) = weighted_vjp(&x[1..], x[0], w); (y, [vec![bk], bx].concat()) })?;
    }

    #[test]
    fn path_length_matches((x, d, w) in flat(2, 1)) {
        check(&x[1..], &d[1..], w,
            |x| path_length(&pairs(x)),
            |x, d| path_length_jvp(&pairs(x), &pairs(d)),
            |x, w| { let (y, (b,)) = path_length_vjp(&pairs(x), w); (y, b.concat()) })?;
    }

    #[test]
    fn iterated_matches((x, d, w) in flat(1, 0)) {
        check(&x, &d, w,
            |x| iterated(&x[1..], x[0]),
            |x, d| iterated_jvp(&x[1..], x[0], &d[1..], d[0]),
            |x, w| { let (y, (bx, bk)) = iterated_vjp(&x[1..], x[0], w); (y, [vec![bk], bx].concat()) })?;
    }

    #[test]
    fn mean_max_matches((x, d, w) in flat(1, 1)) {
        check(&x[1..], &d[1..], w, mean_max, mean_max_jvp,
            |x, w| { let (y, (b,)) = mean_max_vjp(x, w); (y, b) })?;
    }

    #[test]
    fn interp_matches((x, d, w) in flat(1, 2)) {
        // Breakpoints strictly increasing from the drawn values.
        let n = x.len() - 1;
        let xs: Vec<f64> = (0..n).map(|i| i as f64 + 0.3 * x[1 + i].sin()).collect();
        check(&x, &d, w,
            |x| interp(&xs, &x[1..], 2.0 * x[0] + 1.0),
            |x, d| interp_jvp(&xs, &x[1..], 2.0 * x[0] + 1.0, &vec![0.0; n], &d[1..], 2.0 * d[0]),
            |x, w| { let (y, (_, by, bx)) = interp_vjp(&xs, &x[1..], 2.0 * x[0] + 1.0, w); (y, [vec![2.0 * bx], by].concat()) })?;
    }

    #[test]
    fn zipped_matches((x, d, w) in flat(2, 1)) {
        let split = |v: &[f64]| -> (Vec<f64>, Vec<f64>) {
            let n = (v.len() - 1) / 2;
            (v[1..1 + n].to_vec(), v[1 + n..].to_vec())
        };
        check(&x, &d, w,
            |x| { let (a, b) = split(x); zipped(&a, &b) },
            |x, d| { let ((a, b), (da, db)) = (split(x), split(d)); zipped_jvp(&a, &b, &da, &db) },
            |x, w| { let (a, b) = split(x); let (y, (ba, bb)) = zipped_vjp(&a, &b, w); (y, [vec![0.0], ba, bb].concat()) })?;
    }

    #[test]
    fn axle_force_matches((x, d, w) in flat(2, 0)) {
        let flat_wheels = |v: Vec<Wheel>| -> Vec<f64> { v.iter().flat_map(|w| [w.load, w.stiffness]).collect() };
        check(&x, &d, w,
            |x| axle_force(&wheels(&x[1..]), x[0]),
            |x, d| {
                // The tangent of `load = |c| + 0.5` is sign(c)·dc.
                let dw: Vec<Wheel> = wheels(&x[1..]).iter().zip(d[1..].chunks(2)).zip(x[1..].chunks(2))
                    .map(|((w, c), xc)| Wheel { load: xc[0].signum() * c[0], stiffness: c[1], driven: w.driven })
                    .collect();
                axle_force_jvp(&wheels(&x[1..]), x[0], &dw, d[0])
            },
            |x, w| {
                let (y, (bw, ba)) = axle_force_vjp(&wheels(&x[1..]), x[0], w);
                let mut b = flat_wheels(bw);
                for (bi, xc) in b.chunks_mut(2).zip(x[1..].chunks(2)) { bi[0] *= xc[0].signum(); }
                (y, [vec![ba], b].concat())
            })?;
    }

    #[test]
    fn calls_match((x, d, w) in flat(1, 2)) {
        let n = x.len() - 1;
        let table: Vec<f64> = (0..n).map(|i| i as f64 - 1.0).collect();
        check(&x, &d, w,
            |x| calls(&x[1..], &table, x[0]),
            |x, d| calls_jvp(&x[1..], &table, x[0], &d[1..], d[0]),
            |x, w| { let (y, (bx, bk)) = calls_vjp(&x[1..], &table, x[0], w); (y, [vec![bk], bx].concat()) })?;
    }
}

/// An empty slice: a sum of nothing is −0.0 as std's, and the cotangent is
/// empty.
#[test]
fn empty_slices() {
    let (y, (b, bk)) = weighted_vjp(&[], 2.0, 1.0);
    assert_eq!(y.to_bits(), weighted(&[], 2.0).to_bits());
    assert!(b.is_empty());
    assert_eq!(bk, 0.0);
    let (y, (b,)) = path_length_vjp(&[], 1.0);
    assert_eq!((y, b.len()), (0.0, 0));
}

/// The pullback owns what it reads of the slice (a copy), and borrows
/// nothing: it may outlive the slice.
#[test]
fn pullback_outlives_the_slice() {
    let x = vec![1.0, 2.0, 3.0];
    let (y, pb) = weighted_pullback(&x, 2.0);
    drop(x);
    assert_eq!(y, 28.0);
    let (bx, bk) = pb(1.0);
    assert_eq!(bx, vec![4.0, 8.0, 12.0]);
    assert_eq!(bk, 14.0);
}

// ---- one-line property checks: each slice drawn at several lengths ----

/// A quadratic form, checked to second order.
#[differentiable(order = 2, check(x = -1.0..1.0, k = 0.0..1.0))]
fn quadratic(x: &[f64], k: f64) -> f64 {
    let mut s = 0.0;
    for v in x {
        s += k * v * v;
    }
    s
}

/// The ends of a sequence, by `first`, `last` and `get`.
#[differentiable(check(x = -1.0..1.0, i = 2))]
fn ends(x: &[f64], i: usize) -> f64 {
    let a = *x.first().unwrap();
    let b = x.last().copied().unwrap_or(0.0);
    let c = x.get(i).copied().unwrap_or(a * b);
    let d = *x.get(1).unwrap_or(&1.0);
    a * b + c.sin() + d
}

/// The bearing to the nearest point of a path, as a pure-pursuit
/// controller looks for it.
#[differentiable(check(path = -1.0..1.0, p = -1.0..1.0))]
fn nearest_bearing(path: &[[f64; 2]], p: [f64; 2]) -> f64 {
    let mut best = f64::INFINITY;
    let mut idx = 0;
    for (i, q) in path.iter().enumerate() {
        let d = (q[0] - p[0]).hypot(q[1] - p[1]);
        if d < best {
            best = d;
            idx = i;
        }
    }
    let (dx, dy) = (path[idx][0] - p[0], path[idx][1] - p[1]);
    dy.atan2(dx) + best
}

const GAINS: [f64; 4] = [0.5, 1.0, 1.5, 2.0];

/// A `&Vec` argument, a constant table, and an array passed on as a slice.
#[differentiable(check(x = -1.0..1.0, a = -1.0..1.0, gains = &GAINS))]
fn mixed(x: &Vec<f64>, a: [f64; 3], #[constant] gains: &[f64]) -> f64 {
    let g = gains[x.len() % gains.len()];
    g * weighted(x, 0.5) + mean_max(&a) + path_length(&[[a[0], a[1]], [a[1], a[2]]])
}

#[derive(Clone, Copy, Debug, Tangent)]
struct Corner {
    #[tangent(range = 0.5..2.0)]
    load: f64,
    #[tangent(range = -1.0..1.0)]
    slip: f64,
}

/// A slice of derived structs, drawn from the fields' ranges.
#[differentiable(check())]
fn corner_forces(corners: &[Corner]) -> f64 {
    corners.iter().map(|c| c.load * (1.2 * c.slip).atan()).sum()
}

/// The same, around one element given as an example.
#[differentiable(check(corners = Corner { load: 1.0, slip: 0.1 }))]
fn corner_energy(corners: &[Corner]) -> f64 {
    corners.iter().map(|c| c.load * c.slip * c.slip).sum()
}

/// A slice of integers is passive, as an integer is: read for decisions
/// and indices.
#[differentiable(check(k = -1.0..1.0, gears = &[1usize, 3, 2]))]
fn gear_sum(k: f64, gears: &[usize]) -> f64 {
    let mut s = 0.0;
    for i in 0..gears.len() {
        s += k * gears[i] as f64;
    }
    s + k * gears[gears.len() - 1] as f64
}

/// A `Vec` by value: its tangent and cotangent are `Vec`s too, and the
/// pullback moves it in.
#[differentiable(check(x = -1.0..1.0, k = 0.5..2.0))]
fn owned(x: Vec<f64>, k: f64) -> f64 {
    let mut s = 0.0;
    for v in &x {
        s += (k * v).sin();
    }
    s * x[0] + weighted(&x, k)
}

/// `for` loops over windows and exact chunks, of a slice and of an array.
#[differentiable(check(path = -1.0..1.0, a = -1.0..1.0))]
fn windowed(path: &[[f64; 2]], a: [f64; 6]) -> f64 {
    let mut length = 0.0;
    for w in path.windows(2) {
        length += (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
    }
    let mut turn = 0.0;
    for (i, w) in a.windows(3).enumerate() {
        turn += (i as f64 + 1.0) * (w[2] - 2.0 * w[1] + w[0]).powi(2);
    }
    for c in a.chunks_exact(2) {
        turn += c[0] * c[1];
    }
    length + turn
}

const RPM: [f64; 5] = [1000.0, 2000.0, 3500.0, 5000.0, 6500.0];
const TORQUE: [f64; 5] = [120.0, 180.0, 210.0, 200.0, 160.0];

/// An engine map: constant breakpoints, a drawn torque curve of their
/// length (a slice given whole fixes the length of the drawn ones).
#[differentiable(check(rpm = &RPM, torque = -300.0..300.0, n = 1200.0..6400.0))]
fn engine_torque(#[constant] rpm: &[f64], torque: &[f64], n: f64) -> f64 {
    let mut i = 0;
    while i + 2 < rpm.len() && rpm[i + 1] < n {
        i += 1;
    }
    let t = (n - rpm[i]) / (rpm[i + 1] - rpm[i]);
    torque[i] + t * (torque[i + 1] - torque[i])
}

/// The same map, its torque drawn around a given curve.
#[differentiable(check(rpm = &RPM, torque = &TORQUE, n = 1200.0..6400.0))]
fn engine_power(#[constant] rpm: &[f64], torque: &[f64], n: f64) -> f64 {
    engine_torque(rpm, torque, n) * n * std::f64::consts::PI / 30.0
}

/// A tangent of the wrong length is refused at the call, naming the
/// argument.
#[test]
#[should_panic(expected = "the tangent of `x` has 2 elements for a slice of 3")]
fn a_tangent_of_another_length_is_refused() {
    let _ = weighted_jvp(&[1.0, 2.0, 3.0], 1.0, &[1.0, 0.0], 0.0);
}

/// A `&Vec` argument takes any slice as its tangent.
#[test]
fn a_vec_arguments_tangent_is_a_slice() {
    let (_, d) = zipped_jvp(&[1.0, 2.0], &vec![3.0, 4.0], &[1.0, 0.0], &[0.0, 0.0]);
    assert_eq!(d, 3.0 - 2.0 * (2.0 - 1.0));
}

/// A slice argument in a function whose result may be missing: the first
/// time a sampled trace crosses zero, by interpolation.
#[differentiable(check(t = &[0.0, 1.0, 2.0, 3.0], y = -1.0..1.0))]
fn first_crossing(t: &[f64], y: &[f64]) -> Option<f64> {
    for i in 1..y.len() {
        if y[i - 1] > 0.0 && y[i] <= 0.0 {
            let s = y[i - 1] / (y[i - 1] - y[i]);
            return Some(t[i - 1] + s * (t[i] - t[i - 1]));
        }
    }
    None
}

#[test]
fn a_slice_function_returning_option() {
    let t = [0.0, 1.0, 2.0, 3.0];
    let y = vec![2.0, 1.0, -1.0, -2.0];
    let (c, (bt, by)) = first_crossing_vjp(&t, &y, 1.0);
    assert_eq!(c, Some(1.5));
    // Against central differences of the function itself.
    let h = 1e-6;
    for i in 0..4 {
        let (mut yp, mut ym) = (y.clone(), y.clone());
        yp[i] += h;
        ym[i] -= h;
        let fd = (first_crossing(&t, &yp).unwrap() - first_crossing(&t, &ym).unwrap()) / (2.0 * h);
        assert!((by[i] - fd).abs() < 1e-8, "{i}: {} {fd}", by[i]);
    }
    assert_eq!(bt, vec![0.0, 0.5, 0.5, 0.0]);
    let (c, d) = first_crossing_jvp(&t, &y, &[0.0; 4], &[0.0, 1.0, 0.0, 0.0]);
    assert_eq!(c, Some(1.5));
    assert!((d.unwrap() - by[1]).abs() < 1e-15);
    // No crossing: no result, zero cotangents of the slices' lengths.
    let (c, (bt, by)) = first_crossing_vjp(&t, &[1.0, 2.0, 3.0, 4.0], 1.0);
    assert_eq!((c, bt.len(), by), (None, 4, vec![0.0; 4]));
    let (_, pb) = first_crossing_pullback(&t, &[1.0, 2.0, 3.0, 4.0]);
    assert_eq!(pb(1.0).1.len(), 4);
}

// ---- slices through traits, closures and early exits ----

/// A differentiable trait whose method reads a slice.
#[differentiable]
pub trait Sampler {
    fn at(&self, xs: &[f64], s: f64) -> f64;
}

#[derive(Clone, Copy, Debug, Tangent)]
pub struct Gain {
    pub k: f64,
}

#[differentiable]
impl Sampler for Gain {
    fn at(&self, xs: &[f64], s: f64) -> f64 {
        let mut acc = 0.0;
        for (i, &x) in xs.iter().enumerate() {
            acc += self.k * x * (s - i as f64).tanh();
        }
        acc
    }
}

/// Generic over the trait, passing the slice on.
#[differentiable]
pub fn total<T: Sampler>(t: &T, xs: &[f64], s: f64) -> f64 {
    t.at(xs, s) * 2.0
}

/// A closure reading the slice, a `while` with an early `return`, a `for`
/// with a `break`.
#[differentiable(check(xs = -1.0..1.0, s = -2.0..2.0))]
pub fn closure_and_exits(xs: &[f64], s: f64) -> f64 {
    let g = |i: usize| xs[i] * s;
    let mut acc = 0.0;
    let mut i = 0;
    while i < xs.len() {
        if g(i) > 1.5 {
            return acc;
        }
        acc += g(i).sin();
        i += 1;
    }
    for j in 0..xs.len() {
        if xs[j] < -0.9 {
            break;
        }
        acc += xs[j] * xs[j];
    }
    acc
}

/// A generic function over the trait, called with a concrete implementor.
#[differentiable(check(xs = -1.0..1.0, s = -2.0..2.0))]
pub fn via_generic(xs: &[f64], s: f64) -> f64 {
    total(&Gain { k: 1.5 }, xs, s)
}
