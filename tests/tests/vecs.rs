//! `Vec` locals and results: built by `push`, `vec![..]`, `.to_vec()` and
//! `.collect()`, read by index and iteration, changed by index, carried
//! through loops and branches, returned, and passed on between functions.
//! Each function's companions are compared with central differences of the
//! function itself (every output element), the dot-product identity and
//! its own primal (bit for bit), over random lengths and values; `check(..)`
//! covers the same through a weighting of the result.

// Written as engineers write them: index loops.
#![allow(clippy::needless_range_loop, clippy::ptr_arg)]

use adrift::{Tangent, differentiable};
use proptest::prelude::*;

/// Squares scaled, pushed in a loop.
#[differentiable(check(x = -2.0..2.0, k = 0.5..2.0))]
fn scaled(x: &[f64], k: f64) -> Vec<f64> {
    let mut out = Vec::with_capacity(x.len());
    for &v in x {
        out.push(k * v * v);
    }
    out
}

/// A map collected.
#[differentiable(check(x = -2.0..2.0, k = 0.5..2.0))]
fn mapped(x: &[f64], k: f64) -> Vec<f64> {
    x.iter().map(|&v| (k * v).sin()).collect()
}

/// A running sum: each element reads the one pushed before it.
#[differentiable(check(x = -2.0..2.0, decay = 0.1..0.9))]
fn running(x: &[f64], decay: f64) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::new();
    for i in 0..x.len() {
        let prev = if i == 0 { 0.0 } else { out[i - 1] };
        out.push(decay * prev + x[i]);
    }
    out
}

/// A three-point smoother into zeros filled by index (`+=` too).
#[differentiable(check(x = -2.0..2.0, w = 0.0..0.5))]
fn smoothed(x: &[f64], w: f64) -> Vec<f64> {
    let n = x.len();
    let mut y = vec![0.0; n];
    for i in 0..n {
        y[i] = (1.0 - 2.0 * w) * x[i];
        if i > 0 {
            y[i] += w * x[i - 1];
        }
        if i + 1 < n {
            y[i] += w * x[i + 1];
        }
    }
    y
}

/// A path offset sideways by `d`: a `Vec` of points, collected.
#[differentiable(check(path = -5.0..5.0, d = -1.0..1.0))]
fn offset(path: &[[f64; 2]], d: f64) -> Vec<[f64; 2]> {
    (0..path.len())
        .map(|i| {
            let (a, b) = if i + 1 < path.len() {
                (path[i], path[i + 1])
            } else if i > 0 {
                (path[i - 1], path[i])
            } else {
                (path[i], [path[i][0] + 1.0, path[i][1]])
            };
            let (tx, ty) = (b[0] - a[0], b[1] - a[1]);
            let l = (tx * tx + ty * ty).sqrt().max(1e-9);
            [path[i][0] - d * ty / l, path[i][1] + d * tx / l]
        })
        .collect::<Vec<[f64; 2]>>()
}

/// Only the loads over a threshold, kept (a data-dependent length).
#[differentiable(check(loads = -3.0..3.0, gain = 0.5..2.0))]
fn over(loads: &[f64], gain: f64) -> Vec<f64> {
    let mut kept = Vec::new();
    for &f in loads {
        if f > 0.5 {
            kept.push(gain * f);
        }
    }
    kept
}

/// A copy changed in place.
#[differentiable(check(x = -2.0..2.0, k = 0.5..2.0))]
fn scaled_copy(x: &[f64], k: f64) -> Vec<f64> {
    let mut y = x.to_vec();
    for i in 0..y.len() {
        y[i] *= k;
    }
    y
}

/// A literal `vec![..]`, and an array copied into a `Vec`.
#[differentiable(check(a = -2.0..2.0, p = -2.0..2.0))]
fn literal(a: [f64; 2], p: f64) -> Vec<f64> {
    let mut v = a.to_vec();
    let w = vec![p, p * p, a[0] * p];
    for x in &w {
        v.push(x.exp());
    }
    v
}

/// `Vec::from` of an array and of a slice.
#[differentiable(check(a = -2.0..2.0, xs = -2.0..2.0))]
fn from_parts(a: [f64; 3], xs: &[f64]) -> Vec<f64> {
    let mut v = Vec::from(a);
    let w = Vec::from(xs);
    v.push(a[0] * a[1] + w.iter().sum::<f64>());
    v
}

/// The functions above called from a scalar function: `Vec` results bound
/// with their type, passed on as slices, iterated and summed.
#[differentiable(check(x = -2.0..2.0, k = 0.5..2.0))]
fn composed(x: &[f64], k: f64) -> f64 {
    let ys: Vec<f64> = scaled(x, k);
    let zs: Vec<f64> = smoothed(&ys, 0.25);
    let r: Vec<f64> = running(&zs, 0.5);
    let mut s = 0.0;
    for (i, v) in r.iter().enumerate() {
        s += (i as f64 + 1.0) * v;
    }
    s + zs.iter().map(|z| z * z).sum::<f64>()
}

