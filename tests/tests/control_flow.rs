//! Branches, early returns, mutation and loops: every form checked by
//! finite differences, the dot-product identity and bit-equal primals
//! (adrift::check::gradient via `corpus!`), plus the documented behaviour
//! at branch boundaries.

// The corpus writes these forms on purpose, to exercise the macro on them.
#![allow(
    clippy::assign_op_pattern,
    clippy::neg_cmp_op_on_partial_ord,
    clippy::needless_range_loop
)]

use adrift::{Tangent, check, differentiable};
use adrift_tests::{corpus, direction, random_like, strategies};
use adrift_vehicle::tyre::{Tyre, pacejka};
use proptest::prelude::*;

corpus! {
    if_statement(x: f64 = -2.0..2.0) -> f64 {
        let mut y = x * 2.0;
        if x > 0.5 {
            y = y.sin();
        } else {
            y += x * x;
        }
        y * x
    }
    if_without_else(x: f64 = -2.0..2.0) -> f64 {
        let mut y = x;
        if x < 0.0 {
            y = -y * 3.0;
        }
        y.exp()
    }
    if_expression(x: f64 = -2.0..2.0, y: f64 = -2.0..2.0) -> f64 {
        let z = if x < y { x * y } else if x > 1.0 { x.exp() } else { y - x };
        z * 2.0
    }
    nested_branches(x: f64 = -2.0..2.0, y: f64 = -2.0..2.0) -> f64 {
        let mut a = x;
        let mut b = y;
        if x > 0.0 && y > 0.0 {
            if x > y {
                a = a * b;
            } else {
                b = b.sin();
            }
        } else if !(x > -1.0) || y < -1.5 {
            a = a.cos() + b;
            b *= 2.0;
        }
        a * b
    }
    branch_values_with_calls(alpha: f64 = -0.3..0.3, t: Tyre = strategies::tyre()) -> f64 {
        let fy = if alpha > 0.0 { pacejka(alpha, 4000.0, &t) } else { -pacejka(-alpha, 4000.0, &t) };
        fy / 4000.0
    }
    block_expression(x: f64 = -2.0..2.0) -> f64 {
        let y = {
            let t = x * 2.0;
            t.sin()
        };
        y + x
    }
    early_returns(x: f64 = -2.0..2.0) -> f64 {
        let a = x * 2.0;
        if a > 1.0 {
            return a.sin();
        }
        let b = a + 1.0;
        if b < 0.0 {
            let c = b * b;
            return c * x;
        }
        b.exp()
    }
    return_at_the_end(x: f64 = -2.0..2.0) -> f64 {
        let y = x * x;
        return y.sin();
    }
    array_mutation(x: [f64; 3] = [-2.0..2.0, -2.0..2.0, -2.0..2.0]) -> [f64; 3] {
        let mut a = x;
        a[0] = a[1] * 2.0;
        a[2] += a[0];
        a[1] *= a[2];
        a
    }
    struct_mutation(t: Tyre = strategies::tyre()) -> Tyre {
        let mut u = t;
        u.b *= 2.0;
        u.mu = u.b * u.c;
        u.e -= u.mu / 10.0;
        u
    }
    for_constant_range(x: [f64; 4] = [-2.0..2.0, -2.0..2.0, -2.0..2.0, -2.0..2.0]) -> f64 {
        let mut s = 0.0;
        for i in 0..4 {
            s += x[i] * x[i];
        }
        s.sqrt() + 1.0
    }
    for_inclusive_and_rev(x: [f64; 4] = [-2.0..2.0, -2.0..2.0, -2.0..2.0, -2.0..2.0]) -> f64 {
        let mut s = 0.0;
        for i in (1..=3).rev() {
            s = s * x[i] + x[i - 1];
        }
        s
    }
    for_over_array(x: [f64; 3] = [-2.0..2.0, -2.0..2.0, -2.0..2.0]) -> f64 {
        let mut p = 1.0;
        for v in x {
            p *= v + 3.0;
        }
        p
    }
    for_over_iter(x: [f64; 3] = [-2.0..2.0, -2.0..2.0, -2.0..2.0]) -> f64 {
        let mut s = 0.0;
        for v in x.iter() {
            s += *v * v.sin();
        }
        s
    }
    loop_with_branches(x: f64 = -1.0..1.0) -> f64 {
        let mut y = x;
        let mut z = 0.0;
        for k in 0..6 {
            if y > 0.0 {
                y = y * 0.5 - 0.1;
            } else {
                y = y * y + 0.2;
                z += y;
            }
            z = z * 0.9 + (k as f64) * y;
        }
        y + z
    }
    nested_loops(x: [f64; 3] = [-2.0..2.0, -2.0..2.0, -2.0..2.0]) -> f64 {
        let mut s = 0.0;
        for i in 0..3 {
            for j in 0..3 {
                s += x[i] * x[j] * ((i + j) as f64);
            }
        }
        s
    }
    loop_mutating_array(x: [f64; 4] = [-1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0]) -> [f64; 4] {
        let mut a = x;
        for i in 1..4 {
            a[i] = a[i] + a[i - 1] * 0.5;
        }
        a
    }
    while_fixed_count(x: f64 = 0.5..4.0) -> f64 {
        // Newton's iteration for the square root, a fixed number of steps.
        let mut y = x;
        let mut k = 0;
        while k < 8 {
            y = 0.5 * (y + x / y);
            k += 1;
        }
        y
    }
    while_data_dependent(x: f64 = 0.6..50.0) -> f64 {
        // Halve until below 1; y·s stays x, so the result is smooth.
        let mut y = x;
        let mut s = 1.0;
        while y > 1.0 {
            y = y / 2.0;
            s *= 2.0;
        }
        let r = y * s;
        r.sin() * r
    }
}

