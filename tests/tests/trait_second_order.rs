//! `order = 2` on methods: a differentiable trait whose method has
//! second-order companions (declared on the trait, written by each impl),
//! an inherent method, and `order = 2` functions generic over the trait
//! calling them. The second-order companions are checked by `check(..)`
//! (which checks `f_jvp`'s companions too) and the HVP against central
//! differences of the gradient.

use adrift::{Tangent, differentiable};

/// A tyre as an `order = 2` car needs it.
#[differentiable]
pub trait Grip {
    /// Lateral force (N) at slip angle `alpha` under load `fz`.
    #[differentiable(order = 2)]
    fn fy(&self, alpha: f64, fz: f64) -> f64;
}

#[derive(Clone, Copy, Debug, Tangent)]
pub struct Magic {
    #[tangent(range = 5.0..15.0)]
    pub b: f64,
    #[tangent(range = 1.2..1.6)]
    pub c: f64,
}

#[differentiable]
impl Grip for Magic {
    #[differentiable(order = 2)]
    fn fy(&self, alpha: f64, fz: f64) -> f64 {
        -fz * (self.c * (self.b * alpha).atan()).sin()
    }
}

#[derive(Clone, Copy, Debug, Tangent)]
pub struct Linear {
    #[tangent(range = 5.0..20.0)]
    pub k: f64,
}

#[differentiable]
impl Grip for Linear {
    #[differentiable(order = 2)]
    fn fy(&self, alpha: f64, fz: f64) -> f64 {
        -self.k * alpha * fz * (1.0 - 1e-4 * fz)
    }
}

/// An inherent method with second-order companions.
#[differentiable]
impl Linear {
    #[differentiable(order = 2)]
    pub fn relaxed(&self, alpha: f64, sigma: f64) -> f64 {
        self.k * alpha / (1.0 + sigma * alpha * alpha)
    }
}

/// An axle generic over its tyre, to second order.
#[differentiable(order = 2)]
pub fn axle<T: Grip>(t: &T, alpha: f64, fz: f64) -> f64 {
    2.0 * t.fy(alpha, 0.5 * fz) * t.fy(alpha * 0.5, fz) * 1e-4
}

#[differentiable(order = 2, check(m = Magic { b: 10.0, c: 1.4 }, alpha = -0.2..0.2, fz = 1000.0..5000.0))]
pub fn magic_axle(m: &Magic, alpha: f64, fz: f64) -> f64 {
    axle(m, alpha, fz) + m.fy(alpha, fz)
}

#[differentiable(order = 2, check(l = Linear { k: 10.0 }, alpha = -0.2..0.2, fz = 1000.0..5000.0))]
pub fn linear_axle(l: &Linear, alpha: f64, fz: f64) -> f64 {
    axle(l, alpha, fz) + l.relaxed(alpha, 0.5 * alpha)
}

/// The HVP of the generic function equals central differences of its
/// gradient (the VJP), for a direction in every argument.
#[test]
fn hvp_matches_differences_of_the_gradient() {
    let m = Magic { b: 10.0, c: 1.4 };
    let (alpha, fz) = (0.05, 4000.0);
    let dm = Magic { b: 0.3, c: -0.02 };
    let (da, dfz) = (0.01, 50.0);
    let (_, (hm, ha, hfz)) = axle_hvp(&m, alpha, fz, &dm, da, dfz, 1.0);
    let grad = |s: f64| {
        let mm = Magic {
            b: m.b + s * dm.b,
            c: m.c + s * dm.c,
        };
        axle_vjp(&mm, alpha + s * da, fz + s * dfz, 1.0).1
    };
    let h = 1e-5;
    let (p, q) = (grad(h), grad(-h));
    let fd = |a: f64, b: f64| (a - b) / (2.0 * h);
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-5 * (1.0 + y.abs());
    assert!(
        close(hm.b, fd(p.0.b, q.0.b)),
        "{} {}",
        hm.b,
        fd(p.0.b, q.0.b)
    );
    assert!(
        close(hm.c, fd(p.0.c, q.0.c)),
        "{} {}",
        hm.c,
        fd(p.0.c, q.0.c)
    );
    assert!(close(ha, fd(p.1, q.1)), "{ha} {}", fd(p.1, q.1));
    assert!(close(hfz, fd(p.2, q.2)), "{hfz} {}", fd(p.2, q.2));
    // The method's own HVP, by the same measure.
    let (_, (hm, ..)) = m.fy_hvp(alpha, fz, &dm, da, dfz, 1.0);
    let g = |s: f64| {
        let mm = Magic {
            b: m.b + s * dm.b,
            c: m.c + s * dm.c,
        };
        mm.fy_vjp(alpha + s * da, fz + s * dfz, 1.0).1
    };
    let (p, q) = (g(h), g(-h));
    assert!(
        close(hm.b, fd(p.0.b, q.0.b)),
        "{} {}",
        hm.b,
        fd(p.0.b, q.0.b)
    );
}
