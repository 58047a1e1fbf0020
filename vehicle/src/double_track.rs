//! A double-track (four-wheel) model with roll: states `[v, r, φ, φ̇]`
//! (lateral velocity, yaw rate, roll angle — positive towards the right,
//! the outside of a left turn — and roll rate), forward speed held
//! constant, the steering-wheel angle as an input.
//!
//! - Each wheel has its own vertical load: the static axle load shared
//!   between its two wheels, plus the lateral load transfer of its axle —
//!   elastic, through the axle's roll stiffness and damping
//!   (`(k φ + c φ̇)/t`), and geometric, through its roll-centre height
//!   (`m_axle a_y h_rc / t`).
//! - The roll degree of freedom: `I_x φ̈ = m a_y (h − h_ra) + m g (h − h_ra) φ
//!   − (k_f + k_r) φ − (c_f + c_r) φ̇`, with `h_ra` the roll axis' height
//!   under the CG.
//! - The lateral acceleration in the load transfer and the roll excitation
//!   is `U r`: exact in a steady state, and in transients it leaves out
//!   `v̇`, which would make the model implicit.
//! - Steering: road-wheel angle `δ = δ_sw / steer_ratio`, with `ackermann`
//!   (0: parallel steer, 1: full Ackermann, linearised) turning the inner
//!   wheel more.
//! - Each wheel's slip angle comes from its own velocity (track widths
//!   included). Tyre forces act normal to the body's x-axis, as in the
//!   single-track model (small steer angles), with a simple Pacejka or an
//!   MF 6.1 tyre per axle ([`AxleTyre`]).
//!
//! With `roll = false`, zero track widths, a steer ratio of 1 and no
//! Ackermann, it is the single-track model (`tests/tests/double_track.rs`
//! checks states and gradients to 1e-13, relative). Forward speed as a state with a
//! longitudinal force input is not in it yet.

use crate::GRAVITY;
use crate::mf61::{Mf61, Point, forces, forces_jvp};
use crate::single_track::Vehicle;
use crate::tyre::{Tyre, pacejka, pacejka_jvp};
use adrift::{Tangent, differentiable};

/// An axle's tyre: the simple Pacejka (`mf = false`) or MF 6.1 (`mf =
/// true`, at `pressure` Pa); both sets of coefficients are parameters.
/// An MF 6.1 file describes a tyre of one side (`right_side`, its
/// `TYRESIDE`); the wheels of the other side run it mirrored,
/// `F_y(α) → −F_y(−α)`, so that its ply-steer and conicity offsets cancel
/// across the axle as on a real car. (The simple Pacejka is odd in `α`:
/// mirrored, it is itself.)
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct AxleTyre {
    pub mf: bool,
    pub simple: Tyre,
    pub mf61: Mf61,
    pub pressure: f64,
    pub right_side: bool,
}

/// The double-track car's parameters.
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct DoubleTrack {
    pub mass: f64,
    pub yaw_inertia: f64,
    /// Roll moment of inertia about the roll axis, kg m².
    pub roll_inertia: f64,
    pub lf: f64,
    pub lr: f64,
    /// Track widths, m.
    pub track_f: f64,
    pub track_r: f64,
    /// CG height and front/rear roll-centre heights, m.
    pub cg_height: f64,
    pub rc_height_f: f64,
    pub rc_height_r: f64,
    /// Roll stiffness (N m/rad) and damping (N m s/rad) per axle.
    pub roll_stiffness_f: f64,
    pub roll_stiffness_r: f64,
    pub roll_damping_f: f64,
    pub roll_damping_r: f64,
    /// Forward speed, m/s, held constant.
    pub speed: f64,
    /// Steering-wheel angle over road-wheel angle.
    pub steer_ratio: f64,
    /// 0: parallel steer; 1: (linearised) full Ackermann.
    pub ackermann: f64,
    pub front: AxleTyre,
    pub rear: AxleTyre,
    /// Roll and load transfer on; off, the wheels keep their static loads
    /// and `φ` stays 0.
    pub roll: bool,
}

