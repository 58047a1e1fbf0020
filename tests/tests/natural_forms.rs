//! Forms engineers write without thinking about differentiation: `mut`
//! arguments, loops over `&arr`, `for &x in arr.iter()`, `.enumerate()`.
//! Each under finite differences, the dot-product identity and bit-equal
//! primals.

use adrift_tests::corpus;

corpus! {
    // A `mut` argument is a local copy: the input itself is not changed.
    mut_scalar(x: f64 = -2.0..2.0, k: f64 = 0.5..2.0) -> f64 { scaled_twice(x, k) }
    mut_argument_loop(x: [f64; 3] = [-1.0..1.0, -1.0..1.0, -1.0..1.0], g: f64 = 0.5..1.5) -> f64 {
        damp(x, g)
    }
    // `for w in &xs` and `for &v in xs.iter()`.
    borrowed_loop(x: [f64; 3] = [-1.0..1.0, -1.0..1.0, -1.0..1.0]) -> f64 {
        let mut s = 0.0;
        for w in &x {
            s += *w * w.sin();
        }
        for &v in x.iter() {
            s = s * 0.5 + v;
        }
        s
    }
    // `.enumerate()`: the index is the element's position, also reversed.
    enumerated(x: [f64; 4] = [-1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0]) -> f64 {
        let mut s = 0.0;
        for (i, v) in x.iter().enumerate() {
            s += v * (i as f64 + 1.0);
        }
        for (i, &v) in x.iter().enumerate().rev() {
            if i % 2 == 0 {
                s *= v.cos();
            }
        }
        s
    }
}

/// A scalar `mut` argument, changed twice.
#[adrift::differentiable]
pub fn scaled_twice(mut x: f64, k: f64) -> f64 {
    let y = x;
    x *= k;
    x += y.sin();
    x * y
}

/// `mut x`: the body works on a local copy; assignments version it. (The
/// index loop is the form under test.)
#[allow(clippy::needless_range_loop)]
#[adrift::differentiable]
pub fn damp(mut x: [f64; 3], mut g: f64) -> f64 {
    for i in 0..3 {
        x[i] *= g + i as f64;
        g *= 0.9;
    }
    x[0] + x[1] * x[2] + g
}

#[test]
fn mut_arguments_leave_the_inputs_alone() {
    let x = [0.5, -0.25, 1.0];
    let (y, (bx, bg)) = damp_vjp(x, 1.2, 1.0);
    assert_eq!(y, damp(x, 1.2));
    // d/dx0 = g (its value when x[0] was scaled).
    assert!((bx[0] - 1.2).abs() < 1e-15);
    assert!(bg.is_finite());
}

// Closures defined in the body and called there, inlined at each call.
corpus! {
    // The combined-slip weighting of the magic formula, as a closure.
    combined_slip_weight(kappa: f64 = -0.3..0.3, alpha: f64 = -0.2..0.2, b: f64 = 5.0..15.0, c: f64 = 1.0..1.5) -> f64 {
        let shape = |x: f64| (c * (b * x).atan()).cos();
        shape(kappa) * shape(alpha) / shape(0.0)
    }
    // Called in a loop, capturing a value computed before it.
    closure_in_loop(x: [f64; 3] = [-1.0..1.0, -1.0..1.0, -1.0..1.0], k: f64 = 0.5..2.0) -> f64 {
        let k2 = k * k;
        let f = |v: f64| v * k2 + v.sin();
        let mut s = 0.0;
        for v in x {
            s += f(v);
        }
        s
    }
    // A `move` closure keeps the value it captured, whatever happens after.
    move_closure(x: f64 = -2.0..2.0, g: f64 = 0.5..2.0) -> f64 {
        let mut gain = g;
        let scaled = move |v: f64| v * gain;
        gain *= 3.0;
        scaled(x) + gain
    }
    // Untyped parameters, a block body, a closure calling a closure.
    nested_closures(x: f64 = -2.0..2.0) -> f64 {
        let sq = |v| v * v;
        let poly = |v: f64| {
            let s = sq(v);
            s * v + 2.0 * s
        };
        poly(x) + sq(x + 1.0)
    }
}

#[test]
fn a_move_closure_keeps_its_captured_value() {
    // d/dg of x·g + 3g is x + 3, with the closure's gain the value at its definition.
    let (y, d) = move_closure::f_jvp(1.5, 2.0, 0.0, 1.0);
    assert_eq!(y, 1.5 * 2.0 + 6.0);
    assert!((d - 4.5).abs() < 1e-15);
}

