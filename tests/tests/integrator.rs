//! The differentiable integrator: convergence orders on a linear ODE with an
//! exact solution, dense output, FSAL cost counts, forward sensitivities and
//! the discrete adjoint against analytic derivatives and each other, typed
//! errors, and the seed study's gradient.

use adrift::ode::{Method, Options, Problem, Rhs, Seed};
use adrift::{Error, Tangent, differentiable, rhs};
use adrift_tests::models::{StepSteer, StepSteerModel};
use adrift_vehicle::single_track::{self, Vehicle};

/// ẋ = A x with A = [[-a, w], [-w, -a]]: a damped rotation, exactly
/// x(t) = e^{-at} R(wt) x0.
#[differentiable]
pub fn spiral(_t: f64, x: [f64; 2], p: &[f64; 2]) -> [f64; 2] {
    let [a, w] = *p;
    [-a * x[0] + w * x[1], -w * x[0] - a * x[1]]
}
rhs!(Spiral = spiral; 2, [f64; 2]);

fn exact(t: f64, x0: [f64; 2], p: [f64; 2]) -> [f64; 2] {
    let [a, w] = p;
    let (s, c) = (w * t).sin_cos();
    let e = (-a * t).exp();
    [e * (c * x0[0] + s * x0[1]), e * (-s * x0[0] + c * x0[1])]
}

const P: [f64; 2] = [0.5, 2.0];
const X0: [f64; 2] = [1.0, 0.5];

fn error_at(method: Method, h: f64) -> f64 {
    let opts = match method {
        // Dopri5 at a constant step: accept everything, never resize.
        Method::Dopri5 => Options {
            h0: Some(h),
            rtol: 0.5,
            atol: adrift::ode::ATOL_LIMIT,
            max_factor: 1.0,
            min_factor: 1.0,
            safety: 1.0,
            ..Options::default()
        },
        _ => Options {
            step: h,
            ..Options::default()
        },
    };
    let sol = Problem::new(&Spiral, (0.0, 2.0), X0, P)
        .method(method)
        .options(&opts)
        .solve()
        .unwrap();
    let ex = exact(2.0, X0, P);
    (sol.final_state[0] - ex[0]).hypot(sol.final_state[1] - ex[1])
}

#[test]
fn convergence_orders() {
    for (method, order, h) in [
        (Method::Euler, 1.0, 0.01),
        (Method::Heun, 2.0, 0.01),
        (Method::Rk4, 4.0, 0.02),
        (Method::Dopri5, 5.0, 0.05),
    ] {
        let (e1, e2) = (error_at(method, h), error_at(method, h / 2.0));
        let observed = (e1 / e2).log2();
        assert!(
            (observed - order).abs() < 0.15,
            "{method:?}: observed order {observed:.3}, expected {order}"
        );
    }
}

#[test]
fn dense_output_is_accurate() {
    let opts = Options {
        rtol: 1e-10,
        atol: 1e-12,
        ..Options::default()
    };
    let times: Vec<f64> = (0..=40).map(|i| i as f64 * 0.05).collect();
    let sol = Problem::new(&Spiral, (0.0, 2.0), X0, P)
        .method(Method::Dopri5)
        .options(&opts)
        .outputs(&times)
        .solve()
        .unwrap();
    assert_eq!(sol.outputs.len(), times.len());
    for (t, x) in times.iter().zip(&sol.outputs) {
        let ex = exact(*t, X0, P);
        assert!(
            (x[0] - ex[0]).abs() < 1e-8 && (x[1] - ex[1]).abs() < 1e-8,
            "t = {t}: {x:?} vs {ex:?}"
        );
    }
    assert_eq!(sol.outputs.last(), Some(&sol.final_state));
}

/// FSAL: after the first evaluation (and Hairer's two for the initial step),
/// every trial step costs six new evaluations.
#[test]
fn fsal_evaluation_count() {
    let opts = Options {
        rtol: 1e-8,
        atol: 1e-10,
        ..Options::default()
    };
    let sol = Problem::new(&Spiral, (0.0, 2.0), X0, P)
        .method(Method::Dopri5)
        .options(&opts)
        .solve()
        .unwrap();
    let s = sol.stats;
    assert_eq!(s.rhs_evals, 2 + 6 * (s.accepted + s.rejected), "{s:?}");
    assert_eq!(sol.t.len(), s.accepted + 1);
    assert_eq!(*sol.t.last().unwrap(), 2.0);
    let fixed = Problem::new(&Spiral, (0.0, 1.0), X0, P)
        .method(Method::Rk4)
        .options(&Options {
            step: 0.1,
            ..Options::default()
        })
        .solve()
        .unwrap();
    assert_eq!((fixed.stats.accepted, fixed.stats.rhs_evals), (10, 40));
}

