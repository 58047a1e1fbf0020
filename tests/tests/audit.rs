//! The derivative audit (`Options::audit`): where a run's frozen-step
//! derivative is not the solution's to its tolerance, the pass says so
//! (`Error::UnresolvedDerivative`) instead of returning it; where it is,
//! the pass returns the same value as without the audit. Every derivative
//! a pass returns here is checked against central differences of whole
//! re-runs at rtol 1e-12.

use adrift::Tangent;
use adrift::ode::{
    AUDIT_GAIN, AUDIT_RTOLS, AUTO_STREAK, Audit, FLOOR_TIMES, Method, Options, Problem, RhsJvp,
    RhsVjp, Seed,
};
use adrift::{Error, differentiable, rhs};
use adrift_tests::bari::Vdp;
use adrift_tests::braking::{BrakingCar, Car, SPAN, car, trim};
use adrift_tests::models::{StepSteer, StepSteerModel};
use adrift_vehicle::single_track::Vehicle;

fn opts(rtol: f64, audit: Audit) -> Options {
    Options {
        rtol,
        atol: rtol * 1e-3,
        audit,
        ..Options::default()
    }
}

/// One problem: `x[comp](t1)` and a direction `dp` of the parameters.
struct Case<'m, M: RhsJvp<N>, const N: usize> {
    model: &'m M,
    span: (f64, f64),
    x0: [f64; N],
    p: M::P,
    dp: M::P,
    comp: usize,
}

impl<M, const N: usize> Case<'_, M, N>
where
    M: RhsJvp<N> + RhsVjp<N>,
    M::P: Copy,
{
    fn problem(&self, method: Method, o: &Options) -> Problem<'_, M, N> {
        Problem::new(self.model, self.span, self.x0, self.p)
            .method(method)
            .options(o)
    }

    /// The solution's derivative: central differences of whole re-runs at
    /// rtol 1e-12.
    fn truth(&self) -> f64 {
        let (flat, dflat) = (adrift::flatten(&self.p), adrift::flatten(&self.dp));
        let eps = 1e-5;
        let at = |s: f64| {
            let q: Vec<f64> = (flat.iter().zip(&dflat))
                .map(|(a, b)| a + s * eps * b)
                .collect();
            let q = adrift::unflatten::<M::P>(&q).unwrap();
            let o = opts(1e-12, Audit::Off);
            self.problem(Method::Auto, &o)
                .with_params(q)
                .solve()
                .unwrap()
                .final_state[self.comp]
        };
        (at(1.0) - at(-1.0)) / (2.0 * eps)
    }

    /// The forward and the reverse pass's derivative.
    fn passes(&self, method: Method, o: &Options) -> [Result<f64, Error>; 2] {
        let pr = self.problem(method, o);
        let fwd = (pr.solve_jvp(&[([0.0; N], self.dp)])).map(|(_, t)| t.final_state[0][self.comp]);
        let mut bar = [0.0; N];
        bar[self.comp] = 1.0;
        let adj = (pr.solve())
            .and_then(|run| run.adjoint(Seed::final_state(bar)))
            .map(|g| g.p.dot(&self.dp));
        [fwd, adj]
    }
}

fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

fn van_der_pol() -> Case<'static, Vdp, 2> {
    // μ = 1000 over 900 time units: through one jump.
    Case {
        model: &Vdp,
        span: (0.0, 900.0),
        x0: [2.0, 0.0],
        p: 1000.0,
        dp: 1.0,
        comp: 0,
    }
}

#[derive(Clone, Copy, Debug, Tangent)]
pub struct Ringing {
    omega: f64,
    zeta: f64,
    rest: f64,
}

/// A lightly damped oscillator (ζ = 0.001) about `rest`.
#[differentiable]
fn ringing(_t: f64, x: [f64; 2], q: &Ringing) -> [f64; 2] {
    [
        x[1],
        -q.omega * q.omega * (x[0] - q.rest) - 2.0 * q.zeta * q.omega * x[1],
    ]
}
rhs!(RingingModel = ringing; 2, Ringing);