// Iterator chains over arrays, differentiated as the loops they mean.
corpus! {
    iter_sum(x: [f64; 4] = [-1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0]) -> f64 {
        x.iter().sum::<f64>() * x[0]
    }
    iter_product(x: [f64; 3] = [0.5..2.0, 0.5..2.0, 0.5..2.0]) -> f64 {
        let p: f64 = x.iter().product();
        p + x.into_iter().sum::<f64>()
    }
    map_sum(x: [f64; 3] = [-1.0..1.0, -1.0..1.0, -1.0..1.0], k: f64 = 0.5..2.0) -> f64 {
        x.iter().map(|v| v * v * k).sum::<f64>() + x.iter().map(|&v| v.sin()).sum::<f64>()
    }
    map_sum_typed(x: [f64; 3] = [-1.0..1.0, -1.0..1.0, -1.0..1.0]) -> f64 {
        x.iter().map(|v: &f64| (*v).exp()).sum()
    }
    fold_energy(x: [f64; 3] = [-1.0..1.0, -1.0..1.0, -1.0..1.0], damping: f64 = 0.1..0.9) -> f64 {
        x.iter().fold(0.0, |acc, v| acc * damping + v * v)
    }
}

/// Passive fields: a wheel's flag and side are configuration in the
/// parameter struct, decisions in the code, and carry no derivative.
#[derive(Clone, Copy, Debug, PartialEq, adrift::Tangent)]
pub enum Side {
    Left,
    Right,
}

#[derive(Clone, Copy, Debug, PartialEq, adrift::Tangent)]
pub struct Wheel {
    pub steered: bool,
    pub side: Side,
    pub c: f64,
    pub y: f64,
}

/// The yaw moment of an axle's lateral forces about the centre line.
#[adrift::differentiable]
pub fn axle_moment(w: [Wheel; 2], steer: f64) -> f64 {
    let mut m = 0.0;
    for wheel in &w {
        let delta = if wheel.steered { steer } else { 0.0 };
        let arm = match wheel.side {
            Side::Left => wheel.y,
            Side::Right => -wheel.y,
        };
        m += wheel.c * delta.sin() * arm;
    }
    m
}

fn wheel(steered: bool, side: Side) -> impl proptest::strategy::Strategy<Value = Wheel> {
    use proptest::strategy::Strategy;
    (0.5..2.0f64, 0.5..1.0f64).prop_map(move |(c, y)| Wheel {
        steered,
        side,
        c,
        y,
    })
}

corpus! {
    passive_fields(
        front: [Wheel; 2] = [wheel(true, Side::Left), wheel(true, Side::Right)],
        rear: [Wheel; 2] = [wheel(false, Side::Left), wheel(false, Side::Right)],
        steer: f64 = -0.2..0.2
    ) -> f64 {
        axle_moment(front, steer) + axle_moment(rear, steer) + front[0].c * rear[1].y
    }
}

#[test]
fn passive_fields_have_no_slot_and_stay_the_primal_s() {
    assert_eq!(<Wheel as adrift::Tangent>::DIM, 2);
    assert_eq!(adrift::names::<Wheel>("w"), ["w.c", "w.y"]);
    let w = [
        Wheel {
            steered: true,
            side: Side::Left,
            c: 1.0,
            y: 0.8,
        },
        Wheel {
            steered: false,
            side: Side::Right,
            c: 1.0,
            y: 0.8,
        },
    ];
    // Only the steered wheel turns: d/d steer = c·cos(δ)·y of the left one.
    let (_, (bar_w, bar_steer)) = axle_moment_vjp(w, 0.1, 1.0);
    assert!((bar_steer - 0.8 * 0.1f64.cos()).abs() < 1e-15);
    assert_eq!(bar_w[1].c, 0.0);
    // The cotangent's passive fields hold their zero.
    assert!(!bar_w[0].steered && bar_w[1].side == Side::Left);
}

/// Magic-formula coefficients, passed by reference as engineers do.
#[derive(Clone, Copy, Debug, PartialEq, adrift::Tangent)]
pub struct Tyre {
    pub b: f64,
    pub c: f64,
    pub mu: f64,
}

/// A worn tyre: a local copy of the coefficients, changed.
#[adrift::differentiable]
pub fn worn_force(alpha: f64, t: &Tyre) -> f64 {
    let mut w = *t;
    w.mu *= 0.9;
    w.b -= 0.5;
    -w.mu * (w.c * (w.b * alpha).atan()).sin()
}

/// The coefficients unpacked by a struct pattern.
#[adrift::differentiable]
pub fn unpacked_force(alpha: f64, t: &Tyre) -> f64 {
    let Tyre { b, c, mu: grip } = *t;
    -grip * (c * (b * alpha).atan()).sin()
}

