//! The car a procedure drives: [`Model`], what the steady-state,
//! frequency-response and transfer-function procedures need of a car (its
//! right-hand side in the road-wheel steer, with `x[0] = v`, `x[1] = r`,
//! the derivatives its `order = 2` companions give, and the parameters a
//! procedure reads: speed, wheelbase, validity), and the two cars the crate
//! ships that implement it, [`SingleTrack`] and [`FourWheel`]. Procedures
//! import the car from here; the cars import no procedure.

use crate::double_track::{self, DoubleTrack};
use crate::error::Error;
use crate::single_track::{self, Vehicle};
use adrift::{Tangent, differentiable};

/// A car the procedures can drive: its right-hand side `f(x, δ, p)` in
/// the road-wheel steer `δ` with `x[0] = v`, `x[1] = r`, and the
/// derivatives the gradients need (those the macro generates for an
/// `order = 2` function).
pub trait Model<const N: usize> {
    /// The parameters (their own tangent type).
    type P: Tangent + Copy;
    fn f(x: [f64; N], d: f64, p: &Self::P) -> [f64; N];
    /// `J·(dx, dd, dp)`.
    fn jvp(x: [f64; N], d: f64, p: &Self::P, dx: [f64; N], dd: f64, dp: &Self::P) -> [f64; N];
    /// `wᵀJ` in `(x, δ, p)`.
    fn vjp(x: [f64; N], d: f64, p: &Self::P, w: [f64; N]) -> ([f64; N], f64, Self::P);
    /// `∇(wᵀ J·(dx, dd, dp))` in `(x, δ, p)`.
    #[allow(clippy::too_many_arguments)]
    fn hvp(
        x: [f64; N],
        d: f64,
        p: &Self::P,
        dx: [f64; N],
        dd: f64,
        dp: &Self::P,
        w: [f64; N],
    ) -> ([f64; N], f64, Self::P);
    fn validate(p: &Self::P) -> Result<(), Error>;
    fn speed(p: &Self::P) -> f64;
    fn with_speed(p: &Self::P, u: f64) -> Self::P;
    /// The tangent that is 1 in the speed and 0 elsewhere.
    fn unit_speed() -> Self::P;
    fn wheelbase(p: &Self::P) -> f64;
    /// The wheelbase's gradient (1 in `lf` and `lr`).
    fn unit_wheelbase() -> Self::P;
    /// The linear understeer gradient, for Newton's first steer.
    fn linear_understeer(p: &Self::P) -> f64;
    /// The roll angle's index in `x`, if the model rolls.
    fn roll_index(p: &Self::P) -> Option<usize>;
}

/// The single-track car ([`single_track::rhs`]).
#[derive(Clone, Copy, Debug)]
pub struct SingleTrack;

impl Model<2> for SingleTrack {
    type P = Vehicle;
    fn f(x: [f64; 2], d: f64, p: &Vehicle) -> [f64; 2] {
        single_track::rhs(x, d, p)
    }
    fn jvp(x: [f64; 2], d: f64, p: &Vehicle, dx: [f64; 2], dd: f64, dp: &Vehicle) -> [f64; 2] {
        single_track::rhs_jvp(x, d, p, dx, dd, dp).1
    }
    fn vjp(x: [f64; 2], d: f64, p: &Vehicle, w: [f64; 2]) -> ([f64; 2], f64, Vehicle) {
        single_track::rhs_vjp(x, d, p, w).1
    }
    fn hvp(
        x: [f64; 2],
        d: f64,
        p: &Vehicle,
        dx: [f64; 2],
        dd: f64,
        dp: &Vehicle,
        w: [f64; 2],
    ) -> ([f64; 2], f64, Vehicle) {
        single_track::rhs_hvp(x, d, p, dx, dd, dp, w).1
    }
    fn validate(p: &Vehicle) -> Result<(), Error> {
        p.validate()
    }
    fn speed(p: &Vehicle) -> f64 {
        p.speed
    }
    fn with_speed(p: &Vehicle, speed: f64) -> Vehicle {
        Vehicle { speed, ..*p }
    }
    fn unit_speed() -> Vehicle {
        let mut z = Vehicle::zero();
        z.speed = 1.0;
        z
    }
    fn wheelbase(p: &Vehicle) -> f64 {
        p.lf + p.lr
    }
    fn unit_wheelbase() -> Vehicle {
        let mut z = Vehicle::zero();
        (z.lf, z.lr) = (1.0, 1.0);
        z
    }
    fn linear_understeer(p: &Vehicle) -> f64 {
        crate::linear::understeer_gradient(p)
    }
    fn roll_index(_: &Vehicle) -> Option<usize> {
        None
    }
}

