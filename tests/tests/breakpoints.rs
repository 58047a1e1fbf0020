//! Breakpoints in the integrator (the guide's "Inputs and breakpoints"): a model with a
//! time-varying input declares where the input has kinks; the integrator
//! steps onto each one, evaluates a step's stages with one segment's
//! formula, and restarts after it. Breakpoints that move with the
//! parameters (the dwell's start, the sine's frequency) are differentiated
//! too: forward ≡ adjoint to round-off, both equal to central differences
//! of the whole discrete run with the breakpoint nodes moved (`Run::replay`), and
//! close to the closed-form solution's exact gradient.

// Index loops over states and parameters read as the formulas they check.
#![allow(clippy::needless_range_loop)]

use adrift::ode::input::SineWithDwell;
use adrift::ode::{Method, Options, Problem, Rhs, Run, Seed};
use adrift::{Tangent, differentiable, rhs};
use std::f64::consts::TAU;

/// Two first-order lags with rates `a1`, `a2` following one sine-with-dwell.
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
struct Lags {
    a1: f64,
    a2: f64,
    u: SineWithDwell,
}

#[differentiable]
fn lags(t: f64, x: [f64; 2], p: &Lags) -> [f64; 2] {
    let u = p.u.at(t);
    [-p.a1 * x[0] + u, -p.a2 * x[1] + u]
}

#[differentiable]
fn lag_breaks(p: &Lags) -> [f64; 4] {
    p.u.breakpoints()
}

rhs!(LagModel = lags; 2, Lags; breakpoints = lag_breaks);
// The same equations without declared breakpoints: the controller alone.
rhs!(LagBlind = lags; 2, Lags);

/// One lag `ẋ = −a x + u` over `[r0, r1]` from `x0` with a constant input.
#[differentiable]
fn lag_const(a: f64, x0: f64, c: f64, r0: f64, r1: f64) -> f64 {
    let e = (-a * (r1 - r0)).exp();
    e * x0 + c / a * (1.0 - e)
}

/// The same with `u = A sin(2πf (t − s))`: the periodic particular solution
/// plus the decaying homogeneous one.
#[differentiable]
fn lag_sine(a: f64, x0: f64, amp: f64, f: f64, s: f64, r0: f64, r1: f64) -> f64 {
    let w = TAU * f;
    let xp0 = amp * (a * (w * (r0 - s)).sin() - w * (w * (r0 - s)).cos()) / (a * a + w * w);
    let xp1 = amp * (a * (w * (r1 - s)).sin() - w * (w * (r1 - s)).cos()) / (a * a + w * w);
    xp1 + (-a * (r1 - r0)).exp() * (x0 - xp0)
}

/// The closed-form `x(t_end)` of one lag from `x(0) = 0`, for `t_end` after
/// the completion of steer.
#[differentiable]
fn lag_exact(a: f64, u: &SineWithDwell, t_end: f64) -> f64 {
    let b = u.breakpoints();
    let x = lag_const(a, 0.0, 0.0, 0.0, b[0]);
    let x = lag_sine(a, x, u.amplitude, u.frequency, u.t0, b[0], b[1]);
    let x = lag_const(a, x, -u.amplitude, b[1], b[2]);
    let x = lag_sine(a, x, u.amplitude, u.frequency, u.t0 + u.dwell, b[2], b[3]);
    lag_const(a, x, 0.0, b[3], t_end)
}

#[differentiable]
fn exact(p: &Lags, t_end: f64) -> [f64; 2] {
    [lag_exact(p.a1, &p.u, t_end), lag_exact(p.a2, &p.u, t_end)]
}

const T_END: f64 = 3.0;

fn car() -> Lags {
    Lags {
        a1: 2.0,
        a2: 7.0,
        u: SineWithDwell::new(0.25, 0.1, 0.7, 0.5).unwrap(),
    }
}

fn tight() -> Options {
    Options {
        rtol: 1e-11,
        atol: 1e-13,
        ..Options::default()
    }
}

/// Unit directions in every parameter.
fn directions() -> Vec<([f64; 2], Lags)> {
    (0..Lags::DIM)
        .map(|j| {
            let mut e = vec![0.0; Lags::DIM];
            e[j] = 1.0;
            ([0.0; 2], Lags::read_flat(&e))
        })
        .collect()
}

