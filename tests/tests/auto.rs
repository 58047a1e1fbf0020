//! `Method::Auto`: Dopri5 where it is the cheaper method, KenCarp4 where a
//! stiff mode would hold Dopri5 at its stability limit for thousands of
//! steps — chosen at `t0` from the modes there, or on the way by the
//! probe's stiffness test (the run then goes on with KenCarp4 from there,
//! and back to Dopri5 where the stiffness is gone) — and every derivative
//! pass follows the run's methods (tests/switching.rs chains the pieces).

use adrift::ode::{AUTO_STEPS, Method, Options, Problem, Rhs, Seed};
use adrift_tests::bari::{self, Case};
use adrift_tests::braking;

fn opts<const N: usize, P>(pr: &Case<N, P>, rtol: f64) -> Options {
    Options {
        rtol,
        atol: rtol * pr.atol_per_rtol,
        ..Options::default()
    }
}

/// A Bari problem under `Method::Auto` at rtol 1e-8.
fn auto<M: adrift::ode::RhsVjp<N>, const N: usize>(
    m: &M,
    pr: &Case<N, M::P>,
) -> adrift::ode::Solution<N> {
    Problem::new(m, pr.span, pr.x0, pr.p)
        .method(Method::Auto)
        .options(opts(pr, 1e-8))
        .solve()
        .unwrap()
        .into_solution()
}

#[test]
fn the_trimmed_braking_car_stays_explicit_where_dopri5_pays() {
    // Wheel-spin modes near 400 1/s over 3 s: at rtol 1e-10 Dopri5's 1351
    // steps cost less than KenCarp4's 590 (1.66 ms against 2.65 ms with
    // the gradient, the work-precision bench), and at 1e-4 its 340 are
    // too few for a trial to find. (At 1e-6 to 1e-8 the run goes on with
    // KenCarp4 part-way: tests/switching.rs.)
    for rtol in [1e-4, 1e-10] {
        let o = Options {
            rtol,
            atol: rtol * 1e-2,
            ..Options::default()
        };
        let (p, x0) = (braking::car(), braking::trim());
        let auto = Problem::new(&braking::BrakingCar, braking::SPAN, x0, p)
            .method(Method::Auto)
            .options(&o)
            .solve()
            .unwrap();
        let dopri = Problem::new(&braking::BrakingCar, braking::SPAN, x0, p)
            .method(Method::Dopri5)
            .options(&o)
            .solve()
            .unwrap();
        assert_eq!(auto.methods(), [Method::Dopri5]);
        assert_eq!(
            auto.final_state, dopri.final_state,
            "the same run, bit for bit"
        );
        assert_eq!(auto.steps(), dopri.steps());
    }
}

#[test]
fn stiff_problems_get_the_stiff_method() {
    // HIRES: stiff after its first seconds (10⁴ Dopri5 steps), and not
    // in its last decay; Robertson: not at t0 (its fast mode needs
    // y₂ > 0), found on the way; Pollution, stiff from t0; Van der Pol,
    // stiff on its slow branches and not through its jumps.
    let hires = bari::hires_problem();
    let sol = auto(&bari::Hires, &hires);
    eprintln!("HIRES {:?} at {:?}", sol.methods(), sol.switches);
    assert_eq!(
        sol.methods(),
        [Method::Dopri5, Method::KenCarp4, Method::Dopri5]
    );
    assert!(bari::error(&sol.final_state, &hires.reference, 1e-6) < 1e-7);

    let rober = bari::robertson();
    let o = opts(&rober, 1e-8);
    let sol = Problem::new(&bari::Rober, rober.span, rober.x0, rober.p)
        .method(Method::Auto)
        .options(&o)
        .solve()
        .unwrap();
    assert_eq!(sol.methods(), [Method::Dopri5, Method::KenCarp4]);
    assert!(bari::error(&sol.final_state, &rober.reference, 1e-6) < 1e-7);

    let pollu = bari::pollution();
    let sol = auto(&bari::Pollu, &pollu);
    assert_eq!(sol.methods(), [Method::KenCarp4]);

    let vdp = bari::van_der_pol();
    let sol = auto(&bari::Vdp, &vdp);
    let stiff = Problem::new(&bari::Vdp, vdp.span, vdp.x0, vdp.p)
        .method(Method::KenCarp4)
        .options(opts(&vdp, 1e-8))
        .solve()
        .unwrap();
    eprintln!(
        "Van der Pol {:?}: {} steps, KenCarp4 alone {}",
        sol.methods(),
        sol.steps(),
        stiff.steps()
    );
    // Each jump to the other branch is Dopri5's, each branch KenCarp4's.
    let methods = sol.methods();
    assert!(methods.len() >= 4, "{methods:?}");
    assert!(methods.windows(2).all(|w| w[0] != w[1]));
    assert!(bari::error(&sol.final_state, &vdp.reference, 1e-6) < 1e-6);
}

