//! The operator-overloading baseline: the seed's model and Dopri5 written
//! once, generic over the scalar, and run on `num_dual::Dual64` for one
//! forward direction — what a Rust user would otherwise write. Bench code
//! only: the model is a transcription of `adrift_vehicle`'s `pacejka` and
//! `single_track::rhs`, and the solver takes the same steps as adrift's
//! Dopri5 (same tableau, error norm on the real parts, same controller), so
//! the two forward passes do the same work and give the same derivative.

use adrift::ode::Options;
use adrift::ode::tableau::dopri5;
use adrift_vehicle::GRAVITY;
use adrift_vehicle::single_track::Vehicle;
use num_dual::{Dual64, DualNum};
use std::ops::{Add, Div, Mul, Neg, Sub};

/// What the generic model needs of a scalar.
pub trait Scalar:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    fn constant(v: f64) -> Self;
    fn re(self) -> f64;
    fn sin(self) -> Self;
    fn atan(self) -> Self;
    fn atan2(self, x: Self) -> Self;
}

impl Scalar for f64 {
    fn constant(v: f64) -> Self {
        v
    }
    fn re(self) -> f64 {
        self
    }
    fn sin(self) -> Self {
        f64::sin(self)
    }
    fn atan(self) -> Self {
        f64::atan(self)
    }
    fn atan2(self, x: Self) -> Self {
        f64::atan2(self, x)
    }
}

impl Scalar for Dual64 {
    fn constant(v: f64) -> Self {
        Dual64::from(v)
    }
    fn re(self) -> f64 {
        self.re
    }
    fn sin(self) -> Self {
        DualNum::sin(&self)
    }
    fn atan(self) -> Self {
        DualNum::atan(&self)
    }
    fn atan2(self, x: Self) -> Self {
        DualNum::atan2(&self, x)
    }
}

#[derive(Clone, Copy)]
pub struct TyreG<S> {
    pub b: S,
    pub c: S,
    pub e: S,
    pub mu: S,
}

/// The step-steer parameters over a generic scalar.
#[derive(Clone, Copy)]
pub struct CarG<S> {
    pub mass: S,
    pub yaw_inertia: S,
    pub lf: S,
    pub lr: S,
    pub speed: S,
    pub front: TyreG<S>,
    pub rear: TyreG<S>,
    pub rear_scale: S,
    pub steer: S,
}

impl CarG<Dual64> {
    /// The car and steer with a unit tangent on the rear scale.
    pub fn seeded_rear_scale(car: &Vehicle, steer: f64) -> Self {
        let c = Dual64::from;
        let tyre = |t: &adrift_vehicle::tyre::Tyre| TyreG {
            b: c(t.b),
            c: c(t.c),
            e: c(t.e),
            mu: c(t.mu),
        };
        CarG {
            mass: c(car.mass),
            yaw_inertia: c(car.yaw_inertia),
            lf: c(car.lf),
            lr: c(car.lr),
            speed: c(car.speed),
            front: tyre(&car.front_tyre),
            rear: tyre(&car.rear_tyre),
            rear_scale: Dual64::new(car.rear_scale, 1.0),
            steer: c(steer),
        }
    }
}

fn pacejka<S: Scalar>(alpha: S, fz: S, t: &TyreG<S>) -> S {
    let x = t.b * alpha;
    -t.mu * fz * (t.c * (x - t.e * (x - x.atan())).atan()).sin()
}

pub fn rhs<S: Scalar>(x: [S; 2], p: &CarG<S>) -> [S; 2] {
    let [v, r] = x;
    let g = S::constant(GRAVITY);
    let l = p.lf + p.lr;
    let fz_f = p.mass * g * p.lr / l;
    let fz_r = p.mass * g * p.lf / l;
    let alpha_f = (v + p.lf * r).atan2(p.speed) - p.steer;
    let alpha_r = (v - p.lr * r).atan2(p.speed);
    let fy_f = pacejka(alpha_f, fz_f, &p.front);
    let fy_r = p.rear_scale * pacejka(alpha_r, fz_r, &p.rear);
    [
        (fy_f + fy_r) / p.mass - p.speed * r,
        (p.lf * fy_f - p.lr * fy_r) / p.yaw_inertia,
    ]
}

