//! ISO 7401 continuous-sine frequency response: against the linear
//! single-track transfer functions at a small amplitude, and its gradients
//! against central differences of whole re-runs.

use adrift_vehicle::frequency::frequency_point;
use adrift_vehicle::linear::Linear;
use adrift_vehicle::manoeuvre::Settings;
use adrift_vehicle::single_track::Vehicle;

/// `(gain, phase)` of `c·(jωI − A)⁻¹·b + d`.
fn transfer(lin: &Linear, w: f64, c: [f64; 2], d: f64) -> (f64, f64) {
    let a = lin.a;
    let b = lin.b;
    // (jωI − A) = [[−a00 + jω, −a01], [−a10, −a11 + jω]]; its inverse times b.
    let (m00, m01, m10, m11) = (
        (-a[0][0], w),
        (-a[0][1], 0.0),
        (-a[1][0], 0.0),
        (-a[1][1], w),
    );
    let mul = |x: (f64, f64), y: (f64, f64)| (x.0 * y.0 - x.1 * y.1, x.0 * y.1 + x.1 * y.0);
    let sub = |x: (f64, f64), y: (f64, f64)| (x.0 - y.0, x.1 - y.1);
    let det = sub(mul(m00, m11), mul(m01, m10));
    let inv = |x: (f64, f64)| {
        let n = det.0 * det.0 + det.1 * det.1;
        mul(x, (det.0 / n, -det.1 / n))
    };
    // x = adj(M) b / det.
    let x0 = inv(sub(mul(m11, (b[0], 0.0)), mul(m01, (b[1], 0.0))));
    let x1 = inv(sub(mul(m00, (b[1], 0.0)), mul(m10, (b[0], 0.0))));
    let y = (c[0] * x0.0 + c[1] * x1.0 + d, c[0] * x0.1 + c[1] * x1.1);
    ((y.0 * y.0 + y.1 * y.1).sqrt(), y.1.atan2(y.0))
}

fn settings() -> Settings {
    Settings {
        rtol: 1e-9,
        atol: 1e-12,
        ..Settings::default()
    }
}

#[test]
fn small_sines_follow_the_linear_transfer_functions() {
    let car = Vehicle::sedan();
    let lin = Linear::of(&car).unwrap();
    for f in [0.2, 0.5, 1.0, 2.0] {
        let p = frequency_point(&car, 0.02f64.to_radians(), f, &settings()).unwrap();
        let w = std::f64::consts::TAU * f;
        let (g, ph) = transfer(&lin, w, [0.0, 1.0], 0.0);
        let (ga, pha) = transfer(&lin, w, [lin.a[0][0], lin.a[0][1] + car.speed], lin.b[0]);
        assert!(
            (p.yaw_rate.gain / g - 1.0).abs() < 1e-4,
            "{f} Hz: yaw gain {} vs {g}",
            p.yaw_rate.gain
        );
        assert!(
            (p.yaw_rate.phase - ph).abs() < 1e-4,
            "{f} Hz: yaw phase {} vs {ph}",
            p.yaw_rate.phase
        );
        assert!(
            (p.lateral_accel.gain / ga - 1.0).abs() < 1e-4,
            "{f} Hz: a_y gain {} vs {ga}",
            p.lateral_accel.gain
        );
        assert!(
            (p.lateral_accel.phase - pha).abs() < 1e-4,
            "{f} Hz: a_y phase {} vs {pha}",
            p.lateral_accel.phase
        );
    }
}

#[test]
fn gradients_match_central_differences_of_re_runs() {
    let car = Vehicle::sedan();
    let s = settings();
    let amp = 1f64.to_radians();
    let p = frequency_point(&car, amp, 1.0, &s).unwrap();
    let flat = adrift::flatten(&car);
    let names = adrift::names::<Vehicle>("");
    let (dg, dp) = (
        adrift::flatten(&p.yaw_rate.d_gain),
        adrift::flatten(&p.yaw_rate.d_phase),
    );
    for (j, name) in names.iter().enumerate() {
        let h = 1e-5 * flat[j].abs().max(1e-3);
        let at = |e: f64| {
            let mut v = flat.clone();
            v[j] += e;
            frequency_point(&Vehicle::read_flat(&v), amp, 1.0, &s)
                .unwrap()
                .yaw_rate
        };
        let (a, b) = (at(h), at(-h));
        let fd_g = (a.gain - b.gain) / (2.0 * h);
        let fd_p = (a.phase - b.phase) / (2.0 * h);
        let tol = |x: f64, scale: f64| 1e-5 * x.abs() + 1e-9 * scale / flat[j].abs().max(1e-3);
        assert!(
            (fd_g - dg[j]).abs() <= tol(dg[j], p.yaw_rate.gain),
            "{name}: gain fd {fd_g} vs {}",
            dg[j]
        );
        assert!(
            (fd_p - dp[j]).abs() <= tol(dp[j], 1.0),
            "{name}: phase fd {fd_p} vs {}",
            dp[j]
        );
    }
    eprintln!(
        "sedan, 1 Hz, 1°: yaw gain {:.4} 1/s, phase {:.2}°; d phase/d yaw_inertia {:.3e} rad/(kg m²)",
        p.yaw_rate.gain,
        p.yaw_rate.phase.to_degrees(),
        p.yaw_rate.d_phase.yaw_inertia
    );
}