fn tyre() -> impl proptest::strategy::Strategy<Value = Tyre> {
    use proptest::strategy::Strategy;
    (4.0..12.0f64, 1.1..1.9f64, 0.5..1.2f64).prop_map(|(b, c, mu)| Tyre { b, c, mu })
}

corpus! {
    copy_of_reference(alpha: f64 = -0.3..0.3, t: Tyre = tyre()) -> f64 { worn_force(alpha, &t) }
    struct_pattern(alpha: f64 = -0.3..0.3, t: Tyre = tyre()) -> f64 { unpacked_force(alpha, &t) }
}

/// A wet-road variant by struct update from the dry tyre.
#[adrift::differentiable]
pub fn wet_force(alpha: f64, t: &Tyre, wet: f64) -> f64 {
    let w = Tyre {
        mu: t.mu * wet,
        ..*t
    };
    let v = Tyre { b: w.b + 1.0, ..w };
    -v.mu * (v.c * (v.b * alpha).atan()).sin()
}

corpus! {
    struct_update(alpha: f64 = -0.3..0.3, t: Tyre = tyre(), wet: f64 = 0.5..1.0) -> f64 { wet_force(alpha, &t, wet) }
}

/// `let w = &wheels[i];`: a read-only view of part of an input.
#[adrift::differentiable]
pub fn front_load_share(wheels: [Wheel; 2], i: usize) -> f64 {
    let w = &wheels[i];
    let other: &Wheel = &wheels[1 - i];
    w.c * w.y / (w.c * w.y + other.c * other.y)
}

corpus! {
    borrowed_part(
        front: [Wheel; 2] = [wheel(true, Side::Left), wheel(true, Side::Right)]
    ) -> f64 {
        front_load_share(front, 0) + 2.0 * front_load_share(front, 1)
    }
}

/// Closures are scoped like any binding: one defined in a block or an arm
/// does not replace an outer one of the same name after it.
#[adrift::differentiable]
pub fn scoped_closures(x: f64) -> f64 {
    let f = |v: f64| v * 3.0;
    let inner = {
        let f = |v: f64| v.sin();
        f(x)
    };
    let arm = if x > 0.0 {
        let f = |v: f64| v * v;
        f(x)
    } else {
        f(x) * 2.0
    };
    f(x) + inner + arm
}

corpus! {
    closure_scopes(x: f64 = -2.0..2.0) -> f64 { scoped_closures(x) }
}

#[test]
fn closures_follow_rust_s_scopes() {
    for x in [-1.5, 0.7] {
        let (y, _) = scoped_closures_jvp(x, 1.0);
        assert_eq!(y, scoped_closures(x));
    }
}

// `zip` over two arrays, also with references, enumerate and reversal.
corpus! {
    zipped(x: [f64; 3] = [-1.0..1.0, -1.0..1.0, -1.0..1.0], y: [f64; 3] = [-1.0..1.0, -1.0..1.0, -1.0..1.0]) -> f64 {
        let mut s = 0.0;
        for (a, b) in x.iter().zip(&y) {
            s += a * b.sin();
        }
        for (&a, &b) in x.iter().zip(y.iter()).rev() {
            s = s * 0.5 + a - b;
        }
        for (i, (a, b)) in x.iter().zip(y).enumerate() {
            s += (i as f64) * a * b;
        }
        s
    }
    // The shorter array decides, as `zip` does.
    zipped_unequal(x: [f64; 2] = [-1.0..1.0, -1.0..1.0], y: [f64; 3] = [-1.0..1.0, -1.0..1.0, -1.0..1.0]) -> f64 {
        let mut s = y[2];
        for (a, b) in y.iter().zip(&x) {
            s += a * b;
        }
        s
    }
}

/// Passive fields in struct literals and updates: the configuration is
/// part of the value built, the derivative flows through the rest.
#[adrift::differentiable]
pub fn mirrored_moment(w: Wheel, steer: f64) -> f64 {
    let right = Wheel {
        steered: w.steered,
        side: Side::Right,
        c: w.c * 1.1,
        y: w.y,
    };
    let unsteered = Wheel {
        steered: false,
        ..right
    };
    axle_moment([w, right], steer) + axle_moment([unsteered, w], steer)
}

corpus! {
    passive_literals(w: Wheel = wheel(true, Side::Left), steer: f64 = -0.2..0.2) -> f64 {
        mirrored_moment(w, steer)
    }
}

/// A `#[differentiable]` helper for iterator chains by name.
#[adrift::differentiable]
pub fn squared(v: f64) -> f64 {
    v * v
}

#[adrift::differentiable]
pub fn energy(acc: f64, v: f64) -> f64 {
    0.5 * acc + v * v
}

