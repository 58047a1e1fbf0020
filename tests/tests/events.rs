//! Events (the guide's "Events"): zero crossings of `g(t, x, p)` located
//! on the dense output to round-off, in their direction, recorded or
//! terminal, with exact sensitivities of the event times and states by the
//! implicit function theorem: closed forms (a half-life, a falling ball, a
//! threshold on a clock), forward ≡ adjoint to round-off, and central
//! differences of the discrete map (`Run::replay`) on a damped
//! oscillator's turning points.

// Index loops over states and parameters read as the formulas they check.
#![allow(clippy::needless_range_loop)]

use adrift::ode::{Direction, Event, Method, Options, Problem, Seed};
use adrift::{Tangent, differentiable, event, rhs};

fn tight() -> Options {
    Options {
        rtol: 1e-11,
        atol: 1e-13,
        ..Options::default()
    }
}

// ---- A half-life: ẋ = −k x reaches c at t* = ln(1/c)/k.

#[derive(Clone, Copy, Debug, Tangent)]
struct Decay {
    k: f64,
    c: f64,
}

#[differentiable]
fn decay(_t: f64, x: [f64; 1], p: &Decay) -> [f64; 1] {
    [-p.k * x[0]]
}
rhs!(DecayModel = decay; 1, Decay);

#[differentiable]
fn below(_t: f64, x: [f64; 1], p: &Decay) -> f64 {
    x[0] - p.c
}
event!(Below = below; 1, Decay);

#[test]
fn a_half_life_and_its_gradient() {
    let p = Decay { k: 1.5, c: 0.3 };
    let events = [Event::new(&Below, Direction::Falling)];
    let dirs = [
        ([0.0], Decay { k: 1.0, c: 0.0 }),
        ([0.0], Decay { k: 0.0, c: 1.0 }),
        ([1.0], Decay { k: 0.0, c: 0.0 }),
    ];
    let (sol, tan) = Problem::new(&DecayModel, (0.0, 3.0), [1.0], p)
        .method(Method::Dopri5)
        .options(tight())
        .events(&events)
        .solve_jvp(&dirs)
        .unwrap();
    assert_eq!(sol.events.len(), 1);
    let hit = sol.events[0];
    let l = (1.0 / p.c).ln();
    assert_eq!(hit.event, 0);
    assert!((hit.t - l / p.k).abs() < 1e-11, "{} vs {}", hit.t, l / p.k);
    // The run went on to t1: a recorded event.
    assert!(sol.stopped().is_none() && sol.t.last() == Some(&3.0));
    // dt*/dk = −ln(1/c)/k², dt*/dc = −1/(c k), dt*/dx0 = 1/(k x0); x* = c.
    let exact = [-l / (p.k * p.k), -1.0 / (p.c * p.k), 1.0 / p.k];
    for (d, want) in exact.iter().enumerate() {
        let (dt, dx) = tan.events[d][0];
        assert!((dt - want).abs() < 1e-9, "direction {d}: {dt} vs {want}");
        let dx_want = if d == 1 { 1.0 } else { 0.0 };
        assert!(
            (dx[0] - dx_want).abs() < 1e-12,
            "direction {d}: dx* = {}",
            dx[0]
        );
    }
    // Reverse: the event time's gradient in one pass.
    let g = sol
        .adjoint(
            Seed::final_state([0.0])
                .outputs(&[])
                .events(&[(1.0, [0.0])]),
        )
        .unwrap();
    assert!((g.p.k - tan.events[0][0].0).abs() < 1e-14);
    assert!((g.p.c - tan.events[1][0].0).abs() < 1e-14);
    assert!((g.x0[0] - tan.events[2][0].0).abs() < 1e-14);
    // One cotangent per event that fired, zeros spelled out: an empty
    // slice (once read as zeros, d t*/d k = 0) and one too many are errors.
    for bar in [&[][..], &[(1.0, [0.0]), (1.0, [0.0])][..]] {
        let err = sol
            .adjoint(Seed::final_state([0.0]).outputs(&[]).events(bar))
            .unwrap_err();
        assert!(
            err.to_string()
                .contains("event cotangents for 1 events that fired"),
            "{err}"
        );
    }
    let none = sol
        .adjoint(
            Seed::final_state([0.0])
                .outputs(&[])
                .events(&[(0.0, [0.0])]),
        )
        .unwrap();
    assert_eq!((none.p.k, none.p.c, none.x0[0]), (0.0, 0.0, 0.0));
}

