//! Numbers that used to come out wrong without a word, each checked
//! against a value computed independently: the linear theory at a tiny
//! steer, a plainly bisected root for the rear-scale design, and the
//! evidence a divergence verdict needs.

use adrift_vehicle::design::{critical_speed, sensitivity_map, target_gain};
use adrift_vehicle::linear::Linear;
use adrift_vehicle::manoeuvre::{Settings, metrics, step_steer};
use adrift_vehicle::single_track::Vehicle;

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// Below a few hundredths of a degree the car is linear: the gain, the
/// steady state and d r/d δ do not depend on the steer's size, however
/// small, down to what f64 can resolve; nor do the response metrics and
/// elasticities. Steer derivatives that cancel below round-off are 0 and
/// flagged, never noise.
#[test]
fn a_tiny_steer_is_resolved_like_a_small_one() {
    let car = Vehicle::sedan();
    let s = Settings::default();
    let lin = Linear::of(&car).unwrap();
    // The linear response (a 1e-4° step), and a small one whose steer
    // derivatives are still resolved (1e-2°) for the metrics.
    let linear = step_steer(&car, 1e-4_f64.to_radians(), 4.0, &s).unwrap();
    let small = step_steer(&car, 1e-2_f64.to_radians(), 4.0, &s).unwrap();
    let small_m = metrics(&small, &s).unwrap();
    let small_map = sensitivity_map(&small).unwrap();
    for deg in [3e-3_f64, 1e-8, 1e-14, 1e-100, 1e-180] {
        let r = step_steer(&car, deg.to_radians(), 4.0, &s).unwrap();
        assert!(
            rel(r.gain(), linear.gain()) < 1e-6,
            "{deg}°: gain {} vs {}",
            r.gain(),
            linear.gain()
        );
        let st = r.steady.as_ref().unwrap();
        let gain_ss = st.yaw_rate / r.params.steer;
        assert!(
            rel(gain_ss, lin.yaw_rate_gain) < 1e-5,
            "{deg}°: steady gain {gain_ss} vs linear {}",
            lin.yaw_rate_gain
        );
        // d r/d δ is the gain itself in the linear range (+5.2, not −2e7).
        assert!(
            rel(r.d_yaw_rate.steer, linear.d_yaw_rate.steer) < 1e-6,
            "{deg}°"
        );
        let m = metrics(&r, &s).unwrap();
        assert!(
            (m.response_time - small_m.response_time).abs() < 1e-6,
            "{deg}°"
        );
        let (a, b) = (
            m.peak.as_ref().unwrap().overshoot,
            small_m.peak.as_ref().unwrap().overshoot,
        );
        assert!((a - b).abs() < 1e-5, "{deg}°: overshoot {a} vs {b}");
        let map = sensitivity_map(&r).unwrap();
        // By name: in the linear range B, C and μ tie, so the ranking is free.
        for e in &map {
            let f = small_map.iter().find(|f| f.name == e.name).unwrap();
            assert!(
                (e.elasticity - f.elasticity).abs() < 1e-4,
                "{deg}° {}: {} vs {}",
                e.name,
                e.elasticity,
                f.elasticity
            );
        }
        // The steer derivatives of steer-free quantities cancel as the
        // steer shrinks; below round-off they are 0 and said to be, never
        // noise (1e87 s/rad at 1e-100°, before).
        let steer = map.iter().find(|e| e.name == "steer").unwrap();
        let p = m.peak.as_ref().unwrap();
        if deg >= 1e-3 {
            assert!(steer.resolved && m.unresolved.is_empty(), "{deg}°");
        } else {
            assert!(!steer.resolved && steer.derivative == 0.0, "{deg}°");
            assert_eq!(
                m.unresolved,
                [
                    "d_response_time.steer",
                    "d_peak_time.steer",
                    "d_overshoot.steer"
                ]
            );
            assert_eq!(
                (m.d_response_time.steer, p.d_time.steer, p.d_overshoot.steer),
                (0.0, 0.0, 0.0)
            );
        }
        // Whatever is reported is small in the steer's own scale.
        for d in [
            m.d_response_time.steer * r.params.steer / m.response_time,
            p.d_time.steer * r.params.steer / p.time,
        ] {
            assert!(d.abs() < 1e-3, "{deg}°: elasticity {d}");
        }
    }
    // Below what f64 resolves: refused, with the reason.
    let e = step_steer(&car, 1e-300_f64.to_radians(), 4.0, &s)
        .unwrap_err()
        .to_string();
    assert!(e.contains("too small to resolve"), "{e}");
}