/// The oscillator at rest, and the derivative along its rest position:
/// the state excites nothing, the tangent rings for the whole span.
fn at_rest() -> Case<'static, RingingModel, 2> {
    let mut dp = Ringing::zero();
    dp.rest = 1.0;
    Case {
        model: &RingingModel,
        span: (0.0, 5.0),
        x0: [1.0, 0.0],
        p: Ringing {
            omega: 30.0,
            zeta: 0.001,
            rest: 1.0,
        },
        dp,
        comp: 0,
    }
}

#[test]
fn a_tangent_through_a_relaxation_oscillation_is_refused_not_returned() {
    let case = van_der_pol();
    let truth = case.truth();
    for rtol in [1e-4, 1e-6] {
        // Without the audit both passes agree with each other, and are wrong.
        let [fwd, adj] = case.passes(Method::Auto, &opts(rtol, Audit::Off));
        let (fwd, adj) = (fwd.unwrap(), adj.unwrap());
        assert!(relative(fwd, adj) < 1e-6, "{fwd} vs {adj}");
        assert!(
            relative(fwd, truth) > 0.1,
            "rtol {rtol:e}: {fwd} vs {truth}"
        );
        for pass in case.passes(Method::Auto, &opts(rtol, Audit::Auto)) {
            let err = pass.unwrap_err();
            let Error::UnresolvedDerivative {
                gain,
                moved,
                allowed,
                ..
            } = err
            else {
                panic!("{err}")
            };
            assert!(gain > 10.0 * AUDIT_GAIN && moved > 10.0 * allowed, "{err}");
            let msg = err.to_string();
            assert!(
                msg.contains("relaxation oscillation") && msg.contains("Audit::Within"),
                "{msg}"
            );
        }
    }
}

#[test]
fn within_takes_a_derivative_to_the_accuracy_asked() {
    let case = van_der_pol();
    let truth = case.truth();
    let [fwd, adj] = case.passes(Method::Auto, &opts(1e-8, Audit::Within(1e-4)));
    for d in [fwd.unwrap(), adj.unwrap()] {
        assert!(relative(d, truth) < 1e-4, "{d} vs {truth}");
    }
    // Asked for more than the run's steps give, it says so.
    let [fwd, _] = case.passes(Method::Auto, &opts(1e-8, Audit::Within(1e-7)));
    assert!(matches!(fwd, Err(Error::UnresolvedDerivative { .. })));
    // Any move at all, at the audit's cost, is Audit::Off: refused as such.
    for tol in [f64::INFINITY, f64::NAN, -1.0] {
        let e = opts(1e-8, Audit::Within(tol)).validate().unwrap_err();
        assert!(e.to_string().contains("Audit::Off takes no audit"), "{e}");
    }
}

#[test]
fn kencarp4_over_an_oscillation_at_rest_is_refused_and_auto_gets_it() {
    let case = at_rest();
    let truth = case.truth();
    for rtol in [1e-4, 1e-6, 1e-8] {
        // KenCarp4's derivative, unaudited: 2400× rtol off at 1e-6.
        let [off, _] = case.passes(Method::KenCarp4, &opts(rtol, Audit::Off));
        assert!(relative(off.unwrap(), truth) > 1000.0 * rtol);
        for pass in case.passes(Method::KenCarp4, &opts(rtol, Audit::Auto)) {
            let err = pass.unwrap_err();
            assert!(
                matches!(err, Error::UnresolvedDerivative { stiff: true, .. }),
                "{err}"
            );
            assert!(err.to_string().contains("Method::Dopri5"), "{err}");
        }
        // Auto takes Dopri5 here (nothing is stiff): its derivative is the
        // solution's to the tolerance, or (at rtol 1e-4, where its steps
        // reach the stability limit and the audit runs) refused.
        for pass in case.passes(Method::Auto, &opts(rtol, Audit::Auto)) {
            match pass {
                Ok(d) => assert!(
                    relative(d, truth) < 100.0 * rtol,
                    "rtol {rtol:e}: {d} vs {truth}"
                ),
                Err(e) => {
                    eprintln!("rtol {rtol:e}: {e}");
                    let refused = matches!(e, Error::UnresolvedDerivative { .. });
                    assert!(rtol > 1e-5 && refused, "{e}")
                }
            }
        }
    }
}

