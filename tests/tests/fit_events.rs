//! Fitting to a measured stop (`adrift::fit::Mark`): a braking test
//! recorded up to the stop, whose run ends on a terminal event. The
//! residuals of the stopping time, the stopping distance and the mean
//! deceleration (an output of the event's time) have exact derivatives by
//! the implicit function theorem at the root: forward and adjoint agree,
//! and both match central differences of whole re-runs; noiseless data
//! give the true car back.

use adrift::fit::{self, Channel, Free, Jacobian, Mark, Problem, Quantity, fit, residuals};
use adrift::ode::{self, Direction, Event, Method, Options};
use adrift::{Tangent, differentiable, event, rhs};

#[derive(Clone, Copy, Debug, Tangent)]
struct Brake {
    /// The tyre-road friction reached once the brake is on.
    mu: f64,
    /// Drag and rolling resistance: `c·v²`, per unit mass (1/m).
    drag: f64,
    /// The brake's build-up time, s.
    tau: f64,
}

const G: f64 = 9.81;
const V0: f64 = 30.0;

/// Distance and speed of a car braking from `V0` (the pressure building
/// up as `1 − e^{−t/τ}`).
#[differentiable]
fn braking(t: f64, x: [f64; 2], p: &Brake) -> [f64; 2] {
    let build = 1.0 - (-t / p.tau).exp();
    [x[1], -p.mu * G * build - p.drag * x[1] * x[1]]
}
rhs!(Braking = braking; 2, Brake);

/// Standstill.
#[differentiable]
fn stopped(_t: f64, x: [f64; 2], _p: &Brake) -> f64 {
    x[1]
}
event!(Stopped = stopped; 2, Brake);

/// The mean deceleration to the stop, `V0 / t*`: an output of the
/// event's time as well as its state.
#[differentiable]
fn mean_decel(t: f64, _x: [f64; 2], _p: &Brake) -> f64 {
    V0 / t
}

fn speed(_t: f64, x: &[f64; 2], _p: &Brake) -> (f64, [f64; 2], Brake) {
    (x[1], [0.0, 1.0], Brake::zero())
}

fn distance(_t: f64, x: &[f64; 2], _p: &Brake) -> (f64, f64, [f64; 2], Brake) {
    (x[0], 0.0, [1.0, 0.0], Brake::zero())
}

fn decel(t: f64, x: &[f64; 2], p: &Brake) -> (f64, f64, [f64; 2], Brake) {
    let (y, (bt, bx, bp)) = mean_decel_vjp(t, *x, p, 1.0);
    (y, bt, bx, bp)
}

fn truth() -> Brake {
    Brake {
        mu: 0.9,
        drag: 4e-4,
        tau: 0.25,
    }
}

fn opts() -> Options {
    Options {
        rtol: 1e-11,
        atol: 1e-12,
        ..Options::default()
    }
}

const SPAN: (f64, f64) = (0.0, 20.0);

/// The true car's speed at `times` and its stopping time and distance.
fn measure(times: &[f64]) -> (Vec<f64>, f64, f64) {
    let events = [Event::terminal(&Stopped, Direction::Falling)];
    let sol = ode::Problem::new(&Braking, SPAN, [0.0, V0], truth())
        .method(Method::Dopri5)
        .options(opts())
        .outputs(times)
        .events(&events)
        .solve()
        .unwrap();
    let stop = sol.stopped().unwrap();
    (
        sol.outputs.iter().map(|x| x[1]).collect(),
        stop.t,
        stop.x[0],
    )
}

