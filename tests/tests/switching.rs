//! `Method::Auto` runs that switch method part-way: the pieces are joined
//! in the solution, the prefix is kept (no work lost to a restart), and
//! every derivative pass chains the pieces, so the derivatives are the
//! switched run's — against each other, against central differences of
//! the frozen-step replay, and against central differences of whole
//! re-runs.

use adrift::ode::{Direction, Event, Method, Options, Problem, Rhs, Seed};
use adrift::{Tangent, differentiable, event};
use adrift_tests::braking::{self, BrakingCar, Car};

fn opts(rtol: f64) -> Options {
    Options {
        rtol,
        atol: rtol * 1e-2,
        ..Options::default()
    }
}

/// The car's speed through 20 m/s, braking.
#[differentiable]
fn at_20(_t: f64, x: [f64; 5], _p: &Car) -> f64 {
    x[0] - 20.0
}
event!(At20 = at_20; 5, Car);

/// The car's speed through 24.9 m/s, early in the brake ramp.
#[differentiable]
fn at_24(_t: f64, x: [f64; 5], _p: &Car) -> f64 {
    x[0] - 24.9
}
event!(At24 = at_24; 5, Car);

fn problem(rtol: f64) -> Problem<'static, BrakingCar, 5> {
    Problem::new(&BrakingCar, braking::SPAN, braking::trim(), braking::car())
        .method(Method::Auto)
        .options(opts(rtol))
}

/// A loss's weights on the final state, one per component's scale.
const W: [f64; 5] = [1.0, 0.1, 0.01, -0.02, 0.001];

fn weighted(x: &[f64; 5]) -> f64 {
    (0..5).map(|i| W[i] * x[i]).sum()
}

#[test]
fn the_braking_car_switches_to_the_stiff_method_and_keeps_its_prefix() {
    let run = problem(1e-6).solve().unwrap();
    let dopri = problem(1e-6).method(Method::Dopri5).solve().unwrap();
    let stiff = problem(1e-6).method(Method::KenCarp4).solve().unwrap();
    eprintln!(
        "Auto {:?} at {:?}: {} steps ({} discarded); Dopri5 {}, KenCarp4 {}",
        run.methods(),
        run.switches,
        run.steps(),
        run.stats.discarded_steps,
        dopri.steps(),
        stiff.steps()
    );
    assert_eq!(run.methods(), [Method::Dopri5, Method::KenCarp4]);
    let at = run.switches[0];
    // The prefix is Dopri5's own run, step for step.
    assert_eq!(run.t[..=at.step], dopri.t[..=at.step]);
    assert_eq!(run.x[at.step], dopri.x[at.step]);
    assert_eq!(run.t[at.step], at.t);
    // Only the trial's steps are lost, none of the prefix.
    assert!(
        run.stats.discarded_steps <= 40,
        "{}",
        run.stats.discarded_steps
    );
    assert!(run.steps() < dopri.steps() / 2);
    assert_eq!((run.t.len(), run.h.len()), (run.steps() + 1, run.steps()));
    assert_eq!(*run.t.last().unwrap(), braking::SPAN.1);
    // As accurate as either method alone at this tolerance.
    let reference = problem(1e-12).method(Method::Dopri5).solve().unwrap();
    for i in 0..5 {
        let scale = reference.final_state[i].abs().max(1.0);
        let err = (run.final_state[i] - reference.final_state[i]).abs() / scale;
        assert!(err < 1e-6, "component {i}: {err:e}");
    }
}