/// Forward sensitivities and the adjoint of the linear ODE against the
/// analytic derivatives, and against each other to round-off.
#[test]
fn sensitivities_of_a_linear_ode() {
    let opts = Options {
        rtol: 1e-11,
        atol: 1e-13,
        ..Options::default()
    };
    let t1 = 2.0;
    let dirs = [
        ([0.0, 0.0], [1.0, 0.0]),
        ([0.0, 0.0], [0.0, 1.0]),
        ([1.0, 0.0], [0.0, 0.0]),
    ];
    let (sol, tans) = Problem::new(&Spiral, (0.0, t1), X0, P)
        .method(Method::Dopri5)
        .options(&opts)
        .solve_jvp(&dirs)
        .unwrap();
    let tans = tans.final_state;
    let ex = exact(t1, X0, P);
    // d/da = −t x(t); d/dw = t·[[0, 1], [−1, 0]] x(t); d/dx0[0] = column 0 of e^{At}.
    let da = [-t1 * ex[0], -t1 * ex[1]];
    let dw = [t1 * ex[1], -t1 * ex[0]];
    let dx0 = exact(t1, [1.0, 0.0], P);
    for (got, want) in tans.iter().zip([da, dw, dx0]) {
        for d in 0..2 {
            assert!((got[d] - want[d]).abs() < 1e-8, "{got:?} vs {want:?}");
        }
    }
    // The adjoint of each output component equals the forward tangents.
    for out in 0..2 {
        let mut bar = [0.0; 2];
        bar[out] = 1.0;
        let (bar_x0, bar_p) = sol.adjoint(Seed::final_state(bar)).unwrap().into_parts();
        let fwd = [tans[0][out], tans[1][out], tans[2][out]];
        let rev = [bar_p[0], bar_p[1], bar_x0[0]];
        for (f, r) in fwd.iter().zip(rev) {
            assert!(
                (f - r).abs() <= 1e-13 * f.abs().max(1.0),
                "forward {f} vs adjoint {r}"
            );
        }
    }
    assert_eq!(sol.stats.accepted, sol.h.len());
}

#[test]
fn bad_input_is_a_typed_error() {
    let o = Options::default();
    assert!(matches!(
        Problem::new(&Spiral, (1.0, 0.0), X0, P)
            .method(Method::Dopri5)
            .options(&o)
            .solve(),
        Err(Error::InvalidSpan { .. })
    ));
    assert!(matches!(
        Problem::new(&Spiral, (0.0, 1.0), [f64::NAN, 0.0], P)
            .method(Method::Dopri5)
            .options(&o)
            .solve(),
        Err(Error::NotFinite { .. })
    ));
    assert!(matches!(
        Problem::new(&Spiral, (0.0, 1.0), X0, [f64::INFINITY, 1.0])
            .method(Method::Dopri5)
            .options(&o)
            .solve(),
        Err(Error::NotFiniteParameter {
            value: f64::INFINITY,
            ..
        })
    ));
    // The parameter by name, as `adrift::names` gives it.
    let e = Problem::new(
        &StepSteerModel,
        (0.0, 1.0),
        [0.0; 2],
        StepSteer {
            car: Vehicle {
                yaw_inertia: f64::NAN,
                ..Vehicle::sedan()
            },
            steer: 0.01,
        },
    )
    .method(Method::Dopri5)
    .options(&o)
    .solve()
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "parameter `car.yaw_inertia` is NaN, not a finite number"
    );
    let few = Options {
        max_steps: 3,
        rtol: 1e-12,
        atol: 1e-14,
        ..Options::default()
    };
    assert!(matches!(
        Problem::new(&Spiral, (0.0, 10.0), X0, P)
            .method(Method::Dopri5)
            .options(&few)
            .solve(),
        Err(Error::MaxSteps { .. })
    ));
    let neg = Options {
        rtol: -1.0,
        ..Options::default()
    };
    assert!(matches!(
        Problem::new(&Spiral, (0.0, 1.0), X0, P)
            .method(Method::Dopri5)
            .options(&neg)
            .solve(),
        Err(Error::InvalidOption(_))
    ));
    assert!(matches!(
        Problem::new(&Spiral, (0.0, 1.0), X0, P)
            .method(Method::Dopri5)
            .options(&o)
            .outputs(&[0.5, 0.2])
            .solve(),
        Err(Error::InvalidOutputTime { .. })
    ));
    assert!(matches!(
        Problem::new(&Spiral, (0.0, 1.0), X0, P)
            .method(Method::Rk4)
            .options(&o)
            .outputs(&[0.5])
            .solve(),
        Err(Error::InvalidOption(_))
    ));
}

/// d(yaw rate at 4 s)/d(rear_scale) for a 1° step steer at 25 m/s is
/// −8.2360e-2 in both modes (the notebook: −8.235954e-2 forward,
/// −8.235930e-2 reverse; the reference JAX value at rtol 1e-12 is
/// −8.235953870815947e-2).
#[test]
fn seed_gradient_in_both_modes() {
    let p = StepSteer {
        car: Vehicle::sedan(),
        steer: 1.0_f64.to_radians(),
    };
    let opts = Options {
        rtol: 1e-9,
        atol: 1e-11,
        ..Options::default()
    };
    let mut dp = StepSteer::zero();
    dp.car.rear_scale = 1.0;
    let (sol, tans) = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve_jvp(&[([0.0; 2], dp)])
        .unwrap();
    let tans = tans.final_state;
    let fwd = tans[0][1];
    let bar_p = sol.adjoint(Seed::final_state([0.0, 1.0])).unwrap().p;
    let rev = bar_p.car.rear_scale;
    assert!((fwd - rev).abs() <= 1e-12 * fwd.abs(), "{fwd} vs {rev}");
    assert!((fwd - -8.2360e-2).abs() < 5e-7, "{fwd}");
    assert!(
        (fwd - -8.235953870815947e-2).abs() < 1e-6 * 8.24e-2,
        "{fwd}"
    );
    // The primal is the one simulate computes.
    let plain = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve()
        .unwrap();
    assert_eq!(plain.final_state, sol.final_state);
    assert!(StepSteerModel.eval(0.0, &[0.0; 2], &p)[1] > 0.0);
}

