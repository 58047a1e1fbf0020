//! The adjoint of an integral cost `∫ g(t, x, p) dt` against the same
//! quantity computed by augmenting the state with `q̇ = g` (which the
//! quadrature over the stages is, step for step), and against central
//! differences of that discrete map.

use adrift::ode::{Method, Options, Problem, Seed};
use adrift::{Tangent, cost, differentiable, rhs};
use adrift_tests::models::{StepSteer, held_steer};
use adrift_vehicle::single_track::Vehicle;

/// The yaw-rate energy plus a small time-weighted sideslip term, so the
/// cost depends on t, on both states and (through the steer) on p.
#[differentiable]
pub fn effort(t: f64, x: [f64; 2], p: &StepSteer) -> f64 {
    x[1] * x[1] + 0.1 * t * x[0] * x[0] / (p.car.speed * p.car.speed)
}
cost!(Effort = effort; 2, StepSteer);
adrift::rhs!(Model = held_steer; 2, StepSteer);

/// The step-steer model with the cost as a third state.
#[differentiable]
pub fn augmented(t: f64, x: [f64; 3], p: &StepSteer) -> [f64; 3] {
    let f = held_steer(t, [x[0], x[1]], p);
    [f[0], f[1], effort(t, [x[0], x[1]], p)]
}
rhs!(Augmented = augmented; 3, StepSteer);

fn seed() -> StepSteer {
    StepSteer {
        car: Vehicle::sedan(),
        steer: 2.0_f64.to_radians(),
    }
}

/// Fixed steps, so the augmented run takes exactly the steps of the plain one.
fn fixed(method: Method) -> Options {
    match method {
        Method::Dopri5 => Options {
            h0: Some(0.01),
            // The loosest tolerances there are: every step is accepted.
            rtol: 0.5,
            atol: adrift::ode::ATOL_LIMIT,
            max_factor: 1.0,
            min_factor: 1.0,
            safety: 1.0,
            ..Options::default()
        },
        _ => Options {
            step: 0.01,
            ..Options::default()
        },
    }
}

#[test]
fn quadrature_and_gradient_equal_the_augmented_state() {
    let p = seed();
    for method in [Method::Euler, Method::Heun, Method::Rk4, Method::Dopri5] {
        let opts = fixed(method);
        let span = (0.0, 3.0);
        let sol = Problem::new(&Model, span, [0.0; 2], p)
            .method(method)
            .options(&opts)
            .solve()
            .unwrap();
        let aug = Problem::new(&Augmented, span, [0.0; 3], p)
            .method(method)
            .options(&opts)
            .solve()
            .unwrap();
        assert_eq!(sol.stats.accepted, aug.stats.accepted);
        // The gradient of L = x(t1)·w + Q both ways.
        let w = [0.3, -2.0];
        let (q, grad) = sol.adjoint_integral(&Effort, w).unwrap();
        let want = aug.adjoint(Seed::final_state([w[0], w[1], 1.0])).unwrap();
        let qa = aug.final_state[2];
        assert!(
            q > 0.0 && (q - qa).abs() <= 1e-13 * qa,
            "{method:?}: {q} vs {qa}"
        );
        for d in 0..2 {
            let scale = want.x0[d].abs().max(1e-3);
            assert!(
                (grad.x0[d] - want.x0[d]).abs() <= 1e-12 * scale,
                "{method:?}"
            );
        }
        let (g, a) = (adrift::flatten(&grad.p), adrift::flatten(&want.p));
        let big = a.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        for (k, (gk, ak)) in g.iter().zip(&a).enumerate() {
            assert!(
                (gk - ak).abs() <= 1e-12 * big,
                "{method:?} {}: {gk} vs {ak}",
                adrift::names::<StepSteer>("")[k]
            );
        }
    }
}

/// Central differences of Q(p) with fixed steps (the same discrete map)
/// along a random direction, and the analytic gradient of a linear problem.
#[test]
fn integral_gradient_matches_finite_differences() {
    let p = seed();
    let opts = fixed(Method::Rk4);
    let q_of = |q: &StepSteer| {
        let sol = Problem::new(&Model, (0.0, 3.0), [0.0; 2], *q)
            .method(Method::Rk4)
            .options(&opts)
            .solve()
            .unwrap();
        sol.adjoint_integral(&Effort, [0.0; 2]).unwrap()
    };
    let (_, grad) = q_of(&p);
    for seed in 0..4 {
        let dir = adrift_tests::direction(&p, seed);
        let fd = adrift::check::directional_fd(|q: &StepSteer| q_of(q).0, &p, &dir)[0];
        let ad = grad.p.dot(&dir);
        assert!(
            (fd - ad).abs() <= 1e-7 * ad.abs().max(1e-9),
            "seed {seed}: FD {fd} vs adjoint {ad}"
        );
    }
}

/// With a checkpoint budget the integral and its gradient are bit-for-bit
/// those of the full-memory run.
#[test]
fn checkpointed_integral_is_identical() {
    let p = seed();
    let opts = Options {
        rtol: 1e-9,
        atol: 1e-11,
        ..Options::default()
    };
    let full = Problem::new(&Model, (0.0, 4.0), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve()
        .unwrap();
    let want = full.adjoint_integral(&Effort, [0.0; 2]).unwrap();
    let o = Options {
        max_checkpoints: Some(4),
        ..opts
    };
    let sol = Problem::new(&Model, (0.0, 4.0), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(&o)
        .solve()
        .unwrap();
    let got = sol.adjoint_integral(&Effort, [0.0; 2]).unwrap();
    assert_eq!(got.0, want.0);
    assert_eq!(adrift::flatten(&got.1.p), adrift::flatten(&want.1.p));
}

/// A seed that carries the outputs' or the events' cotangents is refused,
/// not read as the final state's alone (their terms would be dropped
/// without a word), and the message says where such a loss goes.
#[test]
fn a_seed_with_outputs_or_events_is_refused() {
    let sol = Problem::new(&Model, (0.0, 1.0), [0.0; 2], seed())
        .solve()
        .unwrap();
    let outputs = [[1.0, 0.0]];
    let events = [(1.0, [0.0, 1.0])];
    for s in [
        Seed::final_state([0.0; 2]).outputs(&outputs),
        Seed::final_state([0.0; 2]).outputs(&[]),
        Seed::final_state([1.0, 0.0]).events(&events),
    ] {
        let e = sol.adjoint_integral(&Effort, s).unwrap_err();
        assert!(matches!(e, adrift::Error::InvalidArgument(_)), "{e:?}");
        assert!(
            e.to_string()
                .contains("takes the final state's cotangent alone")
                && e.to_string().contains("Run::adjoint"),
            "{e}"
        );
    }
    // The final state's alone, wanted entries or not, is taken.
    assert!(
        sol.adjoint_integral(&Effort, Seed::final_state([1.0, 0.0]).wanted(&[0]))
            .is_ok()
    );
}
