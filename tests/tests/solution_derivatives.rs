//! Derivatives that are the solution's, not only the discrete map's: a fast
//! mode at rest (started at its equilibrium) lets the step controller grow
//! the step past the explicit stability limit, where the frozen-step
//! tangent of that mode grows instead of decaying. The probe tangent
//! (Options::probe, on by default) keeps every pass's steps where the
//! tangents are resolved; these tests compare both passes with the exact
//! derivative and with central differences of whole re-runs.

use adrift::ode::{Method, Options, Problem, Seed};
use adrift::{Tangent, differentiable, rhs};

/// The fast mode's rate and its equilibrium.
#[derive(Clone, Copy, Debug, Tangent)]
struct Fast {
    lambda: f64,
    p: f64,
}

/// `x₀' = −λ(x₀ − p)`, `x₁' = x₀ − x₁`: a fast lag onto `p` feeding a slow one.
#[differentiable]
fn fast(_t: f64, x: [f64; 2], q: &Fast) -> [f64; 2] {
    [-q.lambda * (x[0] - q.p), x[0] - x[1]]
}
rhs!(FastModel = fast; 2, Fast);

/// `d x₁(T)/d p` from `x = [1, 0]` at `p = 1`: the tangent of the fast lag is
/// `1 − e^{−λt}`, which the slow one integrates.
fn exact(lambda: f64, t: f64) -> f64 {
    1.0 - lambda / (lambda - 1.0) * (-t).exp() + (-lambda * t).exp() / (lambda - 1.0)
}

fn opts(rtol: f64) -> Options {
    Options {
        rtol,
        atol: rtol * 1e-2,
        ..Options::default()
    }
}

/// Forward, adjoint and a central difference of whole re-runs of `x₁(T)`.
fn derivatives(lambda: f64, rtol: f64, method: Method) -> (f64, f64, f64, usize) {
    let (span, x0) = ((0.0, 3.0), [1.0, 0.0]);
    let q = Fast { lambda, p: 1.0 };
    let o = opts(rtol);
    let dp = Fast {
        lambda: 0.0,
        p: 1.0,
    };
    let (sol, tan) = Problem::new(&FastModel, span, x0, q)
        .method(method)
        .options(&o)
        .solve_jvp(&[([0.0; 2], dp)])
        .expect("forward");
    let adj = sol.adjoint(Seed::final_state([0.0, 1.0])).expect("adjoint");
    let x1 = |p: f64| {
        let run = Problem::new(&FastModel, span, x0, Fast { p, ..q })
            .method(method)
            .options(&o)
            .solve()
            .unwrap();
        run.final_state[1]
    };
    let d = 1e-4;
    let fd = (x1(1.0 + d) - x1(1.0 - d)) / (2.0 * d);
    (tan.final_state[0][1], adj.p.p, fd, sol.steps())
}

#[test]
fn a_fast_mode_at_rest_gives_the_solutions_derivative() {
    for method in [Method::Dopri5, Method::KenCarp4] {
        for lambda in [50.0, 200.0, 1e4] {
            for rtol in [1e-6, 1e-8, 1e-10] {
                let (fwd, adj, fd, steps) = derivatives(lambda, rtol, method);
                let want = exact(lambda, 3.0);
                let (ef, ea, ed) = ((fwd - want).abs(), (adj - want).abs(), (fd - want).abs());
                eprintln!(
                    "{method:?} λ {lambda:e} rtol {rtol:e}: fwd err {ef:.2e} adj err {ea:.2e} fd err {ed:.2e} steps {steps}"
                );
                // Global error of a run at rtol: within 100 rtol of the exact value.
                assert!(
                    ef <= 100.0 * rtol,
                    "{method:?} λ {lambda} rtol {rtol}: forward {fwd} vs {want}"
                );
                assert!(
                    ea <= 100.0 * rtol,
                    "{method:?} λ {lambda} rtol {rtol}: adjoint {adj} vs {want}"
                );
            }
        }
    }
}

