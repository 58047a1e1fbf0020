//! proptest strategies for physically sensible vehicle inputs.

use adrift_vehicle::single_track::Vehicle;
use adrift_vehicle::tyre::Tyre;
use proptest::prelude::*;

/// Magic-formula tyres with B 4–16, C 1.1–1.9 and the given E and μ ranges.
fn tyre_in(e: std::ops::Range<f64>, mu: std::ops::Range<f64>) -> impl Strategy<Value = Tyre> {
    (4.0..16.0, 1.1..1.9, e, mu).prop_map(|(b, c, e, mu)| Tyre { b, c, e, mu })
}

/// Magic-formula coefficients of road tyres: B 4–16, C 1.1–1.9, E −1–1, μ 0.5–1.3.
pub fn tyre() -> impl Strategy<Value = Tyre> {
    tyre_in(-1.0..1.0, 0.5..1.3)
}

/// A car from a city car to a van (800–3000 kg, 800–5000 kg m², axles
/// 0.8–2 m from the CG) at 5–50 m/s, with the given tyres and rear scale.
fn car_with(
    tyres: impl Strategy<Value = (Tyre, Tyre)>,
    rear_scale: impl Strategy<Value = f64>,
) -> impl Strategy<Value = Vehicle> {
    (
        (800.0..3000.0, 800.0..5000.0, 0.8..2.0, 0.8..2.0, 5.0..50.0),
        tyres,
        rear_scale,
    )
        .prop_map(
            |((mass, yaw_inertia, lf, lr, speed), (front_tyre, rear_tyre), rear_scale)| Vehicle {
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

/// Cars from a city car to a van, at 5–50 m/s, rear scale 0.3–2.
pub fn vehicle() -> impl Strategy<Value = Vehicle> {
    car_with((tyre(), tyre()), 0.3..2.0)
}

/// Road cars: both axles with at least 0.8 g of grip (`μ_f`, `rear_scale·μ_r`
/// in 0.8–1.3), curvature factors E in −1–0.5, at 5–50 m/s.
pub fn road_car() -> impl Strategy<Value = Vehicle> {
    let road = || tyre_in(-1.0..0.5, 0.8..1.3);
    (car_with((road(), road()), Just(1.0)), 0.8..1.3f64).prop_map(|(mut car, grip)| {
        car.rear_scale = grip / car.rear_tyre.mu;
        car
    })
}
