//! ISO 7401's frequency response from the linearisation at straight
//! running: the yaw-rate and lateral-acceleration gain and phase against the
//! road-wheel steer at any frequency, the resonance frequency, the
//! peak-to-steady gain ratio and the phase lags at 1 Hz — each with its
//! exact gradient with respect to every vehicle parameter.
//!
//! At `x = 0, δ = 0` the model's Jacobian `A = f_x` and input vector
//! `b = f_δ` give `H(jω) = c (jωI − A)⁻¹ b + d`. [`response`] is that
//! transfer function written out for two states, `#[differentiable(order =
//! 2)]` in `(ω, A, b, U)`; the model's own second derivatives
//! (`single_track::rhs_hvp`) carry its gradients from `(A, b)` to the
//! parameters, because `∇_p (wᵀ f_x v) = ` one Hessian-vector product.
//! Straight running is a steady state for every parameter value, so no
//! implicit-function term enters.
//!
//! The resonance is where `∂G/∂ω = 0` (`G` the yaw-rate gain): a grid to
//! 5 Hz, then Newton with `∂²G/∂ω²`; its gradient by the implicit function
//! theorem, `dω*/dp = −∂_p(∂_ω G) / ∂²_ω G`, and the peak's by the envelope
//! theorem. A car whose gain only falls with frequency has no resonance
//! (`None`), and its peak ratio is 1.
//!
//! `frequency::frequency_point` measures the same curves in the time domain
//! (sine runs of the nonlinear model); at small amplitude the two agree
//! (`vehicle/tests/frequency.rs`).

use crate::error::{Error, num};
use crate::single_track::{Vehicle, rhs_hvp, rhs_jvp};
use adrift::{Tangent, differentiable};
use std::f64::consts::{PI, TAU};

/// `[|H_r|, arg H_r, |H_ay|, arg H_ay]` of the two-state linear model
/// `ẋ = A x + b δ` at angular frequency `w` (rad/s), with `A` row-major as
/// `a = [A₀₀, A₀₁, A₁₀, A₁₁]`, the yaw rate `x₁` and the lateral
/// acceleration `a_y = ẋ₀ + U x₁`. Phases in (−π, π], negative a lag.
///
/// ```
/// use adrift_vehicle::transfer::response;
/// // A first-order yaw mode ṙ = −r + δ (no lateral dynamics): at ω = 1
/// // the gain is 1/√2 and the phase −45°.
/// let h = response(1.0, [-1.0, 0.0, 0.0, -1.0], [0.0, 1.0], 20.0);
/// assert!((h[0] - 0.5f64.sqrt()).abs() < 1e-15);
/// assert!((h[1].to_degrees() + 45.0).abs() < 1e-12);
/// ```
#[differentiable(order = 2)]
pub fn response(w: f64, a: [f64; 4], b: [f64; 2], u: f64) -> [f64; 4] {
    // det(jωI − A) = (det A − ω²) − jω tr A; the numerators are adj(jωI − A)·b.
    let dr = a[0] * a[3] - a[1] * a[2] - w * w;
    let di = -w * (a[0] + a[3]);
    let (yr, yi) = (a[2] * b[0] - a[0] * b[1], w * b[1]);
    let (vr, vi) = (a[1] * b[1] - a[3] * b[0], w * b[0]);
    // a_y = jω v + U r.
    let (ar, ai) = (u * yr - w * vi, w * vr + u * yi);
    let den = (dr * dr + di * di).sqrt();
    let lag = di.atan2(dr);
    [
        (yr * yr + yi * yi).sqrt() / den,
        wrap(yi.atan2(yr) - lag),
        (ar * ar + ai * ai).sqrt() / den,
        wrap(ai.atan2(ar) - lag),
    ]
}

/// An angle brought into (−π, π] (a shift by whole turns: its derivative
/// is 1).
#[differentiable(order = 2)]
fn wrap(phi: f64) -> f64 {
    if phi > PI {
        phi - TAU
    } else if phi <= -PI {
        phi + TAU
    } else {
        phi
    }
}

/// The linearisation `(A, b)` of the single-track model at straight running.
fn linearise(car: &Vehicle) -> ([f64; 4], [f64; 2]) {
    let zero = Vehicle::zero();
    let c0 = rhs_jvp([0.0; 2], 0.0, car, [1.0, 0.0], 0.0, &zero).1;
    let c1 = rhs_jvp([0.0; 2], 0.0, car, [0.0, 1.0], 0.0, &zero).1;
    let b = rhs_jvp([0.0; 2], 0.0, car, [0.0; 2], 1.0, &zero).1;
    ([c0[0], c1[0], c0[1], c1[1]], b)
}