// ---- A falling ball: Dopri5 is exact on the parabola, so are t* and its derivatives.

#[differentiable]
fn fall(_t: f64, x: [f64; 2], g: &f64) -> [f64; 2] {
    [x[1], -g]
}
rhs!(Fall = fall; 2, f64);

#[differentiable]
fn height(_t: f64, x: [f64; 2], _g: &f64) -> f64 {
    x[0]
}
event!(Floor = height; 2, f64);

#[test]
fn a_terminal_event_ends_the_run_with_exact_derivatives() {
    let (h, g) = (2.0, 9.81);
    let events = [Event::terminal(&Floor, Direction::Falling)];
    let outs = [0.1, 0.5, 0.6, 0.7, 3.0];
    let dirs = [([1.0, 0.0], 0.0), ([0.0, 0.0], 1.0), ([0.0, 1.0], 0.0)];
    let opts = Options::default();
    let (sol, tan) = Problem::new(&Fall, (0.0, 5.0), [h, 0.0], g)
        .method(Method::Dopri5)
        .options(&opts)
        .outputs(&outs)
        .events(&events)
        .solve_jvp(&dirs)
        .unwrap();
    let ts = (2.0 * h / g).sqrt();
    let hit = *sol.stopped().unwrap();
    assert!((hit.t - ts).abs() < 1e-14, "{} vs {ts}", hit.t);
    assert_eq!(sol.final_state, hit.x);
    assert!((hit.x[1] + (2.0 * g * h).sqrt()).abs() < 1e-13);
    // Outputs after the impact (t* ≈ 0.639 s) are dropped.
    assert_eq!(sol.output_times, [0.1, 0.5, 0.6]);
    assert_eq!(sol.outputs.len(), 3);
    // t* = √(2h/g), v* = −√(2gh), and for an initial upward speed u:
    // dt*/du = 1/(g t*)·… = 1/√(2gh) at u = 0, dv*/du = 0 + … (energy: v*² = u² + 2gh).
    let want_t = [1.0 / (2.0 * g * h).sqrt(), -0.5 * ts / g, 1.0 / g];
    let want_v = [-(g / (2.0 * h)).sqrt(), -(h / (2.0 * g)).sqrt(), 0.0];
    for d in 0..3 {
        let (dt, dx) = tan.events[d][0];
        assert!(
            (dt - want_t[d]).abs() < 1e-12,
            "direction {d}: dt* {dt} vs {}",
            want_t[d]
        );
        assert_eq!(dx[0], 0.0, "on the floor whatever the parameters");
        assert!(
            (dx[1] - want_v[d]).abs() < 1e-12,
            "direction {d}: dv* {} vs {}",
            dx[1],
            want_v[d]
        );
        assert_eq!(tan.final_state[d], dx);
    }
    // The adjoint of L = 3 t* + 2 v* (the final state is the event state).
    let g_adj = sol
        .adjoint(
            Seed::final_state([0.0, 2.0])
                .outputs(&[[0.0; 2]; 3])
                .events(&[(3.0, [0.0, 0.0])]),
        )
        .unwrap();
    let fwd = |d: usize| 3.0 * tan.events[d][0].0 + 2.0 * tan.final_state[d][1];
    assert!(
        (g_adj.x0[0] - fwd(0)).abs() < 1e-13,
        "{} vs {}",
        g_adj.x0[0],
        fwd(0)
    );
    assert!((g_adj.p - fwd(1)).abs() < 1e-13);
    assert!((g_adj.x0[1] - fwd(2)).abs() < 1e-13);
    // A loss of the final state alone still sees the stop: the final state
    // is the event state, whose motion with t* its cotangent carries (the
    // seed's events left out: no terms of t* itself).
    let g_final = sol.adjoint(Seed::final_state([0.0, 2.0])).unwrap();
    let fwd_v = |d: usize| 2.0 * tan.final_state[d][1];
    assert!((g_final.x0[0] - fwd_v(0)).abs() < 1e-13);
    assert!((g_final.p - fwd_v(1)).abs() < 1e-13);
    assert!((g_final.x0[1] - fwd_v(2)).abs() < 1e-13);
    // The end-time derivative has no meaning at a stop.
    assert!(sol.d_final_d_t_end().is_err());
    // Checkpointed, the same gradient bit for bit.
    let o = Options {
        max_checkpoints: Some(2),
        ..opts
    };
    let sc = Problem::new(&Fall, (0.0, 5.0), [h, 0.0], g)
        .method(Method::Dopri5)
        .options(&o)
        .outputs(&outs)
        .events(&events)
        .solve()
        .unwrap();
    let gc = sc
        .adjoint(
            Seed::final_state([0.0, 2.0])
                .outputs(&[[0.0; 2]; 3])
                .events(&[(3.0, [0.0, 0.0])]),
        )
        .unwrap();
    assert_eq!((gc.x0, gc.p), (g_adj.x0, g_adj.p));
}

