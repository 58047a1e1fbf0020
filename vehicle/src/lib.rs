//! # adrift-vehicle
//!
//! Yaw-plane vehicle dynamics written as plain `f64` Rust and differentiated
//! by adrift: the simple Pacejka magic-formula tyre ([`tyre`]), the
//! single-track ("bicycle") model with constant forward speed
//! ([`single_track`]), linear understeer theory ([`linear`]), handling
//! manoeuvres with their gradients ([`manoeuvre`]), design studies on top
//! of them ([`design`]), vehicles as TOML files ([`file`]), and the seed
//! handling study with its report and plots ([`study`], [`plots`]).
//!
//! ```
//! use adrift_vehicle::{single_track::{self, Vehicle}, tyre};
//!
//! let car = Vehicle::sedan();
//! // The front cornering stiffness, -dFy/dalpha at zero slip, by forward mode:
//! let fz = car.front_axle_load();
//! let (_, dfy) = tyre::pacejka_jvp(0.0, fz, &car.front_tyre, 1.0, 0.0, &tyre::Tyre::ZERO);
//! assert!((-dfy - 85_020.0).abs() < 1.0);
//! // The yaw-plane right-hand side at rest with 1° of steer:
//! let dx = single_track::rhs([0.0, 0.0], 1.0_f64.to_radians(), &car);
//! assert!(dx[0] > 0.0 && dx[1] > 0.0);
//! ```

pub mod circular;
pub mod design;
pub mod double_track;
pub mod double_track_file;
pub mod error;
pub mod file;
pub mod four_wheel;
pub mod frequency;
pub mod json;
pub mod linear;
pub mod manoeuvre;
pub mod mf61;
pub mod output;
#[cfg(feature = "plots")]
pub mod plots;
pub mod sine_dwell;
pub mod single_track;
pub mod study;
pub mod tir;
pub mod transfer;
pub mod tyre;

pub use error::Error;

/// Gravitational acceleration, m/s².
pub const GRAVITY: f64 = 9.81;