/// The adjoint of a loss on the dense outputs (a least-squares-like sum
/// over output times, plus the final state) equals the forward tangents of
/// the same outputs, to round-off.
#[test]
fn adjoint_of_outputs_matches_forward_tangents() {
    let times = [0.0, 0.3, 0.77, 0.771, 1.5, 2.0];
    let opts = Options {
        rtol: 1e-8,
        atol: 1e-10,
        ..Options::default()
    };
    let dirs = [
        ([0.0, 0.0], [1.0, 0.0]),
        ([0.0, 0.0], [0.0, 1.0]),
        ([1.0, 0.0], [0.0, 0.0]),
        ([0.0, 1.0], [0.0, 0.0]),
    ];
    let (sol, tans) = Problem::new(&Spiral, (0.0, 2.0), X0, P)
        .method(Method::Dopri5)
        .options(&opts)
        .outputs(&times)
        .solve_jvp(&dirs)
        .unwrap();
    let w: Vec<[f64; 2]> = (0..times.len())
        .map(|k| [0.5 - 0.2 * k as f64, 0.1 * k as f64 - 0.3])
        .collect();
    let w_end = [0.3, -0.7];
    let (bar_x0, bar_p) = sol
        .adjoint(Seed::final_state(w_end).outputs(&w))
        .unwrap()
        .into_parts();
    let reverse = [bar_p[0], bar_p[1], bar_x0[0], bar_x0[1]];
    for (d, rev) in reverse.iter().enumerate() {
        let mut fwd = w_end[0] * tans.final_state[d][0] + w_end[1] * tans.final_state[d][1];
        for (k, wk) in w.iter().enumerate() {
            fwd += wk[0] * tans.outputs[d][k][0] + wk[1] * tans.outputs[d][k][1];
        }
        assert!(
            (fwd - rev).abs() <= 1e-13 * fwd.abs().max(1.0),
            "direction {d}: forward {fwd} vs adjoint {rev}"
        );
    }
    // The output tangents are the derivatives of the outputs (analytic, to the tolerance).
    let d_out = tans.outputs[0][2];
    let ex = exact(0.77, X0, P);
    assert!((d_out[0] + 0.77 * ex[0]).abs() < 1e-6 && (d_out[1] + 0.77 * ex[1]).abs() < 1e-6);
}

