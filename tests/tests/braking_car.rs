//! A user's braking car trimmed at 25 m/s (`adrift_tests::braking`): a
//! parameter that moves the trim's slip (the wheel radius) excites the
//! wheel-spin modes in the tangent from t = 0, where the primal's error
//! estimate sees nothing of them. The derivatives of the stopping run are
//! checked against central differences of whole re-runs, with and without
//! the probe.

use adrift::Tangent;
use adrift::ode::{Method, Options, Problem, Seed};
use adrift_tests::braking::{BrakingCar, Car, SPAN, car, trim};

fn opts(rtol: f64, probe: bool) -> Options {
    Options {
        rtol,
        atol: rtol * 1e-2,
        probe,
        ..Options::default()
    }
}

/// d(distance at 3 s)/d radius: forward, adjoint, and central differences
/// of whole re-runs (at the same options).
fn d_distance_d_radius(o: &Options) -> (f64, f64, f64, usize) {
    d_distance_d_radius_by(Method::Dopri5, o)
}

fn d_distance_d_radius_by(method: Method, o: &Options) -> (f64, f64, f64, usize) {
    let p = car();
    let mut dp = Car::zero();
    dp.radius = 1.0;
    let (sol, tan) = Problem::new(&BrakingCar, SPAN, trim(), p)
        .method(method)
        .options(o)
        .solve_jvp(&[([0.0; 5], dp)])
        .unwrap();
    let adj = sol
        .adjoint(Seed::final_state([0.0, 1.0, 0.0, 0.0, 0.0]))
        .unwrap();
    let s = |radius: f64| {
        let q = Car { radius, ..p };
        Problem::new(&BrakingCar, SPAN, trim(), q)
            .method(method)
            .options(o)
            .solve()
            .unwrap()
            .final_state[1]
    };
    let d = 1e-5;
    let fd = (s(p.radius + d) - s(p.radius - d)) / (2.0 * d);
    (tan.final_state[0][1], adj.p.radius, fd, sol.steps())
}

#[test]
fn the_trimmed_car_gets_the_solutions_derivative() {
    // The solution's derivative, from a tight reference run's differences.
    let (_, _, reference, _) = d_distance_d_radius(&opts(1e-12, true));
    for rtol in [1e-6, 1e-8, 1e-10] {
        let (fwd, adj, fd, steps) = d_distance_d_radius(&opts(rtol, true));
        eprintln!(
            "rtol {rtol:e}: forward {fwd:.10e} adjoint {adj:.10e} re-runs {fd:.10e} reference \
             {reference:.10e} ({steps} steps)"
        );
        let rel = |v: f64| (v - reference).abs() / reference.abs();
        // Measured: 9e-10 at every rtol (the reference's own differences).
        assert!(rel(fwd) < 1e-7, "rtol {rtol}: forward {fwd} vs {reference}");
        assert!(rel(adj) < 1e-7, "rtol {rtol}: adjoint {adj} vs {reference}");
        assert!(rel(fd) < 1e-5, "rtol {rtol}: re-runs {fd} vs {reference}");
    }
}

#[test]
fn without_the_probe_the_frozen_steps_are_far_off() {
    let (_, _, reference, _) = d_distance_d_radius(&opts(1e-12, true));
    // The audit sees those steps held by Dopri5's stability limit and
    // refuses the derivative.
    let unprobed = opts(1e-10, false);
    let mut dp = Car::zero();
    dp.radius = 1.0;
    let pr = Problem::new(&BrakingCar, SPAN, trim(), car()).method(Method::Dopri5);
    let refused = pr.clone().options(&unprobed).solve_jvp(&[([0.0; 5], dp)]);
    assert!(matches!(
        refused,
        Err(adrift::Error::UnresolvedDerivative { .. })
    ));
    // Taken as it is, the frozen steps' derivative:
    let frozen = Options {
        audit: adrift::ode::Audit::Off,
        ..unprobed
    };
    let (fwd, adj, _, steps) = d_distance_d_radius(&frozen);
    eprintln!("no probe: forward {fwd:e} adjoint {adj:e} vs {reference:e} ({steps} steps)");
    // The passes agree (to the round-off the unstable steps amplify)...
    assert!((fwd - adj).abs() <= 1e-6 * fwd.abs(), "{fwd} vs {adj}");
    // ...and both are wrong (measured: −1.85e6 against 42.2).
    assert!(
        (fwd - reference).abs() > 0.1 * reference.abs(),
        "and both are wrong"
    );
}