#[test]
fn every_pass_chains_the_pieces_of_a_switched_run() {
    let events = [
        Event::new(&At24, Direction::Falling),
        Event::new(&At20, Direction::Falling),
    ];
    let times = [0.3, 1.0, 1.7, 2.4, 2.9];
    let pr = problem(1e-6).outputs(&times).events(&events);
    let run = pr.solve().unwrap();
    assert_eq!(run.methods(), [Method::Dopri5, Method::KenCarp4]);
    let at = run.switches[0].t;
    assert_eq!(run.events.len(), 2);
    // Outputs on both sides of the switch, and an event in each piece.
    assert!(times.iter().any(|&t| t < at) && times.iter().any(|&t| t > at));
    assert!(
        run.events[0].t < at && run.events[1].t > at,
        "switch at {at}"
    );

    // A loss of the final state, every output and both events.
    let ybar: Vec<[f64; 5]> = (0..times.len())
        .map(|k| W.map(|v| v * (k as f64 + 1.0)))
        .collect();
    let ebar = [(0.7, W.map(|v| -v)), (-1.3, W)];
    let seed = Seed::final_state(W).outputs(&ybar).events(&ebar);
    let g = run.adjoint(seed).unwrap();
    let loss_of = |xf: &[f64; 5], ys: &[[f64; 5]], hits: &[(f64, [f64; 5])]| {
        let mut s = weighted(xf);
        for (k, y) in ys.iter().enumerate() {
            s += (0..5).map(|i| ybar[k][i] * y[i]).sum::<f64>();
        }
        for (j, (t, x)) in hits.iter().enumerate() {
            s += ebar[j].0 * t + (0..5).map(|i| ebar[j].1[i] * x[i]).sum::<f64>();
        }
        s
    };

    // Forward mode along the front brake share and the initial speed.
    let d_balance = Car {
        balance: 1.0,
        ..Car::zero()
    };
    let mut du0 = [0.0; 5];
    du0[0] = 1.0;
    let dirs = [([0.0; 5], d_balance), (du0, Car::zero())];
    let (run2, tan) = pr.solve_jvp(&dirs).unwrap();
    assert_eq!(run2.final_state, run.final_state);
    assert_eq!(run2.switches, run.switches);
    let fwd: Vec<f64> = (0..2)
        .map(|d| loss_of(&tan.final_state[d], &tan.outputs[d], &tan.events[d]))
        .collect();
    let close = |a: f64, b: f64, tol: f64| (a - b).abs() <= tol * a.abs().max(b.abs());
    assert!(
        close(fwd[0], g.p.balance, 1e-9),
        "{} vs {}",
        fwd[0],
        g.p.balance
    );
    assert!(close(fwd[1], g.x0[0], 1e-9), "{} vs {}", fwd[1], g.x0[0]);

    // Central differences of the frozen-step replay, through both pieces.
    let loss = |x0: [f64; 5], p: &Car| {
        let (xf, ys, hits) = run.replay(x0, p).unwrap();
        loss_of(&xf, &ys, &hits)
    };
    let (x0, p) = (braking::trim(), braking::car());
    assert_eq!(run.replay(x0, &p).unwrap().0, run.final_state);
    let h = 1e-6;
    let moved = |db: f64| Car {
        balance: p.balance + db,
        ..p
    };
    let fd = (loss(x0, &moved(h)) - loss(x0, &moved(-h))) / (2.0 * h);
    assert!(
        close(fd, g.p.balance, 1e-6),
        "replay {fd} vs {}",
        g.p.balance
    );
    let h = 1e-5;
    let (mut xp, mut xm) = (x0, x0);
    xp[0] += h;
    xm[0] -= h;
    let fd = (loss(xp, &p) - loss(xm, &p)) / (2.0 * h);
    assert!(close(fd, g.x0[0], 1e-6), "replay {fd} vs {}", g.x0[0]);
}

#[test]
fn the_recorded_and_checkpointed_adjoints_of_a_switched_run_agree() {
    let run = problem(1e-6).solve().unwrap();
    assert_eq!(run.methods(), [Method::Dopri5, Method::KenCarp4]);
    let g = run.adjoint(Seed::final_state(W)).unwrap();
    // The recorded adjoint tapes the first piece and reverses the rest.
    let (run2, g2) = problem(1e-6).solve_adjoint(W).unwrap();
    assert_eq!(run2.switches, run.switches);
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * a.abs().max(b.abs());
    assert!(
        close(g.p.torque, g2.p.torque),
        "{} vs {}",
        g.p.torque,
        g2.p.torque
    );
    assert!((0..5).all(|i| close(g.x0[i], g2.x0[i])));
    // Under a checkpoint budget each piece is replayed from its own.
    let o = Options {
        max_checkpoints: Some(4),
        ..opts(1e-6)
    };
    let run3 = problem(1e-6).options(o).solve().unwrap();
    assert_eq!(run3.switches, run.switches);
    assert_eq!(run3.final_state, run.final_state);
    let g3 = run3.adjoint(Seed::final_state(W)).unwrap();
    assert_eq!(g3.p.torque, g.p.torque);
    assert_eq!(g3.x0, g.x0);
    assert!(
        g3.stats.rhs_evals > 0,
        "the checkpointed pass replays steps"
    );
    // The end time moves only the last piece's last step: dx/dt1 ≈ f, to
    // the stiff method's accuracy on a state's scale over the span (the
    // load transfer, 1273 N, settles at 4e-4 N/s; its discrete rate is
    // -9e-5).
    let dx = run.d_final_d_t_end().unwrap();
    let x1 = run.final_state;
    let f = BrakingCar.eval(braking::SPAN.1, &x1, &braking::car());
    for i in 0..5 {
        let scale = f[i].abs().max(x1[i].abs() / braking::SPAN.1);
        assert!(
            (dx[i] - f[i]).abs() <= 1e-5 * scale,
            "{i}: {} vs {}",
            dx[i],
            f[i]
        );
    }
}