/// The full sensitivity matrices in one pass agree with chosen directions.
#[test]
fn sensitivity_matrices() {
    let opts = Options {
        rtol: 1e-9,
        atol: 1e-11,
        ..Options::default()
    };
    let (_, dx0, dp) = Problem::new(&Spiral, (0.0, 1.0), X0, P)
        .method(Method::Dopri5)
        .options(&opts)
        .sensitivities()
        .unwrap();
    assert_eq!(
        (dx0.nrows(), dx0.ncols(), dp.nrows(), dp.ncols()),
        (2, 2, 2, 2)
    );
    let (_, t) = Problem::new(&Spiral, (0.0, 1.0), X0, P)
        .method(Method::Dopri5)
        .options(&opts)
        .solve_jvp(&[([0.0; 2], [0.0, 1.0])])
        .unwrap();
    // Four directions on a 2-state model go through the local Jacobian
    // (two pullbacks per stage), one direction through a JVP: equal to
    // round-off, not bit for bit.
    for c in 0..2 {
        let (a, b) = (dp[(c, 1)], t.final_state[0][c]);
        assert!((a - b).abs() <= 1e-14 * b.abs(), "{a} vs {b}");
    }
    let ex = exact(1.0, [1.0, 0.0], P);
    assert!((dx0[(0, 0)] - ex[0]).abs() < 1e-8 && (dx0[(1, 0)] - ex[1]).abs() < 1e-8);
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(32))]
    /// Over random vehicles and steer angles: the adjoint gradient equals the
    /// forward sensitivities to 1e-10 relative, and both equal central finite
    /// differences of the same discrete solver with its steps frozen
    /// (`Run::replay`), to 1e-6 of the magnitude of the terms; a checkpointed
    /// adjoint equals the full-memory one.
    #[test]
    fn random_vehicles_adjoint_forward_and_fd(car in adrift_tests::strategies::vehicle(), steer_abs in 0.005..0.08f64, left in proptest::prelude::any::<bool>(), seed in proptest::prelude::any::<u64>()) {
        // No steer at all leaves the car at rest: the error estimate is 0,
        // the controller takes giant steps, and the frozen-step derivative of
        // that (unstable) discrete map is huge though the primal is exact —
        // the case tangent-aware error control exists for.
        let steer = if left { steer_abs } else { -steer_abs };
        let p = StepSteer { car, steer };
        // The fastest mode of the car at rest bounds the step: h·|λ| ≤ 1.
        let jac = |j: usize| {
            let mut e = [0.0; 2];
            e[j] = 1.0;
            single_track::rhs_jvp([0.0; 2], steer, &car, e, 0.0, &Vehicle::zero()).1
        };
        let (a, b) = (jac(0), jac(1));
        let (tr, det) = (a[0] + b[1], a[0] * b[1] - b[0] * a[1]);
        let disc = tr * tr / 4.0 - det;
        let lam = if disc >= 0.0 { tr.abs() / 2.0 + disc.sqrt() } else { det.abs().sqrt() };
        let opts = Options { rtol: 1e-8, atol: 1e-10, max_step: 1.0 / lam.max(1e-3), ..Options::default() };
        let dir = adrift_tests::direction(&p, seed);
        let Ok((sol, tans)) = Problem::new(&StepSteerModel, (0.0, 2.0), [0.0; 2], p).method(Method::Dopri5).options(&opts).solve_jvp(&[([0.0; 2], dir)]) else {
            // Some random vehicles diverge (strong oversteer at speed); not this test's subject.
            return Ok(());
        };
        // Finite differences are only meaningful where the response is not
        // diverging: keep vehicles whose final state is a stable equilibrium
        // of the linearised model (trace < 0 < det of the state Jacobian).
        let xf = sol.final_state;
        let col = |j: usize| {
            let mut e = [0.0; 2];
            e[j] = 1.0;
            single_track::rhs_jvp(xf, steer, &car, e, 0.0, &Vehicle::zero()).1
        };
        let (c0, c1) = (col(0), col(1));
        let (trace, det) = (c0[0] + c1[1], c0[0] * c1[1] - c1[0] * c0[1]);
        proptest::prop_assume!(trace < 0.0 && det > 0.0);
        let w = adrift_tests::random_like(&[0.0; 2], seed ^ 11);
        let bar_p = sol.adjoint(Seed::final_state(w)).unwrap().p;
        // A checkpoint budget replays the same operations: the gradient is
        // bit-for-bit the full-memory one (well within 1e-14 relative).
        let budget = Options { max_checkpoints: Some(3), ..opts.clone() };
        let cp = Problem::new(&StepSteerModel, (0.0, 2.0), [0.0; 2], p).method(Method::Dopri5).options(&budget).solve().unwrap();
        let cp_bar = cp.adjoint(Seed::final_state(w)).unwrap().p;
        proptest::prop_assert_eq!(adrift::flatten(&cp_bar), adrift::flatten(&bar_p));
        let fwd = w[0] * tans.final_state[0][0] + w[1] * tans.final_state[0][1];
        let rev = bar_p.dot(&dir);
        // Forward and adjoint sum the same terms in transposed order. Steps
        // near the explicit method's stability limit (the controller grows
        // them as the car settles) amplify the rounding of those sums — to
        // 1e-10 and beyond on some cars — so the run caps the step at
        // 1/|λ| of the car's fastest mode, where they agree to round-off.
        let mag: f64 = adrift::flatten(&bar_p).iter().zip(adrift::flatten(&dir)).map(|(a, b)| (a * b).abs()).sum();
        proptest::prop_assert!((fwd - rev).abs() <= 1e-10 * mag.max(fwd.abs()), "forward {fwd} vs adjoint {rev}");
        let replay = |q: &StepSteer| sol.replay([0.0; 2], q).map(|r| r.0).unwrap();
        let fd = adrift::check::directional_fd(replay, &p, &dir);
        let fdw = w[0] * fd[0] + w[1] * fd[1];
        // Where the frozen-step map is too nonlinear for finite differences
        // at this scale (near-unstable vehicles), the estimate with half the
        // step disagrees: no finite difference is a derivative there.
        let mut half = dir;
        half.scale(0.5);
        let fd2 = adrift::check::directional_fd(replay, &p, &half);
        let fdw2 = 2.0 * (w[0] * fd2[0] + w[1] * fd2[1]);
        // Relative to the magnitudes of the terms (the weighted sum may cancel).
        let scale = (w[0] * tans.final_state[0][0]).abs() + (w[1] * tans.final_state[0][1]).abs()
            + 1e-9 * (sol.final_state[0].abs() + sol.final_state[1].abs()) + 1e-12;
        proptest::prop_assume!((fdw - fdw2).abs() <= 1e-7 * scale);
        proptest::prop_assert!((fdw - fwd).abs() <= 1e-6 * scale, "FD {fdw} vs forward {fwd} (scale {scale})");
        proptest::prop_assert!((fdw - rev).abs() <= 1e-6 * scale, "FD {fdw} vs adjoint {rev} (scale {scale})");
    }
}