// ---- u' = 1 and g = u − q: dt*/dq = 1 exactly (OrdinaryDiffEq #4388).

#[differentiable]
fn clock(_t: f64, _x: [f64; 1], _q: &f64) -> [f64; 1] {
    [1.0]
}
rhs!(Clock = clock; 1, f64);
#[differentiable]
fn reaches(_t: f64, x: [f64; 1], q: &f64) -> f64 {
    x[0] - q
}
event!(Reaches = reaches; 1, f64);

#[test]
fn a_threshold_on_a_clock_moves_one_for_one() {
    let events = [Event::terminal(&Reaches, Direction::Rising)];
    let q = 0.737;
    let (sol, tan) = Problem::new(&Clock, (0.0, 2.0), [0.0], q)
        .method(Method::Dopri5)
        .events(&events)
        .solve_jvp(&[([0.0], 1.0)])
        .unwrap();
    assert!((sol.events[0].t - q).abs() < 1e-15);
    // One to round-off: the interpolant's slope is 1 up to its rounding.
    assert!((tan.events[0][0].0 - 1.0).abs() < 1e-15);
    let g = sol
        .adjoint(
            Seed::final_state([0.0])
                .outputs(&[])
                .events(&[(1.0, [0.0])]),
        )
        .unwrap();
    assert!((g.p - 1.0).abs() < 1e-15);
}

// ---- A damped oscillator: turning points (recorded, both ways) and a terminal bound.

#[derive(Clone, Copy, Debug, Tangent)]
struct Osc {
    k: f64,
    c: f64,
    cubic: f64,
    bound: f64,
}

#[differentiable]
fn osc(_t: f64, x: [f64; 2], p: &Osc) -> [f64; 2] {
    [
        x[1],
        -p.k * x[0] - p.c * x[1] - p.cubic * x[0] * x[0] * x[0],
    ]
}
rhs!(OscModel = osc; 2, Osc);

#[differentiable]
fn turning(_t: f64, x: [f64; 2], _p: &Osc) -> f64 {
    x[1]
}
event!(Turning = turning; 2, Osc);

#[differentiable]
fn inside(t: f64, x: [f64; 2], p: &Osc) -> f64 {
    x[0] * x[0] + 0.1 * t - p.bound
}
event!(Inside = inside; 2, Osc);

fn osc_p() -> Osc {
    Osc {
        k: 4.0,
        c: 0.3,
        cubic: 0.5,
        bound: 0.9,
    }
}

