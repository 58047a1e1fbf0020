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
    let (fwd, adj, _, steps) = d_distance_d_radius(&opts(1e-10, false));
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