/// A gradient in `(A, b, U)` carried to the vehicle's parameters:
/// `Σ_ij g_A[ij] ∇_p A_ij + Σ_i g_b[i] ∇_p b_i + g_U ∇_p U`, where each
/// column of `A` and `b` is one Hessian-vector product of the model.
fn to_parameters(car: &Vehicle, ga: [f64; 4], gb: [f64; 2], gu: f64) -> Vehicle {
    let zero = Vehicle::zero();
    let mut g = zero;
    for (dx, ds, w) in [
        ([1.0, 0.0], 0.0, [ga[0], ga[2]]),
        ([0.0, 1.0], 0.0, [ga[1], ga[3]]),
        ([0.0, 0.0], 1.0, gb),
    ] {
        let (_, (_, _, gp)) = rhs_hvp([0.0; 2], 0.0, car, dx, ds, &zero, w);
        g.accumulate(&gp);
    }
    g.speed += gu;
    g
}

/// Gain and phase of one response at one frequency, with their gradients
/// with respect to the vehicle's parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Response {
    /// `|H|`: 1/s for the yaw rate, (m/s²)/rad for the lateral acceleration.
    pub gain: f64,
    /// `arg H`, rad in (−π, π]; negative: the response lags the steer.
    pub phase: f64,
    pub d_gain: Vehicle,
    pub d_phase: Vehicle,
}

/// The yaw-rate and lateral-acceleration responses at one frequency.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    /// Hz.
    pub frequency: f64,
    pub yaw_rate: Response,
    pub lateral_accel: Response,
}

/// The linearised car, checked once: what every frequency reuses.
#[derive(Clone, Copy, Debug)]
pub struct Linearised {
    car: Vehicle,
    a: [f64; 4],
    b: [f64; 2],
}

impl Linearised {
    /// The single-track `car` linearised at straight running; an error for
    /// a car outside the physical ranges, or one that is not stable going
    /// straight (a linear mode grows: it has no frequency response).
    ///
    /// ```
    /// use adrift_vehicle::{single_track::Vehicle, transfer::Linearised};
    /// let lin = Linearised::of(&Vehicle::sedan()).unwrap();
    /// let p = lin.at(1.0).unwrap();
    /// assert!(p.yaw_rate.phase < 0.0); // the yaw rate lags the steer at 1 Hz
    /// assert!(p.yaw_rate.d_phase.yaw_inertia < 0.0); // a larger inertia lags more
    /// ```
    pub fn of(car: &Vehicle) -> Result<Self, Error> {
        car.validate()?;
        let (a, b) = linearise(car);
        let tr = a[0] + a[3];
        let det = a[0] * a[3] - a[1] * a[2];
        crate::manoeuvre::check_finite("the linearisation", &[a[0], a[1], a[2], a[3], b[0], b[1]])?;
        // Both eigenvalues in the open left half-plane.
        if !(tr < 0.0 && det > 0.0) {
            return Err(Error::Argument(format!(
                "the car is not stable going straight at {} m/s (trace {}, determinant {} of its \
                 linearisation): it has no frequency response",
                num(car.speed),
                num(tr),
                num(det)
            )));
        }
        Ok(Linearised { car: *car, a, b })
    }

    /// The responses at `frequency` Hz (0 is the steady state), with their
    /// gradients.
    pub fn at(&self, frequency: f64) -> Result<Point, Error> {
        if !(frequency.is_finite() && (0.0..=20.0).contains(&frequency)) {
            return Err(Error::Argument(format!(
                "the frequency must be in [0, 20] Hz (got {})",
                num(frequency)
            )));
        }
        let w = TAU * frequency;
        let h = response(w, self.a, self.b, self.car.speed);
        let one = |k: usize| {
            let mut e = [0.0; 4];
            e[k] = 1.0;
            let (_, (_, ga, gb, gu)) = response_vjp(w, self.a, self.b, self.car.speed, e);
            to_parameters(&self.car, ga, gb, gu)
        };
        let point = Point {
            frequency,
            yaw_rate: Response {
                gain: h[0],
                phase: h[1],
                d_gain: one(0),
                d_phase: one(1),
            },
            lateral_accel: Response {
                gain: h[2],
                phase: h[3],
                d_gain: one(2),
                d_phase: one(3),
            },
        };
        let all: Vec<f64> = h
            .into_iter()
            .chain(
                [
                    point.yaw_rate.d_gain,
                    point.yaw_rate.d_phase,
                    point.lateral_accel.d_gain,
                    point.lateral_accel.d_phase,
                ]
                .iter()
                .flat_map(adrift::flatten),
            )
            .collect();
        crate::manoeuvre::check_finite("a linearised frequency response", &all)?;
        Ok(point)
    }

    /// The yaw-rate gain `G(ω)` and its first two derivatives in `ω`.
    fn gain_slopes(&self, w: f64) -> (f64, f64, f64) {
        let u = self.car.speed;
        let za = [0.0; 4];
        let (h, dh) = response_jvp(w, self.a, self.b, u, 1.0, za, [0.0; 2], 0.0);
        let (_, (g2, ..)) = response_hvp(
            w,
            self.a,
            self.b,
            u,
            1.0,
            za,
            [0.0; 2],
            0.0,
            [1.0, 0.0, 0.0, 0.0],
        );
        (h[0], dh[0], g2)
    }

