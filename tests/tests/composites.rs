//! The composites of the issue — the Pacejka force and the yaw-plane
//! right-hand side — and every body form, each checked by finite
//! differences, the dot-product identity and bit-equal primals.

use adrift::{Tangent, check, differentiable};
use adrift_tests::{corpus, direction, random_like, strategies};
use adrift_vehicle::single_track::{self, Vehicle, rhs, rhs_jvp, rhs_vjp};
use adrift_vehicle::tyre::{self, Tyre, pacejka, pacejka_jvp, pacejka_vjp};
use proptest::prelude::*;

proptest! {
    #[test]
    fn pacejka_derivatives(alpha in -0.5..0.5f64, fz in 1000.0..10000.0f64, t in strategies::tyre(), seed in any::<u64>()) {
        type X = (f64, f64, Tyre);
        let x: X = (alpha, fz, t);
        let v = direction(&x, seed);
        let report = check::gradient(
            |x: &X| pacejka(x.0, x.1, &x.2),
            |x: &X, v: &X| pacejka_jvp(x.0, x.1, &x.2, v.0, v.1, &v.2),
            |x: &X, w: &f64| {
                let (y, (a, f, t)) = pacejka_vjp(x.0, x.1, &x.2, *w);
                (y, (a, f, t))
            },
            &x, &v, &random_like(&0.0, seed ^ 1),
        );
        prop_assert!(report.result().is_ok(), "{:?}: {:#?}", report.result(), report);
    }

    #[test]
    fn single_track_derivatives(
        v in -3.0..3.0f64, r in -1.0..1.0f64, steer in -0.15..0.15f64,
        p in strategies::vehicle(), seed in any::<u64>(),
    ) {
        type X = ([f64; 2], f64, Vehicle);
        let x: X = ([v, r], steer, p);
        let dir = direction(&x, seed);
        let report = check::gradient(
            |x: &X| rhs(x.0, x.1, &x.2),
            |x: &X, d: &X| rhs_jvp(x.0, x.1, &x.2, d.0, d.1, &d.2),
            |x: &X, w: &[f64; 2]| rhs_vjp(x.0, x.1, &x.2, *w),
            &x, &dir, &random_like(&[0.0; 2], seed ^ 2),
        );
        prop_assert!(report.result().is_ok(), "{:?}: {:#?}", report.result(), report);
    }
}

/// The generated signatures are the documented contract, spelled out.
#[test]
#[allow(clippy::type_complexity)]
fn contract_signatures() {
    let _: fn(f64, f64, &Tyre, f64, f64, &Tyre) -> (f64, f64) = pacejka_jvp;
    let _: fn(f64, f64, &Tyre, f64) -> (f64, (f64, f64, Tyre)) = pacejka_vjp;
    let _: fn([f64; 2], f64, &Vehicle, [f64; 2], f64, &Vehicle) -> ([f64; 2], [f64; 2]) = rhs_jvp;
    let _: fn([f64; 2], f64, &Vehicle, [f64; 2]) -> ([f64; 2], ([f64; 2], f64, Vehicle)) = rhs_vjp;
    let _: fn(f64, [f64; 2], &Tyre, usize, f64, [f64; 2], &Tyre) -> (f64, f64) = contract_jvp;
    let _: fn(f64, [f64; 2], &Tyre, usize, f64) -> (f64, (f64, [f64; 2], Tyre)) = contract_vjp;
    let _: fn(f64, f64, f64) -> (f64, f64) = only_x_jvp;
    let _: fn(f64, f64, f64) -> (f64, (f64,)) = only_x_vjp;
    let _: fn(f64, f64, f64) -> (f64, f64) = marked_jvp;
    let _: fn(f64, f64, f64) -> (f64, (f64,)) = marked_vjp;
}

/// The example signature `f(a, b, p, n)`.
#[differentiable]
pub fn contract(a: f64, b: [f64; 2], p: &Tyre, n: usize) -> f64 {
    a * b[n] + p.b * b[1 - n]
}

/// `wrt` removes the slots of `k`.
#[differentiable(wrt(x))]
pub fn only_x(x: f64, k: f64) -> f64 {
    k * x.sin()
}