corpus! {
    // Functions by path in `map` and `fold`, as well as closures.
    chains_by_path(x: [f64; 3] = [-1.0..1.0, -1.0..1.0, -1.0..1.0]) -> f64 {
        x.into_iter().map(f64::sin).sum::<f64>()
            + x.into_iter().map(squared).sum::<f64>()
            + x.into_iter().fold(0.0, energy)
    }
}

corpus! {
    // Const generics: one axle function for any number of wheels.
    const_generic_axle(w3: [f64; 3] = [0.5..2.0, 0.5..2.0, 0.5..2.0], w5: [f64; 5] = [0.5..2.0, 0.5..2.0, 0.5..2.0, 0.5..2.0, 0.5..2.0], a: f64 = -0.3..0.3) -> f64 {
        axle_n(w3, a) + axle_n(w5, 0.5 * a) * axle_n([a, 1.0], a)
    }
}

/// Generic over the number of wheels: every companion takes `N` too.
#[adrift::differentiable]
pub fn axle_n<const N: usize>(c: [f64; N], alpha: f64) -> f64 {
    let mut f = 0.0;
    for (i, ci) in c.iter().enumerate() {
        f += ci * (alpha * (1.0 + 0.1 * i as f64)).atan();
    }
    let mut m = [0.0; N];
    for i in 0..N {
        m[i] = c[i] * alpha;
    }
    f + m.iter().sum::<f64>() / N as f64
}

corpus! {
    // `xs.map(|v| ..)` on arrays, also changing the element type.
    array_map(x: [f64; 3] = [-1.0..1.0, -1.0..1.0, -1.0..1.0], k: f64 = 0.5..2.0) -> [f64; 3] {
        let y = x.map(|v| (k * v).sin());
        let z = y.map(f64::cos);
        [z[0] * y[1], z[1] + y[2], z[2] * k]
    }
    array_map_struct(w: [Wheel; 2] = [wheel(true, Side::Left), wheel(false, Side::Right)], a: f64 = -0.3..0.3) -> f64 {
        let loads = w.map(|x| x.c * a.cos());
        loads[0] * w[1].y + loads[1] * loads[0]
    }
}

corpus! {
    // Two desugared chains in one function after an early return (each
    // desugaring binds the same hidden names; they must stay distinct).
    two_chains_after_return(x: [f64; 3] = [-1.0..1.0, -1.0..1.0, -1.0..1.0], y: f64 = -1.0..1.0) -> f64 {
        let mut v = y;
        if v > 0.9 {
            return v * 2.0;
        }
        let m = x.map(|a| (a + v).sin());
        v += x.iter().map(|a| (a * 0.5).sin()).sum::<f64>() * 0.25;
        v * m[0] + x.iter().fold(0.0, |acc, a| acc + a * m[1])
    }
}

corpus! {
    // Nested arrays `m[i][j]` (a 3×3 matrix times a vector) and tuple fields.
    nested_arrays(m: [[f64; 3]; 3] = [[-1.0..1.0, -1.0..1.0, -1.0..1.0], [-1.0..1.0, -1.0..1.0, -1.0..1.0], [-1.0..1.0, -1.0..1.0, -1.0..1.0]], v: [f64; 3] = [-1.0..1.0, -1.0..1.0, -1.0..1.0]) -> [f64; 3] {
        let mut out = [0.0; 3];
        for i in 0..3 {
            for j in 0..3 {
                out[i] += m[i][j] * v[j];
            }
        }
        let mut n = m;
        n[1][2] = out[0].sin();
        [out[0] + n[1][2], out[1] * n[2][0], out[2]]
    }
    tuple_fields(s: (f64, f64) = (-1.0..1.0, -1.0..1.0), k: f64 = 0.5..2.0) -> (f64, f64) {
        let mut t = s;
        t.0 *= k;
        t.1 = t.0.sin() + s.1;
        (t.1 * t.0, s.0 + t.1)
    }
}

// Tests of a number are decisions (`x.is_finite()`), and printing is the
// plain function's: the companions compute the same values silently.
corpus! {
    guarded_by_tests(x: f64 = -2.0..2.0, y: f64 = -2.0..2.0) -> f64 {
        let r = x * y;
        let safe = if r.is_finite() && !r.is_nan() && x.is_normal() { r } else { 0.0 };
        if y.is_sign_negative() || x.is_infinite() { safe - y.sin() } else { safe * x.cos() }
    }
    printed_on_the_way(x: f64 = -2.0..2.0, k: f64 = 0.5..2.0) -> f64 {
        let y = x * k;
        println!("y = {y}");
        eprintln!("k = {k}");
        dbg!(y);
        y.sin() + k
    }
}