fn problem(jacobian: Jacobian, with_speed: bool) -> Problem<'static, Braking, 2> {
    let times: Vec<f64> = (1..=12).map(|i| 0.25 * i as f64).collect();
    let (v, t_stop, s_stop) = measure(&times);
    let channels = if with_speed {
        vec![Channel {
            name: "speed".into(),
            output: &speed,
            data: v,
            weight: 10.0,
        }]
    } else {
        vec![]
    };
    let mark = |name: &str, quantity, data| Mark {
        name: name.into(),
        event: 0,
        occurrence: 0,
        quantity,
        data,
        weight: 1.0,
    };
    Problem {
        model: &Braking,
        span: SPAN,
        x0: [0.0, V0],
        times: if with_speed { times } else { vec![] },
        channels,
        events: vec![Event::terminal(&Stopped, Direction::Falling)],
        marks: vec![
            mark("stopping time", Quantity::Time, t_stop),
            mark("stopping distance", Quantity::Output(&distance), s_stop),
            mark(
                "mean deceleration",
                Quantity::Output(&decel),
                mean_decel(t_stop, [s_stop, 0.0], &truth()),
            ),
        ],
        free: ["mu", "drag", "tau"]
            .iter()
            .map(|n| Free {
                name: (*n).into(),
                bounds: None,
            })
            .collect(),
        method: Method::Dopri5,
        options: opts(),
        jacobian,
    }
}

/// Another car than the truth: every residual away from zero.
fn trial() -> Brake {
    Brake {
        mu: 0.8,
        drag: 6e-4,
        tau: 0.35,
    }
}

#[test]
fn mark_jacobians_are_those_of_whole_re_runs() {
    for with_speed in [true, false] {
        let fwd = residuals(&problem(Jacobian::Forward, with_speed), &trial()).unwrap();
        let adj = residuals(&problem(Jacobian::Adjoint, with_speed), &trial()).unwrap();
        let rows = fwd.r.len();
        assert_eq!(rows, if with_speed { 15 } else { 3 });
        assert_eq!(fwd.r, adj.r);
        let pr = problem(Jacobian::Forward, with_speed);
        for (k, name) in ["mu", "drag", "tau"].iter().enumerate() {
            let at = |s: f64| {
                let mut p = trial();
                let v = adrift::get(&p, name).unwrap();
                adrift::set(&mut p, name, v * (1.0 + s)).unwrap();
                (residuals(&pr, &p).unwrap().r, v * s)
            };
            let h = 1e-5;
            let ((up, dv), (down, _)) = (at(h), at(-h));
            for row in 0..rows {
                let fd = (up[row] - down[row]) / (2.0 * dv);
                let (f, a) = (fwd.jacobian[row][k], adj.jacobian[row][k]);
                let scale = f.abs().max(1e-3);
                assert!(
                    (f - fd).abs() < 1e-6 * scale,
                    "row {row}, {name}: forward {f} against central differences {fd}"
                );
                assert!(
                    (f - a).abs() < 1e-10 * scale,
                    "row {row}, {name}: forward {f} against adjoint {a}"
                );
            }
        }
        // The marks' rows: the stopping time falls with more friction, and
        // the mean deceleration rises.
        let n = rows - 3;
        assert!(fwd.jacobian[n][0] < 0.0 && fwd.jacobian[n + 2][0] > 0.0);
    }
}

#[test]
fn a_measured_stop_gives_the_car_back() {
    for (jacobian, with_speed) in [
        (Jacobian::Forward, true),
        (Jacobian::Adjoint, true),
        (Jacobian::Forward, false),
    ] {
        let mut pr = problem(jacobian, with_speed);
        if !with_speed {
            // Three marks fit two parameters (τ held at its true value).
            pr.free.retain(|f| f.name != "tau");
        }
        let start = Brake {
            tau: if with_speed { trial().tau } else { truth().tau },
            ..trial()
        };
        let f = fit(&pr, &start).unwrap();
        let t = truth();
        for (v, want) in f.values.iter().zip([t.mu, t.drag, t.tau]) {
            assert!(
                (v / want - 1.0).abs() < 1e-7,
                "{:?} against {t:?}",
                f.values
            );
        }
        assert_eq!(f.rms.len(), pr.channels.len() + 3);
        assert!(f.rms.iter().all(|r| *r < 1e-8), "{:?}", f.rms);
    }
}

