//! Linear understeer theory: the single-track model with the tyres
//! replaced by their cornering stiffnesses (T. D. Gillespie, *Fundamentals
//! of Vehicle Dynamics*, ch. 6).
//!
//! ```text
//! C_f = B_f C_f μ_f F_zf,   C_r = k_r B_r C_r μ_r F_zr       (−dFy/dα at α = 0)
//! K_us = (m / L) (l_r / C_f − l_f / C_r)                     (rad s²/m)
//! r/δ  = U / (L + K_us U²)                                    (steady yaw-rate gain)
//! U_char = √(L / K_us) (K_us > 0),   U_crit = √(−L / K_us) (K_us < 0)
//! ```
//! The rear stiffness includes the rear scale `k_r`, so the understeer
//! gradient is the handling study's `k_us(k_r)`. The functions are `#[differentiable]`, so the linear theory's
//! own design sensitivities come for free.

use crate::GRAVITY;
use crate::error::Error;
use crate::single_track::Vehicle;
use adrift::differentiable;

/// The front cornering stiffness `B·C·μ·F_zf`, N/rad.
///
/// ```
/// let car = adrift_vehicle::single_track::Vehicle::sedan();
/// assert_eq!(adrift_vehicle::linear::front_stiffness(&car).round(), 85020.0);
/// ```
#[differentiable(check())]
pub fn front_stiffness(car: &Vehicle) -> f64 {
    let fz = car.mass * GRAVITY * car.lr / (car.lf + car.lr);
    car.front_tyre.b * car.front_tyre.c * car.front_tyre.mu * fz
}

/// The rear cornering stiffness `k_r·B·C·μ·F_zr`, N/rad.
///
/// ```
/// let car = adrift_vehicle::single_track::Vehicle::sedan();
/// assert_eq!(adrift_vehicle::linear::rear_stiffness(&car).round(), 102024.0);
/// ```
#[differentiable(check())]
pub fn rear_stiffness(car: &Vehicle) -> f64 {
    let fz = car.mass * GRAVITY * car.lf / (car.lf + car.lr);
    car.rear_scale * car.rear_tyre.b * car.rear_tyre.c * car.rear_tyre.mu * fz
}

/// The understeer gradient `K_us`, rad·s²/m: positive understeers.
///
/// ```
/// use adrift_vehicle::{linear, single_track::Vehicle};
/// let car = Vehicle::sedan();
/// assert!((linear::understeer_gradient(&car) - 0.00327).abs() < 1e-5);
/// // Its gradient by reverse mode: a stiffer rear understeers more.
/// let (_, (d,)) = linear::understeer_gradient_vjp(&car, 1.0);
/// assert!(d.rear_scale > 0.0);
/// ```
#[differentiable(check())]
pub fn understeer_gradient(car: &Vehicle) -> f64 {
    let l = car.lf + car.lr;
    car.mass / l * (car.lr / front_stiffness(car) - car.lf / rear_stiffness(car))
}

/// The steady yaw-rate gain `r/δ = U / (L + K_us U²)`, 1/s.
///
/// ```
/// let car = adrift_vehicle::single_track::Vehicle::sedan();
/// assert!((adrift_vehicle::linear::yaw_rate_gain(&car) - 5.272).abs() < 1e-3);
/// ```
#[differentiable]
pub fn yaw_rate_gain(car: &Vehicle) -> f64 {
    let l = car.lf + car.lr;
    car.speed / (l + understeer_gradient(car) * car.speed * car.speed)
}

/// The linear model's state matrix of `[v, r]` and steer input vector.
fn state_space(car: &Vehicle) -> ([[f64; 2]; 2], [f64; 2]) {
    let (cf, cr) = (front_stiffness(car), rear_stiffness(car));
    let (m, iz, a_, b_, u) = (car.mass, car.yaw_inertia, car.lf, car.lr, car.speed);
    let a = [
        [-(cf + cr) / (m * u), -(a_ * cf - b_ * cr) / (m * u) - u],
        [
            -(a_ * cf - b_ * cr) / (iz * u),
            -(a_ * a_ * cf + b_ * b_ * cr) / (iz * u),
        ],
    ];
    (a, [cf / m, a_ * cf / iz])
}