/// The seed case's steady state, from Newton started at the simulated final
/// state: the equilibrium, its stability and eigenvalues, and the gradient of
/// the steady yaw rate by the implicit function theorem, against the
/// reference (fixture).
#[test]
fn seed_steady_state_matches_the_reference() {
    use adrift::ode::{NewtonOptions, Problem, steady_gradient, steady_state};
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/handling_cases.json"
    ))
    .unwrap();
    let all: serde_json::Value = serde_json::from_str(&text).unwrap();
    let case = &all["cases"][0];
    let st = &case["steady"];
    let p = StepSteer {
        car: Vehicle::sedan(),
        steer: 1.0_f64.to_radians(),
    };
    let opts = Options {
        rtol: 1e-10,
        atol: 1e-12,
        ..Options::default()
    };
    let sol = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve()
        .unwrap();
    let s = steady_state(
        &StepSteerModel,
        4.0,
        sol.final_state,
        &p,
        &NewtonOptions::default(),
    )
    .unwrap();
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs();
    assert!(
        rel(s.x[1], st["yaw_rate"].as_f64().unwrap()) < 1e-9,
        "{:?}",
        s.x
    );
    assert!(rel(s.x[0], st["lateral_velocity"].as_f64().unwrap()) < 1e-9);
    assert_eq!(s.stable, st["stable"].as_bool().unwrap());
    assert!(s.iterations <= 6, "{} iterations", s.iterations);
    let mut eig: Vec<(f64, f64)> = s.eigenvalues.iter().map(|e| (e.re, e.im)).collect();
    eig.sort_by(|a, b| a.1.partial_cmp(&b.1).unwrap());
    let mut want: Vec<(f64, f64)> = st["eigenvalues"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| (e[0].as_f64().unwrap(), e[1].as_f64().unwrap()))
        .collect();
    want.sort_by(|a, b| a.1.partial_cmp(&b.1).unwrap());
    for (g, w) in eig.iter().zip(&want) {
        assert!(
            (g.0 - w.0).abs() < 1e-8 && (g.1 - w.1).abs() < 1e-8,
            "{g:?} vs {w:?}"
        );
    }
    let grad = steady_gradient(&StepSteerModel, 4.0, &s, &p, [0.0, 1.0]).unwrap();
    let names: Vec<String> = adrift::names::<StepSteer>("")
        .into_iter()
        .map(|n| n.trim_start_matches("car.").to_string())
        .collect();
    let want = &st["d_yaw_rate"];
    let largest = names
        .iter()
        .map(|n| want[n].as_f64().unwrap().abs())
        .fold(0.0, f64::max);
    for (n, g) in names.iter().zip(adrift::flatten(&grad)) {
        let w = want[n].as_f64().unwrap();
        assert!(
            (g - w).abs() <= 1e-8 * largest,
            "steady d_yaw_rate/{n}: {g} vs {w}"
        );
    }
}

/// x₀² + c = 0 has no real root for c > 0.
#[differentiable]
pub fn no_root(_t: f64, x: [f64; 2], c: &f64) -> [f64; 2] {
    [x[0] * x[0] + c, x[1]]
}
rhs!(NoRoot = no_root; 2, f64);

#[test]
fn newton_failures_are_typed_errors() {
    use adrift::ode::{NewtonOptions, steady_state};
    let o = NewtonOptions::default();
    // No root: Newton wanders (chaotically) and gives up or lands on a
    // singular point; either way a typed error, never a panic.
    let r = steady_state(&NoRoot, 0.0, [1.0, 0.0], &1.0, &o);
    assert!(
        matches!(
            r,
            Err(Error::NewtonFailed { .. } | Error::SingularJacobian { .. })
        ),
        "{r:?}"
    );
    // At x₀ = 0 the Jacobian is singular.
    assert!(matches!(
        steady_state(&NoRoot, 0.0, [0.0, 0.0], &1.0, &o),
        Err(Error::SingularJacobian { .. })
    ));
    assert!(matches!(
        steady_state(&NoRoot, 0.0, [f64::NAN, 0.0], &1.0, &o),
        Err(Error::NotFinite { .. })
    ));
    // With a root (c < 0) it converges quadratically.
    let s = steady_state(&NoRoot, 0.0, [1.0, 0.3], &-2.0, &o).unwrap();
    assert!((s.x[0] - 2.0_f64.sqrt()).abs() < 1e-14 && s.x[1] == 0.0 && s.iterations <= 6);
    assert!(!s.stable); // eigenvalues 2√2 and 1
}

fn case_params(case: &serde_json::Value) -> StepSteer {
    let par = |k: &str| case["params"][k].as_f64().unwrap();
    let tyre = |axle: &str| adrift_vehicle::tyre::Tyre {
        b: par(&format!("{axle}.b")),
        c: par(&format!("{axle}.c")),
        e: par(&format!("{axle}.e")),
        mu: par(&format!("{axle}.mu")),
    };
    StepSteer {
        car: Vehicle {
            mass: par("mass"),
            yaw_inertia: par("yaw_inertia"),
            lf: par("lf"),
            lr: par("lr"),
            speed: par("speed"),
            front_tyre: tyre("front_tyre"),
            rear_tyre: tyre("rear_tyre"),
            rear_scale: par("rear_scale"),
        },
        steer: par("steer"),
    }
}