/// A sine of zero, negative or too large an amplitude is refused by value.
#[test]
fn bad_amplitudes_are_refused() {
    let car = Vehicle::sedan();
    for amp in [0.0, -0.01, 0.6, f64::INFINITY] {
        let err = frequency_point(&car, amp, 1.0, &settings()).unwrap_err();
        assert!(err.to_string().contains("amplitude"), "{err}");
    }
}

/// Central differences of `m(car)` in each parameter, against `grad`.
fn check_gradient(what: &str, car: &Vehicle, grad: &Vehicle, m: impl Fn(&Vehicle) -> f64) {
    let flat = adrift::flatten(car);
    let g = adrift::flatten(grad);
    let value = m(car);
    for (j, name) in adrift::names::<Vehicle>("").iter().enumerate() {
        let h = 1e-6 * flat[j].abs().max(1e-3);
        let at = |e: f64| {
            let mut v = flat.clone();
            v[j] += e;
            m(&Vehicle::read_flat(&v))
        };
        let fd = (at(h) - at(-h)) / (2.0 * h);
        let tol = 1e-6 * g[j].abs() + 1e-9 * value.abs().max(1.0) / flat[j].abs().max(1e-3);
        assert!(
            (fd - g[j]).abs() <= tol,
            "{what}, {name}: fd {fd} vs {}",
            g[j]
        );
    }
}

/// The linearised response is the closed-form transfer function of the
/// linear theory (an independent implementation above) at every frequency,
/// and the small-amplitude sine runs of the nonlinear model measure it,
/// gradients included.
#[test]
fn linearised_response_is_the_linear_theory_and_what_sine_runs_measure() {
    use adrift_vehicle::transfer::Linearised;
    for speed in [12.0, 25.0, 40.0] {
        let car = Vehicle {
            speed,
            ..Vehicle::sedan()
        };
        let lin = Linear::of(&car).unwrap();
        let tf = Linearised::of(&car).unwrap();
        for f in [0.0, 0.1, 0.5, 1.0, 1.7, 2.0, 5.0] {
            let p = tf.at(f).unwrap();
            let w = std::f64::consts::TAU * f;
            let (g, ph) = transfer(&lin, w, [0.0, 1.0], 0.0);
            let (ga, pha) = transfer(&lin, w, [lin.a[0][0], lin.a[0][1] + speed], lin.b[0]);
            for (x, y, what) in [
                (p.yaw_rate.gain, g, "yaw gain"),
                (p.yaw_rate.phase, ph, "yaw phase"),
                (p.lateral_accel.gain, ga, "a_y gain"),
                (p.lateral_accel.phase, pha, "a_y phase"),
            ] {
                assert!(
                    (x - y).abs() <= 1e-12 * y.abs().max(1.0),
                    "{speed} m/s, {f} Hz, {what}: {x} vs {y}"
                );
            }
        }
    }
    let car = Vehicle::sedan();
    let tf = Linearised::of(&car).unwrap();
    let amp = 0.02f64.to_radians();
    for f in [0.5, 1.0] {
        let lin = tf.at(f).unwrap();
        let run = frequency_point(&car, amp, f, &settings()).unwrap();
        for (a, b, what) in [
            (&lin.yaw_rate.d_gain, &run.yaw_rate.d_gain, "yaw gain"),
            (&lin.yaw_rate.d_phase, &run.yaw_rate.d_phase, "yaw phase"),
            (
                &lin.lateral_accel.d_phase,
                &run.lateral_accel.d_phase,
                "a_y phase",
            ),
        ] {
            // Gradients relative to each parameter's size (p·∂m/∂p).
            let (a, b, p) = (
                adrift::flatten(a),
                adrift::flatten(b),
                adrift::flatten(&car),
            );
            let scale = a
                .iter()
                .zip(&p)
                .map(|(x, q)| (x * q).abs())
                .fold(0.0, f64::max);
            for j in 0..a.len() {
                assert!(
                    ((a[j] - b[j]) * p[j]).abs() <= 1e-4 * scale,
                    "{f} Hz, {what}, parameter {j}: linearised {} vs sine run {}",
                    a[j],
                    b[j]
                );
            }
        }
    }
}