/// The double-track car's right-hand side in the road-wheel steer `δ`
/// (the steering-wheel angle `δ · steer_ratio`). Without roll the roll
/// states relax to 0 here (`−φ`, `−φ̇`) instead of standing still, so that
/// the steady state stays unique and its Jacobian regular.
#[differentiable(order = 2)]
pub fn double_track_road(x: [f64; 4], d: f64, p: &DoubleTrack) -> [f64; 4] {
    let f = double_track::rhs(x, d * p.steer_ratio, p);
    if p.roll {
        f
    } else {
        [f[0], f[1], -x[2], -x[3]]
    }
}

/// The double-track car ([`double_track::rhs`]), steered by the road wheel.
#[derive(Clone, Copy, Debug)]
pub struct FourWheel;

impl Model<4> for FourWheel {
    type P = DoubleTrack;
    fn f(x: [f64; 4], d: f64, p: &DoubleTrack) -> [f64; 4] {
        double_track_road(x, d, p)
    }
    fn jvp(
        x: [f64; 4],
        d: f64,
        p: &DoubleTrack,
        dx: [f64; 4],
        dd: f64,
        dp: &DoubleTrack,
    ) -> [f64; 4] {
        double_track_road_jvp(x, d, p, dx, dd, dp).1
    }
    fn vjp(x: [f64; 4], d: f64, p: &DoubleTrack, w: [f64; 4]) -> ([f64; 4], f64, DoubleTrack) {
        double_track_road_vjp(x, d, p, w).1
    }
    fn hvp(
        x: [f64; 4],
        d: f64,
        p: &DoubleTrack,
        dx: [f64; 4],
        dd: f64,
        dp: &DoubleTrack,
        w: [f64; 4],
    ) -> ([f64; 4], f64, DoubleTrack) {
        double_track_road_hvp(x, d, p, dx, dd, dp, w).1
    }
    fn validate(p: &DoubleTrack) -> Result<(), Error> {
        p.validate()
    }
    fn speed(p: &DoubleTrack) -> f64 {
        p.speed
    }
    fn with_speed(p: &DoubleTrack, speed: f64) -> DoubleTrack {
        DoubleTrack { speed, ..*p }
    }
    fn unit_speed() -> DoubleTrack {
        let mut z = DoubleTrack::zero();
        z.speed = 1.0;
        z
    }
    fn wheelbase(p: &DoubleTrack) -> f64 {
        p.lf + p.lr
    }
    fn unit_wheelbase() -> DoubleTrack {
        let mut z = DoubleTrack::zero();
        (z.lf, z.lr) = (1.0, 1.0);
        z
    }
    fn linear_understeer(p: &DoubleTrack) -> f64 {
        // The axles' cornering stiffnesses at the static loads, by forward mode.
        let l = p.lf + p.lr;
        let stiffness = |t: &double_track::AxleTyre, fz: f64| {
            let zero = double_track::AxleTyre::zero();
            -2.0 * double_track::wheel_force_jvp(0.0, fz, t, p.speed, 1.0, 0.0, &zero, 0.0).1
        };
        let g = crate::GRAVITY;
        let cf = stiffness(&p.front, 0.5 * p.mass * g * p.lr / l);
        let cr = stiffness(&p.rear, 0.5 * p.mass * g * p.lf / l);
        p.mass / l * (p.lr / cf - p.lf / cr)
    }
    fn roll_index(p: &DoubleTrack) -> Option<usize> {
        p.roll.then_some(2)
    }
}