/// Every case of the reference (tests/fixtures/handling_cases.json): final
/// state to 1e-6 relative and every gradient entry to 1e-6 of the case's
/// largest entry at rtol 1e-10; where the reference has a steady state, the
/// equilibrium, its stability and its gradient likewise.
#[test]
fn all_reference_cases() {
    use adrift::ode::{NewtonOptions, Problem, Seed, steady_gradient, steady_state};
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/handling_cases.json"
    ))
    .unwrap();
    let all: serde_json::Value = serde_json::from_str(&text).unwrap();
    let names: Vec<String> = adrift::names::<StepSteer>("")
        .into_iter()
        .map(|n| n.trim_start_matches("car.").to_string())
        .collect();
    let opts = Options {
        rtol: 1e-10,
        atol: 1e-12,
        ..Options::default()
    };
    let cases = all["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 8);
    for (i, case) in cases.iter().enumerate() {
        let p = case_params(case);
        let t_end = case["t_end"].as_f64().unwrap();
        let sol = Problem::new(&StepSteerModel, (0.0, t_end), [0.0; 2], p)
            .method(Method::Dopri5)
            .options(&opts)
            .solve()
            .unwrap();
        let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-300);
        assert!(
            rel(sol.final_state[1], case["yaw_rate"].as_f64().unwrap()) < 1e-6,
            "case {i} yaw rate"
        );
        assert!(
            rel(
                sol.final_state[0],
                case["lateral_velocity"].as_f64().unwrap()
            ) < 1e-6,
            "case {i} lateral velocity"
        );
        let check = |grad: &StepSteer, want: &serde_json::Value, what: &str, tol: f64| {
            let largest = names
                .iter()
                .map(|n| want[n].as_f64().unwrap().abs())
                .fold(0.0, f64::max);
            for (n, g) in names.iter().zip(adrift::flatten(grad)) {
                let w = want[n].as_f64().unwrap();
                assert!(
                    (g - w).abs() <= tol * largest,
                    "case {i} {what}/{n}: {g} vs {w}"
                );
            }
        };
        for (component, key) in [(1, "d_yaw_rate"), (0, "d_lateral_velocity")] {
            let mut bar = [0.0; 2];
            bar[component] = 1.0;
            let g = sol.adjoint(Seed::final_state(bar)).unwrap().p;
            check(&g, &case[key], key, 1e-6);
        }
        if let Some(st) = case.get("steady") {
            let s = steady_state(
                &StepSteerModel,
                t_end,
                sol.final_state,
                &p,
                &NewtonOptions::default(),
            )
            .unwrap();
            assert!(
                rel(s.x[1], st["yaw_rate"].as_f64().unwrap()) < 1e-8,
                "case {i} steady yaw rate"
            );
            assert!(
                rel(s.x[0], st["lateral_velocity"].as_f64().unwrap()) < 1e-8,
                "case {i} steady lateral velocity"
            );
            assert_eq!(
                s.stable,
                st["stable"].as_bool().unwrap(),
                "case {i} stability"
            );
            let g = steady_gradient(&StepSteerModel, t_end, &s, &p, [0.0, 1.0]).unwrap();
            check(&g, &st["d_yaw_rate"], "steady d_yaw_rate", 1e-6);
        }
    }
}

/// The derivative with respect to t_end: against central differences of the
/// discrete solution with the last step moved, and ≈ f(t1, x(t1)).
#[test]
fn derivative_with_respect_to_t_end() {
    let opts = Options {
        rtol: 1e-9,
        atol: 1e-11,
        ..Options::default()
    };
    let sol = Problem::new(&Spiral, (0.0, 2.0), X0, P)
        .method(Method::Dopri5)
        .options(&opts)
        .solve()
        .unwrap();
    let d = sol.d_final_d_t_end().unwrap();
    // Central differences of whole re-runs to a moved end, at a tolerance
    // where their error (~1e-12 / eps) is below the check's.
    let tight = Options {
        rtol: 1e-13,
        atol: 1e-15,
        ..Options::default()
    };
    let moved = |dt: f64| {
        Problem::new(&Spiral, (0.0, 2.0 + dt), X0, P)
            .method(Method::Dopri5)
            .options(&tight)
            .solve()
            .unwrap()
            .final_state
    };
    let eps = 1e-4;
    let (a, b) = (moved(eps), moved(-eps));
    for c in 0..2 {
        let fd = (a[c] - b[c]) / (2.0 * eps);
        assert!((fd - d[c]).abs() < 1e-7, "{fd} vs {}", d[c]);
    }
    let f = adrift::ode::Rhs::eval(&Spiral, 2.0, &sol.final_state, &P);
    assert!((f[0] - d[0]).abs() < 1e-6 && (f[1] - d[1]).abs() < 1e-6);
}

/// A car at rest with no steer has a zero error estimate, so without the
/// probe the primal controller takes giant steps and the frozen-step
/// derivative with respect to the steer is meaningless; with the probe
/// (the default) or the tangents in the error norm it matches a
/// small-step reference.
#[test]
fn tangent_aware_error_control() {
    let p = StepSteer {
        car: Vehicle::sedan(),
        steer: 0.0,
    };
    let mut dp = StepSteer::zero();
    dp.steer = 1.0;
    let run = |opts: &Options| {
        let (sol, t) = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
            .method(Method::Dopri5)
            .options(opts)
            .solve_jvp(&[([0.0; 2], dp)])
            .unwrap();
        (t.final_state[0][1], sol.stats.accepted)
    };
    let base = Options {
        rtol: 1e-8,
        atol: 1e-10,
        probe: false,
        ..Options::default()
    };
    let (frozen, frozen_steps) = run(&base);
    let (aware, aware_steps) = run(&Options {
        tangent_error_control: true,
        ..base.clone()
    });
    let (probed, probed_steps) = run(&Options {
        probe: true,
        ..base.clone()
    });
    eprintln!("steps: frozen {frozen_steps}, tangents {aware_steps}, probe {probed_steps}");
    assert!(probed_steps > frozen_steps);
    let (reference, _) = run(&Options {
        max_step: 0.005,
        ..base.clone()
    });
    for got in [aware, probed] {
        assert!(
            (got - reference).abs() <= 1e-6 * reference.abs(),
            "{got} vs {reference}"
        );
    }
    assert!(
        (frozen - reference).abs() > 1.0 * reference.abs(),
        "the frozen-step gradient should be off here: {frozen}"
    );
    assert!(aware_steps > frozen_steps);
    // The linear steady yaw-rate gain U / (L + K_us U²) ≈ 5.27 1/s is what
    // the derivative of the settled yaw rate with respect to the steer is.
    assert!((reference - 5.27).abs() < 0.05, "{reference}");
}