#[test]
fn samples_after_the_stop_and_absent_crossings_are_refused() {
    // A sample after the car has stopped cannot be compared with the run.
    let mut pr = problem(Jacobian::Forward, true);
    pr.times[11] = 19.0;
    let e = residuals(&pr, &truth()).unwrap_err().to_string();
    assert!(
        e.starts_with("the run ended at t = ")
            && e.contains(", on terminal event 0, before the sample at t = 19"),
        "{e}"
    );
    // A second stop never happens: the run ends at the first.
    let mut pr = problem(Jacobian::Adjoint, false);
    pr.marks[1].occurrence = 1;
    let e = residuals(&pr, &truth()).unwrap_err().to_string();
    assert!(
        e.contains("mark `stopping distance` is crossing 1 of event 0")
            && e.contains("ended at t = ")
            && e.contains("on terminal event 0 and crossed it 1 time"),
        "{e}"
    );
    // A mark at an event the problem does not watch.
    let mut pr = problem(Jacobian::Forward, false);
    pr.marks[2].event = 1;
    let e = fit(&pr, &trial()).unwrap_err().to_string();
    assert!(
        e.contains("mark `mean deceleration` is at event 1, but the problem has 1 event"),
        "{e}"
    );
    // Nor bad data or weights.
    let mut pr = problem(Jacobian::Forward, false);
    pr.marks[0].data = f64::NAN;
    assert!(
        fit(&pr, &trial())
            .unwrap_err()
            .to_string()
            .contains("not finite")
    );
    let mut pr = problem(Jacobian::Forward, false);
    pr.marks[0].weight = 0.0;
    assert!(
        fit(&pr, &trial())
            .unwrap_err()
            .to_string()
            .contains("positive weight")
    );
}

/// Hand-written output derivatives are checked by central differences
/// before they are used: a mean deceleration whose `∂y/∂t` is left at 0
/// (the crossing moves with the parameters, so its row would be wrong in
/// both modes), or a speed channel whose `∂y/∂x` names the wrong state, is
/// refused naming the output and the partial; the true derivatives pass.
#[test]
fn wrong_hand_written_output_derivatives_are_refused() {
    fn decel_no_dt(t: f64, x: &[f64; 2], p: &Brake) -> (f64, f64, [f64; 2], Brake) {
        let (y, _, dx, dp) = decel(t, x, p);
        (y, 0.0, dx, dp)
    }
    fn speed_wrong_state(_t: f64, x: &[f64; 2], _p: &Brake) -> (f64, [f64; 2], Brake) {
        (x[1], [1.0, 0.0], Brake::zero())
    }
    assert!(residuals(&problem(Jacobian::Forward, true), &trial()).is_ok());
    let mut pr = problem(Jacobian::Forward, true);
    pr.marks[2].quantity = Quantity::Output(&decel_no_dt);
    for err in [
        residuals(&pr, &trial()).unwrap_err(),
        fit(&pr, &trial()).unwrap_err(),
    ] {
        let m = err.to_string();
        assert!(m.contains("mark `mean deceleration`'s ∂y/∂t is 0"), "{m}");
    }
    let mut pr = problem(Jacobian::Adjoint, true);
    pr.channels[0].output = &speed_wrong_state;
    let m = residuals(&pr, &trial()).unwrap_err().to_string();
    assert!(m.contains("channel `speed`'s ∂y/∂x[0] is 1"), "{m}");
}

/// The check does not refuse right derivatives its own differences cannot
/// resolve: an output with a large offset (central differences good to
/// 1e-1 there), or one whose derivative is off at a point only, as at a
/// kink (here up to t = 1, the first sample checked), is accepted.
#[test]
fn right_output_derivatives_are_not_refused() {
    fn far(_t: f64, x: &[f64; 2], _p: &Brake) -> (f64, [f64; 2], Brake) {
        (x[1] + 1e9, [0.0, 1.0], Brake::zero())
    }
    fn off_early(t: f64, x: &[f64; 2], _p: &Brake) -> (f64, [f64; 2], Brake) {
        let slope = if t <= 1.0 { 0.0 } else { 1.0 };
        (x[1], [0.0, slope], Brake::zero())
    }
    for output in [&far as fit::Output<'_, 2, Brake>, &off_early] {
        let mut pr = problem(Jacobian::Forward, true);
        pr.channels[0].output = output;
        assert!(residuals(&pr, &trial()).is_ok());
    }
}