// `a.midpoint(b)`, `a.div_euclid(b)` (piecewise constant, like `floor`),
// and `f64::from` of an integer field of a struct.
corpus! {
    halfway(a: f64 = -2.0..2.0, b: f64 = -2.0..2.0) -> f64 {
        a.midpoint(b) * b + f64::midpoint(a, 1.0)
    }
    euclid_steps(x: f64 = 0.1..9.9, w: f64 = 1.1..2.9) -> f64 {
        // The step count is a decision; the remainder carries the slope.
        let n = x.div_euclid(w);
        x - n * w + n
    }
    geared(x: f64 = 0.5..2.0, g: Gear = gear()) -> f64 { wheel_speed(x, &g) }
}

/// A gearbox stage: the ratio's teeth counts are integers.
#[derive(Clone, Copy, Debug, adrift::Tangent)]
pub struct Gear {
    pub teeth_in: u32,
    pub teeth_out: u32,
    pub efficiency: f64,
}

fn gear() -> impl proptest::strategy::Strategy<Value = Gear> {
    use proptest::prelude::*;
    (10u32..40, 10u32..40, 0.8..0.99).prop_map(|(a, b, e)| Gear {
        teeth_in: a,
        teeth_out: b,
        efficiency: e,
    })
}

#[adrift::differentiable]
pub fn wheel_speed(x: f64, g: &Gear) -> f64 {
    x * f64::from(g.teeth_in) / f64::from(g.teeth_out) * g.efficiency
}

/// A cast of a sum of integer fields (its type only the fields know).
#[adrift::differentiable(check(x = -2.0..2.0, g = Gear { teeth_in: 12, teeth_out: 30, efficiency: 0.9 }))]
pub fn mean_teeth(x: f64, g: &Gear) -> f64 {
    let n = (g.teeth_in + g.teeth_out) as f64;
    0.5 * n * g.efficiency * x.sin()
}

// A matrix filled in from `[[0.0; 3]; 3]`.
corpus! {
    filled_matrix(x: f64 = -2.0..2.0, v: [f64; 3] = [-1.0..1.0, -1.0..1.0, -1.0..1.0]) -> f64 {
        let mut m = [[0.0; 3]; 3];
        for i in 0..3 {
            m[i][i] = x * v[i];
            m[i][(i + 1) % 3] = v[i].sin();
        }
        let mut s = 0.0;
        for row in &m {
            for (r, w) in row.iter().zip(&v) {
                s += r * w;
            }
        }
        s
    }
}

// Ranges through `.step_by(k)`, `.skip(n)`, `.take(n)` and `.rev()`.
corpus! {
    stepped_ranges(x: [f64; 6] = [-1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0], g: Gear = gear()) -> f64 {
        // A count from an integer field: a run-time trip count.
        let n = (g.teeth_in % 4 + 1) as usize;
        let mut s = 0.0;
        for i in (0..6).step_by(2) {
            s += x[i] * x[i];
        }
        for i in (1..6).skip(1).take(n).rev() {
            s = s * 0.5 + x[i].sin();
        }
        for i in (0..=5).rev().step_by(n) {
            s += x[i] * (i as f64);
        }
        s
    }
}