    /// ISO 7401's frequency-response characteristics, with gradients.
    ///
    /// ```
    /// use adrift_vehicle::{single_track::Vehicle, transfer::Linearised};
    /// let mut car = Vehicle::sedan();
    /// car.speed = 33.0; // 120 km/h: less damped, the yaw gain peaks
    /// let s = Linearised::of(&car).unwrap().summary().unwrap();
    /// let f = s.resonance.unwrap();
    /// assert!(f.frequency > 0.3 && f.frequency < 2.0 && s.peak_ratio > 1.0);
    /// // More yaw inertia lowers the resonance.
    /// assert!(f.d_frequency.yaw_inertia < 0.0);
    /// ```
    pub fn summary(&self) -> Result<Summary, Error> {
        let steady = self.at(0.0)?;
        let at_1hz = self.at(1.0)?;
        let g0 = steady.yaw_rate.gain;
        // The largest gain on a grid to 5 Hz, then Newton on ∂G/∂ω = 0.
        let top = TAU * 5.0;
        let n = 500;
        let (mut best, mut w) = (g0, 0.0);
        for i in 1..=n {
            let wi = top * i as f64 / n as f64;
            let g = self.gain_slopes(wi).0;
            if g > best {
                (best, w) = (g, wi);
            }
        }
        let interior = w > 0.0 && w < top && best > g0 * (1.0 + 1e-9);
        let resonance = if interior {
            let mut converged = false;
            for _ in 0..50 {
                let (_, g1, g2) = self.gain_slopes(w);
                if g2.is_nan() || g2 >= 0.0 {
                    break;
                }
                let step = -g1 / g2;
                w += step;
                if step.abs() <= 1e-14 * w {
                    converged = true;
                    break;
                }
            }
            if !(converged && w > 0.0 && w < top) {
                return Err(Error::Argument(format!(
                    "the yaw-rate gain's peak near {} Hz could not be located (Newton on its slope \
                     did not converge)",
                    num(w / TAU)
                )));
            }
            let u = self.car.speed;
            let (_, _, g2) = self.gain_slopes(w);
            // ∇ of ∂G/∂ω over (ω, A, b, U): one HVP along ω.
            let (_, (_, ga, gb, gu)) = response_hvp(
                w,
                self.a,
                self.b,
                u,
                1.0,
                [0.0; 4],
                [0.0; 2],
                0.0,
                [1.0, 0.0, 0.0, 0.0],
            );
            let mut d_w = to_parameters(&self.car, ga, gb, gu);
            d_w.scale(-1.0 / (g2 * TAU));
            let (h, (_, ga, gb, gu)) = response_vjp(w, self.a, self.b, u, [1.0, 0.0, 0.0, 0.0]);
            Some(Resonance {
                frequency: w / TAU,
                d_frequency: d_w,
                gain: h[0],
                d_gain: to_parameters(&self.car, ga, gb, gu),
            })
        } else {
            None
        };
        let (peak_ratio, d_peak_ratio) = match &resonance {
            Some(r) => {
                let ratio = r.gain / g0;
                let mut d = steady.yaw_rate.d_gain;
                d.scale(-ratio);
                d.accumulate(&r.d_gain);
                d.scale(1.0 / g0);
                (ratio, d)
            }
            None => (1.0, Vehicle::zero()),
        };
        let mut all = vec![peak_ratio];
        all.extend(adrift::flatten(&d_peak_ratio));
        if let Some(r) = &resonance {
            all.extend([r.frequency, r.gain]);
            all.extend(adrift::flatten(&r.d_frequency));
        }
        crate::manoeuvre::check_finite("the frequency-response summary", &all)?;
        Ok(Summary {
            steady,
            at_1hz,
            resonance,
            peak_ratio,
            d_peak_ratio,
        })
    }
}

/// The yaw-rate gain's peak.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Resonance {
    /// Hz.
    pub frequency: f64,
    pub d_frequency: Vehicle,
    /// The yaw-rate gain there, 1/s.
    pub gain: f64,
    pub d_gain: Vehicle,
}

/// ISO 7401 §14's characteristic values of the frequency response (road
/// wheel steer as the input).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Summary {
    /// At 0 Hz: the steady gains (phase 0).
    pub steady: Point,
    /// At 1 Hz: the phase lags ISO 7401 reports.
    pub at_1hz: Point,
    /// `None` where the yaw-rate gain only falls with frequency (to 5 Hz).
    pub resonance: Option<Resonance>,
    /// The peak yaw-rate gain over the steady one (1 without a resonance).
    pub peak_ratio: f64,
    pub d_peak_ratio: Vehicle,
}