#[test]
fn every_pass_follows_the_runs_method() {
    let rober = bari::robertson();
    let (m, o) = (&bari::Rober, opts(&rober, 1e-7));
    let span = (0.0, 1e5);
    let w = [1.0, 1e4, 1.0];
    let sol = Problem::new(m, span, rober.x0, rober.p)
        .method(Method::Auto)
        .options(&o)
        .solve()
        .unwrap();
    assert_eq!(
        sol.methods(),
        [Method::Dopri5, Method::KenCarp4],
        "stiff by t = 1e5"
    );
    let g = sol.adjoint(Seed::final_state(w)).unwrap();
    // The sensitivity run chooses as the primal did, step for step.
    let v = [([0.0; 3], [1.0, 0.0, 0.0])];
    let (sol2, tan) = Problem::new(m, span, rober.x0, rober.p)
        .method(Method::Auto)
        .options(&o)
        .solve_jvp(&v)
        .unwrap();
    assert_eq!(
        (&sol2.switches, sol2.final_state),
        (&sol.switches, sol.final_state)
    );
    let fwd: f64 = (0..3).map(|i| w[i] * tan.final_state[0][i]).sum();
    assert!(
        (fwd - g.p[0]).abs() <= 1e-9 * fwd.abs(),
        "{fwd} vs {}",
        g.p[0]
    );
    // solve_adjoint takes the same run.
    let (sol3, g3) = Problem::new(m, span, rober.x0, rober.p)
        .method(Method::Auto)
        .options(&o)
        .solve_adjoint(w)
        .unwrap();
    assert_eq!(
        (&sol3.switches, sol3.final_state),
        (&sol.switches, sol.final_state)
    );
    assert_eq!(g3.p, g.p);
    // Central differences of whole Auto re-runs (each choosing again).
    let at = |k0: f64| {
        let p = [k0, rober.p[1], rober.p[2]];
        let x = Problem::new(m, span, rober.x0, p)
            .method(Method::Auto)
            .options(&o)
            .solve()
            .unwrap()
            .final_state;
        (0..3).map(|i| w[i] * x[i]).sum::<f64>()
    };
    let h = 1e-6 * rober.p[0];
    let fd = (at(rober.p[0] + h) - at(rober.p[0] - h)) / (2.0 * h);
    assert!((fd - fwd).abs() <= 1e-4 * fwd.abs(), "{fd} vs {fwd}");
}

/// A model written by hand, with no forward mode: KenCarp4 is impossible
/// and the probe cannot watch, so Auto is Dopri5 throughout.
struct NoJacobian;
impl Rhs<1> for NoJacobian {
    type P = f64;
    fn eval(&self, _t: f64, x: &[f64; 1], k: &f64) -> [f64; 1] {
        [-k * x[0]]
    }
}

#[test]
fn a_model_without_forward_mode_runs_explicit() {
    // Stiff enough at t0 (1e4 · 10 / 3.3 > AUTO_STEPS) that KenCarp4 would be chosen.
    assert!(1e4 * 10.0 / 3.3 > AUTO_STEPS as f64);
    let o = Options {
        max_steps: 100_000,
        ..Options::default()
    };
    let sol = Problem::new(&NoJacobian, (0.0, 10.0), [1.0], 1e4)
        .method(Method::Auto)
        .options(&o)
        .solve()
        .unwrap();
    assert_eq!(sol.method, Method::Dopri5);
}