// Iterator chains as engineers write them: zips, filters, `copied`,
// `enumerate` with a tuple accumulator, a max by `fold`, `position` and
// `find` with a default, `any`/`all` as decisions, windows, ranges.
corpus! {
    zipped_dot(x: [f64; 4] = [-1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0], y: [f64; 4] = [-1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0]) -> f64 {
        let d: f64 = x.iter().zip(y.iter()).map(|(a, b)| a * b).sum();
        let t: f64 = x.iter().zip(&y).zip(y.iter()).map(|((a, b), c)| a * b * c).sum();
        d + t
    }
    filtered_energy(x: [f64; 4] = [-1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0]) -> f64 {
        let pos: f64 = x.iter().copied().filter(|&v| v > 0.0).map(|v| v * v).sum();
        let neg: f64 = x.iter().filter(|v| **v < 0.0).map(|v| v.sin()).sum();
        let n = x.iter().filter(|&&v| v > 0.2).count();
        pos - neg + n as f64
    }
    weighted_by_position(x: [f64; 4] = [-1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0]) -> f64 {
        let s = x.iter().enumerate().fold(0.0, |acc, (i, &v)| acc + v * (i as f64 + 1.0));
        let (n, t) = x.iter().fold((0usize, 0.0), |(n, t), &v| (n + 1, t + v * v));
        let r: f64 = x.iter().enumerate().map(|(i, v)| v * i as f64).sum();
        s + t / n as f64 + r
    }
    peak_and_first(x: [f64; 4] = [-1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0]) -> f64 {
        let peak = x.iter().copied().fold(f64::MIN, f64::max);
        let low = x.iter().cloned().fold(f64::INFINITY, f64::min);
        let k = x.iter().position(|&v| v > 0.5).unwrap_or(3);
        let first_neg = x.iter().copied().find(|&v| v < 0.0).unwrap_or(0.5);
        peak * low + x[k] + first_neg
    }
    decided_by_any(x: [f64; 4] = [-1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0]) -> f64 {
        let s: f64 = x.iter().map(|v| v * v).sum();
        if x.iter().any(|&v| v > 0.9) {
            s.sqrt()
        } else if x.iter().all(|v| *v > -0.5) {
            s * 2.0
        } else {
            s
        }
    }
    windows_and_ranges(x: [f64; 5] = [-1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0]) -> f64 {
        let slope: f64 = x.windows(2).map(|w| (w[1] - w[0]).powi(2)).sum();
        let curv: f64 = x.windows(3).map(|w| w[0] - 2.0 * w[1] + w[2]).map(|c| c * c).sum();
        let back: f64 = (0..5).rev().map(|i| x[i] * (i as f64)).sum();
        let odd: f64 = (1..5).step_by(2).map(|i| x[i].cos()).sum();
        let tail: f64 = x.iter().skip(1).take(3).map(|v| v.exp()).sum();
        slope + curv + back + odd + tail
    }
    chunked(x: [f64; 6] = [-1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0], y: [f64; 5] = [-1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0]) -> f64 {
        // Pairs of a fixed table (wheel loads by axle), triples, and the
        // exact chunks of a length with a remainder (left out, as std does).
        let pairs: f64 = x.chunks(2).map(|c| c[0] * c[1]).sum();
        let triples: f64 = x.chunks(3).map(|c| c[0] + c[1].sin() * c[2]).fold(0.0, f64::max);
        let exact: f64 = y.chunks_exact(2).enumerate().map(|(i, c)| (i as f64 + 1.0) * (c[1] - c[0]).powi(2)).sum();
        // Zipped after the chunks: each axle's pair with its own slip.
        let axles: f64 = x.chunks_exact(2).zip(y.iter()).map(|(c, s)| (c[0] - c[1]) * s.sin()).sum();
        let moving: f64 = y.windows(2).zip(x.iter()).zip(&y).map(|((w, a), b)| w[1] * a - w[0] * b).sum();
        pairs + triples + exact + axles + moving
    }
}

#[test]
#[should_panic(expected = "`chunks(2)` of a length that is not a multiple of 2")]
fn chunks_with_a_remainder_are_refused_at_run_time() {
    #[adrift::differentiable]
    fn pairs(x: [f64; 5]) -> f64 {
        x.chunks(2).map(|c| c[0] * c[c.len() - 1]).sum()
    }
    // The primal runs (its last chunk is one element); the derivative code
    // cannot read that chunk as an array, and says so.
    assert!(pairs([1.0; 5]).is_finite());
    let _ = pairs_jvp([1.0; 5], [1.0; 5]);
}

// Loops over `.iter_mut()` (`*x = ..`), also zipped with a read array, and
// over arrays through `.skip`, `.take`, `.step_by` and `.rev`.
corpus! {
    zipped_in_place(x: [f64; 4] = [-1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0], g: [f64; 3] = [0.5..2.0, 0.5..2.0, 0.5..2.0]) -> f64 {
        let mut y = x;
        for (v, &k) in y.iter_mut().zip(g.iter()) {
            *v = *v * k + (k * *v).sin();
        }
        for (i, (v, k)) in y.iter_mut().zip(&g).enumerate().rev() {
            *v -= 0.1 * k * (i as f64);
        }
        y.iter().map(|v| v * v).sum::<f64>() + y[3]
    }
    scaled_in_place(x: [f64; 4] = [-1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0], k: f64 = 0.5..2.0) -> f64 {
        let mut y = x;
        for v in y.iter_mut() {
            *v = *v * k + v.sin();
        }
        for v in &mut y {
            *v -= 0.1 * k;
        }
        for (i, v) in y.iter_mut().enumerate() {
            if *v > 0.0 {
                *v *= i as f64 + 1.0;
            } else {
                *v -= k;
            }
        }
        y[0] * y[1] + y[2] - y[3]
    }
    array_adaptors(x: [f64; 5] = [-1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0]) -> f64 {
        let mut s = 0.0;
        for v in x.iter().skip(1).take(3) {
            s += v * v;
        }
        for (i, v) in x.iter().enumerate().step_by(2) {
            s += v * i as f64;
        }
        for v in x.iter().skip(2).rev() {
            s = s * 0.5 + v.cos();
        }
        s
    }
}

