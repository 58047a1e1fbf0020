//! The yaw-plane single-track model: states `[v, r]` (lateral velocity,
//! yaw rate), forward speed held constant, steer as an input.
//!
//! ```text
//! α_f = atan2(v + l_f r, U) − δ        α_r = atan2(v − l_r r, U)
//! F_f = Fy(α_f, F_zf, front)           F_r = k_r · Fy(α_r, F_zr, rear)
//! v̇ = (F_f + F_r) / m − U r            ṙ = (l_f F_f − l_r F_r) / I_z
//! ```
//! with static axle loads `F_zf = m g l_r / L`, `F_zr = m g l_f / L`.

use crate::GRAVITY;
use crate::tyre::{LateralTyre, Tyre};
use adrift::{Tangent, differentiable};

/// A vehicle's yaw-plane parameters (a tangent struct: its tangent is a
/// `Vehicle` of parameter derivatives), on tyres `T`: the crate's
/// magic-formula [`Tyre`] unless said, or any [`LateralTyre`].
#[derive(Clone, Copy, Debug, PartialEq, Tangent, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Vehicle<T = Tyre> {
    /// Mass, kg.
    #[tangent(range = 800.0..3000.0)]
    pub mass: f64,
    /// Yaw moment of inertia, kg m².
    #[tangent(range = 800.0..5000.0)]
    pub yaw_inertia: f64,
    /// CG to front axle, m.
    #[tangent(range = 0.8..2.0)]
    pub lf: f64,
    /// CG to rear axle, m.
    #[tangent(range = 0.8..2.0)]
    pub lr: f64,
    /// Forward speed, m/s, held constant.
    #[tangent(range = 5.0..50.0)]
    pub speed: f64,
    pub front_tyre: T,
    pub rear_tyre: T,
    /// Scale on the rear lateral force, `k_r` (1 for the car as built).
    #[tangent(range = 0.3..2.0)]
    pub rear_scale: f64,
}

impl Vehicle {
    /// The number of scalars of the car on the crate's own tyres
    /// ([`Tangent::DIM`]; `Vehicle::DIM` names this car, as a bare
    /// `Vehicle` does in a type).
    pub const DIM: usize = <Self as Tangent>::DIM;

    /// The zero tangent ([`Tangent::zero`]) of the car on the crate's own
    /// tyres: `Vehicle::zero()`, with the tyre type as a bare `Vehicle` has it.
    ///
    /// ```
    /// let dp = adrift_vehicle::single_track::Vehicle::zero();
    /// assert_eq!(dp.mass, 0.0);
    /// ```
    pub fn zero() -> Self {
        <Self as Tangent>::zero()
    }

    /// The car read from scalars as `write_flat` wrote them
    /// ([`Tangent::read_flat`]), on the crate's own tyres.
    pub fn read_flat(src: &[f64]) -> Self {
        <Self as Tangent>::read_flat(src)
    }

    /// The seed study's mid-size sedan: understeering at 25 m/s.
    ///
    /// ```
    /// use adrift_vehicle::single_track::Vehicle;
    /// let car = Vehicle::sedan();
    /// // Static axle loads share the weight: m g = Fz_f + Fz_r.
    /// let w = car.front_axle_load() + car.rear_axle_load();
    /// assert!((w - 1500.0 * adrift_vehicle::GRAVITY).abs() < 1e-9);
    /// assert!(car.front_axle_load() > car.rear_axle_load()); // CG nearer the front
    /// ```
    pub fn sedan() -> Self {
        Vehicle {
            mass: 1500.0,
            yaw_inertia: 2250.0,
            lf: 1.2,
            lr: 1.5,
            speed: 25.0,
            front_tyre: Tyre {
                b: 8.0,
                c: 1.3,
                e: 0.97,
                mu: 1.0,
            },
            rear_tyre: Tyre {
                b: 12.0,
                c: 1.3,
                e: 0.97,
                mu: 1.0,
            },
            rear_scale: 1.0,
        }
    }
}

impl<T> Vehicle<T> {
    /// The same car on other tyres, front and rear alike.
    pub fn with_tyres<U>(&self, tyre: U) -> Vehicle<U>
    where
        U: Copy,
    {
        Vehicle {
            mass: self.mass,
            yaw_inertia: self.yaw_inertia,
            lf: self.lf,
            lr: self.lr,
            speed: self.speed,
            front_tyre: tyre,
            rear_tyre: tyre,
            rear_scale: self.rear_scale,
        }
    }

    /// Static front axle load `m g l_r / L`, N.
    pub fn front_axle_load(&self) -> f64 {
        self.mass * GRAVITY * self.lr / (self.lf + self.lr)
    }

    /// Static rear axle load `m g l_f / L`, N.
    pub fn rear_axle_load(&self) -> f64 {
        self.mass * GRAVITY * self.lf / (self.lf + self.lr)
    }
}

/// The right-hand side `[v̇, ṙ]` at state `x = [v, r]` and steer angle `steer` (rad).
///
/// ```
/// use adrift_vehicle::single_track::{rhs_jvp, Vehicle};
/// use adrift::Tangent;
///
/// let car = Vehicle::sedan();
/// let mut dp = Vehicle::zero();
/// dp.rear_scale = 1.0;
/// // d[v̇, ṙ]/d rear_scale in a left-hand turn:
/// let (_, d) = rhs_jvp([-0.2, 0.09], 0.0175, &car, [0.0; 2], 0.0, &dp);
/// assert!(d[0] > 0.0 && d[1] < 0.0);
/// ```
#[differentiable(order = 2)]
pub fn rhs<T: LateralTyre>(x: [f64; 2], steer: f64, p: &Vehicle<T>) -> [f64; 2] {
    let [v, r] = x;
    let l = p.lf + p.lr;
    let fz_f = p.mass * GRAVITY * p.lr / l;
    let fz_r = p.mass * GRAVITY * p.lf / l;
    let alpha_f = (v + p.lf * r).atan2(p.speed) - steer;
    let alpha_r = f64::atan2(v - p.lr * r, p.speed);
    let fy_f = p.front_tyre.fy(alpha_f, fz_f);
    let fy_r = p.rear_scale * p.rear_tyre.fy(alpha_r, fz_r);
    [
        (fy_f + fy_r) / p.mass - p.speed * r,
        (p.lf * fy_f - p.lr * fy_r) / p.yaw_inertia,
    ]
}

/// [`rhs`] on the crate's own tyres, as the property test (`check(..)`
/// needs concrete types) draws it: to second order.
#[cfg(test)]
#[differentiable(order = 2, check(x = -1.0..1.0, steer = -0.1..0.1))]
fn rhs_on_pacejka_tyres(x: [f64; 2], steer: f64, p: &Vehicle) -> [f64; 2] {
    rhs(x, steer, p)
}