/// A `Vec` chosen by a branch and carried by a `while` loop.
#[differentiable(check(x = -2.0..2.0, k = 0.5..2.0))]
fn branchy(x: &[f64], k: f64) -> Vec<f64> {
    let mut v = if k > 1.0 {
        x.to_vec()
    } else {
        vec![k; x.len()]
    };
    let mut i = 0;
    while i < v.len() {
        v[i] = v[i] * k + 0.1;
        i += 1;
    }
    v
}

#[derive(Clone, Copy, Tangent)]
struct Corner {
    #[tangent(range = 2000.0..6000.0)]
    load: f64,
    #[tangent(range = 0.02..0.2)]
    slip: f64,
}

/// A `Vec` of structs: each corner's force.
#[differentiable(check(corners = Corner { load: 4000.0, slip: 0.1 }, mu = 0.8..1.2))]
fn corner_forces(corners: &[Corner], mu: f64) -> Vec<f64> {
    corners
        .iter()
        .map(|c| mu * c.load * (10.0 * c.slip).atan())
        .collect()
}

/// A copy of a slice of which one element is read: the slice's cotangent
/// still has the slice's length.
#[differentiable(check(xs = -2.0..2.0))]
fn first_of_copy(xs: &[f64]) -> f64 {
    let v = xs.to_vec();
    v[0] * 2.0
}

/// Two callees that copy the same slice.
#[differentiable(check(xs = -2.0..2.0))]
fn two_copies(xs: &[f64]) -> f64 {
    let v = xs.to_vec();
    let w: Vec<f64> = v.iter().map(|x| x * x).collect();
    first_of_copy(xs) - first_of_copy(&w) + v.len() as f64
}

/// A `Vec` read by a chain and used again after it, and changed through
/// `iter_mut`.
#[differentiable(check(u = -2.0..2.0))]
fn detrend(u: &[f64]) -> Vec<f64> {
    let mut v = u.to_vec();
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    for x in v.iter_mut() {
        *x -= mean;
    }
    let peak = v.iter().fold(f64::MIN, |a, &b| a.max(b));
    v.push(peak);
    v
}

/// The last element read inside the loop that pushes after it.
#[differentiable(check(xs = -1.5..1.5))]
fn products(xs: &[f64]) -> Vec<f64> {
    let mut v = vec![1.0];
    for &x in xs {
        let last = v[v.len() - 1];
        v.push(last * x);
        let first = *v.first().unwrap();
        let n = v.len();
        v[n - 1] += 0.1 * first * *v.last().unwrap();
    }
    v
}

#[test]
fn a_copied_slice_has_a_cotangent_of_its_length() {
    let (_, (b,)) = first_of_copy_vjp(&[1.0, 2.0, 3.0, 4.0], 1.0);
    assert_eq!(b, vec![2.0, 0.0, 0.0, 0.0]);
    let x = [0.5, -1.0, 2.0];
    let (_, (b,)) = two_copies_vjp(&x, 1.0);
    assert_eq!(b, vec![2.0 - 4.0 * 0.5, 0.0, 0.0]);
}

/// The direction of each segment of a path relative to the first: needs
/// two points, so its check draws paths of at least two.
#[differentiable(check(path = -5.0..5.0, min_len = 2))]
fn headings(path: &[[f64; 2]]) -> Vec<f64> {
    let first = (path[1][1] - path[0][1]).atan2(path[1][0] - path[0][0] + 20.0);
    let mut out = Vec::with_capacity(path.len() - 1);
    for w in path.windows(2) {
        out.push((w[1][1] - w[0][1]).atan2(w[1][0] - w[0][0] + 20.0) - first);
    }
    out
}

/// A `Vec` argument taken by value.
#[differentiable]
fn owned_total(v: Vec<f64>, k: f64) -> f64 {
    k * v.iter().sum::<f64>()
}

/// `Vec` locals moved into it, one of them constant.
#[differentiable(check(x = -2.0..2.0, k = -2.0..2.0))]
fn moved_in(x: &[f64], k: f64) -> f64 {
    let v = vec![1.0, 2.0, x[0]];
    let w = vec![3.0; 2];
    owned_total(v, k) + owned_total(w, k)
}

/// Pushes in a nested loop, under a condition.
#[differentiable(check(x = -2.0..2.0))]
fn pairwise_rises(x: &[f64]) -> Vec<f64> {
    let mut out = Vec::new();
    for i in 0..x.len() {
        for j in 0..i {
            if x[i] > x[j] {
                out.push(x[i] - x[j]);
            }
        }
    }
    out
}