fn wrms<S: Scalar, const N: usize>(v: &[S; N], a: &[S; N], b: &[S; N], o: &Options) -> f64 {
    let mut s = 0.0;
    for d in 0..N {
        let sc = o.atol + o.rtol * a[d].re().abs().max(b[d].re().abs());
        s += (v[d].re() / sc).powi(2);
    }
    (s / N as f64).sqrt()
}

fn axpy<S: Scalar, const N: usize>(x: &[S; N], h: f64, coef: &[f64], k: &[[S; N]]) -> [S; N] {
    let mut out = *x;
    for (c, ki) in coef.iter().zip(k) {
        if *c != 0.0 {
            for d in 0..N {
                out[d] = out[d] + S::constant(h * c) * ki[d];
            }
        }
    }
    out
}

/// Dopri5 from `x0` over `[0, t1]` with adrift's controller; returns the
/// final state and the accepted steps.
pub fn dopri5_generic<S: Scalar, const N: usize>(
    f: impl Fn([S; N]) -> [S; N],
    x0: [S; N],
    t1: f64,
    o: &Options,
) -> ([S; N], usize) {
    let tab = dopri5();
    let e = tab.e.unwrap();
    let mut x = x0;
    let mut k1 = f(x);
    // Hairer's initial step, on the real parts.
    let d0 = wrms(&x, &x, &x, o);
    let d1 = wrms(&k1, &x, &x, o);
    let h0 = if d0 < 1e-5 || d1 < 1e-5 {
        1e-6
    } else {
        0.01 * d0 / d1
    };
    let h0 = h0.min(o.max_step);
    let x1 = axpy(&x, h0, &[1.0], &[k1]);
    let f1 = f(x1);
    let mut diff = f1;
    for d in 0..N {
        diff[d] = f1[d] - k1[d];
    }
    let d2 = wrms(&diff, &x, &x, o) / h0;
    let dm = d1.max(d2);
    let h1 = if dm <= 1e-15 {
        (h0 * 1e-3).max(1e-6)
    } else {
        (0.01 / dm).powf(1.0 / 6.0)
    };
    let mut h = (100.0 * h0).min(h1).min(o.max_step);
    let (mut t, mut steps, mut rejected_last) = (0.0, 0, false);
    while t < t1 {
        if t + 1.01 * h >= t1 {
            h = t1 - t;
        }
        let mut k = [k1; 7];
        for s in 1..7 {
            let xs = axpy(&x, h, &tab.a[s][..s], &k[..s]);
            k[s] = f(xs);
        }
        let xn = axpy(&x, h, &tab.b, &k);
        let mut est = [S::constant(0.0); N];
        for d in 0..N {
            let mut acc = 0.0;
            for (i, ki) in k.iter().enumerate() {
                acc += h * e[i] * ki[d].re();
            }
            est[d] = S::constant(acc);
        }
        let err = wrms(&est, &x, &xn, o);
        if err <= 1.0 {
            let mut fac = if err == 0.0 {
                o.max_factor
            } else {
                o.safety * err.powf(-0.2)
            };
            fac = fac.clamp(o.min_factor, o.max_factor);
            if rejected_last {
                fac = fac.min(1.0);
            }
            rejected_last = false;
            t = if h == t1 - t { t1 } else { t + h };
            x = xn;
            k1 = k[6];
            steps += 1;
            h = (h * fac).min(o.max_step);
        } else {
            rejected_last = true;
            h *= (o.safety * err.powf(-0.2)).max(o.min_factor);
        }
    }
    (x, steps)
}