/// Integer arguments as loop bounds: a run-time trip count (a `Vec` tape).
#[differentiable]
pub fn runtime_bound(x: [f64; 5], n: usize) -> f64 {
    let mut s = 0.0;
    for i in 0..n {
        s = s * 0.5 + x[i].sin();
    }
    s
}

/// `match` on an integer argument and on a plain enum.
#[derive(Clone, Copy, PartialEq)]
pub enum Model {
    Linear,
    Cubic,
    Saturating,
}

#[differentiable]
pub fn by_model(x: f64, model: Model, k: usize) -> f64 {
    let base = match model {
        Model::Linear => x * 2.0,
        Model::Cubic => x * x * x,
        Model::Saturating => x.tanh(),
    };
    match k {
        0 => base,
        1 | 2 => base * x,
        6.. => {
            let t = base.exp();
            t - 1.0
        }
        _ => -base,
    }
}

fn check_scalar(
    f: impl Fn(f64) -> f64,
    jvp: impl Fn(f64, f64) -> (f64, f64),
    vjp: impl Fn(f64, f64) -> (f64, f64),
    x: f64,
) {
    check::gradient(
        |x: &f64| f(*x),
        |x: &f64, v: &f64| jvp(*x, *v),
        |x: &f64, w: &f64| vjp(*x, *w),
        &x,
        &0.7,
        &1.3,
    )
    .assert_ok();
}

#[test]
fn match_on_integers_and_enums() {
    for model in [Model::Linear, Model::Cubic, Model::Saturating] {
        for k in [0, 1, 2, 3, 7] {
            check_scalar(
                |x| by_model(x, model, k),
                |x, v| by_model_jvp(x, model, k, v),
                |x, w| {
                    let (y, (b,)) = by_model_vjp(x, model, k, w);
                    (y, b)
                },
                0.4,
            );
        }
    }
}

proptest! {
    #[test]
    fn runtime_trip_counts(x in [-2.0..2.0f64, -2.0..2.0, -2.0..2.0, -2.0..2.0, -2.0..2.0], n in 0usize..=5, seed in any::<u64>()) {
        let report = check::gradient(
            |x: &[f64; 5]| runtime_bound(*x, n),
            |x: &[f64; 5], v: &[f64; 5]| runtime_bound_jvp(*x, n, *v),
            |x: &[f64; 5], w: &f64| {
                let (y, (b,)) = runtime_bound_vjp(*x, n, *w);
                (y, b)
            },
            &x, &direction(&x, seed), &random_like(&0.0, seed ^ 5),
        );
        prop_assert!(report.result().is_ok(), "{:?}: {:#?}", report.result(), report);
    }
}