#[test]
fn event_gradients_are_derivatives_of_the_discrete_map() {
    let p = osc_p();
    let events = [
        Event::new(&Turning, Direction::Either),
        Event::terminal(&Inside, Direction::Rising),
    ];
    let x0 = [1.0, 0.0];
    let opts = Options {
        rtol: 1e-6,
        atol: 1e-9,
        ..Options::default()
    };
    let mut dirs: Vec<([f64; 2], Osc)> = (0..Osc::DIM)
        .map(|j| {
            let mut e = vec![0.0; Osc::DIM];
            e[j] = 1.0;
            ([0.0; 2], Osc::read_flat(&e))
        })
        .collect();
    dirs.push(([1.0, 0.0], Osc::zero()));
    dirs.push(([0.0, 1.0], Osc::zero()));
    let (sol, tan) = Problem::new(&OscModel, (0.0, 20.0), x0, p)
        .method(Method::Dopri5)
        .options(&opts)
        .events(&events)
        .solve_jvp(&dirs)
        .unwrap();
    let turns = sol.events.iter().filter(|h| h.event == 0).count();
    let stop = sol.stopped().expect("the bound ends the run");
    assert_eq!(stop.event, 1);
    assert!(turns >= 3, "{turns} turning points before t = {}", stop.t);
    // Each turning point has zero speed: dv* = 0 in every direction.
    for d in 0..dirs.len() {
        for (j, hit) in sol.events.iter().enumerate() {
            if hit.event == 0 {
                assert!(tan.events[d][j].1[1].abs() < 1e-12);
            }
        }
    }
    // Central differences of the replayed run (the steps frozen, the
    // events located again on the replayed interpolants).
    let flat = adrift::flatten(&p);
    let at = |d: usize, e: f64| {
        let mut q = flat.clone();
        let mut x = x0;
        if d < Osc::DIM {
            q[d] += e;
        } else {
            x[d - Osc::DIM] += e;
        }
        sol.replay(x, &Osc::read_flat(&q)).unwrap()
    };
    for d in 0..dirs.len() {
        let e = 1e-6;
        let ((xp, _, hp), (xm, _, hm)) = (at(d, e), at(d, -e));
        for j in 0..sol.events.len() {
            let fd_t = (hp[j].0 - hm[j].0) / (2.0 * e);
            let dt = tan.events[d][j].0;
            assert!(
                (fd_t - dt).abs() <= 1e-6 * dt.abs().max(1.0),
                "d{d} event {j}: fd {fd_t} vs {dt}"
            );
            for c in 0..2 {
                let fd_x = (hp[j].1[c] - hm[j].1[c]) / (2.0 * e);
                let dx = tan.events[d][j].1[c];
                assert!(
                    (fd_x - dx).abs() <= 1e-6 * dx.abs().max(1.0),
                    "d{d} event {j} x{c}: fd {fd_x} vs {dx}"
                );
            }
        }
        for c in 0..2 {
            let fd = (xp[c] - xm[c]) / (2.0 * e);
            assert!((fd - tan.final_state[d][c]).abs() <= 1e-6 * fd.abs().max(1.0));
        }
    }
    // The dot-product identity with cotangents on every event and the end.
    let bar_events: Vec<(f64, [f64; 2])> = (0..sol.events.len())
        .map(|j| (0.3 + j as f64, [1.0 - 0.5 * j as f64, 0.25 * j as f64]))
        .collect();
    let bar = [0.7, -1.1];
    let g = sol
        .adjoint(Seed::final_state(bar).outputs(&[]).events(&bar_events))
        .unwrap();
    let gp = adrift::flatten(&g.p);
    for d in 0..dirs.len() {
        let mut lhs = bar[0] * tan.final_state[d][0] + bar[1] * tan.final_state[d][1];
        for (j, (bt, bx)) in bar_events.iter().enumerate() {
            let (dt, dx) = tan.events[d][j];
            lhs += bt * dt + bx[0] * dx[0] + bx[1] * dx[1];
        }
        let rhs = if d < Osc::DIM {
            gp[d]
        } else {
            g.x0[d - Osc::DIM]
        };
        assert!(
            (lhs - rhs).abs() <= 1e-12 * lhs.abs().max(1.0),
            "d{d}: {lhs} vs {rhs}"
        );
    }
}

// ---- Location: directions, several crossings in one step, time order, t0, grazing.

#[differentiable]
fn still(_t: f64, _x: [f64; 1], _w: &f64) -> [f64; 1] {
    [0.0]
}
rhs!(Still = still; 1, f64);
#[differentiable]
fn wave(t: f64, _x: [f64; 1], w: &f64) -> f64 {
    (w * t).sin()
}
event!(Wave = wave; 1, f64);
#[differentiable]
fn late(t: f64, _x: [f64; 1], _w: &f64) -> f64 {
    t - 0.1
}
event!(Late = late; 1, f64);