/// Pushes until a `break`, then read back.
#[differentiable(check(x = -2.0..2.0))]
fn until_large(x: &[f64]) -> f64 {
    let mut v = Vec::new();
    for &a in x {
        if a > 1.5 {
            break;
        }
        v.push(a * a);
    }
    let mut s = 0.0;
    for e in &v {
        s += e;
    }
    s + v.len() as f64
}

#[test]
fn moved_and_broken_out_of() {
    let x = [0.5, 1.0, 2.0, -1.0];
    let (y, (bx, bk)) = moved_in_vjp(&x, 2.0, 1.0);
    assert_eq!(y, moved_in(&x, 2.0));
    assert_eq!(bx, vec![2.0, 0.0, 0.0, 0.0]);
    assert_eq!(bk, 3.5 + 6.0);
    let (s, (b,)) = until_large_vjp(&x, 1.0);
    assert_eq!(s, until_large(&x));
    assert_eq!(b, vec![1.0, 2.0, 0.0, 0.0]);
}

/// Checks a function of a flat vector with a flat vector result: the
/// primal of both companions bit for bit, the JVP against central
/// differences of every element, and `⟨w, J v⟩ = ⟨Jᵀ w, v⟩`.
fn check_vec(
    x: &[f64],
    dir: &[f64],
    f: impl Fn(&[f64]) -> Vec<f64>,
    jvp: impl Fn(&[f64], &[f64]) -> (Vec<f64>, Vec<f64>),
    vjp: impl Fn(&[f64], Vec<f64>) -> (Vec<f64>, Vec<f64>),
) -> Result<(), TestCaseError> {
    let y = f(x);
    let (yj, dy) = jvp(x, dir);
    let bits = |v: &[f64]| v.iter().map(|a| a.to_bits()).collect::<Vec<_>>();
    prop_assert_eq!(bits(&y), bits(&yj), "JVP primal");
    prop_assert_eq!(dy.len(), y.len());
    let w: Vec<f64> = (0..y.len())
        .map(|i| 0.3 + 0.7 * ((i * 7) % 5) as f64)
        .collect();
    let (yv, bar) = vjp(x, w.clone());
    prop_assert_eq!(bits(&y), bits(&yv), "VJP primal");
    prop_assert_eq!(bar.len(), x.len());
    let h = 1e-6;
    let at = |s: f64| -> Vec<f64> { x.iter().zip(dir).map(|(a, d)| a + s * d).collect() };
    let (fp, fm) = (f(&at(h)), f(&at(-h)));
    // (The length may change where a filter's threshold lies inside the
    // stencil: no derivative there.)
    if fp.len() == y.len() && fm.len() == y.len() {
        for i in 0..y.len() {
            let fd = (fp[i] - fm[i]) / (2.0 * h);
            prop_assert!(
                (fd - dy[i]).abs() <= 1e-5 * (1.0 + dy[i].abs()),
                "element {i}: JVP {} against central differences {fd}",
                dy[i]
            );
        }
    }
    let lhs: f64 = bar.iter().zip(dir).map(|(b, d)| b * d).sum();
    let rhs: f64 = w.iter().zip(&dy).map(|(a, b)| a * b).sum();
    prop_assert!(
        (lhs - rhs).abs() <= 1e-12 * (1.0 + lhs.abs()),
        "⟨Jᵀw, v⟩ {lhs} ≠ ⟨w, Jv⟩ {rhs}"
    );
    Ok(())
}

/// Flat vectors of `1 + k*m` values: a scalar and `m` elements.
fn flat(per: usize, min: usize) -> impl Strategy<Value = (Vec<f64>, Vec<f64>)> {
    (min..8usize).prop_flat_map(move |n| {
        let len = 1 + per * n;
        (
            prop::collection::vec(-2.0..2.0f64, len),
            prop::collection::vec(-1.0..1.0f64, len),
        )
    })
}

fn pairs(v: &[f64]) -> Vec<[f64; 2]> {
    v.chunks(2).map(|c| [c[0], c[1]]).collect()
}

fn flat_pairs(v: &[[f64; 2]]) -> Vec<f64> {
    v.iter().flatten().copied().collect()
}

/// A function `(slice, scalar) -> Vec<f64>` as a function of `[k, x..]`.
macro_rules! slice_and_scalar {
    ($f:ident, $jvp:ident, $vjp:ident, $x:expr, $d:expr, $k:expr) => {
        check_vec(
            $x,
            $d,
            |x| $f(&x[1..], $k(x[0])),
            |x, d| $jvp(&x[1..], $k(x[0]), &d[1..], d[0]),
            |x, w| {
                let (y, (bx, bk)) = $vjp(&x[1..], $k(x[0]), w);
                (y, [vec![bk], bx].concat())
            },
        )
    };
}

