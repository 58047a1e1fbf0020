//! The integrator's manoeuvre paths in the perf table: a sine-with-dwell
//! run (FMVSS 126) stepping onto its breakpoints, the adjoint of its
//! yaw-rate ratio through two events, the ISO 7401 step metrics as events,
//! and the stiff solver against Dopri5 on the car at a crawl.

use adrift::ode::input::SineWithDwell;
use adrift::ode::{Direction, Event, Method, Options, Problem, Seed};
use adrift::{Tangent, differentiable, event, rhs};
use adrift_tests::bench::Interleaved;
use adrift_tests::models::{StepSteer, StepSteerModel};
use adrift_vehicle::manoeuvre::{Settings, metrics, step_steer};
use adrift_vehicle::single_track::{self, Vehicle};
use std::hint::black_box;

#[path = "../../examples/relaxation.rs"]
#[allow(dead_code)]
mod relaxation;

/// The car under a sine-with-dwell steer (road-wheel angle).
#[derive(Clone, Copy, Debug, Tangent)]
pub struct Dwell {
    pub car: Vehicle,
    pub steer: SineWithDwell,
}

#[differentiable]
pub fn dwell(t: f64, x: [f64; 2], p: &Dwell) -> [f64; 2] {
    single_track::rhs(x, p.steer.at(t), &p.car)
}

#[differentiable]
pub fn dwell_breaks(p: &Dwell) -> [f64; 4] {
    p.steer.breakpoints()
}
rhs!(pub DwellModel = dwell; 2, Dwell; breakpoints = dwell_breaks);

/// `ṙ`: its rising zeros are the yaw rate's minima.
#[differentiable]
pub fn yaw_acceleration(t: f64, x: [f64; 2], p: &Dwell) -> f64 {
    let f = dwell(t, x, p);
    f[1]
}
event!(pub YawMinimum = yaw_acceleration; 2, Dwell);

/// One second after the completion of steer (a time that moves with the
/// frequency and the dwell).
#[differentiable]
pub fn after_cos(t: f64, _x: [f64; 2], p: &Dwell) -> f64 {
    let b = p.steer.breakpoints();
    t - b[3] - 1.0
}
event!(pub AfterCos = after_cos; 2, Dwell);

fn fmvss() -> Dwell {
    Dwell {
        car: Vehicle {
            speed: 80.0 / 3.6,
            ..Vehicle::sedan()
        },
        steer: SineWithDwell::fmvss126(4f64.to_radians()).expect("a valid FMVSS 126 steer"),
    }
}

fn events() -> [Event<'static, 2, Dwell>; 2] {
    [
        Event::new(&YawMinimum, Direction::Rising),
        Event::terminal(&AfterCos, Direction::Rising),
    ]
}

/// The FMVSS 126 yaw-rate ratio `r(COS + 1 s) / r_peak` (the peak: the
/// first yaw-rate minimum after the steer reversal) and its gradient with
/// respect to every car and steer parameter, in one adjoint pass.
pub fn yaw_rate_ratio(p: &Dwell, opts: &Options) -> (f64, Dwell, usize) {
    let ev = events();
    let sol = Problem::new(&DwellModel, (0.0, 10.0), [0.0; 2], *p)
        .method(Method::Dopri5)
        .options(opts)
        .events(&ev)
        .solve()
        .expect("the FMVSS 126 run");
    let peak = (sol.events.iter())
        .position(|h| h.event == 0 && h.x[1] < 0.0)
        .expect("a yaw-rate peak after the reversal");
    let end = sol.stopped().expect("the run ends one second after COS");
    let (rp, r1) = (sol.events[peak].x[1], end.x[1]);
    let ratio = r1 / rp;
    let mut bar = vec![(0.0, [0.0; 2]); sol.events.len()];
    bar[peak] = (0.0, [0.0, -ratio / rp]);
    // The terminal event's state is the final state: its cotangent is `bar`.
    let g = sol
        .adjoint(Seed::final_state([0.0, 1.0 / rp]).outputs(&[]).events(&bar))
        .expect("the ratio's adjoint");
    (ratio, g.p, sol.steps())
}

