//! The simple Pacejka magic-formula tyre: lateral force from slip angle.
//!
//! `Fy = −μ·Fz·sin(C·atan(B·α − E·(B·α − atan(B·α))))`: linear near zero slip
//! with cornering stiffness `B·C·μ·Fz`, saturating at `μ·Fz`
//! (H. B. Pacejka, *Tyre and Vehicle Dynamics*).
//!
//! [`LateralTyre`] is what a car needs of a tyre; the single-track car is
//! generic over it, so a tyre model of one's own plugs in.

use adrift::{Tangent, differentiable};

/// Magic-formula coefficients. Its tangent is itself: `d_tyre.b` is the
/// derivative with respect to the stiffness factor. The ranges are those
/// of road tyres, which the property checks (`check(..)`) draw from.
#[derive(Clone, Copy, Debug, PartialEq, Tangent, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tyre {
    /// Stiffness factor B (1/rad).
    #[tangent(range = 4.0..16.0)]
    pub b: f64,
    /// Shape factor C.
    #[tangent(range = 1.1..1.9)]
    pub c: f64,
    /// Curvature factor E.
    #[tangent(range = -1.0..1.0)]
    pub e: f64,
    /// Peak friction coefficient μ (D = μ·Fz).
    #[tangent(range = 0.5..1.3)]
    pub mu: f64,
}

impl Tyre {
    /// All coefficients zero: the tangent that differentiates nothing.
    pub const ZERO: Tyre = Tyre {
        b: 0.0,
        c: 0.0,
        e: 0.0,
        mu: 0.0,
    };
}

/// Lateral force (N) at slip angle `alpha` (rad) under vertical load `fz` (N).
///
/// ```
/// use adrift_vehicle::tyre::{pacejka, pacejka_vjp, Tyre};
///
/// let t = Tyre { b: 8.0, c: 1.3, e: 0.97, mu: 1.0 };
/// assert!(pacejka(0.05, 4000.0, &t) < 0.0);
/// // Every input derivative from one reverse pass:
/// let (_, (d_alpha, d_fz, d_t)) = pacejka_vjp(0.05, 4000.0, &t, 1.0);
/// assert!(d_alpha < 0.0 && d_fz < 0.0 && d_t.mu < 0.0);
/// // Second order (`order = 2`): the curvature of the force in slip.
/// let (_, (h_alpha, _, _)) =
///     adrift_vehicle::tyre::pacejka_hvp(0.05, 4000.0, &t, 1.0, 0.0, &Tyre::ZERO, 1.0);
/// assert!(h_alpha > 0.0); // the force saturates: |Fy| grows ever more slowly
/// ```
#[differentiable(order = 2, check(alpha = -0.3..0.3, fz = 1000.0..8000.0))]
pub fn pacejka(alpha: f64, fz: f64, t: &Tyre) -> f64 {
    let x = t.b * alpha;
    -t.mu * fz * (t.c * (x - t.e * (x - x.atan())).atan()).sin()
}

/// What the single-track car needs of a tyre: its lateral force, with
/// second derivatives (the car's right-hand side is `order = 2`).
/// [`Tyre`] implements it by [`pacejka`]; a model of one's own implements
/// it the same way and runs in [`crate::single_track::Vehicle`]:
///
/// ```
/// use adrift::{Tangent, differentiable};
/// use adrift_vehicle::single_track::{rhs, rhs_vjp, Vehicle};
/// use adrift_vehicle::tyre::LateralTyre;
///
/// /// A tyre linear up to a friction limit, smoothed.
/// #[derive(Clone, Copy, Debug, PartialEq, Tangent)]
/// pub struct Brush { pub stiffness: f64, pub mu: f64 }
///
/// #[differentiable]
/// impl LateralTyre for Brush {
///     #[differentiable(order = 2)]
///     fn fy(&self, alpha: f64, fz: f64) -> f64 {
///         let limit = self.mu * fz;
///         -limit * (self.stiffness * alpha / limit).tanh()
///     }
/// }
///
/// let sedan = Vehicle::sedan();
/// let brush = Brush { stiffness: 80_000.0, mu: 1.0 };
/// let car = Vehicle { front_tyre: brush, rear_tyre: Brush { stiffness: 110_000.0, ..brush }, ..sedan.with_tyres(brush) };
/// let (_, (_, _, d_car)) = rhs_vjp([-0.2, 0.09], 0.02, &car, [0.0, 1.0]);
/// assert!(d_car.rear_tyre.stiffness != 0.0); // d ṙ / d rear stiffness
/// assert!(rhs([0.0, 0.0], 0.0, &car) == [0.0, 0.0]);
/// ```
#[differentiable]
pub trait LateralTyre: Copy + std::fmt::Debug + PartialEq {
    /// Lateral force (N) at slip angle `alpha` (rad) under load `fz` (N).
    #[differentiable(order = 2)]
    fn fy(&self, alpha: f64, fz: f64) -> f64;
}

#[differentiable]
impl LateralTyre for Tyre {
    #[differentiable(order = 2)]
    fn fy(&self, alpha: f64, fz: f64) -> f64 {
        pacejka(alpha, fz, self)
    }
}