/// `#[constant]` removes the slots of `k`.
#[differentiable]
pub fn marked(x: f64, #[constant] k: f64) -> f64 {
    k * x.sin()
}

/// Calls pass active values in the constant slots; the `_full` companions
/// must still differentiate them.
#[differentiable]
pub fn calls_constant_slots(x: f64, k: f64) -> f64 {
    only_x(x, k * x) + marked(k, x)
}

#[test]
fn primal_bits_and_wrt_values() {
    let t = Tyre {
        b: 8.0,
        c: 1.3,
        e: 0.97,
        mu: 1.0,
    };
    for n in 0..2 {
        let (y, _) = contract_jvp(1.5, [0.25, -0.5], &t, n, 1.0, [0.0; 2], &Tyre::ZERO);
        assert_eq!(y.to_bits(), contract(1.5, [0.25, -0.5], &t, n).to_bits());
    }
    let (y, dy) = only_x_jvp(0.3, 2.0, 1.0);
    assert_eq!(y, only_x(0.3, 2.0));
    assert_eq!(dy, 2.0 * 0.3_f64.cos());
    let (_, (bx,)) = marked_vjp(0.3, 2.0, 1.0);
    assert_eq!(bx, 2.0 * 0.3_f64.cos());
}

corpus! {
    constant_slots_chain(x: f64 = -2.0..2.0, k: f64 = -2.0..2.0) -> f64 {
        calls_constant_slots(x, k)
    }
    shadowing(x: f64 = -2.0..2.0) -> f64 {
        let y = x * 2.0;
        let y = y.sin() + y;
        let y: f64 = y * x;
        y
    }
    tuple_destructuring(x: f64 = -2.0..2.0, y: f64 = -2.0..2.0) -> f64 {
        let (a, b) = (x * y, x + y);
        let ((c, d), _, e) = ((a, b), 7.0, a * b);
        c + d * e
    }
    array_destructuring(x: [f64; 3] = [-2.0..2.0, -2.0..2.0, -2.0..2.0]) -> f64 {
        let [a, b, c] = x;
        let [p, q]: [f64; 2] = [a * b, c];
        p - q * a
    }
    consts_and_paths(x: [f64; 3] = [-2.0..2.0, -2.0..2.0, -2.0..2.0]) -> f64 {
        use std::f64::consts::PI;
        const K: f64 = 1.5;
        const N: usize = 2;
        x[N] * K + PI * x[0] + std::f64::consts::E * x[N - 1] + core::f64::consts::LN_2
    }
    inactive_values(x: f64 = -2.0..2.0) -> f64 {
        let c = 2.0 * std::f64::consts::PI;
        let _unused = x.exp();
        let s = c.sqrt().sin();
        x * c + s
    }
    returns_array(x: f64 = -2.0..2.0, y: f64 = 0.5..2.0) -> [f64; 3] {
        [x * y, x / y, 4.0]
    }
    returns_tuple(x: f64 = -2.0..2.0, y: f64 = 0.5..2.0) -> (f64, [f64; 2]) {
        (x.exp(), [y.ln(), 1.0])
    }
    returns_struct(x: f64 = -2.0..2.0, y: f64 = 0.5..2.0) -> Tyre {
        let b = x * y;
        Tyre { b, c: y.sqrt(), e: 0.97, mu: x }
    }
    returns_argument(x: [f64; 2] = [-2.0..2.0, -2.0..2.0]) -> [f64; 2] {
        x
    }
    returns_constant(_x: f64 = -2.0..2.0) -> f64 {
        1.0
    }
    struct_by_value(t: Tyre = strategies::tyre(), a: f64 = -0.3..0.3) -> f64 {
        let copy = t;
        tyre::pacejka(a, 4000.0, &copy) + t.b * copy.mu
    }
    struct_literal_argument(a: f64 = -0.3..0.3, b: f64 = 4.0..12.0) -> f64 {
        let t = Tyre { b, c: 1.3, e: 0.97, mu: 1.0 };
        pacejka(a, 4000.0, &t)
    }
    calls_returning_aggregates(x: [f64; 2] = [-2.0..2.0, -2.0..2.0]) -> f64 {
        let [u, w, _] = returns_array::f(x[0], x[1] * x[1] + 0.5);
        let (e, [l, _]) = returns_tuple::f(u, w * w + 0.5);
        e * l + returns_struct::f(u, 1.5).c
    }
    nested_intrinsics(x: f64 = 0.1..2.0, y: f64 = 0.1..2.0) -> f64 {
        (x.sin() * y.cos()).atan2(x.hypot(y)).exp() + f64::powf(x, y).ln_1p() * x.mul_add(y, 1.0)
    }
}