#[test]
fn steps_onto_every_breakpoint_and_matches_the_closed_form() {
    let p = car();
    let sol = Problem::new(&LagModel, (0.0, T_END), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(tight())
        .solve()
        .unwrap();
    let b = p.u.breakpoints();
    assert_eq!(sol.breakpoints(), b);
    for tau in b {
        assert!(sol.t.contains(&tau), "{tau} is not a node: {:?}", sol.t);
    }
    let want = exact(&p, T_END);
    for d in 0..2 {
        let err = (sol.final_state[d] - want[d]).abs();
        assert!(
            err < 1e-11,
            "x{d}: {} vs {} ({err:e})",
            sol.final_state[d],
            want[d]
        );
    }
}

#[test]
fn gradient_matches_the_closed_form_forward_and_reverse() {
    let p = car();
    let dirs = directions();
    let (sol, tan) = Problem::new(&LagModel, (0.0, T_END), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(tight())
        .solve_jvp(&dirs)
        .unwrap();
    for out in 0..2 {
        let mut bar = [0.0; 2];
        bar[out] = 1.0;
        let g = sol.adjoint(Seed::final_state(bar)).unwrap();
        let g = adrift::flatten(&g.p);
        let mut wbar = [0.0; 2];
        wbar[out] = 1.0;
        let (_, (exact_p, _)) = exact_vjp(&p, T_END, wbar);
        let exact_p = adrift::flatten(&exact_p);
        for (j, name) in adrift::names::<Lags>("").iter().enumerate() {
            let fwd = tan.final_state[j][out];
            let scale = exact_p[j].abs().max(1e-3);
            // Forward ≡ adjoint to round-off; both the exact derivative to
            // the solution's accuracy.
            assert!(
                (fwd - g[j]).abs() <= 1e-12 * scale,
                "{name}: {fwd} vs {}",
                g[j]
            );
            assert!(
                (fwd - exact_p[j]).abs() <= 1e-7 * scale,
                "d x{out} / d {name}: {fwd} vs exact {}",
                exact_p[j]
            );
        }
    }
}

/// Central differences of the whole discrete run, the breakpoint nodes moved
/// with the parameters and every other node frozen.
#[test]
fn gradient_is_the_derivative_of_the_discrete_run_with_moving_nodes() {
    let p = car();
    let opts = Options {
        rtol: 1e-6,
        atol: 1e-9,
        ..Options::default()
    };
    // Outputs next to the breakpoints: their steps move.
    let outs = [0.2, 0.3, 1.3, 1.6, 1.9, 2.2, 2.9];
    let dirs = directions();
    let (sol, tan) = Problem::new(&LagModel, (0.0, T_END), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(&opts)
        .outputs(&outs)
        .solve_jvp(&dirs)
        .unwrap();
    let flat = adrift::flatten(&p);
    for (j, name) in adrift::names::<Lags>("").iter().enumerate() {
        let at = |e: f64| {
            let mut q = flat.clone();
            q[j] += e;
            sol.replay([0.0; 2], &Lags::read_flat(&q))
                .map(|(x, outs, _)| (x, outs))
                .unwrap()
        };
        let e = 1e-6;
        let ((xp, op), (xm, om)) = (at(e), at(-e));
        for d in 0..2 {
            let fd = (xp[d] - xm[d]) / (2.0 * e);
            let fwd = tan.final_state[j][d];
            assert!(
                (fd - fwd).abs() <= 1e-7 * fwd.abs().max(1e-2),
                "x{d}(T) / {name}: fd {fd} vs {fwd}"
            );
            for k in 0..outs.len() {
                let fd = (op[k][d] - om[k][d]) / (2.0 * e);
                let fwd = tan.outputs[j][k][d];
                assert!(
                    (fd - fwd).abs() <= 1e-7 * fwd.abs().max(1e-2),
                    "x{d}({}) / {name}: fd {fd} vs {fwd}",
                    outs[k]
                );
            }
        }
    }
    // The dot-product identity through the outputs: ⟨J v, w⟩ = ⟨v, Jᵀ w⟩.
    let w: Vec<[f64; 2]> = (0..outs.len())
        .map(|k| [1.0 + k as f64, 0.5 - k as f64])
        .collect();
    let g = sol
        .adjoint(Seed::final_state([0.3, -0.7]).outputs(&w))
        .unwrap();
    let g = adrift::flatten(&g.p);
    for j in 0..Lags::DIM {
        let mut lhs = 0.3 * tan.final_state[j][0] - 0.7 * tan.final_state[j][1];
        for k in 0..outs.len() {
            lhs += w[k][0] * tan.outputs[j][k][0] + w[k][1] * tan.outputs[j][k][1];
        }
        assert!(
            (lhs - g[j]).abs() <= 1e-13 * lhs.abs().max(1.0),
            "{j}: {lhs} vs {}",
            g[j]
        );
    }
    // The replay reproduces the run at the same parameters (to the last
    // bits: it evaluates each first stage at the stored node rather than
    // reusing the FSAL stage at t + h).
    let (x, o) = sol
        .replay([0.0; 2], &p)
        .map(|(x, outs, _)| (x, outs))
        .unwrap();
    for (a, b) in o
        .iter()
        .chain([&x])
        .zip(sol.outputs.iter().chain([&sol.final_state]))
    {
        for d in 0..2 {
            assert!(
                (a[d] - b[d]).abs() <= 1e-15 * b[d].abs().max(1e-3),
                "{a:?} vs {b:?}"
            );
        }
    }
}

/// At the same accuracy, stepping onto the breakpoints takes fewer steps
/// than leaving the kinks to the error controller.
#[test]
fn breakpoints_save_steps_at_the_same_accuracy() {
    let p = car();
    let want = exact(&p, T_END);
    let error = |x: [f64; 2]| (x[0] - want[0]).abs().max((x[1] - want[1]).abs());
    let run = |blind: bool, rtol: f64| {
        let opts = Options {
            rtol,
            atol: rtol * 1e-3,
            ..Options::default()
        };
        let sol = if blind {
            Problem::new(&LagBlind, (0.0, T_END), [0.0; 2], p)
                .method(Method::Dopri5)
                .options(&opts)
                .solve()
                .map(Run::into_solution)
        } else {
            Problem::new(&LagModel, (0.0, T_END), [0.0; 2], p)
                .method(Method::Dopri5)
                .options(&opts)
                .solve()
                .map(Run::into_solution)
        }
        .unwrap();
        (sol.steps(), sol.stats.rhs_evals, error(sol.final_state))
    };
    let (steps, evals, err) = run(false, 1e-8);
    // The loosest tolerance at which the blind run is as accurate.
    let mut rtol = 1e-8;
    let blind = loop {
        let r = run(true, rtol);
        if r.2 <= err || rtol < 1e-14 {
            break r;
        }
        rtol /= 2.0;
    };
    assert!(
        blind.2 <= err,
        "the blind run never got as accurate: {blind:?} vs {err:e}"
    );
    eprintln!(
        "breakpoints: {steps} steps, {evals} evaluations, error {err:.1e}; \
         without: {} steps, {} evaluations, error {:.1e} (rtol {rtol:.1e})",
        blind.0, blind.1, blind.2
    );
    assert!(
        blind.0 > steps && blind.1 > evals,
        "{blind:?} vs {steps} steps, {evals} evaluations"
    );
}

/// A jump: `ẋ = 1` from `τ` on. Each step sees one formula, so Dopri5 is
/// exact, `x(T) = T − τ`, and `dx(T)/dτ = −1` is all jump term
/// (`f(τ−) − f(τ+)`), in both modes.
#[derive(Clone, Copy, Debug, Tangent)]
struct Switch {
    tau: f64,
}

#[differentiable]
fn switch(t: f64, _x: [f64; 1], p: &Switch) -> [f64; 1] {
    if t >= p.tau { [1.0] } else { [0.0] }
}

#[differentiable]
fn switch_breaks(p: &Switch) -> [f64; 1] {
    [p.tau]
}

rhs!(SwitchModel = switch; 1, Switch; breakpoints = switch_breaks);
rhs!(SwitchBlind = switch; 1, Switch);

#[test]
fn a_jump_is_integrated_exactly_and_its_time_differentiated() {
    let p = Switch { tau: 0.7 };
    let opts = Options::default();
    for method in [Method::Dopri5, Method::Rk4, Method::Euler] {
        let opts = Options {
            step: 0.3,
            ..opts.clone()
        };
        let sol = Problem::new(&SwitchModel, (0.0, 2.0), [0.0], p)
            .method(method)
            .options(&opts)
            .solve()
            .unwrap();
        assert!(
            (sol.final_state[0] - 1.3).abs() < 1e-14,
            "{method:?}: {}",
            sol.final_state[0]
        );
        let (_, tan) = Problem::new(&SwitchModel, (0.0, 2.0), [0.0], p)
            .method(method)
            .options(&opts)
            .solve_jvp(&[([0.0], Switch { tau: 1.0 })])
            .unwrap();
        let g = sol.adjoint(Seed::final_state([1.0])).unwrap();
        assert!(
            (tan.final_state[0][0] + 1.0).abs() < 1e-13,
            "{method:?}: {}",
            tan.final_state[0][0]
        );
        assert!((g.p.tau + 1.0).abs() < 1e-13, "{method:?}: {}", g.p.tau);
    }
    // Undeclared, the controller resolves the jump with many rejected steps
    // and the derivative with respect to τ is silently zero.
    let blind = Problem::new(&SwitchBlind, (0.0, 2.0), [0.0], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve()
        .unwrap();
    let declared = Problem::new(&SwitchModel, (0.0, 2.0), [0.0], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve()
        .unwrap();
    assert!(blind.stats.rejected > declared.stats.rejected);
    let g = blind.adjoint(Seed::final_state([1.0])).unwrap();
    assert_eq!(g.p.tau, 0.0);
}

/// A restart costs one evaluation (the first stage, FSAL cut) and the step
/// size the controller wanted before the breakpoint shortened its step.
#[test]
fn a_breakpoint_restart_costs_one_evaluation() {
    #[differentiable]
    fn drift(_t: f64, x: [f64; 1], p: &Switch) -> [f64; 1] {
        [-x[0] + 0.0 * p.tau]
    }
    rhs!(Plain = drift; 1, Switch);
    rhs!(Broken = drift; 1, Switch; breakpoints = switch_breaks);
    let p = Switch { tau: 1.0 };
    let opts = Options {
        rtol: 1e-3,
        atol: 1e-6,
        h0: Some(0.25),
        max_factor: 1.0,
        ..Options::default()
    };
    // Fixed 0.25 steps (the controller may not grow them): τ = 1 is a node
    // either way; declared, it only adds the fresh first stage.
    let a = Problem::new(&Plain, (0.0, 2.0), [1.0], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve()
        .unwrap();
    let b = Problem::new(&Broken, (0.0, 2.0), [1.0], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve()
        .unwrap();
    assert_eq!((a.steps(), b.steps()), (8, 8));
    assert_eq!(b.stats.rhs_evals, a.stats.rhs_evals + 1);
}

#[test]
fn checkpointed_gradient_equals_the_full_memory_one() {
    let p = car();
    let opts = Options {
        rtol: 1e-8,
        atol: 1e-11,
        ..Options::default()
    };
    let full = Problem::new(&LagModel, (0.0, T_END), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve()
        .unwrap();
    let g = full.adjoint(Seed::final_state([1.0, -2.0])).unwrap();
    for budget in [2, 3, 7, 50] {
        let o = Options {
            max_checkpoints: Some(budget),
            ..opts.clone()
        };
        let sol = Problem::new(&LagModel, (0.0, T_END), [0.0; 2], p)
            .method(Method::Dopri5)
            .options(&o)
            .solve()
            .unwrap();
        let gc = sol.adjoint(Seed::final_state([1.0, -2.0])).unwrap();
        assert_eq!(
            adrift::flatten(&gc.p),
            adrift::flatten(&g.p),
            "budget {budget}"
        );
        assert_eq!(gc.x0, g.x0);
    }
}

/// A breakpoint at or before t0 only picks the first segment; one at t1
/// keeps the last step's stages before it; several at one time are one node; a NaN is refused.
#[test]
fn breakpoints_at_the_span_ends_duplicates_and_bad_ones() {
    struct Given(Vec<f64>);
    impl Rhs<1> for Given {
        type P = f64;
        fn eval(&self, _t: f64, x: &[f64; 1], _p: &f64) -> [f64; 1] {
            [-x[0]]
        }
        fn breakpoints(&self, _p: &f64) -> Vec<f64> {
            self.0.clone()
        }
    }
    let run = |b: Vec<f64>| {
        Problem::new(&Given(b), (0.0, 1.0), [1.0], 0.0)
            .method(Method::Dopri5)
            .solve()
            .map(Run::into_solution)
    };
    let sol = run(vec![1.0, -1.0, 0.0, 0.5, 0.5, 2.0]).unwrap();
    assert_eq!(sol.breakpoints(), [0.5]);
    assert!(sol.t.contains(&0.5) && sol.t.last() == Some(&1.0));
    // One at t1 keeps the end where it was asked for, and the last step's
    // stages before it: a model undefined from t1 on still runs to t1.
    struct UndefinedFrom(f64);
    impl Rhs<1> for UndefinedFrom {
        type P = f64;
        fn eval(&self, t: f64, x: &[f64; 1], _p: &f64) -> [f64; 1] {
            if t >= self.0 { [f64::NAN] } else { [-x[0]] }
        }
        fn breakpoints(&self, _p: &f64) -> Vec<f64> {
            vec![self.0]
        }
        fn state_jvp(&self, t: f64, _x: &[f64; 1], _p: &f64, dx: &[f64; 1]) -> Option<[f64; 1]> {
            Some(if t >= self.0 { [f64::NAN] } else { [-dx[0]] })
        }
    }
    for method in [Method::Dopri5, Method::KenCarp4] {
        let opts = Options::default();
        let sol = Problem::new(&UndefinedFrom(1.0), (0.0, 1.0), [1.0], 0.0)
            .method(method)
            .options(&opts)
            .solve();
        let sol = sol.unwrap_or_else(|e| panic!("{method:?}: {e}"));
        assert_eq!(sol.t.last(), Some(&1.0));
        assert!((sol.x.last().unwrap()[0] - (-1.0f64).exp()).abs() < 1e-6);
    }
    let err = run(vec![0.5, f64::NAN]).unwrap_err();
    assert!(matches!(err, adrift::Error::InvalidInput(_)), "{err}");
    assert!(err.to_string().contains("breakpoint 1"), "{err}");
    // The replay refuses parameters that move a breakpoint past a step.
    let p = Switch { tau: 0.7 };
    let sol = Problem::new(&SwitchModel, (0.0, 2.0), [0.0], p)
        .method(Method::Dopri5)
        .solve()
        .unwrap();
    let err = sol.replay([0.0], &Switch { tau: 2.5 }).unwrap_err();
    assert!(
        matches!(
            err,
            adrift::Error::ReplayTooFar {
                what: "a breakpoint moves past its step",
                ..
            }
        ),
        "{err}"
    );
}

/// Two jumps at one time (`ẋ = H(t − a) + H(t − b)`, `a = b`): one node,
/// which moving one of them alone would split — the derivative passes
/// refuse, rather than give the jump terms of both to the first.
#[derive(Clone, Copy, Debug, Tangent)]
struct TwoJumps {
    a: f64,
    b: f64,
}

#[differentiable]
fn two_jumps(t: f64, _x: [f64; 1], p: &TwoJumps) -> [f64; 1] {
    let ha = if t >= p.a { 1.0 } else { 0.0 };
    let hb = if t >= p.b { 1.0 } else { 0.0 };
    [ha + hb]
}
#[differentiable]
fn two_jumps_breaks(p: &TwoJumps) -> [f64; 2] {
    [p.a, p.b]
}
rhs!(TwoJumpsModel = two_jumps; 1, TwoJumps; breakpoints = two_jumps_breaks);

#[test]
fn coincident_breakpoints_that_would_split_are_refused() {
    let opts = Options::default();
    // Apart: exact, dx/da = dx/db = −1.
    let p = TwoJumps { a: 1.0, b: 1.5 };
    let sol = Problem::new(&TwoJumpsModel, (0.0, 2.0), [0.0], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve()
        .unwrap();
    let g = sol.adjoint(Seed::final_state([1.0])).unwrap();
    assert!(
        (g.p.a + 1.0).abs() < 1e-12 && (g.p.b + 1.0).abs() < 1e-12,
        "{:?}",
        g.p
    );
    // Together: the value is right, the derivatives are refused by name.
    let p = TwoJumps { a: 1.0, b: 1.0 };
    let sol = Problem::new(&TwoJumpsModel, (0.0, 2.0), [0.0], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve()
        .unwrap();
    assert!((sol.final_state[0] - 2.0).abs() < 1e-13);
    let err = sol.adjoint(Seed::final_state([1.0])).unwrap_err();
    assert!(err.to_string().contains("coincide at t = 1"), "{err}");
    let dir = [([0.0], TwoJumps { a: 1.0, b: 0.0 })];
    let err = Problem::new(&TwoJumpsModel, (0.0, 2.0), [0.0], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve_jvp(&dir)
        .unwrap_err();
    assert!(err.to_string().contains("move apart"), "{err}");
    // Moving together they are one node, and fine.
    let both = [([0.0], TwoJumps { a: 1.0, b: 1.0 })];
    let (_, tan) = Problem::new(&TwoJumpsModel, (0.0, 2.0), [0.0], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve_jvp(&both)
        .unwrap();
    assert!((tan.final_state[0][0] + 2.0).abs() < 1e-12);
}

/// A signal built field by field with invalid parameters has NaN
/// breakpoints and values: the run is refused, not integrated.
#[test]
fn invalid_signals_built_field_by_field_are_refused() {
    use adrift::ode::input::{Ramp, Step, Table, table_breakpoints};
    let step = Step {
        t0: 1.0,
        rise: -0.5,
        amplitude: 1.0,
    };
    assert!(step.check().is_err() && step.at(0.7).is_nan());
    assert!(step.breakpoints().iter().all(|b| b.is_nan()));
    let ramp = Ramp {
        t0: 1.0,
        t1: 0.5,
        rate: 1.0,
    };
    assert!(ramp.check().is_err() && ramp.breakpoints()[0].is_nan());
    let dwell = SineWithDwell {
        dwell: -0.3,
        ..SineWithDwell::fmvss126(0.1).unwrap()
    };
    assert!(dwell.check().is_err() && dwell.at(0.2).is_nan());
    let table = Table {
        times: [0.0, 2.0, 1.0],
        values: [0.0; 3],
    };
    assert!(table_breakpoints(&table)[0].is_nan());
    let p = Lags { u: dwell, ..car() };
    let err = Problem::new(&LagModel, (0.0, 3.0), [0.0; 2], p)
        .method(Method::Dopri5)
        .solve()
        .unwrap_err();
    assert!(err.to_string().contains("check()"), "{err}");
}

/// Far from t = 0 a step is rounded to what t can represent, and the
/// stages use the step taken; below the spacing of t, an error.
#[test]
fn steps_far_from_the_origin_use_the_increment_taken() {
    #[differentiable]
    fn climb(_t: f64, _x: [f64; 1], r: &f64) -> [f64; 1] {
        [*r]
    }
    rhs!(Climb = climb; 1, f64);
    let span = (1e16, 1e16 + 8.0);
    for (method, step) in [
        (Method::Euler, 1.5),
        (Method::Euler, 2.5),
        (Method::Heun, 3.0),
        (Method::Rk4, 3.0),
    ] {
        let opts = Options {
            step,
            ..Options::default()
        };
        let sol = Problem::new(&Climb, span, [0.0], 2.0)
            .method(method)
            .options(&opts)
            .solve()
            .unwrap();
        assert!(
            (sol.final_state[0] - 16.0).abs() < 1e-14,
            "{method:?} step {step}: {:?}",
            sol.h
        );
        for (n, h) in sol.h.iter().enumerate() {
            assert_eq!(sol.t[n] + h, sol.t[n + 1]);
        }
    }
    let dopri = Options {
        h0: Some(1.5),
        ..Options::default()
    };
    let sol = Problem::new(&Climb, span, [0.0], 2.0)
        .method(Method::Dopri5)
        .options(&dopri)
        .solve()
        .unwrap();
    assert_eq!(sol.final_state[0], 16.0);
    // A step below the spacing of t (2 at 1e16) cannot move it.
    let tiny = Options {
        step: 0.5,
        ..Options::default()
    };
    let err = Problem::new(&Climb, span, [0.0], 2.0)
        .method(Method::Euler)
        .options(&tiny)
        .solve()
        .unwrap_err();
    assert!(err.to_string().contains("spacing there is 2"), "{err}");
    // min_step: named as such.
    let floor = Options {
        min_step: 1.0,
        ..Options::default()
    };
    let err = Problem::new(&Climb, (0.0, 5.0), [0.0], 2.0)
        .method(Method::Dopri5)
        .options(&floor)
        .solve()
        .unwrap_err();
    assert!(err.to_string().contains("below min_step"), "{err}");
}
