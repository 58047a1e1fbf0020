//! The vehicle crate's new differentiable functions, each checked two
//! ways in random directions through every input and coefficient: against
//! central finite differences and by the dot-product identity
//! ⟨J·v, w⟩ = ⟨v, Jᵀ·w⟩ (`adrift::check::gradient`), with bit-equal primals:
//! the MF 6.1 forces and moment, the double-track right-hand side and
//! wheel loads, and the input signals' `at` and `breakpoints`.

use adrift::check;
use adrift::ode::input::{
    Ramp, Sine, SineWithDwell, Step, Table, table_at, table_at_jvp, table_at_vjp,
};
use adrift_tests::{direction, random_like};
use adrift_vehicle::double_track::{self, DoubleTrack};
use adrift_vehicle::mf61::{self, Mf61, Point};
use adrift_vehicle::single_track::Vehicle;
use adrift_vehicle::tir;
use proptest::prelude::*;

fn tyre() -> Mf61 {
    let text = include_str!("../../vehicle/tests/fixtures/mf61/MagicFormula61_Parameters.tir");
    tir::parse(text, "MagicFormula61_Parameters.tir")
        .unwrap()
        .mf61
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]

    #[test]
    fn mf61_forces(fz in 1500.0..15000.0f64, kappa in -0.3..0.3f64, alpha in -0.3..0.3f64,
                   gamma in -0.08..0.1f64, p in 2.2e5..3.0e5f64, seed in any::<u64>()) {
        type X = (Mf61, Point);
        let x: X = (tyre(), Point { fz, kappa, alpha, gamma, vx: 16.7, p });
        let out = mf61::forces(&x.0, &x.1);
        let r = check::gradient(
            |x: &X| mf61::forces(&x.0, &x.1),
            |x: &X, v: &X| mf61::forces_jvp(&x.0, &x.1, &v.0, &v.1),
            |x: &X, w: &mf61::Forces| {
                let (y, (bt, bq)) = mf61::forces_vjp(&x.0, &x.1, *w);
                (y, (bt, bq))
            },
            &x,
            &direction(&x, seed),
            &random_like(&out, seed ^ 7),
        );
        prop_assert!(r.result().is_ok(), "{r:#?}");
    }

    #[test]
    fn double_track_rhs_and_loads(v in -1.0..1.0f64, r in -0.5..0.5f64, phi in -0.05..0.05f64,
                                  phi_dot in -0.3..0.3f64, steer in -0.5..0.5f64, mf in any::<bool>(),
                                  seed in any::<u64>()) {
        let mut car = DoubleTrack::with_roll(&Vehicle::sedan());
        car.steer_ratio = 16.0;
        car.ackermann = 0.7;
        if mf {
            for axle in [&mut car.front, &mut car.rear] {
                axle.mf = true;
                axle.mf61 = tyre();
                axle.pressure = 2.5e5;
            }
        }
        type X = ([f64; 4], f64, DoubleTrack);
        let x: X = ([v, r, phi, phi_dot], steer, car);
        let r1 = check::gradient(
            |x: &X| double_track::rhs(x.0, x.1, &x.2),
            |x: &X, d: &X| double_track::rhs_jvp(x.0, x.1, &x.2, d.0, d.1, &d.2),
            |x: &X, w: &[f64; 4]| {
                let (y, (bx, bs, bp)) = double_track::rhs_vjp(x.0, x.1, &x.2, *w);
                (y, (bx, bs, bp))
            },
            &x,
            &direction(&x, seed),
            &random_like(&[0.0; 4], seed ^ 3),
        );
        prop_assert!(r1.result().is_ok(), "{r1:#?}");
        type L = (f64, f64, f64, DoubleTrack);
        let l: L = (r, phi, phi_dot, car);
        let r2 = check::gradient(
            |l: &L| double_track::wheel_loads(l.0, l.1, l.2, &l.3),
            |l: &L, d: &L| double_track::wheel_loads_jvp(l.0, l.1, l.2, &l.3, d.0, d.1, d.2, &d.3),
            |l: &L, w: &[f64; 4]| {
                let (y, (a, b, c, p)) = double_track::wheel_loads_vjp(l.0, l.1, l.2, &l.3, *w);
                (y, (a, b, c, p))
            },
            &l,
            &direction(&l, seed ^ 11),
            &random_like(&[0.0; 4], seed ^ 5),
        );
        prop_assert!(r2.result().is_ok(), "{r2:#?}");
    }

    /// `at(t)` and `breakpoints()` of each signal, `t` away from its kinks.
    #[test]
    fn input_signals(frac in 0.0..1.0f64, seed in any::<u64>()) {
        macro_rules! check_signal {
            ($ty:ty, $s:expr) => {{
                let s: $ty = $s;
                let b = s.breakpoints();
                let t = b[0] - 0.5 + frac * (b[b.len() - 1] - b[0] + 1.0);
                if b.iter().all(|&x| (x - t).abs() > 1e-3) {
                    type X = ($ty, f64);
                    let x = (s, t);
                    let r = check::gradient(
                        |x: &X| x.0.at(x.1),
                        |x: &X, v: &X| x.0.at_jvp(x.1, &v.0, v.1),
                        |x: &X, w: &f64| x.0.at_vjp(x.1, *w),
                        &x,
                        &direction(&x, seed),
                        &1.0,
                    );
                    prop_assert!(r.result().is_ok(), "{:?} at {t}: {r:#?}", s);
                }
                let r = check::gradient(
                    |s: &$ty| s.breakpoints(),
                    |s: &$ty, v: &$ty| s.breakpoints_jvp(v),
                    |s: &$ty, w: &_| {
                        let (y, (bs,)) = s.breakpoints_vjp(*w);
                        (y, bs)
                    },
                    &s,
                    &direction(&s, seed ^ 1),
                    &random_like(&b, seed ^ 2),
                );
                prop_assert!(r.result().is_ok(), "{:?}: {r:#?}", s);
            }};
        }
        check_signal!(Step, Step::new(0.4, 0.3, 0.05).unwrap());
        check_signal!(Ramp, Ramp::new(0.2, 1.1, 0.1).unwrap());
        check_signal!(Sine, Sine::new(0.1, 0.05, 0.9, 1.5).unwrap());
        check_signal!(SineWithDwell, SineWithDwell::new(0.2, 0.08, 0.7, 0.5).unwrap());
        let table = Table::new([0.0, 0.4, 1.0, 1.7], [0.0, 0.05, -0.02, 0.01]).unwrap();
        let t = -0.3 + frac * 2.3;
        if table.times.iter().all(|&x| (x - t).abs() > 1e-3) {
            type X = (Table<4>, f64);
            let x: X = (table, t);
            let r = check::gradient(
                |x: &X| table_at(&x.0, x.1),
                |x: &X, v: &X| table_at_jvp(&x.0, x.1, &v.0, v.1),
                |x: &X, w: &f64| table_at_vjp(&x.0, x.1, *w),
                &x,
                &direction(&x, seed),
                &1.0,
            );
            prop_assert!(r.result().is_ok(), "table at {t}: {r:#?}");
        }
    }
}