#[test]
fn a_switched_run_s_gradient_is_the_solution_s() {
    // Whole re-runs, each choosing and switching again, at rtol 1e-8
    // (where Auto switches), against the adjoint at that tolerance; and
    // both against Dopri5 at rtol 1e-12, the solution's own derivative.
    let dtorque = |rtol: f64, method: Method| {
        let at = |torque: f64| {
            let p = Car {
                torque,
                ..braking::car()
            };
            let run = problem(rtol).method(method).with_params(p).solve().unwrap();
            weighted(&run.final_state)
        };
        let h = 1e-4 * braking::car().torque;
        (at(braking::car().torque + h) - at(braking::car().torque - h)) / (2.0 * h)
    };
    let run = problem(1e-8).solve().unwrap();
    assert_eq!(run.methods(), [Method::Dopri5, Method::KenCarp4]);
    let g = run.adjoint(Seed::final_state(W)).unwrap().p.torque;
    let rerun = dtorque(1e-8, Method::Auto);
    let exact = dtorque(1e-12, Method::Dopri5);
    eprintln!("adjoint {g:e}, Auto re-runs {rerun:e}, Dopri5 1e-12 re-runs {exact:e}");
    assert!((g - rerun).abs() <= 1e-4 * exact.abs(), "{g} vs {rerun}");
    assert!((g - exact).abs() <= 1e-5 * exact.abs(), "{g} vs {exact}");
}

/// A lag whose rate decays from 10⁴ 1/s to 1 1/s, following a sine:
/// stiff at first, then not.
#[derive(Clone, Copy, Debug, Tangent)]
struct Relax {
    k: f64,
    tau: f64,
    w: f64,
    c: f64,
}

#[differentiable]
fn relax(t: f64, x: [f64; 2], p: &Relax) -> [f64; 2] {
    let a = p.k * (-t / p.tau).exp() + 1.0;
    [-a * (x[0] - (p.w * t).sin()), x[0] - p.c * x[1]]
}
adrift::rhs!(RelaxModel = relax; 2, Relax);

#[test]
fn max_steps_is_the_switched_run_s_budget() {
    let p = Relax {
        k: 1e4,
        tau: 0.3,
        w: 2.0,
        c: 0.5,
    };
    let solve = |max_steps: usize| {
        let o = Options {
            rtol: 1e-8,
            atol: 1e-10,
            max_steps,
            ..Options::default()
        };
        Problem::new(&RelaxModel, (0.0, 5.0), [0.0, 1.0], p)
            .options(o)
            .solve()
    };
    let free = solve(100_000).unwrap();
    let used = free.stats.accepted + free.stats.rejected;
    eprintln!(
        "{:?} at {:?}: {used} trial steps",
        free.methods(),
        free.switches
    );
    assert_eq!(
        free.methods(),
        [Method::Dopri5, Method::KenCarp4, Method::Dopri5]
    );
    // Enough budget: the same run, whatever the budget.
    let enough = solve(used).unwrap();
    assert_eq!(enough.final_state, free.final_state);
    assert_eq!(enough.switches, free.switches);
    // Too little, after the switches: the run's own error, not a run of
    // another method from t0.
    match solve(used - 1) {
        Err(adrift::Error::MaxSteps { max_steps, t }) => {
            assert_eq!(max_steps, used - 1);
            assert!(t > free.switches[1].t, "ran out at {t}");
        }
        other => panic!("{other:?}"),
    }
}

/// With `stiff_step_weight`, `max_steps` is a budget of work in Dopri5
/// steps: each KenCarp4 step of the run spends that many, so a caller
/// that holds a run to its cost (FMVSS 126's series) is not overrun by a
/// switch to the costlier method.
#[test]
fn a_weighted_budget_counts_each_stiff_step_at_its_weight() {
    let p = Relax {
        k: 1e4,
        tau: 0.3,
        w: 2.0,
        c: 0.5,
    };
    let solve = |max_steps: usize, stiff_step_weight: f64| {
        let o = Options {
            rtol: 1e-8,
            atol: 1e-10,
            max_steps,
            stiff_step_weight,
            ..Options::default()
        };
        Problem::new(&RelaxModel, (0.0, 5.0), [0.0, 1.0], p)
            .options(o)
            .solve()
    };
    let free = solve(100_000, 1.0).unwrap();
    let steps = free.stats.accepted + free.stats.rejected;
    let stiff = free.stats.implicit_steps;
    assert!(stiff > 0 && stiff < steps, "{stiff} of {steps}");
    let weight = 4.0;
    let work = steps - stiff + 4 * stiff;
    // The work the run takes at weight 4: the same run.
    let enough = solve(work, weight).unwrap();
    assert_eq!(enough.final_state, free.final_state);
    assert_eq!(enough.stats.implicit_steps, stiff);
    // The steps it takes are not enough work at that weight.
    match solve(steps, weight) {
        Err(adrift::Error::MaxSteps { max_steps, .. }) => assert_eq!(max_steps, steps),
        other => panic!("{:?}", other.map(|r| r.stats)),
    }
    // Below 1 a stiff step would count for less than it costs.
    assert!(solve(work, 0.5).is_err());
}
