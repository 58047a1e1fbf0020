//! Properties of `adrift-vehicle` over random vehicles: the linear theory
//! agrees with the simulated small-steer response, the elasticities obey
//! the sum rules dimensional analysis gives, and the JSON round-trips.

use adrift_tests::strategies;
use adrift_vehicle::GRAVITY;
use adrift_vehicle::json::StepSteerJson;
use adrift_vehicle::linear::Linear;
use adrift_vehicle::manoeuvre::{
    Settings, StepResponse, StepSteer, cornering, metrics, step_steer,
};
use adrift_vehicle::single_track::Vehicle;
use proptest::prelude::*;

fn coarse() -> Settings {
    Settings {
        samples: 2,
        ..Settings::default()
    }
}

/// `(name, value · d/d value ln r(T))` for every parameter and for `T`.
fn elasticities(r: &StepResponse) -> Vec<(String, f64)> {
    let mut e: Vec<(String, f64)> = r
        .params
        .entries()
        .into_iter()
        .zip(adrift::flatten(&r.d_yaw_rate))
        .map(|((n, v), d)| (n, v * d / r.yaw_rate))
        .collect();
    e.push(("t_end".into(), r.t_end * r.d_t_end[1] / r.yaw_rate));
    e
}

proptest! {
    // The linear-theory property rejects about a third of the drawn cars
    // (oversteering near or above their critical speed).
    #![proptest_config(ProptestConfig { cases: 64, max_global_rejects: 1 << 20, ..ProptestConfig::default() })]

    /// Below 0.1 g the simulated response settles to the linear theory's
    /// yaw-rate gain within 3 %, and the understeer gradient measured from
    /// it, `K = (δ − L·r/U)/(U·r)`, is the theory's `K_us` within 3 % of
    /// the scale it is added to in `1/gain = (L + K_us U²)/U`.
    ///
    /// Two conditions make "linear" meaningful, and the vehicles outside
    /// them are not drawn:
    /// - small is relative to grip: the lateral acceleration is at most 7 %
    ///   of the weakest axle's grip `min(μ_f, rear_scale·μ_r)·g` (at most
    ///   0.091 g with these tyres). The gain's error grows as the square of
    ///   the grip used; over 5000 random cars it stayed under 5.3·u², so
    ///   2.6 % at u = 7 % (a tenth of the grip gave up to 4 %: a 0.15 g axle
    ///   is deep in its nonlinear range at 0.1 g);
    /// - the gain's relative error is K's amplified by
    ///   `(|K_us|U² + L)/(L + K_us U²)`, which grows without bound towards
    ///   an oversteering car's critical speed: it is at most 2 here.
    #[test]
    fn linear_theory_matches_small_steer(
        car in strategies::vehicle(),
        utilisation in 0.01..0.07,
    ) {
        let lin = Linear::of(&car).unwrap();
        let (l, u, k_us) = (car.lf + car.lr, car.speed, lin.understeer_gradient);
        prop_assume!(l + k_us * u * u > 0.0);
        let amplification = (k_us.abs() * u * u + l) / (l + k_us * u * u);
        prop_assume!(amplification <= 2.0);
        let grip = car.front_tyre.mu.min(car.rear_tyre.mu * car.rear_scale);
        let a_y = utilisation * grip * GRAVITY;
        let steer = a_y / (u * lin.yaw_rate_gain);
        // The equilibrium first, for its slowest mode (the nonlinear
        // model's can be slower than the linear one's): at t_end it has
        // decayed by e^{-20}, enough for a near-double eigenvalue's t·e^{λt}.
        let p = StepSteer { car, steer };
        let eq = cornering(&p, lin.steady_state(steer).unwrap()).unwrap();
        prop_assert!(eq.stable);
        let slowest = eq
            .eigenvalues
            .iter()
            .chain(&lin.eigenvalues)
            .map(|e| -e.0)
            .fold(f64::INFINITY, f64::min);
        let t_end = 20.0 / slowest;
        let r = step_steer(&car, steer, t_end, &coarse()).unwrap();
        prop_assert!(r.lateral_accel().abs() < 0.1 * GRAVITY);
        prop_assert!((eq.yaw_rate - r.yaw_rate).abs() < 1e-5 * eq.yaw_rate.abs(), "{} vs {} at {t_end} {:?} {:?} {:?}", eq.yaw_rate, r.yaw_rate, eq.eigenvalues, lin.eigenvalues, r.stats);
        let gain_err = (r.gain() - lin.yaw_rate_gain).abs() / lin.yaw_rate_gain;
        prop_assert!(gain_err < 0.03, "gain {} vs linear {}: {gain_err}", r.gain(), lin.yaw_rate_gain);
        let k_sim = (steer - l * r.yaw_rate / u) / (u * r.yaw_rate);
        let k_err = (k_sim - k_us).abs() / (k_us.abs() + l / (u * u));
        prop_assert!(k_err < 0.03, "K_us {k_us} vs {k_sim}: {k_err}");
    }

    /// The literal form on road cars — every axle with at least
    /// 0.8 g of grip, curvature factor E ≤ 0.5, not near a critical speed
    /// (amplification ≤ 2): under 0.1 g of lateral acceleration the
    /// settled yaw-rate gain (the equilibrium the simulation settles to, as
    /// the property above checks) is the linear theory's within 3 %
    /// (largest seen over 3000 cars: 2.2 %).
    #[test]
    fn linear_theory_under_a_tenth_of_g_on_road_cars(
        car in strategies::road_car(),
        g_fraction in 0.01..0.097,
    ) {
        let lin = Linear::of(&car).unwrap();
        let (l, u, k_us) = (car.lf + car.lr, car.speed, lin.understeer_gradient);
        prop_assume!(l + k_us * u * u > 0.0);
        prop_assume!((k_us.abs() * u * u + l) / (l + k_us * u * u) <= 2.0);
        let steer = g_fraction * GRAVITY / (u * lin.yaw_rate_gain);
        let p = StepSteer { car, steer };
        let eq = cornering(&p, lin.steady_state(steer).unwrap()).unwrap();
        prop_assert!(eq.stable);
        prop_assert!((eq.yaw_rate * u).abs() < 0.1 * GRAVITY);
        let gain_err = (eq.yaw_rate / steer - lin.yaw_rate_gain).abs() / lin.yaw_rate_gain;
        prop_assert!(gain_err < 0.03, "gain {} vs linear {}: {gain_err}", eq.yaw_rate / steer, lin.yaw_rate_gain);
    }

    /// Sum rules of `r(T)`, exact for every vehicle and manoeuvre:
    /// - forces scale with the mass (`D = μ·Fz`, `Fz ∝ m`), so `m` and `I_z`
    ///   enter only as `m/I_z`: `ε_m + ε_Iz = 0`;
    /// - the rear force is `rear_scale · μ_r · …`: `ε_rear_scale = ε_rear_mu`;
    /// - at fixed `g`, scaling lengths by λ, speed and time by √λ and `I_z`
    ///   by λ² leaves slip angles unchanged and scales `r` by λ^{-1/2}:
    ///   `ε_lf + ε_lr + ½ε_U + 2ε_Iz + ½ε_T = −½`.
    ///
    /// The steady state obeys the same with no time and no inertia.
    #[test]
    fn elasticity_sum_rules(
        car in strategies::vehicle(),
        steer_deg in 0.2..3.0f64,
        t_end in 0.5..6.0,
    ) {
        let r = step_steer(&car, steer_deg.to_radians(), t_end, &coarse()).unwrap();
        let e = elasticities(&r);
        let get = |n: &str| e.iter().find(|x| x.0 == n).unwrap().1;
        let scale = e.iter().map(|x| x.1.abs()).fold(1.0, f64::max);
        // Exact rules of the discrete computation too (the direction
        // (m, I_z) is a null direction of every stage), up to round-off —
        // which the step Jacobians amplify once a settled response lets the
        // controller grow h to Dopri5's stability limit: up to ~1e-8 of
        // the largest elasticity at rtol 1e-10 over 3000 random cases. The
        // tangent-aware error control is the remedy where that matters.
        let tol = 1e-7 * scale;
        prop_assert!((get("mass") + get("yaw_inertia")).abs() < tol, "{e:?}");
        prop_assert!((get("rear_scale") - get("rear_tyre.mu")).abs() < tol, "{e:?}");
        let froude = get("lf") + get("lr") + 0.5 * get("speed") + 2.0 * get("yaw_inertia")
            + 0.5 * get("t_end");
        // The frozen step sequence does not scale with time, so the
        // discrete gradient obeys the Froude rule to the solver's accuracy
        // only (the exact rule would need d/dh of every step, not just of
        // the last one that `d_t_end` moves).
        prop_assert!((froude + 0.5).abs() < 1e-6 * scale, "{froude}: {e:?}");
        if let Some(s) = r.steady.as_ref() {
            let d = |n: &str| {
                let i = r.params.entries().iter().position(|x| x.0 == n).unwrap();
                r.params.entries()[i].1 * adrift::flatten(&s.d_yaw_rate)[i] / s.yaw_rate
            };
            let scale = r.params.entries().iter().map(|x| d(&x.0).abs()).fold(1.0, f64::max);
            let tol = 1e-9 * scale;
            prop_assert!(d("mass").abs() < tol && d("yaw_inertia").abs() < tol);
            prop_assert!((d("lf") + d("lr") + 0.5 * d("speed") + 0.5).abs() < tol);
            prop_assert!((d("rear_scale") - d("rear_tyre.mu")).abs() < tol);
        }
    }

    /// What `handling step-steer --json` prints reads back into the same
    /// value, bit for bit.
    #[test]
    fn step_steer_json_round_trips(
        car in strategies::vehicle(),
        steer_deg in -3.0..3.0f64,
        t_end in 0.5..6.0,
    ) {
        let s = Settings { samples: 101, ..Settings::default() };
        let r = step_steer(&car, steer_deg.to_radians(), t_end, &s).unwrap();
        let m = metrics(&r, &s).ok();
        let json = StepSteerJson::new(&r, m.as_ref());
        let text = serde_json::to_string(&json).unwrap();
        let back: StepSteerJson = serde_json::from_str(&text).unwrap();
        prop_assert_eq!(&back, &json);
        prop_assert_eq!(back.d_yaw_rate.len(), 15);
        prop_assert_eq!(back.yaw_rate.to_bits(), r.yaw_rate.to_bits());
    }
}

/// A vehicle the strategies can produce with no steady state: its JSON has
/// `"steady": null`, which reads back as `None`.
#[test]
fn json_without_steady_state() {
    let car = Vehicle {
        rear_scale: 0.35,
        ..Vehicle::sedan()
    };
    let r = step_steer(&car, 2f64.to_radians(), 6.0, &coarse()).unwrap();
    let json = StepSteerJson::new(&r, None);
    let value = serde_json::to_value(&json).unwrap();
    assert!(value["steady"].is_null());
    let back: StepSteerJson = serde_json::from_value(value).unwrap();
    assert_eq!(back.steady, None);
}
