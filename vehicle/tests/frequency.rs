//! ISO 7401 continuous-sine frequency response: against the linear
//! single-track transfer functions at a small amplitude, and its gradients
//! against central differences of whole re-runs.

use adrift::Tangent;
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
