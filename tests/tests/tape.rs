//! `Problem::solve_adjoint`: the run and its adjoint in one call, with the stages'
//! pullbacks kept from the forward pass. Its gradient is `Run::adjoint`'s
//! to round-off on the seed car, on an input with moving breakpoints, and
//! when the tape does not fit its budget (then it recomputes); the steps
//! are `solve`'s, bit for bit.

use adrift::ode::input::SineWithDwell;
use adrift::ode::{Method, Options, Problem, Seed};
use adrift::{Tangent, differentiable, rhs};
use adrift_tests::models::{StepSteer, StepSteerModel};
use adrift_vehicle::single_track::{self, Vehicle};

fn close<P: Tangent>(a: &P, b: &P, x: &[f64], y: &[f64], tol: f64) {
    let (a, b) = (adrift::flatten(a), adrift::flatten(b));
    let scale = a.iter().chain(x).fold(0.0_f64, |m, v| m.max(v.abs()));
    for (i, (u, v)) in a.iter().zip(&b).chain(x.iter().zip(y)).enumerate() {
        assert!((u - v).abs() <= tol * scale, "{i}: {u} vs {v}");
    }
}

#[test]
fn the_seed_gradient_equals_adjoint_final() {
    let p = StepSteer {
        car: Vehicle::sedan(),
        steer: 1f64.to_radians(),
    };
    let opts = Options {
        rtol: 1e-9,
        atol: 1e-11,
        ..Options::default()
    };
    let (sol, g) = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve_adjoint([0.0, 1.0])
        .unwrap();
    let plain = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve()
        .unwrap();
    assert_eq!(
        (sol.final_state, sol.t.clone()),
        (plain.final_state, plain.t.clone())
    );
    let h = plain.adjoint(Seed::final_state([0.0, 1.0])).unwrap();
    close(&g.p, &h.p, &g.x0, &h.x0, 1e-13);
    // Each stage's reverse sweep once (the FSAL stage serving two steps),
    // none of their forward sweeps again.
    assert_eq!(g.stats.vjp_evals, 6 * sol.steps() + 1);
    // Too small a budget: the same gradient, recomputed.
    let tight = Options {
        max_tape_bytes: 1000,
        ..opts.clone()
    };
    let (_, r) = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(&tight)
        .solve_adjoint([0.0, 1.0])
        .unwrap();
    assert_eq!((adrift::flatten(&r.p), r.x0), (adrift::flatten(&h.p), h.x0));
    // Fixed-step and stiff methods, and a checkpoint budget, work too.
    for (method, o) in [
        (
            Method::Rk4,
            Options {
                step: 0.01,
                ..opts.clone()
            },
        ),
        (Method::KenCarp4, opts.clone()),
        (
            Method::Dopri5,
            Options {
                max_checkpoints: Some(4),
                ..opts.clone()
            },
        ),
    ] {
        let (sol, g) = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
            .method(method)
            .options(&o)
            .solve_adjoint([0.0, 1.0])
            .unwrap();
        let h = sol.adjoint(Seed::final_state([0.0, 1.0])).unwrap();
        close(&g.p, &h.p, &g.x0, &h.x0, 1e-12);
    }
}

#[derive(Clone, Copy, Debug, Tangent)]
struct Dwell {
    car: Vehicle,
    steer: SineWithDwell,
}

#[differentiable]
fn dwell(t: f64, x: [f64; 2], p: &Dwell) -> [f64; 2] {
    single_track::rhs(x, p.steer.at(t), &p.car)
}
#[differentiable]
fn dwell_breaks(p: &Dwell) -> [f64; 4] {
    p.steer.breakpoints()
}
rhs!(DwellModel = dwell; 2, Dwell; breakpoints = dwell_breaks);

#[test]
fn moving_breakpoints_are_carried_too() {
    let p = Dwell {
        car: Vehicle::sedan(),
        steer: SineWithDwell::new(0.2, 3f64.to_radians(), 0.7, 0.5).unwrap(),
    };
    let opts = Options {
        rtol: 1e-8,
        atol: 1e-10,
        ..Options::default()
    };
    let (sol, g) = Problem::new(&DwellModel, (0.0, 3.5), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve_adjoint([0.3, 1.0])
        .unwrap();
    let h = sol.adjoint(Seed::final_state([0.3, 1.0])).unwrap();
    close(&g.p, &h.p, &g.x0, &h.x0, 1e-12);
    assert!(g.p.steer.dwell != 0.0 && g.p.steer.t0 != 0.0);
}