#[test]
fn bad_inputs_are_refused_before_the_model_is_evaluated() {
    let rober = bari::robertson();
    let o = opts(&rober, 1e-6);
    for x0 in [[f64::NAN, 0.0, 0.0], [f64::INFINITY, 0.0, 0.0]] {
        assert!(
            Problem::new(&bari::Rober, (0.0, 1.0), x0, rober.p)
                .method(Method::Auto)
                .options(&o)
                .solve()
                .is_err()
        );
    }
    assert!(
        Problem::new(&bari::Rober, (1.0, 0.0), rober.x0, rober.p)
            .method(Method::Auto)
            .options(&o)
            .solve()
            .is_err()
    );
    let nan = [f64::NAN, 3e7, 1e4];
    assert!(
        Problem::new(&bari::Rober, (0.0, 1.0), rober.x0, nan)
            .method(Method::Auto)
            .options(&o)
            .solve()
            .is_err()
    );
}

/// The seed's car, stiff at a crawl (its fastest mode `|λ| ≈ C/(mU)`):
/// smooth there, KenCarp4 takes a few dozen steps where Dopri5's
/// stability needs thousands, and the trial finds it; at road speed the
/// car is not stiff and stays explicit.
#[test]
fn the_seed_car_at_a_crawl_gets_the_stiff_method() {
    use adrift_tests::models::{StepSteer, StepSteerModel};
    use adrift_vehicle::single_track::Vehicle;
    let o = Options {
        rtol: 1e-8,
        atol: 1e-12,
        ..Options::default()
    };
    for (speed, want) in [(0.1, Method::KenCarp4), (25.0, Method::Dopri5)] {
        let p = StepSteer {
            car: Vehicle {
                speed,
                ..Vehicle::sedan()
            },
            steer: 0.02,
        };
        let sol = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
            .method(Method::Auto)
            .options(&o)
            .solve()
            .unwrap();
        let explicit = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
            .method(Method::Dopri5)
            .options(&o)
            .solve()
            .unwrap();
        eprintln!(
            "{speed} m/s: {:?} in {} steps (Dopri5 {}, stiff {})",
            sol.methods(),
            sol.steps(),
            explicit.steps(),
            explicit.stats.stiff_steps
        );
        assert_eq!(sol.methods().last(), Some(&want), "at {speed} m/s");
        if want == Method::KenCarp4 {
            assert!(sol.steps() * 10 < explicit.steps());
        }
    }
}

/// A newcomer's lateral car with a 1 ms steer actuator: stiff throughout.
#[derive(Clone, Copy, Debug, adrift::Tangent)]
struct Lat {
    u: f64,
    m: f64,
    iz: f64,
    a: f64,
    b: f64,
    cf: f64,
    cr: f64,
    tau: f64,
    steer: adrift::ode::input::Step,
}

#[adrift::differentiable]
fn lat(t: f64, x: [f64; 3], p: &Lat) -> [f64; 3] {
    let (v, r, d) = (x[0], x[1], x[2]);
    let fyf = p.cf * (d - (v + p.a * r) / p.u);
    let fyr = p.cr * (-(v - p.b * r) / p.u);
    [
        (fyf + fyr) / p.m - p.u * r,
        (p.a * fyf - p.b * fyr) / p.iz,
        (p.steer.at(t) - d) / p.tau,
    ]
}
#[adrift::differentiable]
fn lat_breaks(p: &Lat) -> [f64; 2] {
    p.steer.breakpoints()
}
adrift::rhs!(LatModel = lat; 3, Lat; breakpoints = lat_breaks);

/// The car at 25 m/s, its actuator's time constant `tau`, steered by
/// 0.02 rad over 50 ms from `start`.
fn lat_car(tau: f64, start: f64) -> Lat {
    Lat {
        u: 25.0,
        m: 1500.0,
        iz: 2500.0,
        a: 1.2,
        b: 1.5,
        cf: 80_000.0,
        cr: 100_000.0,
        tau,
        steer: adrift::ode::input::Step::new(start, 0.05, 0.02).unwrap(),
    }
}