/// Integer arguments: indices, casts and `powi` exponents get no slots.
#[differentiable]
pub fn with_integers(x: [f64; 4], i: usize, k: i32, _flag: bool) -> f64 {
    let j = i + 1;
    x[i] * x[j].powi(k) * (i as f64) + x[3 - i] / (k as f64 + 5.0)
}

#[test]
#[allow(clippy::type_complexity)]
fn integer_arguments() {
    let _: fn([f64; 4], usize, i32, bool, [f64; 4]) -> (f64, f64) = with_integers_jvp;
    let _: fn([f64; 4], usize, i32, bool, f64) -> (f64, ([f64; 4],)) = with_integers_vjp;
    for i in 0..3 {
        for k in -2..3 {
            let x = [0.7, -1.3, 0.4, 2.1];
            let v = direction(&x, (i * 10 + k + 40) as u64);
            check::gradient(
                |x: &[f64; 4]| with_integers(*x, i as usize, k, true),
                |x: &[f64; 4], v: &[f64; 4]| with_integers_jvp(*x, i as usize, k, true, *v),
                |x: &[f64; 4], w: &f64| {
                    let (y, (b,)) = with_integers_vjp(*x, i as usize, k, true, *w);
                    (y, b)
                },
                &x,
                &v,
                &0.7,
            )
            .assert_ok();
        }
    }
}

/// Nested field access through `&T` and path calls across modules.
#[differentiable]
pub fn axle_forces(x: [f64; 2], p: &Vehicle) -> [f64; 2] {
    let front = p.front_tyre;
    let fy_f = tyre::pacejka(x[0], p.mass * p.lr, &front);
    let fy_r = adrift_vehicle::tyre::pacejka(x[1], p.mass * p.lf, &p.rear_tyre);
    [fy_f * p.front_tyre.mu, fy_r * p.rear_tyre.b.sqrt()]
}

proptest! {
    #[test]
    fn nested_fields_and_path_calls(a in -0.3..0.3f64, b in -0.3..0.3f64, p in strategies::vehicle(), seed in any::<u64>()) {
        type X = ([f64; 2], Vehicle);
        let x: X = ([a, b], p);
        let report = check::gradient(
            |x: &X| axle_forces(x.0, &x.1),
            |x: &X, d: &X| axle_forces_jvp(x.0, &x.1, d.0, &d.1),
            |x: &X, w: &[f64; 2]| axle_forces_vjp(x.0, &x.1, *w),
            &x, &direction(&x, seed), &random_like(&[0.0; 2], seed ^ 3),
        );
        prop_assert!(report.result().is_ok(), "{:?}: {:#?}", report.result(), report);
    }
}

/// The linear cornering stiffness B·C·μ·Fz is the JVP of the force at zero
/// slip, and the right-hand side's JVP columns equal its VJP rows.
#[test]
fn cornering_stiffness_and_jacobian_transpose() {
    let car = Vehicle::sedan();
    let fz = car.front_axle_load();
    let (_, dfy) = pacejka_jvp(0.0, fz, &car.front_tyre, 1.0, 0.0, &Tyre::ZERO);
    let c = car.front_tyre.b * car.front_tyre.c * car.front_tyre.mu * fz;
    assert!((-dfy - c).abs() <= 1e-12 * c, "{dfy} vs {c}");

    let x = [-0.2, 0.09];
    let steer = 1.0_f64.to_radians();
    let cols: Vec<[f64; 2]> = (0..2)
        .map(|j| {
            let mut e = [0.0; 2];
            e[j] = 1.0;
            rhs_jvp(x, steer, &car, e, 0.0, &Vehicle::zero()).1
        })
        .collect();
    for i in 0..2 {
        let mut w = [0.0; 2];
        w[i] = 1.0;
        let (_, (row, _, _)) = rhs_vjp(x, steer, &car, w);
        for j in 0..2 {
            let (a, b) = (cols[j][i], row[j]);
            assert!(
                (a - b).abs() <= 1e-14 * a.abs().max(1.0),
                "J[{i}][{j}]: {a} vs {b}"
            );
        }
    }
    let _ = single_track::rhs_pullback::<Tyre>;
}