/// The gain r(4 s)/δ at rear scale `k` (1° of steer).
fn gain_at(k: f64) -> f64 {
    let car = Vehicle {
        rear_scale: k,
        ..Vehicle::sedan()
    };
    let s = Settings {
        samples: 2,
        ..Settings::default()
    };
    step_steer(&car, 1f64.to_radians(), 4.0, &s).unwrap().gain()
}

/// A gain of 10 1/s is reached between rear scales 0.75 and 0.70: the
/// design loop finds it, at the root plain bisection finds.
#[test]
fn a_reachable_target_gain_is_found() {
    let (mut lo, mut hi) = (0.70, 0.75);
    assert!(gain_at(lo) > 10.0 && gain_at(hi) < 10.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if gain_at(mid) > 10.0 {
            lo = mid
        } else {
            hi = mid
        }
    }
    let d = target_gain(
        &Vehicle::sedan(),
        1f64.to_radians(),
        4.0,
        10.0,
        &Settings::default(),
    )
    .unwrap();
    assert!(
        rel(d.rear_scale, 0.5 * (lo + hi)) < 1e-8,
        "{} vs bisection {}",
        d.rear_scale,
        0.5 * (lo + hi)
    );
    assert!(rel(d.gain, 10.0) <= 1e-10);
    // There the car no longer settles within 4 s, and the design says so.
    assert!(!d.settles);
    // An ordinary target: a few Newton steps, a car that settles.
    let d = target_gain(
        &Vehicle::sedan(),
        1f64.to_radians(),
        4.0,
        4.5,
        &Settings::default(),
    )
    .unwrap();
    assert!(d.settles && d.steps.len() <= 5 && rel(d.gain, 4.5) <= 1e-10);
}

/// A target out of reach is refused only with the evidence: the walk
/// reached the end of the valid range, where the gain is still above it.
#[test]
fn an_unreachable_target_gain_is_refused_with_evidence() {
    let e = target_gain(
        &Vehicle::sedan(),
        1f64.to_radians(),
        4.0,
        1.0,
        &Settings::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("2.81658 1/s at rear_scale 1000 (the range ends at it)"),
        "{e}"
    );
    // Independently: the gain falls with the rear scale and stays above 1 at the end.
    let (g1, g100, g1000) = (gain_at(1.0), gain_at(100.0), gain_at(1000.0));
    assert!(
        g1 > g100 && g100 > g1000 && g1000 > 1.0,
        "{g1} {g100} {g1000}"
    );
}

/// A verdict of "settles" or "diverges" needs a run of a few time
/// constants; a shorter one is refused, naming the time needed.
#[test]
fn a_divergence_verdict_needs_a_long_enough_run() {
    let car = Vehicle {
        rear_scale: 0.5,
        ..Vehicle::sedan()
    };
    let s = Settings::default();
    for t_end in [1e-300, 0.1, 5.0] {
        let e = critical_speed(&car, 0.02_f64.to_radians(), 0.1, t_end, &s)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("too short to tell settling from divergence"),
            "{t_end}: {e}"
        );
    }
    let d = critical_speed(&car, 0.02_f64.to_radians(), 0.1, 10.0, &s).unwrap();
    assert!(d.below.settles && !d.above.settles);
}
