//! Input signals (`adrift::ode::input`): each segment's formula is
//! differentiated exactly with respect to the signal's parameters and time
//! (finite differences, the dot-product identity, bit-equal primals), the
//! segments meet at the breakpoints (kinks, not jumps), the breakpoints are
//! where the formulas change, and bad parameters are refused by name.

use adrift::check;
use adrift::ode::input::{
    Ramp, Sine, SineWithDwell, Step, Table, table_on, table_on_jvp, table_on_vjp,
};
use adrift_tests::direction;
use proptest::prelude::*;

/// Checks `on(segment(t), t)` as a function of (signal, t) at `t`.
macro_rules! check_segments {
    ($name:ident, $ty:ty, $strategy:expr) => {
        proptest! {
            #[test]
            fn $name(s in $strategy, frac in 0.0..1.0f64, seed in any::<u64>()) {
                let b = s.breakpoints();
                // A time inside some segment, also before the first and after the last.
                let lo = b[0] - 1.0;
                let hi = b[b.len() - 1] + 1.0;
                let t = lo + frac * (hi - lo);
                prop_assume!(b.iter().all(|&x| (x - t).abs() > 1e-3));
                let seg = s.segment(t);
                type X = ($ty, f64);
                let x: X = (s, t);
                let r = check::gradient(
                    |x: &X| x.0.on(seg, x.1),
                    |x: &X, v: &X| x.0.on_jvp(seg, x.1, &v.0, v.1),
                    |x: &X, w: &f64| {
                        let (y, (bs, bt)) = x.0.on_vjp(seg, x.1, *w);
                        (y, (bs, bt))
                    },
                    &x,
                    &direction(&x, seed),
                    &1.0,
                );
                prop_assert!(r.result().is_ok(), "{:?} at t = {t} (segment {seg}): {:#?}", s, r);
                prop_assert_eq!(s.at(t).to_bits(), s.on(seg, t).to_bits());
                // Continuous at every breakpoint: the segments on both sides agree there.
                for (i, &bp) in b.iter().enumerate() {
                    let (l, r) = (s.on(i, bp), s.on(i + 1, bp));
                    prop_assert!((l - r).abs() <= 1e-12 * (1.0 + l.abs()), "jump at {bp}: {l} vs {r}");
                    prop_assert_eq!(s.segment(bp), i + 1);
                }
            }
        }
    };
}

check_segments!(
    step,
    Step,
    (-1.0..1.0f64, 0.05..0.5f64, -2.0..2.0f64)
        .prop_map(|(t0, rise, a)| Step::new(t0, rise, a).unwrap())
);
check_segments!(
    ramp,
    Ramp,
    (-1.0..1.0f64, 0.5..3.0f64, -1.0..1.0f64)
        .prop_map(|(t0, d, rate)| Ramp::new(t0, t0 + d, rate).unwrap())
);
check_segments!(
    sine,
    Sine,
    (-1.0..1.0f64, -2.0..2.0f64, 0.2..2.0f64, 0.25..2.0f64)
        .prop_map(|(t0, a, f, c)| Sine::new(t0, a, f, c).unwrap())
);
check_segments!(
    sine_with_dwell,
    SineWithDwell,
    (-1.0..1.0f64, -2.0..2.0f64, 0.3..1.5f64, 0.0..1.0f64)
        .prop_map(|(t0, a, f, d)| SineWithDwell::new(t0, a, f, d).unwrap())
);

#[test]
fn sine_with_dwell_is_the_fmvss_126_waveform() {
    let a = 1.3;
    let s = SineWithDwell::fmvss126(a).unwrap();
    let [bos, peak, end_dwell, cos] = s.breakpoints();
    assert_eq!(bos, 0.0);
    // Second peak at ¾ of a 0.7 Hz period, held for 500 ms, done one period plus the dwell in.
    assert!((peak - 0.75 / 0.7).abs() < 1e-15);
    assert!((end_dwell - peak - 0.5).abs() < 1e-15);
    assert!((cos - (1.0 / 0.7 + 0.5)).abs() < 1e-15);
    // First peak +A at ¼ period, −A through the dwell, zero after COS.
    assert!((s.at(0.25 / 0.7) - a).abs() < 1e-15);
    for t in [peak + 0.01, peak + 0.25, end_dwell - 0.01] {
        assert_eq!(s.at(t), -a);
    }
    assert!(s.at(cos - 1e-9).abs() < 1e-8);
    assert_eq!(s.at(cos + 0.3), 0.0);
}