#[test]
fn crossings_are_found_in_their_direction_and_time_order() {
    // ẋ = 0: the steps grow to max_step = 1, and sin(3π t) crosses zero
    // three times in each. Zeros at t = k/3; at t0 = 0 it is not an event.
    let w = 3.0 * std::f64::consts::PI;
    let opts = Options {
        max_step: 1.0,
        ..Options::default()
    };
    let run = |events: &[Event<'_, 1, f64>]| {
        Problem::new(&Still, (0.0, 4.1), [0.0], w)
            .method(Method::Dopri5)
            .options(&opts)
            .events(events)
            .solve()
            .unwrap()
            .into_solution()
    };
    let times = |dir| {
        let sol = run(&[Event::new(&Wave, dir)]);
        // The first steps grow from Hairer's initial step; most are 1 long.
        assert!(sol.steps() <= 12, "{} steps", sol.steps());
        sol.events.iter().map(|h| h.t).collect::<Vec<_>>()
    };
    let all = times(Direction::Either);
    assert_eq!(all.len(), 12, "{all:?}");
    for (j, t) in all.iter().enumerate() {
        assert!((t - (j + 1) as f64 / 3.0).abs() < 1e-13, "{j}: {t}");
    }
    // sin(3πt) falls through zero at odd k/3, rises at even ones.
    let falling = times(Direction::Falling);
    let rising = times(Direction::Rising);
    assert_eq!((falling.len(), rising.len()), (6, 6));
    assert!((falling[0] - 1.0 / 3.0).abs() < 1e-13 && (rising[0] - 2.0 / 3.0).abs() < 1e-13);
    // Two events: listed in time order whatever their order in the list.
    let sol = run(&[
        Event::new(&Wave, Direction::Either),
        Event::new(&Late, Direction::Rising),
    ]);
    assert_eq!(sol.events[0].event, 1);
    assert!(sol.events.windows(2).all(|w| w[0].t <= w[1].t));
}

#[differentiable]
fn cube(t: f64, _x: [f64; 1], _w: &f64) -> f64 {
    (t - 1.0) * (t - 1.0) * (t - 1.0)
}
event!(Cube = cube; 1, f64);

#[test]
fn a_grazing_crossing_has_no_time_derivative() {
    let events = [Event::new(&Cube, Direction::Rising)];
    let opts = Options::default();
    let sol = Problem::new(&Still, (0.0, 2.0), [0.0], 1.0)
        .method(Method::Dopri5)
        .options(&opts)
        .events(&events)
        .solve()
        .unwrap();
    assert!((sol.events[0].t - 1.0).abs() < 1e-5);
    let err = Problem::new(&Still, (0.0, 2.0), [0.0], 1.0)
        .method(Method::Dopri5)
        .options(&opts)
        .events(&events)
        .solve_jvp(&[([0.0], 1.0)])
        .unwrap_err();
    assert!(err.to_string().contains("grazes"), "{err}");
    let err = sol
        .adjoint(
            Seed::final_state([0.0])
                .outputs(&[])
                .events(&[(1.0, [0.0])]),
        )
        .unwrap_err();
    assert!(err.to_string().contains("grazes"), "{err}");
    // Fixed-step methods have no dense output to search.
    let fixed = Problem::new(&Still, (0.0, 2.0), [0.0], 1.0)
        .method(Method::Rk4)
        .options(&opts)
        .events(&events)
        .solve();
    assert!(matches!(fixed, Err(adrift::Error::InvalidOption(_))));
    // Cotangents must match the events that fired.
    let err = sol
        .adjoint(
            Seed::final_state([0.0])
                .outputs(&[])
                .events(&[(1.0, [0.0]), (1.0, [0.0])]),
        )
        .unwrap_err();
    assert!(err.to_string().contains("event cotangents"), "{err}");
}

// ---- On the car: the first time the sideslip exceeds a bound.

use adrift_tests::models::{StepSteer, StepSteerModel};
use adrift_vehicle::single_track::Vehicle;

/// `|β| − 0.5°` for the sedan's left turn (β = atan(v/U) < 0).
#[differentiable]
fn sideslip_beyond(_t: f64, x: [f64; 2], p: &StepSteer) -> f64 {
    -(x[0] / p.car.speed).atan() - 0.5_f64.to_radians()
}
event!(SideslipBound = sideslip_beyond; 2, StepSteer);

#[test]
fn the_first_time_the_sideslip_exceeds_a_bound_with_its_gradient() {
    let p = StepSteer {
        car: Vehicle::sedan(),
        steer: 1f64.to_radians(),
    };
    let events = [Event::terminal(&SideslipBound, Direction::Rising)];
    let opts = Options {
        rtol: 1e-12,
        atol: 1e-14,
        ..Options::default()
    };
    let time = |q: &StepSteer| {
        let sol = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], *q)
            .method(Method::Dopri5)
            .options(&opts)
            .events(&events)
            .solve()
            .unwrap();
        (sol.stopped().expect("the bound is crossed").t, sol)
    };
    let (t, sol) = time(&p);
    assert!(t > 0.05 && t < 1.0, "{t}");
    let g = sol
        .adjoint(
            Seed::final_state([0.0; 2])
                .outputs(&[])
                .events(&[(1.0, [0.0; 2])]),
        )
        .unwrap();
    let flat = adrift::flatten(&p);
    // Central differences of whole re-runs (each choosing its own steps,
    // at a tolerance far below the difference's).
    for (j, name) in adrift::names::<StepSteer>("").iter().enumerate() {
        let e = 1e-6 * flat[j].abs().max(1e-3);
        let at = |s: f64| {
            let mut q = flat.clone();
            q[j] += s;
            time(&StepSteer::read_flat(&q)).0
        };
        let fd = (at(e) - at(-e)) / (2.0 * e);
        let ad = adrift::flatten(&g.p)[j];
        assert!(
            (fd - ad).abs() <= 1e-5 * ad.abs().max(1e-6 / flat[j].abs().max(1e-3)),
            "{name}: fd {fd} vs {ad}"
        );
    }
}