/// A run's cost in Dopri5 steps, by the work-precision bench's measure
/// of a KenCarp4 step with its adjoint (`1 + 0.7·N` Dopri5 steps): its
/// pieces' steps, and the trials' KenCarp4 steps.
fn cost<const N: usize>(sol: &adrift::ode::Solution<N>) -> f64 {
    let stiff = 1.0 + 0.7 * N as f64;
    let starts: Vec<usize> = std::iter::once(0)
        .chain(sol.switches.iter().map(|s| s.step))
        .chain(std::iter::once(sol.steps()))
        .collect();
    let pieces = sol.methods().into_iter().zip(starts.windows(2));
    let steps: f64 = pieces
        .map(|(m, w)| {
            let n = (w[1] - w[0]) as f64;
            if m == Method::KenCarp4 { stiff * n } else { n }
        })
        .sum();
    steps + stiff * sol.stats.discarded_steps as f64
}

#[test]
fn a_steer_actuator_gets_the_cheaper_method_at_each_tolerance() {
    // The steer ramp at t0 holds the first trial short: Dopri5 starts, and
    // the run goes on with KenCarp4 once the ramp is past. At rtol 1e-10
    // KenCarp4's 468 steps cost as much as Dopri5's 1352 (primal and
    // gradient 1.33 ms against 1.30 ms, measured; at 1e-6, 0.15 ms against
    // 1.21 ms): either will do there, and the switched run costs no more.
    for start in [0.0, 0.1] {
        let p = lat_car(1e-3, start);
        for rtol in [1e-6, 1e-8, 1e-10] {
            let o = Options {
                rtol,
                atol: rtol * 1e-3,
                ..Options::default()
            };
            let run = |m| {
                Problem::new(&LatModel, (0.0, 4.0), [0.0; 3], p)
                    .method(m)
                    .options(&o)
                    .solve()
                    .unwrap()
            };
            let (auto, stiff) = (run(Method::Auto), run(Method::KenCarp4));
            let explicit = run(Method::Dopri5);
            eprintln!(
                "step at {start}, rtol {rtol:e}: Auto {:?} {} steps ({} discarded), KenCarp4 {}, \
                 cost {:.0} against Dopri5's {:.0} and KenCarp4's {:.0}",
                auto.methods(),
                auto.steps(),
                auto.stats.discarded_steps,
                stiff.steps(),
                cost(&auto),
                cost(&explicit),
                cost(&stiff)
            );
            let want = Method::KenCarp4;
            assert_eq!(
                auto.methods().last(),
                Some(&want),
                "step at {start}, rtol {rtol}"
            );
            if auto.methods() == [Method::KenCarp4] {
                assert_eq!(auto.final_state, stiff.final_state);
            }
            // Within 1.7× of the cheaper method alone: the declined trials'
            // KenCarp4 steps (55 with the ramp at 0.1 s at rtol 1e-6, cost
            // 360 against KenCarp4's 223 and Dopri5's 1369).
            let best = cost(&explicit).min(cost(&stiff));
            assert!(cost(&auto) <= 1.7 * best, "{} against {best}", cost(&auto));
            // Without the probe the state's own stiffness test watches.
            let quiet = Options {
                probe: false,
                ..o.clone()
            };
            let unprobed = Problem::new(&LatModel, (0.0, 4.0), [0.0; 3], p)
                .method(Method::Auto)
                .options(&quiet)
                .solve();
            {
                let unprobed = unprobed.unwrap();
                assert_eq!(
                    unprobed.methods().last(),
                    Some(&want),
                    "probe off, rtol {rtol}"
                );
            }
            // Lost work is the trials' only: no prefix is run again.
            assert!(auto.stats.discarded_steps <= 60, "{:?}", auto.stats);
        }
    }
}

#[test]
fn auto_is_not_held_to_max_steps_by_its_explicit_attempt() {
    // A 0.1 ms actuator: KenCarp4 needs under 150 trial steps at the
    // default tolerances, Dopri5 about 12 000 (4 s at h ≤ 3.3e-4), and runs
    // out of 150 before its watch has decided.
    // The steer ramp at t0 declines the first trial: Dopri5 starts.
    let p = lat_car(1e-4, 0.0);
    let o = Options {
        max_steps: 150,
        ..Options::default()
    };
    let stiff = Problem::new(&LatModel, (0.0, 4.0), [0.0; 3], p)
        .method(Method::KenCarp4)
        .options(&o)
        .solve()
        .unwrap();
    let explicit = Problem::new(&LatModel, (0.0, 4.0), [0.0; 3], p)
        .method(Method::Dopri5)
        .options(&o)
        .solve();
    assert!(
        matches!(explicit, Err(adrift::Error::MaxSteps { .. })),
        "{explicit:?}"
    );
    let auto = Problem::new(&LatModel, (0.0, 4.0), [0.0; 3], p)
        .method(Method::Auto)
        .options(&o)
        .solve()
        .unwrap();
    // Dopri5's prefix and KenCarp4's rest within the one budget.
    assert_eq!(auto.methods(), [Method::Dopri5, Method::KenCarp4]);
    assert!(auto.stats.accepted + auto.stats.rejected <= 150);
    assert!(
        auto.stats.discarded_steps > 0,
        "the trial's steps are counted"
    );
    for i in 0..3 {
        let scale = stiff.final_state[i].abs().max(1e-3);
        assert!((auto.final_state[i] - stiff.final_state[i]).abs() < 1e-4 * scale);
    }
}