/// At a branch boundary the derivative is that of the branch taken, which
/// is the branch the primal takes: `x > 0.5` is false at exactly 0.5.
#[test]
fn branch_boundary_takes_the_branch_of_the_primal() {
    let x = 0.5;
    let (y, dy) = if_statement::f_jvp(x, 1.0);
    assert_eq!(y, if_statement::f(x));
    // The else branch: y = 2x + x², result y·x, derivative 6x² + 3x²... by hand:
    // d/dx[(2x + x²)·x] = 4x + 3x² at x = 0.5.
    assert_eq!(dy, 4.0 * x + 3.0 * x * x);
    let (_, (bar,)) = if_statement::f_vjp(x, 1.0);
    assert_eq!(bar, dy);
}

// Counts heap allocations per thread, so a test can pin "no allocation"
// for a fixed trip count (and see the `Vec` tape of a run-time trip count).
#[global_allocator]
static ALLOCATOR: adrift_tests::alloc::Counting = adrift_tests::alloc::Counting;

fn allocations(f: impl FnOnce()) -> usize {
    adrift_tests::alloc::measure(f).1.allocations
}

/// A loop with a compile-time trip count keeps its tape in a fixed-size
/// array inside the pullback closure: the reverse mode allocates nothing.
/// A run-time trip count uses a `Vec`, which this check does see.
#[test]
fn fixed_trip_tape_does_not_allocate() {
    let fixed = allocations(|| {
        let (_, pb) = for_constant_range::f_pullback([0.1, 0.2, 0.3, 0.4]);
        std::hint::black_box(pb(1.0));
        let (_, pb) = for_over_array::f_pullback([0.1, 0.2, 0.3]);
        std::hint::black_box(pb(1.0));
    });
    assert_eq!(fixed, 0);
    let dynamic = allocations(|| {
        let (_, pb) = runtime_bound_pullback([0.1, 0.2, 0.3, 0.4, 0.5], 4);
        std::hint::black_box(pb(1.0));
    });
    assert!(dynamic >= 1);
    let _ = Tyre::zero();
    // A bound held in a local bound to a literal is a compile-time count
    // too; a run-time count allocates its tape once, its length known.
    let local = allocations(|| {
        let (_, pb) = local_literal_bound_pullback(0.3);
        std::hint::black_box(pb(1.0));
    });
    assert_eq!(local, 0);
    let once = allocations(|| {
        let (_, pb) = runtime_bound_pullback([0.1, 0.2, 0.3, 0.4, 0.5], 5);
        std::hint::black_box(pb(1.0));
    });
    assert_eq!(once, 1);
}

/// `let n = 20; for _ in 0..n`: the bound is a literal in a local.
#[adrift::differentiable]
pub fn local_literal_bound(x: f64) -> f64 {
    let n = 20;
    let mut s = x;
    for _ in 0..n {
        s = s.sin() + x;
    }
    s
}

corpus! {
    local_bound(x: f64 = -1.0..1.0) -> f64 { local_literal_bound(x) }
}

// Regressions found in review: shadowing inside loops, arms and blocks;
// short-circuit evaluation; negative and outer-constant bounds; `return` in
// an expression arm; the evaluation order of compound assignment; a user
// variable named like the update scratch.
pub const HI: usize = 3;