/// A fixed step past a fast mode's stability limit: the primal at rest looks
/// right, the frozen-step tangent of that mode grows; the derivative passes
/// are refused, naming the step that would do. Within the limit they run.
#[test]
fn a_fixed_step_past_the_stability_limit_is_refused() {
    let (span, x0) = ((0.0, 3.0), [1.0, 0.0]);
    let q = Fast {
        lambda: 200.0,
        p: 1.0,
    };
    let dp = Fast {
        lambda: 0.0,
        p: 1.0,
    };
    // Real-axis limits: Euler h|λ| < 2, RK4 h|λ| < 2.79.
    for (method, unstable, stable) in [(Method::Euler, 0.011, 0.009), (Method::Rk4, 0.015, 0.012)] {
        let at = |step: f64| Options {
            step,
            ..Options::default()
        };
        let sol = Problem::new(&FastModel, span, x0, q)
            .method(method)
            .options(at(unstable))
            .solve()
            .unwrap();
        assert!(
            (sol.final_state[0] - 1.0).abs() < 1e-12,
            "the primal is at rest"
        );
        let err = sol.adjoint(Seed::final_state([0.0, 1.0])).unwrap_err();
        assert!(
            matches!(err, adrift::Error::UnstableStep { h_lambda, .. } if h_lambda > 2.0),
            "{method:?}: {err}"
        );
        let fwd = Problem::new(&FastModel, span, x0, q)
            .method(method)
            .options(at(unstable))
            .solve_jvp(&[([0.0; 2], dp)]);
        assert!(
            matches!(fwd, Err(adrift::Error::UnstableStep { .. })),
            "{method:?}"
        );
        // Within the limit: the discrete map's derivative, near the solution's.
        let sol = Problem::new(&FastModel, span, x0, q)
            .method(method)
            .options(at(stable))
            .solve()
            .unwrap();
        let g = sol.adjoint(Seed::final_state([0.0, 1.0])).unwrap();
        let want = exact(200.0, 3.0);
        assert!(
            (g.p.p - want).abs() < 0.05 * want,
            "{method:?}: {} vs {want}",
            g.p.p
        );
    }
}

/// Pure relative error control (atol = 0) on a state of zeros at rest: the
/// probe must still have a size (it was all zeros, and every pass gave
/// −1.2e71 for a derivative of 1).
#[test]
fn a_state_of_zeros_under_pure_relative_control() {
    let q = Fast {
        lambda: 1e4,
        p: 0.0,
    };
    let dp = Fast {
        lambda: 0.0,
        p: 1.0,
    };
    for rtol in [1e-4, 1e-8] {
        let o = Options {
            rtol,
            atol: 0.0,
            ..Options::default()
        };
        let (sol, tan) = Problem::new(&FastModel, (0.0, 3.0), [0.0; 2], q)
            .method(Method::Dopri5)
            .options(&o)
            .solve_jvp(&[([0.0; 2], dp)])
            .unwrap();
        let adj = sol.adjoint(Seed::final_state([1.0, 0.0])).unwrap();
        // x₀ follows p at once (λ = 1e4): d x₀(3)/d p = 1 − e^{−3e4}.
        for got in [tan.final_state[0][0], adj.p.p] {
            assert!((got - 1.0).abs() < 100.0 * rtol, "rtol {rtol}: {got}");
        }
    }
}

/// `Stats::stiff_steps` tells a run whose steps a fast mode's stability
/// limits (a stiff model, at rest or not: KenCarp4's case) from one whose
/// steps accuracy sets.
#[test]
fn the_stats_count_steps_at_the_stability_edge() {
    let run = |lambda: f64, method: Method| {
        let q = Fast { lambda, p: 1.0 };
        Problem::new(&FastModel, (0.0, 3.0), [1.0, 0.0], q)
            .method(method)
            .options(opts(1e-6))
            .solve()
            .unwrap()
    };
    let stiff = run(1e4, Method::Dopri5);
    eprintln!("λ 1e4: {:?}", stiff.stats);
    // The controller oscillates about the edge: about half its steps past
    // 3.25 (4671 of 9080 measured).
    assert!(
        stiff.stats.stiff_steps > stiff.steps() / 4,
        "{:?}",
        stiff.stats
    );
    assert!(run(1e4, Method::KenCarp4).steps() * 100 < stiff.steps());
    // Without a fast mode no step is near the edge.
    let slow = run(2.0, Method::Dopri5);
    eprintln!("λ 2: {:?}", slow.stats);
    assert!(slow.stats.stiff_steps == 0, "{:?}", slow.stats);
}

/// A lag driving a lightly damped oscillation (ω = 300 rad/s, ζ = 0.01).
#[derive(Clone, Copy, Debug, Tangent)]
struct Ringing {
    a: f64,
}