/// The fastest rate of the linear model, `max |λ|` of its state matrix
/// (1/s): what limits an explicit integrator's step (Dopri5 is stable for
/// `h|λ|` up to about 3.3 on the real axis). The tyres' slopes are largest
/// at zero slip, so this bounds the nonlinear model's rates too. For a car
/// inside the physical ranges; no validation (it is part of it).
///
/// ```
/// use adrift_vehicle::{linear::fastest_rate, single_track::Vehicle};
/// // The sedan's eigenvalues are −5.62 ± 4.59i: |λ| = 7.26 1/s.
/// assert!((fastest_rate(&Vehicle::sedan()) - 7.26).abs() < 0.01);
/// ```
pub fn fastest_rate(car: &Vehicle) -> f64 {
    let (a, _) = state_space(car);
    let tr = a[0][0] + a[1][1];
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    let disc = tr * tr / 4.0 - det;
    if disc < 0.0 {
        det.sqrt()
    } else {
        tr.abs() / 2.0 + disc.sqrt()
    }
}

/// Everything the linear theory says about a vehicle at its speed.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Linear {
    /// Cornering stiffnesses, N/rad (the rear includes `rear_scale`).
    pub front_stiffness: f64,
    pub rear_stiffness: f64,
    /// `K_us`, rad·s²/m.
    pub understeer_gradient: f64,
    /// The steady yaw-rate gain `r/δ`, 1/s (negative or infinite above the
    /// critical speed: no stable steady state there).
    pub yaw_rate_gain: f64,
    /// `√(L/K_us)` for an understeering car: the speed of the largest gain.
    pub characteristic_speed: Option<f64>,
    /// `√(−L/K_us)` for an oversteering car: unstable above it.
    pub critical_speed: Option<f64>,
    /// The state matrix of `[v, r]` and the steer input vector.
    pub a: [[f64; 2]; 2],
    pub b: [f64; 2],
    /// The eigenvalues of `a`, as `(re, im)`.
    pub eigenvalues: [(f64, f64); 2],
    /// For complex eigenvalues: `ωₙ = √det a` (rad/s) and `ζ = −tr a / 2ωₙ`.
    pub natural_frequency: Option<f64>,
    pub damping_ratio: Option<f64>,
}

impl Linear {
    /// The linear theory of `car` at `car.speed`; an error for a car
    /// outside the physical ranges (where the formulas divide by zero).
    ///
    /// ```
    /// use adrift_vehicle::{linear::Linear, single_track::Vehicle};
    /// let lin = Linear::of(&Vehicle::sedan()).unwrap();
    /// assert!(lin.critical_speed.is_none());
    /// assert!((lin.characteristic_speed.unwrap() - 28.7).abs() < 0.1);
    /// assert!(lin.eigenvalues.iter().all(|e| e.0 < 0.0));
    /// ```
    pub fn of(car: &Vehicle) -> Result<Linear, Error> {
        car.validate()?;
        let (cf, cr) = (front_stiffness(car), rear_stiffness(car));
        let k_us = understeer_gradient(car);
        let l = car.lf + car.lr;
        let (a, b) = state_space(car);
        let tr = a[0][0] + a[1][1];
        let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
        let disc = tr * tr / 4.0 - det;
        let (eigenvalues, natural_frequency, damping_ratio) = if disc < 0.0 {
            let im = (-disc).sqrt();
            let wn = det.sqrt();
            (
                [(tr / 2.0, im), (tr / 2.0, -im)],
                Some(wn),
                Some(-tr / (2.0 * wn)),
            )
        } else {
            let s = disc.sqrt();
            ([(tr / 2.0 + s, 0.0), (tr / 2.0 - s, 0.0)], None, None)
        };
        Ok(Linear {
            front_stiffness: cf,
            rear_stiffness: cr,
            understeer_gradient: k_us,
            yaw_rate_gain: yaw_rate_gain(car),
            characteristic_speed: (k_us > 0.0).then(|| (l / k_us).sqrt()),
            critical_speed: (k_us < 0.0).then(|| (-l / k_us).sqrt()),
            a,
            b,
            eigenvalues,
            natural_frequency,
            damping_ratio,
        })
    }

    /// The linear model's steady state `[v, r] = −a⁻¹ b δ` for steer `δ`
    /// (`None` where `a` is singular: at the critical speed).
    ///
    /// ```
    /// use adrift_vehicle::{linear::Linear, single_track::Vehicle};
    /// let lin = Linear::of(&Vehicle::sedan()).unwrap();
    /// let [_, r] = lin.steady_state(0.01).unwrap();
    /// assert!((r - 0.01 * lin.yaw_rate_gain).abs() < 1e-12);
    /// ```
    pub fn steady_state(&self, steer: f64) -> Option<[f64; 2]> {
        let [[a, b], [c, d]] = self.a;
        let det = a * d - b * c;
        if det == 0.0 || !det.is_finite() {
            return None;
        }
        let [e, f] = self.b;
        Some([
            -(d * e - b * f) / det * steer,
            -(a * f - c * e) / det * steer,
        ])
    }
}