/// Every linearised gain and phase has the gradient central differences of
/// the linearisation give, at frequencies across the ISO range.
#[test]
fn linearised_gradients_match_central_differences() {
    use adrift_vehicle::transfer::Linearised;
    let car = Vehicle::sedan();
    for f in [0.0, 0.3, 1.0, 2.0] {
        let p = Linearised::of(&car).unwrap().at(f).unwrap();
        let at = |c: &Vehicle| Linearised::of(c).unwrap().at(f).unwrap();
        check_gradient("yaw gain", &car, &p.yaw_rate.d_gain, |c| {
            at(c).yaw_rate.gain
        });
        check_gradient("yaw phase", &car, &p.yaw_rate.d_phase, |c| {
            at(c).yaw_rate.phase
        });
        check_gradient("a_y gain", &car, &p.lateral_accel.d_gain, |c| {
            at(c).lateral_accel.gain
        });
        check_gradient("a_y phase", &car, &p.lateral_accel.d_phase, |c| {
            at(c).lateral_accel.phase
        });
    }
}

/// The resonance is the yaw-rate gain's maximum; its frequency and the
/// peak ratio have the gradients central differences of whole
/// recomputations give. A car whose gain only falls has none.
#[test]
fn resonance_and_peak_ratio_with_gradients() {
    use adrift_vehicle::transfer::Linearised;
    let car = Vehicle {
        speed: 33.0,
        ..Vehicle::sedan()
    };
    let tf = Linearised::of(&car).unwrap();
    let s = tf.summary().unwrap();
    let r = s
        .resonance
        .expect("the sedan at 120 km/h has a yaw resonance");
    for df in [-1e-3, 1e-3] {
        assert!(tf.at(r.frequency + df).unwrap().yaw_rate.gain < r.gain);
    }
    assert!((tf.at(r.frequency).unwrap().yaw_rate.gain - r.gain).abs() < 1e-15 * r.gain);
    assert!(s.peak_ratio > 1.0);
    assert_eq!(s.peak_ratio, r.gain / s.steady.yaw_rate.gain);
    let summary = |c: &Vehicle| Linearised::of(c).unwrap().summary().unwrap();
    check_gradient("resonance frequency", &car, &r.d_frequency, |c| {
        summary(c).resonance.unwrap().frequency
    });
    check_gradient("peak ratio", &car, &s.d_peak_ratio, |c| {
        summary(c).peak_ratio
    });
    eprintln!(
        "sedan at 33 m/s: resonance {:.4} Hz, peak ratio {:.4}, 1 Hz yaw phase {:.2}°",
        r.frequency,
        s.peak_ratio,
        s.at_1hz.yaw_rate.phase.to_degrees()
    );

    // A slow car with a heavy rear tyre: the yaw gain only falls.
    let slow = Vehicle {
        speed: 8.0,
        ..Vehicle::sedan()
    };
    let tf = Linearised::of(&slow).unwrap();
    let s = tf.summary().unwrap();
    assert!(s.resonance.is_none(), "{:?}", s.resonance);
    assert_eq!(s.peak_ratio, 1.0);
    let mut last = f64::INFINITY;
    for i in 0..=200 {
        let g = tf.at(5.0 * i as f64 / 200.0).unwrap().yaw_rate.gain;
        assert!(
            g <= last,
            "the slow car's gain rises at {} Hz",
            5.0 * i as f64 / 200.0
        );
        last = g;
    }
}

/// A car unstable going straight (above its critical speed) has no
/// frequency response, and says so.
#[test]
fn an_unstable_car_has_no_frequency_response() {
    use adrift_vehicle::transfer::Linearised;
    let mut car = Vehicle::sedan();
    car.rear_scale = 0.5;
    car.speed = 60.0;
    let err = Linearised::of(&car).unwrap_err().to_string();
    assert!(err.contains("not stable going straight"), "{err}");
    let tf = Linearised::of(&Vehicle::sedan()).unwrap();
    for f in [-1.0, f64::NAN, 21.0] {
        assert!(tf.at(f).unwrap_err().to_string().contains("frequency"));
    }
}

/// A car stable going straight that does not settle under the sine (half
/// its rear grip at 25 m/s: it spins at 0.5° and 0.2 Hz) is refused in the
/// time domain: its "yaw-rate gain" came out 388 1/s, a spin read as a
/// sine, with no word.
#[test]
fn a_response_that_does_not_settle_into_a_sine_is_refused() {
    let car = Vehicle {
        rear_scale: 0.5,
        ..Vehicle::sedan()
    };
    assert!(Linear::of(&car).is_ok());
    let e = frequency_point(&car, 0.5f64.to_radians(), 0.2, &Settings::default()).unwrap_err();
    assert!(e.to_string().contains("is not periodic"), "{e}");
    // The sedan settles, and is read.
    let p = frequency_point(
        &Vehicle::sedan(),
        0.5f64.to_radians(),
        0.2,
        &Settings::default(),
    );
    assert!(p.is_ok());
}