impl DoubleTrack {
    /// The single-track `car` as a double-track one with every four-wheel
    /// effect off (it then computes the same forces), and the sedan's roll
    /// figures ready to switch on: 1.55 m tracks, CG 0.55 m, roll centres
    /// 0.05 / 0.10 m, roll stiffness 60 / 40 kN m/rad, damping 4 / 3 kN m s/rad,
    /// roll inertia 500 kg m².
    ///
    /// ```
    /// use adrift_vehicle::double_track::DoubleTrack;
    /// use adrift_vehicle::single_track::Vehicle;
    /// let car = DoubleTrack::from_single(&Vehicle::sedan());
    /// assert!(!car.roll && car.track_f == 0.0);
    /// ```
    pub fn from_single(car: &Vehicle) -> Self {
        let axle = |t: &Tyre| AxleTyre {
            mf: false,
            simple: *t,
            mf61: Mf61::zero(),
            pressure: 0.0,
            right_side: false,
        };
        DoubleTrack {
            mass: car.mass,
            yaw_inertia: car.yaw_inertia,
            roll_inertia: 500.0,
            lf: car.lf,
            lr: car.lr,
            track_f: 0.0,
            track_r: 0.0,
            cg_height: 0.55,
            rc_height_f: 0.05,
            rc_height_r: 0.10,
            roll_stiffness_f: 60_000.0,
            roll_stiffness_r: 40_000.0,
            roll_damping_f: 4_000.0,
            roll_damping_r: 3_000.0,
            speed: car.speed,
            steer_ratio: 1.0,
            ackermann: 0.0,
            front: axle(&car.front_tyre),
            rear: axle(&car.rear_tyre),
            roll: false,
        }
    }

    /// The single-track car of its yaw-plane figures (mass, inertia, axle
    /// positions, speed, simple tyres), for the single-track manoeuvres;
    /// `None` with an MF 6.1 tyre.
    ///
    /// ```
    /// use adrift_vehicle::double_track::DoubleTrack;
    /// use adrift_vehicle::single_track::Vehicle;
    /// let car = Vehicle::sedan();
    /// assert_eq!(DoubleTrack::from_single(&car).yaw_plane(), Some(car));
    /// ```
    pub fn yaw_plane(&self) -> Option<Vehicle> {
        if self.front.mf || self.rear.mf {
            return None;
        }
        Some(Vehicle {
            mass: self.mass,
            yaw_inertia: self.yaw_inertia,
            lf: self.lf,
            lr: self.lr,
            speed: self.speed,
            front_tyre: self.front.simple,
            rear_tyre: self.rear.simple,
            rear_scale: 1.0,
        })
    }

    /// [`DoubleTrack::from_single`] with roll, load transfer and 1.55 m
    /// tracks switched on.
    pub fn with_roll(car: &Vehicle) -> Self {
        DoubleTrack {
            track_f: 1.55,
            track_r: 1.55,
            roll: true,
            ..DoubleTrack::from_single(car)
        }
    }
}

/// The lateral force (N) of one wheel at slip angle `alpha` under load `fz`.
#[differentiable(order = 2)]
pub fn wheel_force(alpha: f64, fz: f64, t: &AxleTyre, speed: f64) -> f64 {
    if t.mf {
        let q = Point {
            fz,
            kappa: 0.0,
            alpha,
            gamma: 0.0,
            vx: speed,
            p: t.pressure,
        };
        let f = forces(&t.mf61, &q);
        f.fy
    } else {
        pacejka(alpha, fz, &t.simple)
    }
}

/// The lateral force of a wheel on the left (`right` false) or right side:
/// an MF 6.1 tyre of the other side mirrored.
#[differentiable(order = 2)]
pub fn side_force(alpha: f64, fz: f64, t: &AxleTyre, speed: f64, right: bool) -> f64 {
    if t.mf && right != t.right_side {
        -wheel_force(-alpha, fz, t, speed)
    } else {
        wheel_force(alpha, fz, t, speed)
    }
}