/// `d r(4 s)/d rear_scale` of the 1° step steer at 0.1 m/s by `method` at
/// the table's tolerances (compare.py's stiff case).
pub fn crawl_rear(method: Method) -> f64 {
    let opts = Options {
        rtol: 1e-9,
        atol: 1e-11,
        ..Options::default()
    };
    let p = StepSteer {
        car: Vehicle {
            speed: 0.1,
            ..Vehicle::sedan()
        },
        steer: 1f64.to_radians(),
    };
    let sol = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
        .method(method)
        .options(&opts)
        .solve()
        .unwrap();
    sol.adjoint(Seed::final_state([0.0, 1.0]))
        .unwrap()
        .p
        .car
        .rear_scale
}

/// The rows and targets of this module, appended to the perf table.
/// Returns the medians of KenCarp4's and Auto's adjoint gradients at the
/// crawl, for the comparison with diffrax's and CasADi's stiff solvers.
pub fn rows(
    rounds: usize,
    table: &mut crate::Table,
    targets: &mut crate::Targets,
) -> (std::time::Duration, std::time::Duration) {
    let row = |t: &mut crate::Table, n: &str, d, r| t.row(n, d, r);
    let opts = Options {
        rtol: 1e-9,
        atol: 1e-11,
        ..Options::default()
    };
    // Sine with dwell.
    let p = fmvss();
    let (ratio, g, steps) = yaw_rate_ratio(&p, &opts);
    let s = Settings::default();
    let resp = step_steer(&Vehicle::sedan(), 1f64.to_radians(), 4.0, &s).unwrap();
    let mut rs = Interleaved::default();
    rs.add(
        "FMVSS 126 sine with dwell, 80 km/h, 4°: primal (to COS + 1 s)",
        || {
            let ev = events();
            black_box(
                Problem::new(&DwellModel, (0.0, 10.0), [0.0; 2], p)
                    .method(Method::Dopri5)
                    .options(&opts)
                    .events(&ev)
                    .solve()
                    .unwrap(),
            );
        },
    );
    rs.add(
        "… yaw-rate ratio and its adjoint, all 19 parameters",
        || {
            black_box(yaw_rate_ratio(black_box(&p), &opts));
        },
    );
    rs.add(
        "ISO 7401 step metrics as events (t90, peak, overshoot + gradients)",
        || {
            black_box(metrics(black_box(&resp), &s).unwrap());
        },
    );
    let r = rs.run(rounds);
    for (name, t) in &r {
        row(table, name, *t, Some(r[0].1));
    }
    table.text(
        "FMVSS 126 yaw-rate ratio r(COS+1)/r_peak; d/d dwell, d/d rear_scale",
        format!(
            "{ratio:.4}; {:.4e}, {:.4e}",
            g.steer.dwell, g.car.rear_scale
        ),
        format!("{steps} steps, 4 breakpoints as nodes"),
    );

    // The stiff case: the seed car at 0.1 m/s, a 1° step steer over 4 s.
    let crawl = StepSteer {
        car: Vehicle {
            speed: 0.1,
            ..Vehicle::sedan()
        },
        steer: 1f64.to_radians(),
    };
    let run = |m: Method, p: &StepSteer| {
        Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], *p)
            .method(m)
            .options(&opts)
            .solve()
            .unwrap()
    };
    let grad = |m: Method, p: &StepSteer| {
        let sol = run(m, p);
        sol.adjoint(Seed::final_state([0.0, 1.0])).unwrap().p
    };
    let (d, k) = (run(Method::Dopri5, &crawl), run(Method::KenCarp4, &crawl));
    let seed = StepSteer {
        car: Vehicle::sedan(),
        steer: 1f64.to_radians(),
    };
    let mut st = Interleaved::default();
    st.add("crawl (0.1 m/s): Dopri5 primal", || {
        black_box(run(Method::Dopri5, &crawl));
    });
    st.add("crawl (0.1 m/s): KenCarp4 primal", || {
        black_box(run(Method::KenCarp4, &crawl));
    });
    st.add("crawl (0.1 m/s): Dopri5 adjoint gradient", || {
        black_box(grad(Method::Dopri5, &crawl));
    });
    st.add("crawl (0.1 m/s): KenCarp4 adjoint gradient", || {
        black_box(grad(Method::KenCarp4, &crawl));
    });
    st.add("crawl (0.1 m/s): Auto adjoint gradient", || {
        black_box(grad(Method::Auto, &crawl));
    });
    st.add("seed (25 m/s, not stiff): Dopri5 primal", || {
        black_box(run(Method::Dopri5, &seed));
    });
    st.add("seed (25 m/s, not stiff): KenCarp4 primal", || {
        black_box(run(Method::KenCarp4, &seed));
    });
    let t = st.run(rounds);
    row(table, &t[0].0, t[0].1, None);
    row(table, &t[1].0, t[1].1, Some(t[0].1));
    row(table, &t[2].0, t[2].1, None);
    row(table, &t[3].0, t[3].1, Some(t[2].1));
    row(table, &t[4].0, t[4].1, Some(t[2].1));
    row(table, &t[5].0, t[5].1, None);
    row(table, &t[6].0, t[6].1, Some(t[5].1));
    let (ds, ks) = (run(Method::Dopri5, &seed), run(Method::KenCarp4, &seed));
    let auto = run(Method::Auto, &crawl);
    table.text(
        "crawl: Auto's pieces",
        format!("{:?}", auto.methods()),
        format!(
            "{} steps, {} of them Dopri5's; {} trial steps lost",
            auto.steps(),
            auto.switches.first().map_or(auto.steps(), |s| s.step),
            auto.stats.discarded_steps
        ),
    );
    table.text(
        "crawl: steps Dopri5 / KenCarp4 (rtol 1e-9)",
        format!("{} / {}", d.steps(), k.steps()),
        format!(
            "{:.0}× fewer; KenCarp4 {} Jacobians, {} LU, {} Newton iterations",
            d.steps() as f64 / k.steps() as f64,
            k.stats.jacobians,
            k.stats.factorizations,
            k.stats.newton_iterations
        ),
    );
    table.text(
        "seed: steps Dopri5 / KenCarp4",
        format!("{} / {}", ds.steps(), ks.steps()),
        "the explicit method's case".into(),
    );
    let crawl_adjoint = (t[3].1, t[4].1);
    let fewer = d.steps() as f64 / k.steps() as f64;
    let faster = t[0].1.as_secs_f64() / t[1].1.as_secs_f64();
    targets.check(
        format!(
            "stiff (car at 0.1 m/s): ≥ 10× fewer steps than Dopri5 ({fewer:.0}×) and less time ({faster:.1}× faster)"
        ),
        fewer >= 10.0 && faster > 1.0,
    );

    // The car with tyre relaxation (tests/examples/relaxation.rs) at 0.1 m/s.
    let relaxed = relaxation::Relaxed {
        car: Vehicle {
            speed: 0.1,
            ..Vehicle::sedan()
        },
        steer: 1f64.to_radians(),
        sigma_f: 0.5,
        sigma_r: 0.6,
    };
    let rrun = |m: Method| {
        Problem::new(&relaxation::RelaxedModel, (0.0, 4.0), [0.0; 4], relaxed)
            .method(m)
            .options(&opts)
            .solve()
            .unwrap()
    };
    let (rd, rk) = (rrun(Method::Dopri5), rrun(Method::KenCarp4));
    let mut rr = Interleaved::default();
    rr.add("relaxation car (0.1 m/s): Dopri5 primal", || {
        black_box(rrun(Method::Dopri5));
    });
    rr.add("relaxation car (0.1 m/s): KenCarp4 primal", || {
        black_box(rrun(Method::KenCarp4));
    });
    let t = rr.run(rounds);
    row(table, &t[0].0, t[0].1, None);
    row(table, &t[1].0, t[1].1, Some(t[0].1));
    let rfewer = rd.steps() as f64 / rk.steps() as f64;
    table.text(
        "relaxation car: steps Dopri5 / KenCarp4",
        format!("{} / {}", rd.steps(), rk.steps()),
        "not stiff: the lag turns the fast mode into a lightly damped ~11 rad/s oscillation".into(),
    );
    targets.check(
        format!(
            "relaxation car at 0.1 m/s: ≥ 10× fewer steps than Dopri5 ({rfewer:.1}×; it is not stiff, see the row)"
        ),
        rfewer >= 10.0,
    );
    crawl_adjoint
}