proptest! {
    #[test]
    fn scaled_matches((x, d) in flat(1, 0)) {
        slice_and_scalar!(scaled, scaled_jvp, scaled_vjp, &x, &d, |k: f64| k)?;
    }

    #[test]
    fn mapped_matches((x, d) in flat(1, 0)) {
        slice_and_scalar!(mapped, mapped_jvp, mapped_vjp, &x, &d, |k: f64| k)?;
    }

    #[test]
    fn running_matches((x, d) in flat(1, 0)) {
        slice_and_scalar!(running, running_jvp, running_vjp, &x, &d, |k: f64| k)?;
    }

    #[test]
    fn smoothed_matches((x, d) in flat(1, 0)) {
        slice_and_scalar!(smoothed, smoothed_jvp, smoothed_vjp, &x, &d, |k: f64| k)?;
    }

    #[test]
    fn over_matches((x, d) in flat(1, 0)) {
        slice_and_scalar!(over, over_jvp, over_vjp, &x, &d, |k: f64| k)?;
    }

    #[test]
    fn scaled_copy_matches((x, d) in flat(1, 0)) {
        slice_and_scalar!(scaled_copy, scaled_copy_jvp, scaled_copy_vjp, &x, &d, |k: f64| k)?;
    }

    #[test]
    fn branchy_matches((x, d) in flat(1, 0)) {
        slice_and_scalar!(branchy, branchy_jvp, branchy_vjp, &x, &d, |k: f64| k + 1.0)?;
    }

    #[test]
    fn offset_matches((x, d) in flat(2, 1)) {
        check_vec(&x, &d,
            |x| flat_pairs(&offset(&pairs(&x[1..]), x[0])),
            |x, d| {
                let (y, dy) = offset_jvp(&pairs(&x[1..]), x[0], &pairs(&d[1..]), d[0]);
                (flat_pairs(&y), flat_pairs(&dy))
            },
            |x, w| {
                let (y, (bp, bd)) = offset_vjp(&pairs(&x[1..]), x[0], pairs(&w));
                (flat_pairs(&y), [vec![bd], flat_pairs(&bp)].concat())
            })?;
    }

    #[test]
    fn literal_matches(a in prop::array::uniform2(-2.0..2.0f64), p in -2.0..2.0f64,
                       d in prop::array::uniform3(-1.0..1.0f64)) {
        let x = [a[0], a[1], p];
        check_vec(&x, &d,
            |x| literal([x[0], x[1]], x[2]),
            |x, d| literal_jvp([x[0], x[1]], x[2], [d[0], d[1]], d[2]),
            |x, w| {
                let (y, (ba, bp)) = literal_vjp([x[0], x[1]], x[2], w);
                (y, vec![ba[0], ba[1], bp])
            })?;
    }

    #[test]
    fn composed_matches((x, d) in flat(1, 0)) {
        check_vec(&x, &d,
            |x| vec![composed(&x[1..], x[0])],
            |x, d| {
                let (y, dy) = composed_jvp(&x[1..], x[0], &d[1..], d[0]);
                (vec![y], vec![dy])
            },
            |x, w| {
                let (y, (bx, bk)) = composed_vjp(&x[1..], x[0], w[0]);
                (vec![y], [vec![bk], bx].concat())
            })?;
    }
}

#[test]
fn empty_inputs_give_empty_results() {
    let (y, dy) = scaled_jvp(&[], 2.0, &[], 1.0);
    assert!(y.is_empty() && dy.is_empty());
    let (y, (bx, bk)) = mapped_vjp(&[], 2.0, vec![]);
    assert!(y.is_empty() && bx.is_empty());
    assert_eq!(bk, 0.0);
}

#[test]
#[should_panic(expected = "the cotangent has 2 elements for a result of 3")]
fn a_cotangent_of_another_length_is_refused() {
    let _ = scaled_vjp(&[1.0, 2.0, 3.0], 1.0, vec![1.0, 1.0]);
}

#[test]
fn a_pullback_takes_a_shorter_cotangent_as_zeros_after_it() {
    let x = [0.5, -1.0, 2.0];
    let (_, pb) = scaled_pullback(&x, 1.5);
    let (bx, bk) = pb(vec![1.0]);
    assert_eq!(bx, vec![2.0 * 1.5 * 0.5, 0.0, 0.0]);
    assert_eq!(bk, 0.25);
}

#[test]
fn the_pullback_outlives_its_input() {
    let pb = {
        let x = vec![0.5, -1.0];
        scaled_pullback(&x, 1.5).1
    };
    let (bx, _) = pb(vec![1.0, 1.0]);
    assert_eq!(bx, vec![1.5, -3.0]);
}
