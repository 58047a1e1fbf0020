//! # adrift-vehicle
//!
//! Vehicle dynamics written as plain `f64` Rust and differentiated by
//! adrift, so every result comes with its exact gradient in every
//! parameter:
//!
//! - tyres: the simple Pacejka magic formula ([`tyre`]) and MF 6.1 from
//!   `.tir` files ([`mf61`], [`tir`]);
//! - cars: the yaw-plane single-track model ([`single_track`], with linear
//!   understeer theory in [`linear`]) and a double-track model with roll and
//!   load transfer ([`double_track`], its files in [`double_track_file`]);
//! - manoeuvres: step steer, sweeps and their metrics ([`manoeuvre`],
//!   [`four_wheel`]), design studies ([`design`]);
//! - the standard tests: ISO 4138 steady-state circular ([`circular`]),
//!   ISO 7401 frequency response ([`transfer`], and [`frequency`] in the
//!   time domain), FMVSS 126 sine with dwell ([`sine_dwell`]);
//! - gradients put to work: fitting a car to a measured run ([`identify`])
//!   and optimising a design under constraints on handling metrics
//!   ([`optimise`], the metrics in [`metric`]);
//! - vehicles as TOML files ([`file`](mod@file)), and the seed handling
//!   study with its report ([`study`], [`json`]) and, with the `plots`
//!   feature (on by default), its figures (`plots`).
//!
//! Features: `cli` (default: the `handling` command, clap) implies `plots`
//! (plotters). A crate that only needs the models depends on
//! `adrift-vehicle = { version = "0.1", default-features = false }`.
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

pub mod car;
pub mod circular;
pub mod design;
pub mod double_track;
pub mod double_track_file;
pub mod error;
pub mod file;
pub mod four_wheel;
#[doc = include_str!("../guide.md")]
pub mod guide {}
pub mod frequency;
pub mod identify;
pub mod json;
pub mod linear;
pub mod manoeuvre;
pub mod metric;
pub mod mf61;
pub mod optimise;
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