// Helpers whose result is a decision, called as they are: in conditions,
// `match` scrutinees, indices and loop bounds, also methods.
corpus! {
    decided_by_helpers(x: f64 = -1.5..1.5, g: Gear = gear()) -> f64 {
        let gear: usize = select_gear(x, &g);
        let base = match gear {
            0 | 1 => x * 2.0,
            2..=3 => x.sin(),
            _ => x * x,
        };
        let mut s = base;
        if is_sliding(x, g.efficiency) && !g.is_reversed() {
            s += x.cos();
        }
        for i in 0..steps_for(x) {
            s = s * 0.5 + TABLE[table_index(x)] * (i as f64 + x);
        }
        s
    }
}

const TABLE: [f64; 4] = [0.5, 1.0, 1.5, 2.0];

/// A plain helper: no `#[differentiable]`, a `bool`.
pub fn is_sliding(slip: f64, limit: f64) -> bool {
    slip.abs() > limit
}

/// A plain helper returning an integer, by a struct's fields.
pub fn select_gear(v: f64, g: &Gear) -> usize {
    ((v.abs() * 3.0) as usize + g.teeth_in as usize % 2).min(5)
}

pub fn steps_for(x: f64) -> usize {
    if x > 0.0 { 3 } else { 2 }
}

pub fn table_index(x: f64) -> usize {
    ((x + 1.5) / 1.0) as usize % 4
}

impl Gear {
    /// A plain method: a decision.
    pub fn is_reversed(&self) -> bool {
        self.teeth_out < self.teeth_in
    }
}

corpus! {
    matched_on_a_call(x: f64 = -1.5..1.5, g: Gear = gear()) -> f64 {
        match select_gear(x, &g) {
            0 => x,
            4 | 5 if is_sliding(x, 1.2) => x * 4.0,
            1..=3 => x.sin() * 2.0,
            _ => x.cos(),
        }
    }
}

// First drafts a review wrote: a decision helper taking a struct by
// reference, `f64::from` of a bool field, untyped float locals read by
// path intrinsics, a peak by `fold(0.0, f64::max)`, ranges as chain
// sources, `iter_mut` through index adaptors, and `dbg!` as a value.
corpus! {
    reviewed_drafts(x: [f64; 3] = [-1.0..1.0, -1.0..1.0, -1.0..1.0], s: Switchy = switchy()) -> f64 {
        let mut a = 0.25;
        a += f64::sin(a) * x[0];
        let mid = f64::midpoint(a, x[1]);
        let peak = x.iter().copied().fold(0.0, f64::max);
        let abs_peak = x.iter().fold(0.0, |m, v| f64::max(m, v.abs()));
        let sq: f64 = (0..3).map(|i| x[i] * x[i]).sum();
        let pos = (0..3).filter(|&i| x[i] > 0.0).count();
        let k = (0..3).position(|i| x[i] > 0.5).unwrap_or(2);
        let mut y = x;
        for v in y.iter_mut().rev().skip(1) {
            *v *= s.gain;
        }
        let d = dbg!(y[0] * y[1]);
        let on = if high(&s) { s.gain } else { 1.0 };
        mid + peak * abs_peak + sq + pos as f64 + x[k] + d + f64::from(s.on) * on * y[2]
            + weighted(x[2], &s)
    }
}

/// The helper's argument held by reference in the caller, and a
/// read-only view handed to it.
#[adrift::differentiable]
pub fn weighted(x: f64, s: &Switchy) -> f64 {
    let pair = [*s, *s];
    let view = &pair[1];
    let lift = if high(view) { 0.5 } else { 0.25 };
    if high(s) {
        x * s.gain + lift
    } else {
        x.sin() * lift
    }
}

#[derive(Clone, Copy, Debug, adrift::Tangent)]
pub struct Switchy {
    pub gain: f64,
    pub on: bool,
}

fn switchy() -> impl proptest::strategy::Strategy<Value = Switchy> {
    use proptest::prelude::*;
    (0.5..1.5, any::<bool>()).prop_map(|(gain, on)| Switchy { gain, on })
}

/// A plain helper on a struct taken by reference.
pub fn high(s: &Switchy) -> bool {
    s.gain > 1.0
}

