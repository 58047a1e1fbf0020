//! The problem and its run (`adrift::ode::Problem`, `Run`, `Seed`): a run's
//! derivative passes read its own problem, a seed says which of the run's
//! results a loss depends on, and a loss of the final state of a run that
//! an event stopped carries the stop's motion — each checked against
//! central differences of whole re-runs.

use adrift::ode::{Direction, Event, Method, Options, Problem, Seed};
use adrift::{Error, Tangent, differentiable, event, rhs};

/// A ball with quadratic drag, dropped from `x0[0]` at rest.
#[derive(Clone, Copy, Debug, Tangent)]
struct Ball {
    g: f64,
    drag: f64,
}

#[differentiable]
fn fall(_t: f64, x: [f64; 2], p: &Ball) -> [f64; 2] {
    [x[1], -p.g + p.drag * x[1] * x[1]]
}
rhs!(Fall = fall; 2, Ball);

#[differentiable]
fn floor(_t: f64, x: [f64; 2], _p: &Ball) -> f64 {
    x[0]
}
event!(Floor = floor; 2, Ball);

fn ball() -> Ball {
    Ball {
        g: 9.81,
        drag: 0.05,
    }
}

fn tight() -> Options {
    Options {
        rtol: 1e-11,
        atol: 1e-13,
        ..Options::default()
    }
}

/// The impact speed `v(t*)` of a run stopped by the floor, as a loss of the
/// final state alone: its gradient includes the stop time's motion, and
/// matches central differences of whole re-runs in the drop height and in
/// both parameters.
#[test]
fn a_final_state_loss_on_a_stopped_run_is_the_whole_run_s_derivative() {
    let events = [Event::terminal(&Floor, Direction::Falling)];
    let problem = Problem::new(&Fall, (0.0, 10.0), [20.0, 0.0], ball())
        .method(Method::Dopri5)
        .options(tight())
        .events(&events);
    let run = problem.solve().unwrap();
    assert!(run.stopped().is_some());
    let g = run.adjoint(Seed::final_state([0.0, 1.0])).unwrap();
    let speed = |pr: &Problem<'_, Fall, 2>| pr.solve().unwrap().final_state[1];
    let central = |plus: Problem<'_, Fall, 2>, minus: Problem<'_, Fall, 2>, eps: f64| {
        (speed(&plus) - speed(&minus)) / (2.0 * eps)
    };
    let eps = 1e-5;
    let mut up = problem.clone();
    let mut down = problem.clone();
    up.x0[0] += eps;
    down.x0[0] -= eps;
    let d_height = central(up, down, eps);
    let p = ball();
    let d_g = central(
        problem.with_params(Ball { g: p.g + eps, ..p }),
        problem.with_params(Ball { g: p.g - eps, ..p }),
        eps,
    );
    let d_drag = central(
        problem.with_params(Ball {
            drag: p.drag + eps,
            ..p
        }),
        problem.with_params(Ball {
            drag: p.drag - eps,
            ..p
        }),
        eps,
    );
    for (what, adj, fd) in [
        ("height", g.x0[0], d_height),
        ("g", g.p.g, d_g),
        ("drag", g.p.drag, d_drag),
    ] {
        assert!(
            (adj - fd).abs() < 1e-6 * fd.abs().max(1.0),
            "{what}: adjoint {adj} vs central differences {fd}"
        );
    }
    // The same loss through forward mode.
    let (_, tan) = problem.solve_jvp(&[([1.0, 0.0], Ball::zero())]).unwrap();
    assert!((tan.final_state[0][1] - g.x0[0]).abs() < 1e-10);
}

/// Leaving a seed's outputs out is the loss that does not depend on them:
/// the same gradient as explicit zeros, at no more cost; a seed that gives
/// them must give one per output time, and one per event that fired.
#[test]
fn a_seed_names_what_the_loss_depends_on() {
    let problem = Problem::new(&Fall, (0.0, 1.0), [20.0, 0.0], ball())
        .method(Method::Dopri5)
        .outputs(&[0.25, 0.5, 0.75])
        .events(&[Event::new(&Floor, Direction::Falling)]);
    let run = problem.solve().unwrap();
    assert!(run.events.is_empty(), "the ball is still falling at t = 1");
    let zeros = [[0.0; 2]; 3];
    let left_out = run.adjoint(Seed::final_state([1.0, 0.0])).unwrap();
    let given = run
        .adjoint(Seed::final_state([1.0, 0.0]).outputs(&zeros).events(&[]))
        .unwrap();
    assert_eq!((left_out.x0, left_out.p.g), (given.x0, given.p.g));
    assert_eq!(left_out.stats.vjp_evals, given.stats.vjp_evals);
    // One output's cotangent moves the gradient, through the dense output.
    let one = [[0.0; 2], [1.0, 0.0], [0.0; 2]];
    let with_output = run
        .adjoint(Seed::final_state([1.0, 0.0]).outputs(&one))
        .unwrap();
    assert!(with_output.p.g != left_out.p.g);
    for bad in [&zeros[..2], &[[0.0; 2]; 4][..]] {
        let err = run
            .adjoint(Seed::final_state([1.0, 0.0]).outputs(bad))
            .unwrap_err();
        assert!(
            matches!(err, Error::InvalidArgument(ref m) if m.contains("output cotangents for 3")),
            "{err}"
        );
    }
    let err = run
        .adjoint(Seed::final_state([1.0, 0.0]).events(&[(1.0, [0.0; 2])]))
        .unwrap_err();
    assert!(
        err.to_string().contains("1 event cotangents for 0"),
        "{err}"
    );
}