#[differentiable]
fn ringing(_t: f64, x: [f64; 3], q: &Ringing) -> [f64; 3] {
    let (w, z) = (300.0, 0.01);
    [
        -100.0 * (x[0] - q.a),
        x[2],
        -w * w * (x[1] - x[0]) - 2.0 * z * w * x[2],
    ]
}
rhs!(RingingModel = ringing; 3, Ringing);

/// Euler and Heun hold no part of the imaginary axis: at any step they grow
/// a lightly damped oscillation the solution damps. At rest it is invisible
/// in the state; the derivative passes are refused (Euler at h = 1e-4 gave
/// 1856 for a derivative near 1). RK4 within its limits runs, and agrees
/// with a tight Dopri5 run.
#[test]
fn a_fixed_step_growing_an_oscillation_is_refused() {
    let (span, x0, q) = ((0.0, 2.0), [1.0, 1.0, 0.0], Ringing { a: 1.0 });
    let fixed = |step: f64| Options {
        step,
        ..Options::default()
    };
    for (method, step) in [(Method::Euler, 1e-4), (Method::Heun, 3e-3)] {
        let sol = Problem::new(&RingingModel, span, x0, q)
            .method(method)
            .options(fixed(step))
            .solve()
            .unwrap();
        assert_eq!(sol.final_state, x0, "{method:?}: the primal stays at rest");
        match sol.adjoint(Seed::final_state([0.0, 1.0, 0.0])) {
            Err(adrift::Error::UnstableStep { stable, .. }) => {
                assert!(stable < step, "{method:?}: {stable}")
            }
            other => panic!("{method:?} at h = {step}: {other:?}"),
        }
    }
    let tight = Options {
        rtol: 1e-11,
        atol: 1e-13,
        ..Options::default()
    };
    let want = (Problem::new(&RingingModel, span, x0, q)
        .method(Method::Dopri5)
        .options(&tight)
        .solve()
        .unwrap())
    .adjoint(Seed::final_state([0.0, 1.0, 0.0]))
    .unwrap()
    .p
    .a;
    let sol = Problem::new(&RingingModel, span, x0, q)
        .method(Method::Rk4)
        .options(fixed(1e-3))
        .solve()
        .unwrap();
    let got = sol.adjoint(Seed::final_state([0.0, 1.0, 0.0])).unwrap().p.a;
    assert!(
        (got - want).abs() < 1e-3 * want.abs(),
        "RK4 {got} vs Dopri5 {want}"
    );
}

/// A 200 1/s lag at rest beside a slow state (the README's example): the
/// lag's own derivative `d x₀(3)/d p = 1`, whose tangent component is small
/// against the probe's slow one. An explicit method's probe must hold each
/// component to its own relative accuracy: weighed against the probe's
/// size instead, Dopri5 stepped past its stability limit and gave 0.9939
/// at rtol 1e-4 (6e-3 off, 60× the tolerance).
#[differentiable]
fn lag_beside_slow(_t: f64, x: [f64; 2], p: &f64) -> [f64; 2] {
    [-200.0 * (x[0] - p), x[0] - x[1]]
}
rhs!(LagBesideSlow = lag_beside_slow; 2, f64);

#[test]
fn a_fast_lag_at_rest_is_resolved_in_its_own_component() {
    for method in [Method::Dopri5, Method::KenCarp4] {
        for rtol in [1e-4, 1e-6, 1e-9] {
            let o = Options {
                rtol,
                atol: rtol * 1e-2,
                ..Options::default()
            };
            let sol = Problem::new(&LagBesideSlow, (0.0, 3.0), [1.0, 1.0], 1.0)
                .method(method)
                .options(&o)
                .solve()
                .unwrap();
            let g = sol.adjoint(Seed::final_state([1.0, 0.0])).unwrap();
            assert!(
                (g.p - 1.0).abs() < 10.0 * rtol,
                "{method:?} at rtol {rtol}: d x0(3)/d p = {} (exact 1)",
                g.p
            );
        }
    }
}

