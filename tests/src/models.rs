//! Models shared by the integrator tests and benchmarks.

use adrift::{Tangent, differentiable, rhs};
use adrift_vehicle::single_track::{self, Vehicle};

/// The seed study's model: the single-track right-hand side under a steer
/// held from t = 0, with the steer as a parameter beside the vehicle.
#[derive(Clone, Copy, Debug, Tangent)]
pub struct StepSteer {
    pub car: Vehicle,
    pub steer: f64,
}

#[differentiable]
pub fn step_steer(_t: f64, x: [f64; 2], p: &StepSteer) -> [f64; 2] {
    single_track::rhs(x, p.steer, &p.car)
}
rhs!(pub StepSteerModel = step_steer; 2, StepSteer);