corpus! {
    // A constant array filled in a loop, and one used as an offset.
    repeat_filled_in_a_loop(x: [f64; 3] = [-2.0..2.0, -2.0..2.0, -2.0..2.0]) -> [f64; 3] {
        let mut y = [0.0; 3];
        for i in 0..3 {
            y[i] = x[i].sin() * x[2 - i];
        }
        let b = [-1.5; 3];
        [y[0] + b[0], y[1] * b[1], y[2] - x[0] * b[2]]
    }
    repeat_accumulated(x: f64 = -2.0..2.0) -> f64 {
        let mut acc = [0.5; 4];
        for i in 0..4 {
            acc[i] += x * (i as f64);
        }
        acc[0] * acc[1] + acc[2] * acc[3]
    }
    shadowing_inside_a_loop(x: f64 = -1.0..1.0) -> f64 {
        let mut s = 1.0;
        let mut acc = 0.0;
        for _ in 0..3 {
            s = s * x;
            let s = s + 1.0;
            acc += s;
        }
        acc + s
    }
    shadowing_inside_an_arm(x: f64 = -1.0..1.0) -> f64 {
        let mut y = x;
        let mut z = 0.0;
        if x > 0.0 {
            y *= 3.0;
            let y = y + 1.0;
            z = y;
        }
        y + z
    }
    shadowing_inside_a_block(x: f64 = -1.0..1.0) -> f64 {
        let mut y = x;
        {
            y *= 3.0;
            let y = 2.0;
            let _ = y;
        }
        y
    }
    short_circuit_guards_an_index(x: [f64; 3] = [0.1..0.9, 0.1..0.9, 0.1..0.9]) -> f64 {
        let mut acc = 0.5;
        let mut k = 0;
        while k < 3 && x[k] * acc < 10.0 {
            acc = acc + x[k];
            k += 1;
        }
        acc
    }
    negative_and_outer_bounds(x: [f64; 5] = [-1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0]) -> f64 {
        const LO: i32 = -2;
        let mut s = 0.0;
        for i in LO..2 {
            s = s * 0.5 + x[(i + 2) as usize];
        }
        for j in 0..HI {
            s += x[HI - 1 - j] * (j as f64);
        }
        s
    }
    compound_right_side_first(x: f64 = -1.0..1.0) -> f64 {
        let mut s = x;
        s += {
            s *= 2.0;
            s
        };
        s
    }
    user_variable_named_updated(x: f64 = -1.0..1.0, y: f64 = -1.0..1.0) -> f64 {
        let updated = [x * y, x + 1.0];
        let mut b = [x, y];
        b[0] = updated[1];
        b[0] * b[1]
    }
}

#[differentiable]
#[allow(clippy::single_match)]
pub fn return_in_an_expression_arm(x: f64, n: usize) -> f64 {
    match n {
        0 => return x.sin(),
        _ => {}
    }
    x * 2.0
}

#[test]
fn return_in_an_expression_arm_works() {
    for n in 0..2 {
        check_scalar(
            |x| return_in_an_expression_arm(x, n),
            |x, v| return_in_an_expression_arm_jvp(x, n, v),
            |x, w| {
                let (y, (b,)) = return_in_an_expression_arm_vjp(x, n, w);
                (y, b)
            },
            0.3,
        );
    }
}

/// A 199-step scan around a 50-step solve: the outer loop's tape is on the
/// heap (a literal range longer than 64), so the reverse sweep fits a test
/// thread's 2 MB stack (as a fixed-size array of 199 × 50 records it did not).
#[adrift::differentiable]
pub fn scan_of_solves(b: f64, c: f64) -> f64 {
    let mut total = 0.0;
    for k in 1..200 {
        let target = 0.004 * k as f64;
        let mut s = 0.01;
        for _ in 0..50 {
            let x = b * s;
            let r = (c * x.atan()).sin() - target;
            s -= 0.5 * r / ((c * x.atan()).cos() * c * b / (1.0 + x * x));
        }
        total += s * 1e-2;
    }
    total
}

#[test]
fn nested_constant_loops_fit_a_test_threads_stack() {
    let (b, c) = (10.0, 1.4);
    let (y, (db, dc)) = scan_of_solves_vjp(b, c, 1.0);
    assert_eq!(y, scan_of_solves(b, c));
    let h = 1e-6;
    let fd_b = (scan_of_solves(b + h, c) - scan_of_solves(b - h, c)) / (2.0 * h);
    let fd_c = (scan_of_solves(b, c + h) - scan_of_solves(b, c - h)) / (2.0 * h);
    assert!((db - fd_b).abs() <= 1e-6 * fd_b.abs(), "{db} vs {fd_b}");
    assert!((dc - fd_c).abs() <= 1e-6 * fd_c.abs(), "{dc} vs {fd_c}");
    // One allocation: the outer tape, its length known up front.
    let n = allocations(|| {
        let (_, pb) = scan_of_solves_pullback(b, c);
        std::hint::black_box(pb(1.0));
    });
    assert_eq!(n, 1);
}