/// A run that events only watched (none stopped it) replays without them:
/// the steps are the same, so the final state and outputs are bit for bit.
#[test]
fn a_run_with_watching_events_replays_without_them() {
    let p = osc_p();
    let events = [Event::new(&Turning, Direction::Either)];
    let opts = Options::default();
    let sol = Problem::new(&OscModel, (0.0, 5.0), [1.0, 0.0], p)
        .method(Method::Dopri5)
        .options(&opts)
        .outputs(&[2.5])
        .events(&events)
        .solve()
        .unwrap();
    assert!(!sol.events.is_empty() && sol.stopped().is_none());
    let (x, outs) = sol
        .replay([1.0, 0.0], &p)
        .map(|(x, outs, _)| (x, outs))
        .unwrap();
    assert_eq!((x, outs), (sol.final_state, sol.outputs.clone()));
}

// ---- An event that moves with an input: a lag driven by a sine with dwell,
// stopped one second after the steer ends.

#[derive(Clone, Copy, Debug, Tangent)]
struct Lagged {
    k: f64,
    steer: adrift::ode::input::SineWithDwell,
}

#[differentiable]
fn lagged(t: f64, x: [f64; 2], p: &Lagged) -> [f64; 2] {
    [-p.k * x[0] + p.steer.at(t), x[0] - x[1]]
}

#[differentiable]
fn lagged_breaks(p: &Lagged) -> [f64; 4] {
    p.steer.breakpoints()
}
rhs!(LaggedModel = lagged; 2, Lagged; breakpoints = lagged_breaks);

#[differentiable]
fn after_steer(t: f64, _x: [f64; 2], p: &Lagged) -> f64 {
    let b = p.steer.breakpoints();
    t - b[3] - 1.0
}
event!(AfterSteer = after_steer; 2, Lagged);

/// The state is zero until the steer starts, and the run stops a fixed
/// time after it ends: `x(t*)` does not depend on the start `t0` at all.
/// KenCarp4's cubic Hermite interpolant has a third-order slope, which
/// went into `dt*`: at rtol 1e-12 `d x₁(t*)/d t0` came out 2.6e-11 (and
/// d/d frequency 5e-11 off Dopri5's at rtol 1e-13), converging as
/// `rtol^0.7`; with `f(t*, x̂*)` as the slope, 2.5e-13 and 5e-13.
#[test]
fn an_event_that_moves_with_an_input_has_the_solution_s_derivative_under_kencarp4() {
    use adrift::ode::Audit;
    let steer = adrift::ode::input::SineWithDwell::fmvss126(0.1).unwrap();
    let p = Lagged { k: 3.0, steer };
    let t_end = steer.breakpoints()[3] + 3.0;
    let events = [Event::terminal(&AfterSteer, Direction::Rising)];
    let gradient = |method: Method, rtol: f64| {
        let opts = Options {
            rtol,
            atol: rtol * 1e-2,
            audit: Audit::Off,
            ..Options::default()
        };
        let run = Problem::new(&LaggedModel, (0.0, t_end), [0.0; 2], p)
            .method(method)
            .options(&opts)
            .events(&events)
            .solve()
            .unwrap();
        assert!(run.stopped().is_some());
        let g = run.adjoint(Seed::final_state([0.0, 1.0])).unwrap();
        g.p.steer
    };
    let reference = gradient(Method::Dopri5, 1e-13);
    let got = gradient(Method::KenCarp4, 1e-12);
    assert!(got.t0.abs() < 2.5e-12, "d x1(t*)/d t0 = {:e}", got.t0);
    assert!(
        (got.frequency - reference.frequency).abs() < 5e-12,
        "{:e} vs {:e}",
        got.frequency,
        reference.frequency
    );
}