/// With a checkpoint budget the forward run keeps at most that many states,
/// and the adjoint (which recomputes the rest) is bit-for-bit the
/// full-memory gradient, for final-state and output losses and d/dt_end.
#[test]
fn checkpointed_adjoint_is_identical() {
    let p = StepSteer {
        car: Vehicle::sedan(),
        steer: 1.0_f64.to_radians(),
    };
    let full_opts = Options {
        rtol: 1e-9,
        atol: 1e-11,
        max_step: 0.002,
        ..Options::default()
    };
    let times = [0.5, 1.0, 2.0, 3.999];
    let full = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(&full_opts)
        .outputs(&times)
        .solve()
        .unwrap();
    assert!(full.h.len() >= 2000, "{} steps", full.h.len());
    let bar_out: Vec<[f64; 2]> = times.iter().map(|t| [0.1 * t, -t]).collect();
    let want = full
        .adjoint(Seed::final_state([0.0, 1.0]).outputs(&bar_out))
        .unwrap();
    let want_dt = full.d_final_d_t_end().unwrap();
    // Cost pinned by counts: full memory runs one pullback per needed
    // Dopri5 stage (6, the FSAL stage has weight 0) and recomputes nothing.
    let plain = full.adjoint(Seed::final_state([0.0, 1.0])).unwrap();
    assert_eq!(
        (plain.stats.vjp_evals, plain.stats.rhs_evals),
        (6 * full.h.len(), 0)
    );
    // Bad cotangents are errors, not NaN gradients.
    assert!(matches!(
        full.adjoint(Seed::final_state([f64::NAN, 1.0])),
        Err(Error::NotFinite { .. })
    ));
    assert!(matches!(
        full.adjoint(Seed::final_state([0.0, 1.0]).outputs(&bar_out[..2])),
        Err(Error::InvalidArgument(_))
    ));
    // A bad output cotangent is named by its output's time and component.
    let mut bad_out = bar_out.clone();
    bad_out[2][1] = f64::NAN;
    match full.adjoint(Seed::final_state([0.0, 1.0]).outputs(&bad_out)) {
        Err(Error::NotFinite {
            what: "output cotangent",
            t,
            component: 1,
        }) => assert_eq!(t, times[2]),
        other => panic!("{other:?}"),
    }
    for budget in [2, 3, 8, 64] {
        let opts = Options {
            max_checkpoints: Some(budget),
            ..full_opts.clone()
        };
        let sol = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
            .method(Method::Dopri5)
            .options(&opts)
            .outputs(&times)
            .solve()
            .unwrap();
        assert!(
            sol.x.len() <= budget,
            "budget {budget}: {} states stored",
            sol.x.len()
        );
        assert_eq!(sol.stats, full.stats);
        assert_eq!(sol.final_state, full.final_state);
        let got = sol
            .adjoint(Seed::final_state([0.0, 1.0]).outputs(&bar_out))
            .unwrap();
        assert_eq!(got.x0, want.x0, "budget {budget}");
        assert_eq!(
            adrift::flatten(&got.p),
            adrift::flatten(&want.p),
            "budget {budget}"
        );
        assert_eq!(sol.d_final_d_t_end().unwrap(), want_dt);
        // Nothing is stored per step; the replay's cost is pinned by counts:
        // every trial step (6 new stages each) at most r times, the least r
        // with C(b + r, b) ≥ the longest segment between checkpoints.
        assert!(sol.t.is_empty() && sol.h.is_empty());
        let steps = full.stats.accepted;
        let binomial =
            |n: usize, k: usize| (1..=k).fold(1f64, |c, i| c * (n - k + i) as f64 / i as f64);
        let ends = sol.x_steps.iter().skip(1).chain(std::iter::once(&steps));
        let longest = ends.zip(&sol.x_steps).map(|(b, a)| b - a).max().unwrap();
        let replays = (1..)
            .find(|&r| binomial(budget + r, budget) >= longest as f64)
            .unwrap();
        let tried = steps + full.stats.rejected;
        assert!(
            got.stats.rhs_evals >= 6 * steps && got.stats.rhs_evals <= 6 * tried * replays,
            "budget {budget}: {} evaluations for {steps} steps, at most {replays} replays",
            got.stats.rhs_evals
        );
        assert_eq!(got.stats.vjp_evals, want.stats.vjp_evals);
    }
    assert!(matches!(
        Problem::new(&StepSteerModel, (0.0, 1.0), [0.0; 2], p)
            .method(Method::Dopri5)
            .options(&Options {
                max_checkpoints: Some(1),
                ..Options::default()
            })
            .solve(),
        Err(Error::InvalidOption(_))
    ));
}

/// Van der Pol, stiff enough at μ = 5 that Dopri5 rejects steps.
#[differentiable]
pub fn van_der_pol(_t: f64, x: [f64; 2], mu: &f64) -> [f64; 2] {
    [x[1], mu * (1.0 - x[0] * x[0]) * x[1] - x[0]]
}
rhs!(VanDerPol = van_der_pol; 2, f64);