#[test]
fn every_derivative_pass_audits() {
    let case = at_rest();
    let o = opts(1e-6, Audit::Always);
    let pr = case.problem(Method::KenCarp4, &o);
    let unresolved = |r: Result<(), Error>| matches!(r, Err(Error::UnresolvedDerivative { .. }));
    assert!(unresolved(pr.solve_jvp(&[([0.0; 2], case.dp)]).map(drop)));
    assert!(unresolved(pr.sensitivities().map(drop)));
    assert!(unresolved(pr.solve_adjoint([1.0, 0.0]).map(drop)));
    let run = pr.solve().unwrap();
    assert!(unresolved(
        run.adjoint(Seed::final_state([1.0, 0.0])).map(drop)
    ));
    // The run itself is kept: only its derivatives are refused.
    assert!(relative(run.final_state[0], 1.0) < 1e-12);
    // The fixed-step methods differentiate the steps the user chose.
    let rk4 = Options { step: 1e-3, ..o };
    assert!(
        case.problem(Method::Rk4, &rk4)
            .solve_jvp(&[([0.0; 2], case.dp)])
            .is_ok()
    );
}

#[test]
fn an_audited_pass_returns_what_the_unaudited_one_does() {
    // The trimmed braking car: its derivatives are right, and an audited
    // pass returns them as they are.
    let mut dp = Car::zero();
    dp.radius = 1.0;
    let case = Case {
        model: &BrakingCar,
        span: SPAN,
        x0: trim(),
        p: car(),
        dp,
        comp: 1,
    };
    let truth = case.truth();
    for rtol in [1e-4, 1e-6, 1e-8] {
        let audited = case.passes(Method::Auto, &opts(rtol, Audit::Always));
        let plain = case.passes(Method::Auto, &opts(rtol, Audit::Off));
        for (a, b) in audited.into_iter().zip(plain) {
            let (a, b) = (a.unwrap(), b.unwrap());
            assert_eq!(a.to_bits(), b.to_bits());
            assert!(relative(a, truth) < 1e-7, "rtol {rtol:e}: {a} vs {truth}");
        }
    }
    // Under Auto it is audited where KenCarp4 took steps.
    let run = case
        .problem(Method::Auto, &opts(1e-8, Audit::Auto))
        .solve()
        .unwrap();
    assert!(
        run.methods().contains(&Method::KenCarp4),
        "{:?}",
        run.methods()
    );
    assert!(run.probe_gain() < AUDIT_GAIN, "{}", run.probe_gain());
}

#[test]
fn the_seed_problem_pays_no_audit() {
    // A car's step steer from straight running: its tangents grow until
    // the end (gain 1), and Dopri5 takes every step.
    let mut dp = StepSteer::zero();
    dp.car.rear_scale = 1.0;
    let case = Case {
        model: &StepSteerModel,
        span: (0.0, 4.0),
        x0: [0.0; 2],
        p: StepSteer {
            car: Vehicle::sedan(),
            steer: 1.0_f64.to_radians(),
        },
        dp,
        comp: 1,
    };
    let truth = case.truth();
    for rtol in [1e-4, 1e-6, 1e-9] {
        let run = case
            .problem(Method::Auto, &opts(rtol, Audit::Auto))
            .solve()
            .unwrap();
        assert!(run.probe_gain() < 2.0, "{}", run.probe_gain());
        assert_eq!(run.methods(), [Method::Dopri5]);
        for pass in case.passes(Method::Auto, &opts(rtol, Audit::Auto)) {
            let d = pass.unwrap();
            assert!(
                relative(d, truth) < 100.0 * rtol,
                "rtol {rtol:e}: {d} vs {truth}"
            );
        }
    }
}