// `.enumerate()` before or after the index adaptors, in chains and loops.
corpus! {
    enumerated_either_way(x: [f64; 5] = [-1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0]) -> f64 {
        let a: f64 = x.iter().enumerate().skip(1).map(|(i, v)| i as f64 * v).sum();
        let b: f64 = x.iter().skip(1).enumerate().map(|(i, v)| i as f64 * v).sum();
        let c: f64 = x.iter().rev().enumerate().map(|(i, v)| i as f64 * v * v).sum();
        let d: f64 = x.iter().enumerate().rev().map(|(i, v)| i as f64 * v * v).sum();
        let mut s = a + b * c - d;
        for (i, v) in x.iter().skip(2).enumerate() {
            if *v < -0.9 {
                continue;
            }
            s += v.sin() * (i as f64 + 1.0);
        }
        for (i, &v) in x.iter().rev().step_by(2).enumerate() {
            s = s * 0.9 + v * i as f64;
        }
        s
    }
}

/// `#[differentiable]` on an inline module annotates every function in it
/// that returns a value, so a helper is annotated by living beside the
/// model; one returning a decision is left as it is and called on the
/// primal values.
#[adrift::differentiable]
pub mod tyre_model {
    /// A plain helper: no attribute of its own.
    pub fn load_factor(fz: f64, fz0: f64) -> f64 {
        (fz / fz0).powf(0.8)
    }

    /// A decision: left as it is.
    pub fn lifted(fz: f64) -> bool {
        fz <= 0.0
    }

    /// Its own options win.
    #[differentiable(wrt(alpha))]
    pub fn fy(alpha: f64, fz: f64) -> f64 {
        if lifted(fz) {
            return 0.0;
        }
        -3000.0 * load_factor(fz, 4000.0) * (10.0 * alpha).atan()
    }

    /// Left alone: not differentiable (a `String`), and marked anyway.
    #[differentiable(skip)]
    pub fn describe(fz: f64) -> String {
        format!("{fz} N")
    }

    /// A `const fn` is left as it is (a constant, called as one).
    pub const fn reference_load() -> f64 {
        4000.0
    }

    pub mod inner {
        /// Read the same way inside a nested module.
        pub fn squared(x: f64) -> f64 {
            x * x
        }
    }
}

#[test]
fn a_module_annotates_its_helpers() {
    use tyre_model::*;
    let (f, (d_alpha,)) = fy_vjp(0.02, 3000.0, 1.0);
    assert_eq!(f, fy(0.02, 3000.0));
    let h = 1e-6;
    let fd = (fy(0.02 + h, 3000.0) - fy(0.02 - h, 3000.0)) / (2.0 * h);
    assert!((d_alpha - fd).abs() < 1e-6 * fd.abs(), "{d_alpha} vs {fd}");
    let (_, d_fz) = load_factor_jvp(3000.0, 4000.0, 1.0, 0.0);
    let fd = (load_factor(3000.0 + 1e-3, 4000.0) - load_factor(3000.0 - 1e-3, 4000.0)) / 2e-3;
    assert!((d_fz - fd).abs() < 1e-8 * fd.abs());
    assert_eq!(inner::squared_jvp(3.0, 1.0), (9.0, 6.0));
    assert!(lifted(-1.0) && describe(1.0) == "1 N");
    assert_eq!(fy(0.1, -5.0), 0.0);
}

/// A const parameter read only in the body: the companions name it when
/// they call each other (it cannot be inferred from the arguments).
#[adrift::differentiable]
pub fn scaled<const N: usize>(x: f64) -> f64 {
    x * x * N as f64
}

#[test]
fn a_const_parameter_read_only_in_the_body() {
    assert_eq!(scaled_jvp::<3>(2.0, 1.0), (12.0, 12.0));
    assert_eq!(scaled_vjp::<3>(2.0, 1.0), (12.0, (12.0,)));
}

// A deferred `let`, assigned last in every arm of the `if` or `match`
// after it (checked by `deferred_let_derivatives`).
// (As engineers write it; clippy would bind it where computed.)
#[allow(clippy::needless_late_init)]
#[adrift::differentiable(check(depth = 0.0..3e-3, v = 1.0..40.0))]
pub fn deferred_let(depth: f64, v: f64) -> f64 {
    let mu;
    if depth > 1e-3 {
        let film = depth / 1e-3;
        mu = 0.9 - 0.3 * film.tanh();
    } else if depth > 0.0 {
        mu = 0.95 - 10.0 * depth;
    } else {
        mu = 1.0;
    }
    let gear: usize = (v / 12.0) as usize;
    let ratio: f64;
    match gear {
        0 => ratio = 3.5,
        1 => {
            let r = 2.1;
            ratio = r * (1.0 + 0.01 * v);
        }
        _ => ratio = 1.3 + 0.001 * v * v,
    }
    mu * ratio * v.sqrt()
}