#[test]
fn bad_parameters_are_refused_by_name() {
    let msg = |e: adrift::Error| e.to_string();
    assert!(msg(Step::new(0.0, 0.0, 1.0).unwrap_err()).contains("rise time must be positive"));
    assert!(msg(Step::new(f64::NAN, 0.1, 1.0).unwrap_err()).contains("start time is NaN"));
    assert!(msg(Ramp::new(1.0, 1.0, 0.2).unwrap_err()).contains("not after its start"));
    assert!(
        msg(Sine::new(0.0, 1.0, -0.5, 1.0).unwrap_err()).contains("frequency must be positive")
    );
    assert!(
        msg(SineWithDwell::new(0.0, 1.0, 0.7, -0.1).unwrap_err())
            .contains("dwell must not be negative")
    );
    assert!(
        msg(SineWithDwell::new(0.0, f64::INFINITY, 0.7, 0.5).unwrap_err())
            .contains("amplitude is inf")
    );
}

fn trace() -> impl Strategy<Value = Table<5>> {
    (
        proptest::array::uniform5(0.2..1.0f64),
        proptest::array::uniform5(-1.0..1.0f64),
    )
        .prop_map(|(gaps, values)| {
            let mut times = [0.0; 5];
            let mut t = -0.5;
            for (ti, g) in times.iter_mut().zip(gaps) {
                t += g;
                *ti = t;
            }
            Table::new(times, values).unwrap()
        })
}

proptest! {
    /// A measured trace: derivatives with respect to its values, its times
    /// and t, on every segment (held ends too).
    #[test]
    fn table(s in trace(), frac in 0.0..1.0f64, seed in any::<u64>()) {
        let b = s.breakpoints();
        let t = (b[0] - 1.0) + frac * (b[4] - b[0] + 2.0);
        prop_assume!(b.iter().all(|&x| (x - t).abs() > 1e-3));
        let seg = s.segment(t);
        type X = (Table<5>, f64);
        let x: X = (s, t);
        let r = check::gradient(
            |x: &X| table_on(&x.0, seg, x.1),
            |x: &X, v: &X| table_on_jvp(&x.0, seg, x.1, &v.0, v.1),
            |x: &X, w: &f64| {
                let (y, (bs, bt)) = table_on_vjp(&x.0, seg, x.1, *w);
                (y, (bs, bt))
            },
            &x,
            &direction(&x, seed),
            &1.0,
        );
        prop_assert!(r.result().is_ok(), "{:?} at t = {t}: {:#?}", s, r);
        for (i, &bp) in b.iter().enumerate() {
            let (l, r) = (table_on(&s, i, bp), table_on(&s, i + 1, bp));
            prop_assert!((l - r).abs() <= 1e-12, "jump at {bp}: {l} vs {r}");
        }
    }
}

#[test]
fn a_table_is_checked() {
    assert!(
        Table::new([0.0, 0.0], [1.0, 2.0])
            .unwrap_err()
            .to_string()
            .contains("times must increase")
    );
    assert!(
        Table::new([0.0], [1.0])
            .unwrap_err()
            .to_string()
            .contains("at least two points")
    );
    assert!(
        Table::new([0.0, 1.0], [1.0, f64::NAN])
            .unwrap_err()
            .to_string()
            .contains("value 1 is NaN")
    );
    // `derive(Tangent)` on a const-generic struct: both arrays are slots.
    assert_eq!(<Table<5> as adrift::Tangent>::DIM, 10);
    assert_eq!(
        adrift::names::<Table<2>>("u"),
        ["u.times[0]", "u.times[1]", "u.values[0]", "u.values[1]"]
    );
}