/// A newcomer's current through a resistance that depends on a
/// temperature held at 300 K: a 100 1/s lag at rest beside a slow state
/// whose probe component swamps it. The probe's error alone let Dopri5
/// take ~600 steps at `h|λ|` up to 4.8, and d i(20)/d v came out 33 % off
/// at rtol 1e-4; the steps are now held to `3/|λ|` of the modes at `t0`.
#[derive(Clone, Copy, Debug, Tangent)]
struct Heated {
    q: f64,
    vs: f64,
    r0: f64,
    alpha: f64,
    tau: f64,
}

#[differentiable]
fn heated(_t: f64, x: [f64; 2], p: &Heated) -> [f64; 2] {
    [
        p.q,
        (p.vs / (p.r0 * (1.0 + p.alpha * (x[0] - 293.0))) - x[1]) / p.tau,
    ]
}
rhs!(HeatedModel = heated; 2, Heated);

#[test]
fn a_lag_swamped_by_a_slow_state_is_held_to_its_stability_limit() {
    let p = Heated {
        q: 0.0,
        vs: 0.01,
        r0: 10.0,
        alpha: 0.004,
        tau: 0.01,
    };
    let resistance = p.r0 * (1.0 + p.alpha * 7.0);
    let x0 = [300.0, p.vs / resistance];
    // At rest: i = v / R(300 K) throughout, so d i / d v = 1/R.
    let exact = 1.0 / resistance;
    for rtol in [1e-4, 1e-6, 1e-9] {
        let o = Options {
            rtol,
            atol: rtol * 1e-3,
            ..Options::default()
        };
        let sol = Problem::new(&HeatedModel, (0.0, 20.0), x0, p)
            .method(Method::Dopri5)
            .options(&o)
            .solve()
            .unwrap();
        let g = sol.adjoint(Seed::final_state([0.0, 1.0])).unwrap();
        assert!(
            (g.p.vs / exact - 1.0).abs() < 10.0 * rtol,
            "rtol {rtol}: d i/d v = {} (exact {exact}) in {} steps",
            g.p.vs,
            sol.steps()
        );
    }
}

/// The seed's car at 0.7 m/s (a 246 1/s mode at straight running): Dopri5's
/// gradient is KenCarp4's to 1e-8 at the manoeuvres' default rtol 1e-10,
/// and central differences of whole re-runs' (it was 3.1e-5 off, with 278
/// of 438 steps past the stability limit, and `Method::Auto` kept it).
#[test]
fn a_slow_car_under_dopri5_has_the_solution_s_gradient() {
    use adrift_vehicle::manoeuvre::{Settings, Solver, step_steer};
    use adrift_vehicle::single_track::Vehicle;
    let car = Vehicle {
        speed: 0.7,
        ..Vehicle::sedan()
    };
    let run = |solver| {
        let s = Settings {
            solver,
            ..Settings::default()
        };
        step_steer(&car, 2f64.to_radians(), 4.0, &s).unwrap()
    };
    let (explicit, stiff) = (run(Solver::Explicit), run(Solver::Stiff));
    assert_eq!(explicit.method, Method::Dopri5);
    let (d, k) = (
        explicit.d_yaw_rate.car.rear_scale,
        stiff.d_yaw_rate.car.rear_scale,
    );
    assert!(
        (d / k - 1.0).abs() < 1e-8,
        "Dopri5 {d} against KenCarp4 {k}"
    );
    // Auto's choice, whichever it is, has the same gradient.
    let auto = run(Solver::Auto).d_yaw_rate.car.rear_scale;
    assert!(
        (auto / k - 1.0).abs() < 1e-8,
        "Auto {auto} against KenCarp4 {k}"
    );
    // And it is the solution's: central differences of whole re-runs, at a
    // tolerance and a step (1e-4) where their own error is below 1e-8, far
    // below the 3.1e-5 the unheld steps were off (measured: 9e-9).
    let tight = Settings {
        solver: Solver::Explicit,
        rtol: 1e-12,
        ..Settings::default()
    };
    let yaw_at = |scale: f64| {
        let c = Vehicle {
            rear_scale: scale,
            ..car
        };
        step_steer(&c, 2f64.to_radians(), 4.0, &tight)
            .unwrap()
            .yaw_rate
    };
    let h = 1e-4 * car.rear_scale;
    let fd = (yaw_at(car.rear_scale + h) - yaw_at(car.rear_scale - h)) / (2.0 * h);
    assert!(
        (d / fd - 1.0).abs() < 1e-7,
        "Dopri5 {d} against central differences {fd}"
    );
}
