//! Models shared by the integrator tests and benchmarks: the seed study's
//! held-steer single-track model, as `adrift-vehicle` defines it (one
//! definition, so the tests exercise what users run).

pub use adrift_vehicle::manoeuvre::{StepSteer, StepSteerModel, held_steer};

use adrift::{Tangent, differentiable, rhs};
use adrift_vehicle::single_track::{self, Vehicle};

/// A platoon of single-track cars changing lane: the leader follows a sine
/// steer, each follower steers towards the lateral position of the car
/// ahead with heading damping. The cars share one vehicle and the two
/// gains, so the parameter count stays 17 while the state grows as 4·N.
#[derive(Clone, Copy, Debug, Tangent)]
pub struct Platoon {
    pub car: Vehicle,
    /// The leader's steer amplitude, rad.
    pub steer: f64,
    /// Follower gains: rad of steer per m of lateral error, and per rad of heading.
    pub k_y: f64,
    pub k_psi: f64,
}

impl Platoon {
    /// The sedan, 1° of leader steer, gains 0.02 rad/m and 0.5.
    pub fn sedan() -> Platoon {
        Platoon {
            car: Vehicle::sedan(),
            steer: 1f64.to_radians(),
            k_y: 0.02,
            k_psi: 0.5,
        }
    }
}

/// One module per platoon size: `platoonN::f` (states `[y, ψ, v, r]` per
/// car, ground-frame lateral position and heading, small angles) and its
/// integrator declaration `platoonN::Model`.
macro_rules! platoon {
    ($($name:ident = $n:expr),* $(,)?) => {$(
        pub mod $name {
            use super::*;
            pub const N: usize = $n;
            #[differentiable]
            pub fn f(t: f64, x: [f64; 4 * N], p: &Platoon) -> [f64; 4 * N] {
                let mut dx = [0.0; 4 * N];
                for i in 0..N {
                    let steer = if i == 0 {
                        p.steer * (1.5 * t).sin()
                    } else {
                        p.k_y * (x[4 * i - 4] - x[4 * i]) - p.k_psi * x[4 * i + 1]
                    };
                    let [dv, dr] = single_track::rhs([x[4 * i + 2], x[4 * i + 3]], steer, &p.car);
                    dx[4 * i] = p.car.speed * x[4 * i + 1] + x[4 * i + 2];
                    dx[4 * i + 1] = x[4 * i + 3];
                    dx[4 * i + 2] = dv;
                    dx[4 * i + 3] = dr;
                }
                dx
            }
            rhs!(pub Model = f; 4 * N, Platoon);
        }
    )*};
}
platoon!(platoon1 = 1, platoon4 = 4, platoon16 = 16, platoon64 = 64);

/// The seed's model with `K` more parameters: a polynomial yaw moment
/// `Σₖ cₖ sᵏ⁺¹ / I_z` in the scaled yaw rate `s = r/10`, zero at the nominal
/// coefficients (so the run is the seed's), for measuring how the cost of
/// a gradient grows with the parameter count. One module per `K`:
/// `yaw_polyK::{Params, f, Model}`.
macro_rules! yaw_poly {
    ($($name:ident = $k:expr),* $(,)?) => {$(
        pub mod $name {
            use super::*;
            pub const K: usize = $k;
            #[derive(Clone, Copy, Debug, Tangent)]
            pub struct Params {
                pub base: StepSteer,
                pub c: [f64; K],
            }
            impl Params {
                /// The seed's 1° step steer with all coefficients zero.
                pub fn seed() -> Params {
                    Params {
                        base: StepSteer {
                            car: Vehicle::sedan(),
                            steer: 1f64.to_radians(),
                        },
                        c: [0.0; K],
                    }
                }
            }
            #[differentiable]
            pub fn f(_t: f64, x: [f64; 2], p: &Params) -> [f64; 2] {
                let [dv, dr] = single_track::rhs(x, p.base.steer, &p.base.car);
                let s = 0.1 * x[1];
                let mut m = 0.0;
                for k in (0..K).rev() {
                    m = m * s + p.c[k];
                }
                [dv, dr + m * s / p.base.car.yaw_inertia]
            }
            rhs!(pub Model = f; 2, Params);
        }
    )*};
}
yaw_poly!(yaw_poly16 = 16, yaw_poly64 = 64, yaw_poly256 = 256);