#[derive(Clone, Copy, Debug, Tangent)]
pub struct QuarterCar {
    body: f64,
    wheel: f64,
    spring: f64,
    damper: f64,
    tyre: f64,
    road: f64,
}

/// A quarter car at rest on a flat road, its tyre stiff and undamped: the
/// wheel hop (707 rad/s) is lightly damped through the suspension alone.
#[differentiable]
fn quarter_car(_t: f64, x: [f64; 4], p: &QuarterCar) -> [f64; 4] {
    let fs = p.spring * (x[2] - x[0]) + p.damper * (x[3] - x[1]);
    let ft = p.tyre * (p.road - x[2]);
    [x[1], fs / p.body, x[3], (ft - fs) / p.wheel]
}
rhs!(QuarterCarModel = quarter_car; 4, QuarterCar);

fn on_a_flat_road() -> Case<'static, QuarterCarModel, 4> {
    let mut dp = QuarterCar::zero();
    dp.road = 1.0;
    Case {
        model: &QuarterCarModel,
        span: (0.0, 1.0),
        x0: [0.0; 4],
        p: QuarterCar {
            body: 300.0,
            wheel: 40.0,
            spring: 2e4,
            damper: 1500.0,
            tyre: 2e7,
            road: 0.0,
        },
        dp,
        comp: 3,
    }
}

#[test]
fn an_undamped_wheel_hop_at_rest_is_refused_and_tangent_control_resolves_it() {
    // Dopri5 takes steps at the wheel hop's stability limit (h·ω ≈ 3), two
    // a period: the state at rest needs nothing more, the road's tangent
    // rings at 707 rad/s unresolved. Measured: 23× this component off at
    // rtol 1e-6 and 6 % at 1e-9, by both passes.
    let case = on_a_flat_road();
    let truth = case.truth();
    for rtol in [1e-6, 1e-9] {
        for method in [Method::Auto, Method::Dopri5] {
            let [off, _] = case.passes(method, &opts(rtol, Audit::Off));
            assert!(relative(off.unwrap(), truth) > 0.01);
            let run = case
                .problem(method, &opts(rtol, Audit::Auto))
                .solve()
                .unwrap();
            assert!(run.stats.stiff_steps >= AUTO_STREAK, "{:?}", run.stats);
            let [fwd, adj] = case.passes(method, &opts(rtol, Audit::Auto));
            let (fwd, adj) = (fwd.unwrap_err().to_string(), adj.unwrap_err().to_string());
            assert!(
                fwd.contains("set Options::tangent_error_control = true"),
                "{fwd}"
            );
            assert!(adj.contains("take the forward pass (solve_jvp)"), "{adj}");
            // The fix the message gives: the tangents in the step control.
            let held = Options {
                tangent_error_control: true,
                ..opts(rtol, Audit::Auto)
            };
            let [fwd, _] = case.passes(method, &held);
            let fwd = fwd.unwrap();
            assert!(
                relative(fwd, truth) < 1e-3,
                "rtol {rtol:e}: {fwd} vs {truth}"
            );
        }
    }
}

#[derive(Clone, Copy, Debug, Tangent)]
pub struct Mount {
    stiffness: f64,
    damping: f64,
    mass: f64,
    preload: f64,
}

/// An engine mount (ω = 100 rad/s, ζ = 0.001) at rest under its preload,
/// beside a state of another size and unit that does not move (a force of
/// 20 N against a deflection of 1 mm).
#[differentiable]
fn mount(_t: f64, x: [f64; 3], p: &Mount) -> [f64; 3] {
    [
        x[1],
        (p.preload - p.stiffness * x[0] - p.damping * x[1]) / p.mass,
        0.0 * x[2],
    ]
}
rhs!(MountModel = mount; 3, Mount);