/// KenCarp4's stages are solved to 1 % of the tolerance, and its passes
/// differentiate the stage equations at the computed stages: the
/// solution's derivative to the run's tolerance, forward ≡ adjoint to
/// round-off, and central differences of whole re-runs (whose Newton
/// iterations vary with the parameter) agree to their own noise.
#[test]
fn the_stiff_method_gets_the_solutions_derivative_too() {
    let (_, _, reference, _) = d_distance_d_radius(&opts(1e-12, true));
    for rtol in [1e-6, 1e-8, 1e-10] {
        let (fwd, adj, fd, steps) = d_distance_d_radius_by(Method::KenCarp4, &opts(rtol, true));
        eprintln!(
            "KenCarp4 rtol {rtol:e}: forward {fwd:.10e} adjoint {adj:.10e} re-runs {fd:.10e} \
             reference {reference:.10e} ({steps} steps)"
        );
        let rel = |v: f64| (v - reference).abs() / reference.abs();
        assert!((fwd - adj).abs() <= 1e-12 * fwd.abs(), "{fwd} vs {adj}");
        // Measured: 3e-9, 1.3e-9, 1.3e-9: the reference differences' own noise.
        assert!(rel(fwd) < 100.0 * rtol, "rtol {rtol}: {fwd} vs {reference}");
        assert!(rel(fd) < 1e-5, "rtol {rtol}: re-runs {fd} vs {reference}");
    }
}

/// The same car on MF 6.1 tyres from a `.tir` file, trimmed at the slip
/// where its wheels roll free: with the default options (`Method::Auto`,
/// the probe, the audit) every derivative a pass returns is the solution's,
/// against central differences of whole re-runs at rtol 1e-12.
#[test]
fn the_mf61_car_gets_the_solutions_derivative() {
    use adrift::ode::Audit;
    use adrift_tests::braking::{BrakingMf61, Mf61Car, mf61_car, mf61_trim};
    let p = mf61_car();
    let x0 = mf61_trim(&p);
    let mut dp = Mf61Car::zero();
    dp.car.radius = 1.0;
    let distance = |q: Mf61Car, o: &Options| {
        let x0 = [
            x0[0],
            0.0,
            x0[2] * p.car.radius / q.car.radius,
            x0[3] * p.car.radius / q.car.radius,
            0.0,
        ];
        Problem::new(&BrakingMf61, SPAN, x0, q)
            .options(o)
            .solve()
            .unwrap()
            .final_state[1]
    };
    // The trim's wheel speeds move with the radius (same slip), as in the
    // passes below: x0's tangent along the radius.
    let dx0 = [0.0, 0.0, -x0[2] / p.car.radius, -x0[3] / p.car.radius, 0.0];
    let tight = Options {
        audit: Audit::Off,
        ..opts(1e-12, true)
    };
    let d = 1e-6;
    let at = |r: f64| {
        let mut q = p;
        q.car.radius = r;
        distance(q, &tight)
    };
    let reference = (at(p.car.radius + d) - at(p.car.radius - d)) / (2.0 * d);
    for rtol in [1e-6, 1e-8, 1e-10] {
        let o = opts(rtol, true);
        let pr = Problem::new(&BrakingMf61, SPAN, x0, p).options(&o);
        let (run, tan) = pr.solve_jvp(&[(dx0, dp)]).unwrap();
        let g = run
            .adjoint(Seed::final_state([0.0, 1.0, 0.0, 0.0, 0.0]))
            .unwrap();
        let adj = g.p.dot(&dp) + g.x0.iter().zip(&dx0).map(|(a, b)| a * b).sum::<f64>();
        let fwd = tan.final_state[0][1];
        eprintln!(
            "MF 6.1 rtol {rtol:e}: forward {fwd:.10e} adjoint {adj:.10e} reference {reference:.10e} \
             ({} steps, {:?}, gain {:.1e})",
            run.steps(),
            run.methods(),
            run.probe_gain()
        );
        let rel = |v: f64| (v - reference).abs() / reference.abs();
        assert!(rel(fwd) < 1e-6, "rtol {rtol}: forward {fwd} vs {reference}");
        assert!(rel(adj) < 1e-6, "rtol {rtol}: adjoint {adj} vs {reference}");
    }
}