/// The wheel loads `[fl, fr, rl, rr]` (N) at roll state `(φ, φ̇)` and yaw rate `r`;
/// a wheel the load transfer would pull below zero has lifted: it carries
/// none and the other wheel of its axle the axle's whole load (a tyre under
/// negative load would push the wrong way). Past lift the roll model itself
/// no longer holds; the loads only stay physical.
#[differentiable(order = 2)]
pub fn wheel_loads(r: f64, phi: f64, phi_dot: f64, p: &DoubleTrack) -> [f64; 4] {
    let l = p.lf + p.lr;
    let fz_f = 0.5 * p.mass * GRAVITY * p.lr / l;
    let fz_r = 0.5 * p.mass * GRAVITY * p.lf / l;
    if !p.roll {
        return [fz_f, fz_f, fz_r, fz_r];
    }
    let ay = p.speed * r;
    let d_f = (p.roll_stiffness_f * phi
        + p.roll_damping_f * phi_dot
        + p.mass * p.lr / l * ay * p.rc_height_f)
        / p.track_f;
    let d_r = (p.roll_stiffness_r * phi
        + p.roll_damping_r * phi_dot
        + p.mass * p.lf / l * ay * p.rc_height_r)
        / p.track_r;
    let (d_f, d_r) = (d_f.clamp(-fz_f, fz_f), d_r.clamp(-fz_r, fz_r));
    [fz_f - d_f, fz_f + d_f, fz_r - d_r, fz_r + d_r]
}

/// The right-hand side `[v̇, ṙ, φ̇, φ̈]` at state `x = [v, r, φ, φ̇]` and
/// steering-wheel angle `steer_sw` (rad).
///
/// ```
/// use adrift_vehicle::double_track::{rhs, DoubleTrack};
/// use adrift_vehicle::single_track::{self, Vehicle};
/// let car = Vehicle::sedan();
/// let d = rhs([-0.2, 0.09, 0.0, 0.0], 0.0175, &DoubleTrack::from_single(&car));
/// let s = single_track::rhs([-0.2, 0.09], 0.0175, &car);
/// assert_eq!((d[0], d[1]), (s[0], s[1])); // every four-wheel effect off
/// ```
#[differentiable(order = 2)]
pub fn rhs(x: [f64; 4], steer_sw: f64, p: &DoubleTrack) -> [f64; 4] {
    let [v, r, phi, phi_dot] = x;
    let l = p.lf + p.lr;
    let delta = steer_sw / p.steer_ratio;
    let ack = p.ackermann * p.track_f / (2.0 * l) * delta * delta.abs();
    let u = p.speed;
    let (hf, hr) = (0.5 * p.track_f, 0.5 * p.track_r);
    let alpha_fl = (v + p.lf * r).atan2(u - hf * r) - (delta + ack);
    let alpha_fr = (v + p.lf * r).atan2(u + hf * r) - (delta - ack);
    let alpha_rl = (v - p.lr * r).atan2(u - hr * r);
    let alpha_rr = (v - p.lr * r).atan2(u + hr * r);
    let fz = wheel_loads(r, phi, phi_dot, p);
    let fy_f = side_force(alpha_fl, fz[0], &p.front, u, false)
        + side_force(alpha_fr, fz[1], &p.front, u, true);
    let fy_r = side_force(alpha_rl, fz[2], &p.rear, u, false)
        + side_force(alpha_rr, fz[3], &p.rear, u, true);
    let mut roll_acc = 0.0;
    if p.roll {
        let h_ra = (p.rc_height_f * p.lr + p.rc_height_r * p.lf) / l;
        let arm = p.cg_height - h_ra;
        roll_acc = (p.mass * u * r * arm + p.mass * GRAVITY * arm * phi
            - (p.roll_stiffness_f + p.roll_stiffness_r) * phi
            - (p.roll_damping_f + p.roll_damping_r) * phi_dot)
            / p.roll_inertia;
    }
    [
        (fy_f + fy_r) / p.mass - u * r,
        (p.lf * fy_f - p.lr * fy_r) / p.yaw_inertia,
        if p.roll { phi_dot } else { 0.0 },
        roll_acc,
    ]
}