#[test]
fn a_small_state_beside_a_large_one_is_held_to_its_own_size() {
    // d x₀(3)/d x₀(0) = e^{−ζωt} cos(ω_d t) + …: the gradient the
    // reverse pass gives, held to the deflection's own tolerance and not
    // to the preload's (against the largest state it passed 2600·rtol off).
    let p = Mount {
        stiffness: 2e5,
        damping: 4.0,
        mass: 20.0,
        preload: 180.0,
    };
    let x0 = [p.preload / p.stiffness, 0.0, 20.0];
    let (zeta, omega) = (0.001_f64, 100.0_f64);
    let wd = omega * (1.0 - zeta * zeta).sqrt();
    let t = 3.0;
    let exact = (-zeta * omega * t).exp() * ((wd * t).cos() + zeta * omega / wd * (wd * t).sin());
    for rtol in [1e-4, 1e-6, 1e-8] {
        for method in [Method::Auto, Method::Dopri5, Method::KenCarp4] {
            let o = Options {
                rtol,
                atol: rtol * 1e-6,
                ..Options::default()
            };
            let pr = Problem::new(&MountModel, (0.0, t), x0, p)
                .method(method)
                .options(&o);
            let got = pr
                .solve()
                .and_then(|run| run.adjoint(Seed::final_state([1.0, 0.0, 0.0])));
            match got {
                Ok(g) => {
                    let largest = g.x0.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
                    let off = (g.x0[0] - exact).abs() / largest;
                    assert!(
                        off < 300.0 * rtol,
                        "{method:?} rtol {rtol:e}: {} vs {exact} ({off:.1e})",
                        g.x0[0]
                    );
                }
                Err(e) => assert!(matches!(e, Error::UnresolvedDerivative { .. }), "{e}"),
            }
        }
    }
}

/// A quarter car over a cosine bump (its ends not declared as
/// breakpoints), from rest, with a stiff tyre (2e6 N/m under a 40 kg
/// wheel: 224 rad/s).
#[derive(Clone, Copy, Debug, Tangent)]
struct Bumped {
    ms: f64,
    mu: f64,
    ks: f64,
    cs: f64,
    kt: f64,
    h: f64,
    t0: f64,
    len: f64,
}

#[differentiable]
fn bump(t: f64, p: &Bumped) -> f64 {
    if t < p.t0 || t > p.t0 + p.len {
        0.0
    } else {
        0.5 * p.h * (1.0 - (2.0 * std::f64::consts::PI * (t - p.t0) / p.len).cos())
    }
}

#[differentiable]
fn bumped(t: f64, x: [f64; 4], p: &Bumped) -> [f64; 4] {
    let fs = p.ks * (x[2] - x[0]) + p.cs * (x[3] - x[1]);
    let ft = p.kt * (bump(t, p) - x[2]);
    [x[1], fs / p.ms, x[3], (ft - fs) / p.mu]
}
rhs!(BumpedModel = bumped; 4, Bumped);

/// Each derivative is held to its own size: against the largest of a
/// pass's results (the body's d/d t0, 0.149), the wheel speed's d/d t0
/// came back 0.16 % off at rtol 1e-6 (5× the promise) from `solve_jvp`
/// and `sensitivities`, and its d/d mu 150× off, while the adjoint of the
/// wheel speed alone was refused.
#[test]
fn a_small_derivative_beside_a_large_one_is_held_to_its_own_size() {
    let p = Bumped {
        ms: 400.0,
        mu: 40.0,
        ks: 2e4,
        cs: 1500.0,
        kt: 2e6,
        h: 0.05,
        t0: 0.5,
        len: 0.3,
    };
    let rtol = 1e-6;
    let o = Options::default();
    assert_eq!(o.rtol, rtol);
    let unit = |name: &str| adrift::unit::<Bumped>(name).unwrap();
    for name in ["t0", "mu"] {
        let case = Case {
            model: &BumpedModel,
            span: (0.0, 2.0),
            x0: [0.0; 4],
            p,
            dp: unit(name),
            comp: 3,
        };
        let truth = case.truth();
        let check = |what: &str, got: Result<f64, Error>| match got {
            Ok(v) => assert!(
                relative(v, truth) < 300.0 * rtol,
                "{what} d vu/d {name}: {v:e} vs {truth:e}"
            ),
            Err(e) => assert!(matches!(e, Error::UnresolvedDerivative { .. }), "{e}"),
        };
        let [fwd, adj] = case.passes(Method::Auto, &o);
        check("solve_jvp", fwd);
        check("adjoint", adj);
        let j = adrift::names::<Bumped>("")
            .iter()
            .position(|n| n == name)
            .unwrap();
        let pr = case.problem(Method::Auto, &o);
        check(
            "sensitivities",
            pr.sensitivities().map(|(_, _, dp)| dp[(3, j)]),
        );
        // Every direction at once, as a user asks for a Jacobian.
        let all: Vec<([f64; 4], Bumped)> = adrift::names::<Bumped>("")
            .iter()
            .map(|n| ([0.0; 4], unit(n)))
            .collect();
        check(
            "solve_jvp (all)",
            pr.solve_jvp(&all).map(|(_, t)| t.final_state[j][3]),
        );
    }
}