#[test]
fn a_slow_lag_near_its_stability_step_costs_no_more_than_either_method() {
    // A 50 ms actuator (20 1/s) over 40 s: about 240 stability-limited
    // Dopri5 steps, and Dopri5's accuracy steps are near them. A trial that
    // judged KenCarp4 by its best steps once sent the whole run to it (2.3×
    // slower); now the run goes on with KenCarp4 after the steer's
    // transient only where its steps pay for their cost.
    let p = lat_car(0.05, 0.1);
    for rtol in [1e-6, 1e-8, 1e-10] {
        let o = Options {
            rtol,
            atol: rtol * 1e-3,
            ..Options::default()
        };
        let run = |m| {
            Problem::new(&LatModel, (0.0, 40.0), [0.0; 3], p)
                .method(m)
                .options(&o)
                .solve()
                .unwrap()
                .into_solution()
        };
        let (auto, explicit, stiff) = (
            run(Method::Auto),
            run(Method::Dopri5),
            run(Method::KenCarp4),
        );
        let best = cost(&explicit).min(cost(&stiff));
        eprintln!(
            "rtol {rtol:e}: {:?}, {} discarded, cost {:.0}; Dopri5 {} steps ({:.0}), KenCarp4 {} ({:.0})",
            auto.methods(),
            auto.stats.discarded_steps,
            cost(&auto),
            explicit.steps(),
            cost(&explicit),
            stiff.steps(),
            cost(&stiff)
        );
        assert!(
            cost(&auto) <= 1.25 * best,
            "rtol {rtol}: {} against {best}",
            cost(&auto)
        );
    }
}

/// The flame of O'Malley's ignition model, `x′ = x²(1 − x)` from a small
/// spark: it smoulders for 1/x₀, ignites, and burns stiffly at x = 1.
#[adrift::differentiable]
fn flame(_t: f64, x: [f64; 1], k: &f64) -> [f64; 1] {
    [k * x[0] * x[0] * (1.0 - x[0])]
}
adrift::rhs!(Flame = flame; 1, f64);

#[test]
fn an_explicit_attempt_that_runs_out_of_steps_is_counted() {
    // Dopri5 runs out of 250 steps in the burning phase before its watch
    // has decided; KenCarp4 takes 186 from t0.
    let o = Options {
        max_steps: 250,
        ..Options::default()
    };
    let span = (0.0, 2e4);
    assert!(
        Problem::new(&Flame, span, [1e-4], 1.0)
            .method(Method::Dopri5)
            .options(&o)
            .solve()
            .is_err()
    );
    let auto = Problem::new(&Flame, span, [1e-4], 1.0)
        .method(Method::Auto)
        .options(&o)
        .solve()
        .unwrap();
    assert_eq!(auto.method, Method::KenCarp4);
    assert!(auto.stats.discarded_steps >= 250 - 15, "{:?}", auto.stats);
    let (tan_sol, _) = Problem::new(&Flame, span, [1e-4], 1.0)
        .method(Method::Auto)
        .options(&o)
        .solve_jvp(&[([0.0], 1.0)])
        .unwrap();
    assert_eq!(tan_sol.stats.discarded_steps, auto.stats.discarded_steps);
    let (run_sol, _) = Problem::new(&Flame, span, [1e-4], 1.0)
        .method(Method::Auto)
        .options(&o)
        .solve_adjoint([1.0])
        .unwrap();
    assert_eq!(run_sol.stats.discarded_steps, auto.stats.discarded_steps);
}
