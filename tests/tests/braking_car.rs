//! A user's braking car, trimmed at 25 m/s: longitudinal speed, front and
//! rear wheel spin (wheel-spin modes near 250 1/s), magic-formula
//! longitudinal tyres, and the longitudinal load transfer as a 0.1 s lag
//! (the loads and forces would otherwise form an algebraic loop). At the
//! trim every slip is exactly zero, so the error estimate sees nothing of
//! the wheel-spin modes until the brakes come on; a parameter that moves
//! the trim's slip (the wheel radius) excites them in the tangent from
//! t = 0. The derivatives of the stopping run are checked against central
//! differences of whole re-runs, with and without the probe.

use adrift::ode::input::Step;
use adrift::ode::{Method, Options, adjoint_final, simulate, simulate_jvp};
use adrift::{Tangent, differentiable, rhs};

#[derive(Clone, Copy, Debug, Tangent)]
struct Car {
    mass: f64,
    /// Each axle's two wheels.
    axle_inertia: f64,
    radius: f64,
    /// Magic formula `Fx = μ Fz sin(C atan(B κ))`.
    b: f64,
    c: f64,
    mu: f64,
    cg_height: f64,
    /// The load transfer's time constant.
    lag: f64,
    /// Total brake torque at full demand, and the front share.
    torque: f64,
    balance: f64,
    /// The brake demand, 0 → 1.
    brake: Step,
}

const A: f64 = 1.2;
const B: f64 = 1.5;
const G: f64 = 9.81;

/// States: speed u, distance s, front and rear wheel speeds, load transfer.
#[differentiable]
fn braking(t: f64, x: [f64; 5], p: &Car) -> [f64; 5] {
    let l = A + B;
    let u = x[0];
    let fz_f = p.mass * G * B / l + x[4];
    let fz_r = p.mass * G * A / l - x[4];
    let slip_f = (x[2] * p.radius - u) / u;
    let slip_r = (x[3] * p.radius - u) / u;
    let fx_f = p.mu * fz_f * (p.c * (p.b * slip_f).atan()).sin();
    let fx_r = p.mu * fz_r * (p.c * (p.b * slip_r).atan()).sin();
    let demand = p.brake.at(t) * p.torque;
    let transfer = -(fx_f + fx_r) * p.cg_height / l;
    [
        (fx_f + fx_r) / p.mass,
        u,
        (-fx_f * p.radius - demand * p.balance) / p.axle_inertia,
        (-fx_r * p.radius - demand * (1.0 - p.balance)) / p.axle_inertia,
        (transfer - x[4]) / p.lag,
    ]
}
#[differentiable]
fn braking_breaks(p: &Car) -> [f64; 2] {
    p.brake.breakpoints()
}
rhs!(BrakingCar = braking; 5, Car; breakpoints = braking_breaks);

fn car() -> Car {
    Car {
        mass: 1500.0,
        axle_inertia: 2.4,
        radius: 0.31,
        b: 12.0,
        c: 1.65,
        mu: 1.0,
        cg_height: 0.55,
        lag: 0.1,
        torque: 2000.0,
        balance: 0.65,
        brake: Step::new(0.5, 0.3, 1.0).unwrap(),
    }
}

/// The trim at 25 m/s with the nominal radius: rolling, no slip, no transfer.
fn trim() -> [f64; 5] {
    let w = 25.0 / 0.31;
    [25.0, 0.0, w, w, 0.0]
}

const SPAN: (f64, f64) = (0.0, 3.0);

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
    let p = car();
    let mut dp = Car::zero();
    dp.radius = 1.0;
    let (sol, tan) = simulate_jvp(
        &BrakingCar,
        SPAN,
        trim(),
        &p,
        &[([0.0; 5], dp)],
        Method::Dopri5,
        o,
        &[],
    )
    .unwrap();
    let adj = adjoint_final(&BrakingCar, &sol, &p, [0.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
    let s = |radius: f64| {
        let q = Car { radius, ..p };
        simulate(&BrakingCar, SPAN, trim(), &q, Method::Dopri5, o, &[])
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