#[differentiable]
fn bump_ends(p: &Bumped) -> [f64; 2] {
    [p.t0, p.t0 + p.len]
}
rhs!(DeclaredModel = bumped; 4, Bumped; breakpoints = bump_ends);

/// The contract of an audited derivative `got` of true value `truth`: its
/// own size to `AUDIT_RTOLS · max(rtol, 1e-8)` (allowing the audit's
/// estimate 3× under), beyond ten times the state's tolerance `tol` for a
/// change of the input by its own `size`.
fn holds(got: f64, truth: f64, rtol: f64, tol: f64, size: f64) -> bool {
    (got - truth).abs()
        <= 3.0 * AUDIT_RTOLS * rtol.max(1e-8) * truth.abs() + FLOOR_TIMES * tol / size
}

/// Central differences of whole re-runs at rtol 1e-12, Richardson-
/// extrapolated from steps of 1e-3 and 5e-4 of the parameter's size (a
/// smaller step leaves the re-runs' own error at 1e-4 of this derivative).
fn extrapolated<const N: usize, M: RhsJvp<N> + RhsVjp<N>>(case: &Case<'_, M, N>, size: f64) -> f64
where
    M::P: Copy,
{
    let (flat, dflat) = (adrift::flatten(&case.p), adrift::flatten(&case.dp));
    let at = |s: f64| {
        let q: Vec<f64> = (flat.iter().zip(&dflat)).map(|(a, b)| a + s * b).collect();
        let q = adrift::unflatten::<M::P>(&q).unwrap();
        let o = opts(1e-12, Audit::Off);
        let run = case
            .problem(Method::Dopri5, &o)
            .with_params(q)
            .solve()
            .unwrap();
        run.final_state[case.comp]
    };
    let cd = |h: f64| (at(h) - at(-h)) / (2.0 * h);
    let h = 1e-3 * size;
    (4.0 * cd(h / 2.0) - cd(h)) / 3.0
}

/// The quarter car over its bump: 50 mm for 0.1 s from 0.2 s, from rest.
fn bumped_car() -> Bumped {
    Bumped {
        ms: 400.0,
        mu: 40.0,
        ks: 2e4,
        cs: 1500.0,
        kt: 2e5,
        h: 0.05,
        t0: 0.2,
        len: 0.1,
    }
}

/// A quarter car over a declared bump (its ends breakpoints), from rest:
/// the wheel's tangent in its own mass peaks at 7e-2 over the bump and
/// ends at 1.7e-6, and the steps, which resolve the state and the probe,
/// leave its final value rtol of the peak off — 3340·rtol at rtol 1e-8, by
/// both passes, with the probe's gain 1.1 and no step held by stability.
/// Each pass's own gain (the tangent's peak, the adjoint's weighed parts)
/// now sets the audit off.
#[test]
fn a_derivative_that_cancels_over_a_transient_audits_itself() {
    let p = bumped_car();
    let unit = |name: &str| adrift::unit::<Bumped>(name).unwrap();
    for (name, size) in [("mu", p.mu), ("t0", p.t0)] {
        for comp in [2, 3] {
            let case = Case {
                model: &DeclaredModel,
                span: (0.0, 1.0),
                x0: [0.0; 4],
                p,
                dp: unit(name),
                comp,
            };
            let truth = extrapolated(&case, size);
            for rtol in [1e-6, 1e-8, 1e-10] {
                let o = opts(rtol, Audit::Auto);
                let run = case.problem(Method::Auto, &o).solve().unwrap();
                assert!(run.probe_gain() < 2.0 && run.methods() == [Method::Dopri5]);
                let tol = o.atol + rtol * run.final_state[comp].abs();
                for (pass, got) in ["solve_jvp", "adjoint"]
                    .iter()
                    .zip(case.passes(Method::Auto, &o))
                {
                    match got {
                        Ok(v) => assert!(
                            holds(v, truth, rtol, tol, size),
                            "{pass} rtol {rtol:e} d x{comp}/d {name}: {v:e} vs {truth:e}"
                        ),
                        Err(e) => assert!(matches!(e, Error::UnresolvedDerivative { .. }), "{e}"),
                    }
                }
            }
        }
    }
    // The case that came back wrong: refused by both passes now, 3000·rtol
    // off without the audit.
    let case = Case {
        model: &DeclaredModel,
        span: (0.0, 1.0),
        x0: [0.0; 4],
        p,
        dp: unit("mu"),
        comp: 3,
    };
    let truth = extrapolated(&case, p.mu);
    for pass in case.passes(Method::Auto, &opts(1e-8, Audit::Off)) {
        let v = pass.unwrap();
        assert!(relative(v, truth) > 1000.0 * 1e-8, "{v:e} vs {truth:e}");
    }
    for pass in case.passes(Method::Auto, &opts(1e-8, Audit::Auto)) {
        let err = pass.unwrap_err();
        let Error::UnresolvedDerivative { gain, .. } = err else {
            panic!("{err}")
        };
        assert!(gain > AUDIT_GAIN, "{err}");
    }
}

/// `Seed::wanted`: the entries a caller keeps are audited, the others are
/// not. On the quarter car over a bump at rtol 1e-8 the wheel velocity's
/// gradient is refused for its derivative in the wheel's mass; a caller
/// that keeps the mass's entry is refused as well, and one that keeps only
/// the body's mass gets the pass's own value, bit for bit.
#[test]
fn a_seed_audits_the_entries_it_wants() {
    let p = bumped_car();
    let index = |name: &str| {
        adrift::names::<Bumped>("")
            .iter()
            .position(|n| n == name)
            .unwrap()
    };
    let pr = Problem::new(&DeclaredModel, (0.0, 1.0), [0.0; 4], p).options(opts(1e-8, Audit::Auto));
    let run = pr.solve().unwrap();
    let bar = [0.0, 0.0, 0.0, 1.0];
    let refused = |r: Result<_, Error>| matches!(r, Err(Error::UnresolvedDerivative { .. }));
    assert!(refused(run.adjoint(Seed::final_state(bar))));
    let mu = [index("mu")];
    assert!(refused(run.adjoint(Seed::final_state(bar).wanted(&mu))));
    let ms = [index("ms")];
    let kept = run.adjoint(Seed::final_state(bar).wanted(&ms)).unwrap();
    let off = pr.options(opts(1e-8, Audit::Off)).solve().unwrap();
    let plain = off.adjoint(Seed::final_state(bar)).unwrap();
    assert_eq!(kept.p.ms.to_bits(), plain.p.ms.to_bits());
    // The body mass's derivative is the solution's.
    let case = Case {
        model: &DeclaredModel,
        span: (0.0, 1.0),
        x0: [0.0; 4],
        p,
        dp: adrift::unit::<Bumped>("ms").unwrap(),
        comp: 3,
    };
    let truth = extrapolated(&case, p.ms);
    let tol = 1e-11 + 1e-8 * run.final_state[3].abs();
    assert!(
        holds(kept.p.ms, truth, 1e-8, tol, p.ms),
        "{} vs {truth}",
        kept.p.ms
    );
}