/// Module-level constants: an index, a cast, a struct.
const N: usize = 1;
const ZT: Tyre = Tyre {
    b: 10.0,
    c: 1.4,
    e: 0.5,
    mu: 0.9,
};

/// A tuple struct with a derived tangent.
#[derive(Clone, Copy, Debug, Tangent)]
pub struct V2(pub f64, pub f64);

corpus! {
    trailing_dot_literals(x: f64 = 0.1..2.0) -> f64 {
        x * 2. + x.max(0.) + f64::sqrt(2.) * x
    }
    raw_identifier(r#in: f64 = -2.0..2.0) -> f64 {
        let r#in = r#in * r#in;
        r#in.sin()
    }
    module_consts(x: [f64; 2] = [-2.0..2.0, -2.0..2.0], a: f64 = -0.3..0.3) -> f64 {
        let z = ZT;
        x[N] * (N as f64 + 0.5) + pacejka(a, 3000.0, &z) * x[0] + pacejka(a, 3000.0, &ZT)
    }
    const_used_above_declaration(x: [f64; 3] = [-2.0..2.0, -2.0..2.0, -2.0..2.0]) -> f64 {
        let y = x[K] * SCALE;
        const K: usize = 2;
        const SCALE: f64 = 3.0;
        y
    }
    tuple_struct_constructor(x: f64 = -2.0..2.0) -> V2 {
        V2(x, x * 2.0)
    }
    tuple_struct_argument(v: V2 = (-2.0..2.0).prop_map(|a| V2(a, a * a))) -> f64 {
        v.0 * v.1.sin()
    }
}

/// `&f64` arguments: the rules' comparisons (`abs`, `min`) see values.
#[differentiable]
pub fn by_ref_scalar(x: &f64, y: f64) -> f64 {
    x.abs() * y + x.min(y) + sq(x)
}

#[differentiable]
pub fn sq(x: &f64) -> f64 {
    x * x
}

/// `f64::from` of an integer is a constant (of an f64, the value itself).
#[differentiable]
#[allow(clippy::useless_conversion)]
pub fn from_integer(x: f64, k: i32) -> f64 {
    x * f64::from(k) + f64::from(x)
}

/// `powi` and `powf` at a zero base with a zero exponent: derivative 0, not NaN.
#[differentiable]
pub fn zero_powers(x: f64, k: i32, e: f64) -> f64 {
    x.powi(k) + x.powf(e)
}

#[test]
fn reference_scalars_integers_and_zero_powers() {
    for (x, y) in [(0.7, -1.2), (-0.4, 0.3), (1.5, 2.0)] {
        check::gradient(
            |p: &(f64, f64)| by_ref_scalar(&p.0, p.1),
            |p: &(f64, f64), v: &(f64, f64)| by_ref_scalar_jvp(&p.0, p.1, &v.0, v.1),
            |p: &(f64, f64), w: &f64| by_ref_scalar_vjp(&p.0, p.1, *w),
            &(x, y),
            &(0.3, -0.6),
            &1.3,
        )
        .assert_ok();
    }
    let (y, dy) = from_integer_jvp(1.5, 3, 1.0);
    assert_eq!((y, dy), (from_integer(1.5, 3), 4.0));
    // d/dx of x⁰ (both forms) at x = 0 is 0. (d/de of xᵉ at x = 0 is -inf
    // from ln 0, as documented, so only the base is tested.)
    let (_, (bar_x, bar_e)) = zero_powers_vjp(0.0, 0, 0.0, 1.0);
    assert_eq!(bar_x, 0.0);
    assert_eq!(bar_e, f64::NEG_INFINITY);
}