/// The passes that give only the final state's derivatives refuse a
/// problem with outputs or events, which they would drop, and say what to
/// take instead.
#[test]
fn final_state_passes_refuse_what_they_would_drop() {
    let plain = Problem::new(&Fall, (0.0, 1.0), [20.0, 0.0], ball()).method(Method::Dopri5);
    assert!(plain.solve_adjoint([1.0, 0.0]).is_ok());
    assert!(plain.sensitivities().is_ok());
    let events = [Event::new(&Floor, Direction::Falling)];
    for problem in [plain.clone().outputs(&[0.5]), plain.clone().events(&events)] {
        for err in [
            problem.solve_adjoint([1.0, 0.0]).unwrap_err(),
            problem.sensitivities().unwrap_err(),
        ] {
            let m = err.to_string();
            assert!(m.contains("take solve() and Run::adjoint"), "{m}");
        }
    }
}

/// A run keeps the problem it solved; `with_params` changes the parameters
/// alone, and the run's replay at them is the frozen-step map's.
#[test]
fn a_run_keeps_its_problem() {
    let problem = Problem::new(&Fall, (0.0, 1.0), [20.0, 0.0], ball())
        .method(Method::Dopri5)
        .options(tight());
    let run = problem.solve().unwrap();
    assert_eq!(run.problem().span, (0.0, 1.0));
    assert_eq!(run.problem().p.g, 9.81);
    let other = problem.with_params(Ball { g: 1.62, drag: 0.0 });
    assert_eq!(
        (other.span, other.x0, other.method),
        (problem.span, problem.x0, problem.method)
    );
    assert_eq!(other.options.rtol, 1e-11);
    // Free fall on the moon for 1 s, exact on Dopri5's steps: 20 − g/2.
    let (x, _, _) = run.replay([20.0, 0.0], &other.p).unwrap();
    assert!((x[0] - (20.0 - 0.81)).abs() < 1e-12, "{x:?}");
    let moon = other.solve().unwrap();
    assert!((moon.final_state[0] - (20.0 - 0.81)).abs() < 1e-12);
    // From 10 m instead, everything else the same.
    let lower = other.with_x0([10.0, 0.0]);
    assert_eq!((lower.p.g, lower.span), (1.62, problem.span));
    assert!((lower.solve().unwrap().final_state[0] - (10.0 - 0.81)).abs() < 1e-12);
}

/// What a newcomer's hostile inputs met, each named for what it is: a NaN
/// in a direction (named by direction and field, before the run), a NaN
/// event cotangent (at the event's time), a seed for outputs a stop
/// dropped (the stop named), a replay whose event left its step, a dense
/// output on a fixed-step method (Auto named among those that have one),
/// and a fixed step too small for `max_steps` (a larger `step` named).
#[test]
fn hostile_inputs_are_named_for_what_they_are() {
    let events = [Event::terminal(&Floor, Direction::Falling)];
    let problem = Problem::new(&Fall, (0.0, 10.0), [20.0, 0.0], ball())
        .method(Method::Dopri5)
        .outputs(&[1.0, 9.0])
        .events(&events);
    let nan_drag = Ball {
        drag: f64::NAN,
        ..Ball::zero()
    };
    let err = problem.solve_jvp(&[([0.0; 2], nan_drag)]).unwrap_err();
    let m = err.to_string();
    assert!(
        matches!(err, Error::InvalidArgument(_))
            && m.contains("direction 0")
            && m.contains("`drag`"),
        "{m}"
    );
    let run = problem.solve().unwrap();
    let t_stop = run.stopped().unwrap().t;
    assert!(t_stop < 9.0 && run.outputs.len() == 1);
    let err = run
        .adjoint(Seed::default().events(&[(f64::NAN, [0.0; 2])]))
        .unwrap_err();
    assert!(
        matches!(err, Error::NotFinite { t, component: 0, .. } if t == t_stop),
        "{err}"
    );
    let m = run
        .adjoint(Seed::default().outputs(&[[1.0, 0.0]; 2]))
        .unwrap_err()
        .to_string();
    assert!(
        m.contains("of the 2 asked for: the run stopped at t = "),
        "{m}"
    );
    // From 40 m instead of 20, the floor is reached in another step.
    let err = run.replay([40.0, 0.0], &ball()).unwrap_err();
    assert!(
        matches!(
            err,
            Error::ReplayTooFar {
                what: "an event of the run no longer fires",
                ..
            }
        ),
        "{err}"
    );
    let m = problem
        .clone()
        .method(Method::Rk4)
        .events(&[])
        .solve()
        .unwrap_err()
        .to_string();
    assert!(
        m.contains("Method::Auto, Method::Dopri5 or Method::KenCarp4"),
        "{m}"
    );
    let tiny = Options {
        step: 1e-9,
        ..Options::default()
    };
    let m = Problem::new(&Fall, (0.0, 1.0), [20.0, 0.0], ball())
        .method(Method::Rk4)
        .options(tiny)
        .solve()
        .unwrap_err()
        .to_string();
    assert!(m.contains("(fixed steps) take a larger `step`"), "{m}");
}
