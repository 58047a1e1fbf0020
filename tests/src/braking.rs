//! A user's braking car, trimmed at 25 m/s: longitudinal speed, front and
//! rear wheel spin (wheel-spin modes near 250 1/s), magic-formula
//! longitudinal tyres, and the longitudinal load transfer as a 0.1 s lag
//! (the loads and forces would otherwise form an algebraic loop), braked by
//! a torque ramp with a front/rear balance. At the trim every slip is
//! exactly zero, so the error estimate sees nothing of the wheel-spin modes
//! until the brakes come on: the stiff, trimmed case of a real car, written
//! as a user writes it (a `#[differentiable]` function and `rhs!`), shared
//! by the tests and the perf bench.

use adrift::ode::input::Step;
use adrift::{Tangent, differentiable, rhs};
use adrift_vehicle::mf61::{self, Mf61, Point};
use adrift_vehicle::tir;

#[derive(Clone, Copy, Debug, Tangent)]
pub struct Car {
    pub mass: f64,
    /// Each axle's two wheels.
    pub axle_inertia: f64,
    pub radius: f64,
    /// Magic formula `Fx = μ Fz sin(C atan(B κ))`.
    pub b: f64,
    pub c: f64,
    pub mu: f64,
    pub cg_height: f64,
    /// The load transfer's time constant.
    pub lag: f64,
    /// Total brake torque at full demand, and the front share.
    pub torque: f64,
    pub balance: f64,
    /// The brake demand, 0 → 1.
    pub brake: Step,
}

const A: f64 = 1.2;
const B: f64 = 1.5;
const G: f64 = 9.81;

/// States: speed u, distance s, front and rear wheel speeds, load transfer.
#[differentiable]
pub fn braking(t: f64, x: [f64; 5], p: &Car) -> [f64; 5] {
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
pub fn braking_breaks(p: &Car) -> [f64; 2] {
    p.brake.breakpoints()
}
rhs!(pub BrakingCar = braking; 5, Car; breakpoints = braking_breaks);

/// The car: a 1500 kg saloon, 2000 N m of brake torque ramped on from
/// 0.5 s over 0.3 s, 65 % on the front axle.
pub fn car() -> Car {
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
pub fn trim() -> [f64; 5] {
    let w = 25.0 / 0.31;
    [25.0, 0.0, w, w, 0.0]
}

/// The run: 3 s, the car still well above walking pace at its end.
pub const SPAN: (f64, f64) = (0.0, 3.0);

/// The same car on MF 6.1 tyres from a `.tir` file (each axle's two wheels
/// alike, no camber, at the file's nominal pressure): the combined-slip
/// longitudinal force where the simple magic formula stood.
#[derive(Clone, Copy, Debug, Tangent)]
pub struct Mf61Car {
    pub car: Car,
    pub tyre: Mf61,
}

/// [`braking`] with each axle's force from [`mf61::forces`].
#[differentiable]
pub fn braking_mf61(t: f64, x: [f64; 5], p: &Mf61Car) -> [f64; 5] {
    let c = &p.car;
    let l = A + B;
    let u = x[0];
    let fz_f = c.mass * G * B / l + x[4];
    let fz_r = c.mass * G * A / l - x[4];
    let slip_f = (x[2] * c.radius - u) / u;
    let slip_r = (x[3] * c.radius - u) / u;
    let front = Point {
        fz: 0.5 * fz_f,
        kappa: slip_f,
        alpha: 0.0,
        gamma: 0.0,
        vx: u,
        p: p.tyre.nompres,
    };
    let rear = Point {
        fz: 0.5 * fz_r,
        kappa: slip_r,
        alpha: 0.0,
        gamma: 0.0,
        vx: u,
        p: p.tyre.nompres,
    };
    let fx_f = 2.0 * mf61::forces(&p.tyre, &front).fx;
    let fx_r = 2.0 * mf61::forces(&p.tyre, &rear).fx;
    let demand = c.brake.at(t) * c.torque;
    let transfer = -(fx_f + fx_r) * c.cg_height / l;
    [
        (fx_f + fx_r) / c.mass,
        u,
        (-fx_f * c.radius - demand * c.balance) / c.axle_inertia,
        (-fx_r * c.radius - demand * (1.0 - c.balance)) / c.axle_inertia,
        (transfer - x[4]) / c.lag,
    ]
}
#[differentiable]
pub fn braking_mf61_breaks(p: &Mf61Car) -> [f64; 2] {
    p.car.brake.breakpoints()
}
rhs!(pub BrakingMf61 = braking_mf61; 5, Mf61Car; breakpoints = braking_mf61_breaks);

/// The MF 6.1 car on the public example file's tyre (fixture of
/// `adrift-vehicle`, from the TNO MF-Tyre 6.1 documentation).
pub fn mf61_car() -> Mf61Car {
    let text = include_str!("../../vehicle/tests/fixtures/mf61/MagicFormula61_Parameters.tir");
    let tyre = tir::parse(text, "MagicFormula61_Parameters.tir")
        .expect("the example file reads")
        .mf61;
    Mf61Car { car: car(), tyre }
}

/// The MF 6.1 car's trim at 25 m/s: each axle's wheels at the slip where
/// its free-rolling force is zero (MF 6.1's offsets put it off κ = 0), no
/// transfer.
pub fn mf61_trim(p: &Mf61Car) -> [f64; 5] {
    let l = A + B;
    let (u, c) = (25.0, &p.car);
    let rolling = |fz: f64| {
        let fx = |kappa: f64| {
            let q = Point {
                fz,
                kappa,
                alpha: 0.0,
                gamma: 0.0,
                vx: u,
                p: p.tyre.nompres,
            };
            mf61::forces(&p.tyre, &q).fx
        };
        // Bisection: the force rises through zero near κ = 0.
        let (mut lo, mut hi) = (-0.02, 0.02);
        for _ in 0..80 {
            let mid = 0.5 * (lo + hi);
            if fx(mid) > 0.0 { hi = mid } else { lo = mid }
        }
        u * (1.0 + 0.5 * (lo + hi)) / c.radius
    };
    let (wf, wr) = (
        rolling(0.5 * c.mass * G * B / l),
        rolling(0.5 * c.mass * G * A / l),
    );
    [u, 0.0, wf, wr, 0.0]
}
