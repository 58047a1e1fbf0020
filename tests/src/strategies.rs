//! proptest strategies for physically sensible vehicle inputs.

use adrift_vehicle::single_track::Vehicle;
use adrift_vehicle::tyre::Tyre;
use proptest::prelude::*;

/// Magic-formula coefficients of road tyres: B 4–16, C 1.1–1.9, E −1–1, μ 0.5–1.3.
pub fn tyre() -> impl Strategy<Value = Tyre> {
    (4.0..16.0, 1.1..1.9, -1.0..1.0, 0.5..1.3).prop_map(|(b, c, e, mu)| Tyre { b, c, e, mu })
}

/// Cars from a city car to a van, at 5–50 m/s.
pub fn vehicle() -> impl Strategy<Value = Vehicle> {
    (
        (800.0..3000.0, 800.0..5000.0, 0.8..2.0, 0.8..2.0, 5.0..50.0),
        tyre(),
        tyre(),
        0.3..2.0,
    )
        .prop_map(
            |((mass, yaw_inertia, lf, lr, speed), front_tyre, rear_tyre, rear_scale)| Vehicle {
                mass,
                yaw_inertia,
                lf,
                lr,
                speed,
                front_tyre,
                rear_tyre,
                rear_scale,
            },
        )
}

/// Road cars: both axles with at least 0.8 g of grip (`μ_f`, `rear_scale·μ_r`
/// in 0.8–1.3), curvature factors E in −1–0.5, at 5–50 m/s.
pub fn road_car() -> impl Strategy<Value = Vehicle> {
    let tyre = || {
        (4.0..16.0, 1.1..1.9, -1.0..0.5, 0.8..1.3).prop_map(|(b, c, e, mu)| Tyre { b, c, e, mu })
    };
    (
        (800.0..3000.0, 800.0..5000.0, 0.8..2.0, 0.8..2.0, 5.0..50.0),
        tyre(),
        tyre(),
        0.8..1.3,
    )
        .prop_map(
            |((mass, yaw_inertia, lf, lr, speed), front_tyre, rear_tyre, grip)| Vehicle {
                mass,
                yaw_inertia,
                lf,
                lr,
                speed,
                front_tyre,
                rear_scale: grip / rear_tyre.mu,
                rear_tyre,
            },
        )
}
