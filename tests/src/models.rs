//! Models shared by the integrator tests and benchmarks: the seed study's
//! held-steer single-track model, as `adrift-vehicle` defines it (one
//! definition, so the tests exercise what users run).

pub use adrift_vehicle::manoeuvre::{
    StepSteer, StepSteerModel, held_steer, held_steer_jvp, held_steer_vjp,
};