/// The replay from checkpoints reproduces rejected trials too: the
/// checkpointed gradient is bit-for-bit the full-memory one on a run with
/// many rejections.
#[test]
fn checkpoint_replay_through_rejected_steps() {
    let opts = Options {
        rtol: 1e-7,
        atol: 1e-9,
        ..Options::default()
    };
    let (span, x0, mu) = ((0.0, 20.0), [2.0, 0.0], 5.0);
    let full = Problem::new(&VanDerPol, span, x0, mu)
        .method(Method::Dopri5)
        .options(&opts)
        .solve()
        .unwrap();
    assert!(full.stats.rejected > 10, "{:?}", full.stats);
    let want = full.adjoint(Seed::final_state([1.0, 0.5])).unwrap();
    for budget in [2, 5, 17] {
        let o = Options {
            max_checkpoints: Some(budget),
            ..opts.clone()
        };
        let sol = Problem::new(&VanDerPol, span, x0, mu)
            .method(Method::Dopri5)
            .options(&o)
            .solve()
            .unwrap();
        assert_eq!(sol.stats, full.stats);
        let got = sol.adjoint(Seed::final_state([1.0, 0.5])).unwrap();
        assert_eq!((got.x0, got.p), (want.x0, want.p), "budget {budget}");
        assert!(got.stats.rejected >= full.stats.rejected);
    }
    // Forward mode agrees with the adjoint to round-off here too.
    let (_, t) = Problem::new(&VanDerPol, span, x0, mu)
        .method(Method::Dopri5)
        .options(&opts)
        .solve_jvp(&[([0.0; 2], 1.0)])
        .unwrap();
    let fwd = t.final_state[0][0] + 0.5 * t.final_state[0][1];
    assert!(
        (fwd - want.p).abs() <= 1e-10 * want.p.abs(),
        "{fwd} vs {}",
        want.p
    );
}

/// Many directions share each stage: with more directions than states the
/// stage tangents come from the local Jacobian (N pullbacks), with the
/// counts to show it, and equal one-direction-at-a-time passes to round-off.
#[test]
fn many_directions_share_the_stages() {
    let p = StepSteer {
        car: Vehicle::sedan(),
        steer: 1f64.to_radians(),
    };
    let opts = Options {
        rtol: 1e-9,
        atol: 1e-11,
        ..Options::default()
    };
    let all = adrift_tests::parameter_directions::<StepSteer, 2>(StepSteer::DIM);
    let run = |dirs: &[([f64; 2], StepSteer)]| {
        Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
            .method(Method::Dopri5)
            .options(&opts)
            .solve_jvp(dirs)
            .unwrap()
    };
    let (few, _) = run(&all[..2]);
    let (many, t_all) = run(&all);
    // Two directions: a JVP each per stage evaluation.
    let stages = few.stats.jvp_evals / 2;
    assert_eq!((few.stats.jvp_evals, few.stats.vjp_evals), (2 * stages, 0));
    // Fifteen: two pullbacks (one per state) per stage evaluation, no JVP.
    assert_eq!(
        (many.stats.jvp_evals, many.stats.vjp_evals),
        (0, 2 * stages)
    );
    assert_eq!(few.stats.accepted, many.stats.accepted);
    // The stage values the Jacobian path returns are the primal's, bit for
    // bit: the same steps and the same final state as `solve`.
    let plain = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve()
        .unwrap();
    assert_eq!(many.final_state, plain.final_state);
    assert_eq!(few.final_state, plain.final_state);
    // Compared as p·∂x/∂p, all on one scale (mass's entry is a near-zero
    // result of cancellation).
    let values = adrift::flatten(&p);
    for c in 0..2 {
        let scale = (0..StepSteer::DIM)
            .map(|i| (values[i] * t_all.final_state[i][c]).abs())
            .fold(0.0, f64::max);
        for (i, d) in all.iter().enumerate() {
            let (_, t1) = run(std::slice::from_ref(d));
            let (a, b) = (t_all.final_state[i][c], t1.final_state[0][c]);
            assert!(
                (values[i] * (a - b)).abs() <= 1e-13 * scale,
                "direction {i}: {a} vs {b}"
            );
        }
    }
}

/// An output time a rounding past the span's end says by how much: six
/// digits alone would print `0.3 is after 0.3`.
#[test]
fn an_output_time_off_the_span_says_by_how_much() {
    let p = StepSteer {
        car: Vehicle::sedan(),
        steer: 0.01,
    };
    let run = |times: &[f64]| {
        Problem::new(&StepSteerModel, (0.0, 0.3), [0.0; 2], p)
            .method(Method::Dopri5)
            .outputs(times)
            .solve()
            .map(|_| ())
            .unwrap_err()
            .to_string()
    };
    let m = run(&[0.1, 0.2, 3.0 * 0.1]);
    assert_eq!(
        m,
        "output time 0.3 is after the span's end 0.3 (by 5.55e-17)"
    );
    let m = run(&[-1e-9, 0.1]);
    assert!(m.contains("before the span's start 0 (by 1.00e-9)"), "{m}");
    let m = run(&[0.2, 0.1]);
    assert!(m.contains("must not decrease"), "{m}");
    assert_eq!(run(&[f64::NAN]), "an output time is NaN");
}
