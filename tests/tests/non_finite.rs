//! Bad numbers through every entry point of the integrator: a parameter,
//! initial state or option set to NaN, ±∞, zero, a negative or an extreme
//! value gives a typed error or a finite result — never a panic, a hang or
//! a NaN passed on.

use adrift::Tangent;
use adrift::ode::{Method, NewtonOptions, Options, Problem, Seed, steady_gradient, steady_state};
use adrift::{cost, differentiable};
use adrift_tests::models::{StepSteer, StepSteerModel};
use adrift_vehicle::single_track::Vehicle;
use proptest::prelude::*;

#[differentiable]
pub fn yaw_energy(_t: f64, x: [f64; 2], _p: &StepSteer) -> f64 {
    x[1] * x[1]
}
cost!(YawEnergy = yaw_energy; 2, StepSteer);

use adrift_tests::BAD_NUMBERS as BAD;

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn seed() -> StepSteer {
    StepSteer {
        car: Vehicle::sedan(),
        steer: 1.0_f64.to_radians(),
    }
}

/// The seed with component `k` of its flattened parameters set to `v`.
fn spoil(k: usize, v: f64) -> StepSteer {
    let mut flat = adrift::flatten(&seed());
    let n = flat.len();
    flat[k % n] = v;
    StepSteer::read_flat(&flat)
}

fn opts(budget: bool) -> Options {
    Options {
        rtol: 1e-8,
        atol: 1e-10,
        max_steps: 20_000,
        max_checkpoints: budget.then_some(4),
        ..Options::default()
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Every entry point with one parameter spoiled.
    #[test]
    fn spoiled_parameters(k in 0..StepSteer::DIM, i in 0..BAD.len(), budget in any::<bool>()) {
        let bad = spoil(k, BAD[i]);
        let good = seed();
        let o = opts(budget);
        let span = (0.0, 2.0);
        let times = [0.5, 1.0];
        if let Ok(sol) = Problem::new(&StepSteerModel, span, [0.0; 2], bad).method(Method::Dopri5).options(&o).outputs(&times).solve() {
            prop_assert!(finite(&sol.final_state) && finite(sol.outputs.as_flattened()));
            if let Ok(g) = sol.adjoint(Seed::final_state([0.0, 1.0])) {
                prop_assert!(finite(&g.x0) && finite(&adrift::flatten(&g.p)));
            }
            if let Ok(d) = sol.d_final_d_t_end() {
                prop_assert!(finite(&d));
            }
        }
        let dirs = [([0.0; 2], adrift_tests::direction(&good, 1))];
        if let Ok((sol, t)) = Problem::new(&StepSteerModel, span, [0.0; 2], bad).method(Method::Dopri5).options(&o).outputs(&times).solve_jvp(&dirs) {
            prop_assert!(finite(&sol.final_state) && finite(t.final_state.as_flattened()));
        }
        if let Ok((_, dx0, dp)) = Problem::new(&StepSteerModel, span, [0.0; 2], bad).method(Method::Rk4).options(&Options { step: 0.01, ..o.clone() }).sensitivities() {
            prop_assert!(finite(dx0.as_slice()) && finite(dp.as_slice()));
        }
        // The reverse passes and the steady state given a good forward run
        // but spoiled parameters (or the other way round).
        let sol = Problem::new(&StepSteerModel, span, [0.0; 2], good).method(Method::Dopri5).options(&o).outputs(&times).solve().unwrap();
        let p = &bad;
        if let Ok(g) = sol.adjoint(Seed::final_state([0.0, 1.0])) {
            prop_assert!(finite(&g.x0) && finite(&adrift::flatten(&g.p)));
        }
        if let Ok(g) = sol.adjoint(Seed::final_state([0.0; 2]).outputs(&[[1.0, 0.0], [0.0, 1.0]])) {
            prop_assert!(finite(&g.x0) && finite(&adrift::flatten(&g.p)));
        }
        if let Ok((q, g)) = sol.adjoint_integral(&YawEnergy, [0.0; 2]) {
            prop_assert!(q.is_finite() && finite(&g.x0) && finite(&adrift::flatten(&g.p)));
        }
        if !budget && let Ok(x) = sol.replay([0.0; 2], p).map(|r| r.0) {
            prop_assert!(finite(&x));
        }
        if let Ok(s) = steady_state(&StepSteerModel, 0.0, sol.final_state, p, &NewtonOptions::default()) {
            prop_assert!(finite(&s.x) && finite(s.jacobian.as_slice()));
            if let Ok(g) = steady_gradient(&StepSteerModel, 0.0, &s, p, [0.0, 1.0]) {
                prop_assert!(finite(&adrift::flatten(&g)));
            }
        }
        let s = steady_state(&StepSteerModel, 0.0, sol.final_state, &good, &NewtonOptions::default()).unwrap();
        if let Ok(g) = steady_gradient(&StepSteerModel, 0.0, &s, &bad, [0.0, 1.0]) {
            prop_assert!(finite(&adrift::flatten(&g)));
        }
    }

    /// Spoiled initial states, cotangents, spans and options.
    #[test]
    fn spoiled_inputs(i in 0..BAD.len(), j in 0..BAD.len(), which in 0..8usize) {
        let (a, b) = (BAD[i], BAD[j]);
        let p = seed();
        let mut o = opts(false);
        let mut span = (0.0, 2.0);
        let mut x0 = [0.0; 2];
        match which {
            0 => x0 = [a, b],
            1 => span = (a, b),
            2 => { o.rtol = a; o.atol = b; }
            3 => { o.max_step = a; o.min_step = b; }
            4 => { o.h0 = Some(a); o.step = b; }
            5 => { o.safety = a; o.max_factor = b; }
            6 => { o.min_factor = a; o.max_checkpoints = Some(j); }
            _ => span = (0.0, a),
        }
        for method in [Method::Euler, Method::Rk4, Method::Dopri5] {
            if let Ok(sol) = Problem::new(&StepSteerModel, span, x0, p).method(method).options(&o).solve() {
                prop_assert!(finite(&sol.final_state));
                for bar in [[a, b], [0.0, 1.0]] {
                    if let Ok(g) = sol.adjoint(Seed::final_state(bar)) {
                        prop_assert!(finite(&g.x0) && finite(&adrift::flatten(&g.p)));
                    }
                }
            }
            let dirs = [([a, b], p)];
            if let Ok((_, t)) = Problem::new(&StepSteerModel, span, x0, p).method(method).options(&o).solve_jvp(&dirs) {
                prop_assert!(finite(&t.final_state[0]));
            }
        }
        let newton = NewtonOptions { tol: a, max_iterations: j };
        if let Ok(s) = steady_state(&StepSteerModel, 0.0, [a, b], &p, &newton) {
            prop_assert!(finite(&s.x));
        }
    }
}
