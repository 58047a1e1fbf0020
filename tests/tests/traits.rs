//! A differentiable trait: `#[differentiable]` on `trait TyreModel`
//! declares each method's companions as trait items, on each `impl
//! TyreModel for ..` writes them, and functions and structs generic over
//! the trait (`fn axle_fy<T: TyreModel>`, `struct Car<T>`) differentiate
//! through `t.fy(..)` for every implementor: a tyre model plugged into a
//! car.

use adrift::check::Property;
use adrift::{Tangent, differentiable};

/// What a car needs of a tyre: its lateral force.
#[differentiable]
pub trait TyreModel {
    /// Lateral force (N) at slip angle `alpha` under load `fz`.
    fn fy(&self, alpha: f64, fz: f64) -> f64;

    /// A provided method is differentiated as the default: the cornering
    /// stiffness by a small-slip secant.
    fn stiffness(&self, fz: f64) -> f64 {
        -self.fy(1e-3, fz) / 1e-3
    }

    /// Not differentiated: a name for reports.
    #[differentiable(skip)]
    fn label(&self) -> &'static str;
}

#[derive(Clone, Copy, Debug, Tangent)]
pub struct LinearTyre {
    #[tangent(range = 5.0..20.0)]
    pub k: f64,
}

#[differentiable]
impl TyreModel for LinearTyre {
    fn fy(&self, alpha: f64, fz: f64) -> f64 {
        -self.k * alpha * fz
    }

    #[differentiable(skip)]
    fn label(&self) -> &'static str {
        "linear"
    }
}

#[derive(Clone, Copy, Debug, Tangent)]
pub struct MagicTyre {
    #[tangent(range = 4.0..16.0)]
    pub b: f64,
    #[tangent(range = 1.2..1.8)]
    pub c: f64,
    #[tangent(range = 0.7..1.2)]
    pub mu: f64,
}

#[differentiable]
impl TyreModel for MagicTyre {
    fn fy(&self, alpha: f64, fz: f64) -> f64 {
        -self.mu * fz * (self.c * (self.b * alpha).atan()).sin()
    }

    /// An implementor may override a provided method.
    fn stiffness(&self, fz: f64) -> f64 {
        self.b * self.c * self.mu * fz
    }

    #[differentiable(skip)]
    fn label(&self) -> &'static str {
        "magic formula"
    }
}

/// An axle of two tyres sharing the load.
#[differentiable]
pub fn axle_fy<T: TyreModel>(t: &T, alpha: f64, fz: f64) -> f64 {
    2.0 * t.fy(alpha, 0.5 * fz)
}

/// A single-track car generic over its tyre model.
#[derive(Clone, Copy, Debug, Tangent)]
pub struct Car<T> {
    pub front: T,
    pub rear: T,
    pub mass: f64,
    pub yaw_inertia: f64,
    pub lf: f64,
    pub lr: f64,
    pub speed: f64,
}

/// `[v̇, ṙ]` of the single-track car.
#[differentiable]
pub fn rhs<T: TyreModel>(x: [f64; 2], steer: f64, car: &Car<T>) -> [f64; 2] {
    let [v, r] = x;
    let l = car.lf + car.lr;
    let g = 9.81;
    let fz_f = car.mass * g * car.lr / l;
    let fz_r = car.mass * g * car.lf / l;
    let alpha_f = (v + car.lf * r).atan2(car.speed) - steer;
    let alpha_r = (v - car.lr * r).atan2(car.speed);
    let ff = axle_fy(&car.front, alpha_f, fz_f);
    let fr = car.rear.fy(alpha_r, fz_r);
    [
        (ff + fr) / car.mass - car.speed * r,
        (car.lf * ff - car.lr * fr) / car.yaw_inertia,
    ]
}

/// A caller with a concrete tyre, through the generic function.
#[differentiable]
pub fn magic_yaw_accel(x: [f64; 2], car: &Car<MagicTyre>) -> f64 {
    rhs(x, 0.02, car)[1]
}

fn car<T>(front: T, rear: T, p: &mut Property) -> Car<T> {
    Car {
        front,
        rear,
        mass: p.uniform("mass", 800.0..3000.0, true),
        yaw_inertia: p.uniform("yaw_inertia", 800.0..5000.0, true),
        lf: p.uniform("lf", 0.8..2.0, true),
        lr: p.uniform("lr", 0.8..2.0, true),
        speed: p.uniform("speed", 5.0..50.0, true),
    }
}

/// The generic right-hand side, checked for both tyre models: finite
/// differences, the dot-product identity, bit-equal primals.
fn check_rhs<T: TyreModel + std::fmt::Debug>(
    name: &'static str,
    tyre: impl Fn(&mut Property) -> T,
) {
    let mut p = Property::new(name, 128);
    while p.next_case() {
        let x: [f64; 2] = p.uniform("x", -1.0..1.0, true);
        let steer: f64 = p.uniform("steer", -0.1..0.1, true);
        let (f, r) = (tyre(&mut p), tyre(&mut p));
        let c = car(f, r, &mut p);
        type X<T> = ([f64; 2], f64, Car<T>);
        p.gradient(
            (x, steer, c),
            |a: &X<T>| rhs(a.0, a.1, &a.2),
            |a: &X<T>, d: &X<T>| rhs_jvp(a.0, a.1, &a.2, d.0, d.1, &d.2),
            |a: &X<T>, w: &[f64; 2]| rhs_vjp(a.0, a.1, &a.2, *w),
        );
    }
}

#[test]
fn a_car_generic_over_its_tyre_differentiates_with_each_model() {
    check_rhs("rhs::<LinearTyre>", |p| {
        p.declared::<LinearTyre>("tyre", true)
    });
    check_rhs("rhs::<MagicTyre>", |p| {
        p.declared::<MagicTyre>("tyre", true)
    });
}

#[test]
fn trait_methods_and_their_defaults_differentiate() {
    let mut p = Property::new("TyreModel", 128);
    while p.next_case() {
        let t: MagicTyre = p.declared("t", true);
        let l: LinearTyre = p.declared("l", true);
        let fz: f64 = p.uniform("fz", 1000.0..8000.0, true);
        // A default method (LinearTyre's stiffness) and an overriding one.
        p.gradient(
            (l, fz),
            |a: &(LinearTyre, f64)| a.0.stiffness(a.1),
            |a: &(LinearTyre, f64), d: &(LinearTyre, f64)| a.0.stiffness_jvp(a.1, &d.0, d.1),
            |a: &(LinearTyre, f64), w: &f64| a.0.stiffness_vjp(a.1, *w),
        );
        p.gradient(
            (t, fz),
            |a: &(MagicTyre, f64)| axle_fy(&a.0, 0.05, a.1),
            |a: &(MagicTyre, f64), d: &(MagicTyre, f64)| {
                axle_fy_jvp(&a.0, 0.05, a.1, &d.0, 0.0, d.1)
            },
            |a: &(MagicTyre, f64), w: &f64| {
                let (y, (bt, _, bfz)) = axle_fy_vjp(&a.0, 0.05, a.1, *w);
                (y, (bt, bfz))
            },
        );
    }
}

#[test]
fn derivatives_agree_with_central_differences_of_the_concrete_caller() {
    let car = Car {
        front: MagicTyre {
            b: 10.0,
            c: 1.5,
            mu: 1.0,
        },
        rear: MagicTyre {
            b: 11.0,
            c: 1.4,
            mu: 0.95,
        },
        mass: 1500.0,
        yaw_inertia: 2500.0,
        lf: 1.2,
        lr: 1.5,
        speed: 25.0,
    };
    let x = [0.1, 0.05];
    let (_, (_, d_car)) = magic_yaw_accel_vjp(x, &car, 1.0);
    let h = 1e-6;
    let at = |b: f64| {
        let mut c = car;
        c.rear.b = b;
        magic_yaw_accel(x, &c)
    };
    let fd = (at(11.0 + h) - at(11.0 - h)) / (2.0 * h);
    assert!(
        (d_car.rear.b - fd).abs() <= 1e-6 * fd.abs(),
        "{} vs {fd}",
        d_car.rear.b
    );
    assert_eq!(
        (car.front.label(), LinearTyre { k: 1.0 }.label()),
        ("magic formula", "linear")
    );
}

/// An impl that overrides a default without differentiating it
/// (`#[differentiable(skip)]`) would inherit the default's derivative
/// beside its own value: the default's companions refuse, loudly.
#[derive(Clone, Copy, Debug, Tangent)]
pub struct Stiff {
    pub k: f64,
}

#[differentiable]
impl TyreModel for Stiff {
    fn fy(&self, alpha: f64, fz: f64) -> f64 {
        -self.k * alpha.tanh() * fz
    }

    #[differentiable(skip)]
    fn stiffness(&self, fz: f64) -> f64 {
        self.k * fz
    }

    #[differentiable(skip)]
    fn label(&self) -> &'static str {
        "stiff"
    }
}

#[test]
fn a_skipped_override_of_a_default_is_refused() {
    let t = Stiff { k: 10.0 };
    let r = std::panic::catch_unwind(|| t.stiffness_jvp(4000.0, &Stiff { k: 1.0 }, 0.0));
    let msg = r.unwrap_err().downcast_ref::<String>().cloned().unwrap();
    assert!(msg.contains("`stiffness` is overridden"), "{msg}");
    let r = std::panic::catch_unwind(|| t.stiffness_vjp(4000.0, 1.0));
    assert!(r.is_err());
    // A default not overridden differentiates as before.
    let l = LinearTyre { k: 10.0 };
    assert_eq!(
        l.stiffness_jvp(4000.0, &LinearTyre { k: 1.0 }, 0.0).0,
        l.stiffness(4000.0)
    );
}

/// The methods of a trait's `impl` annotated one by one (the trait itself
/// annotated), and a private method of an inherent `impl` called by a
/// public one.
mod one_by_one {
    use adrift::{Tangent, differentiable};

    #[differentiable]
    pub trait Spring {
        fn force(&self, x: f64) -> f64;
    }

    #[derive(Clone, Copy, Debug, Tangent)]
    pub struct Cubic {
        pub k: f64,
        pub k3: f64,
    }

    impl Spring for Cubic {
        #[differentiable]
        fn force(&self, x: f64) -> f64 {
            self.k * x + self.k3 * x * x * x
        }
    }

    impl Cubic {
        #[differentiable]
        fn stiffness(&self, x: f64) -> f64 {
            self.k + 3.0 * self.k3 * x * x
        }

        #[differentiable]
        pub fn energy_rate(&self, x: f64, v: f64) -> f64 {
            self.force(x) * v + 0.0 * self.stiffness(x)
        }
    }

    #[test]
    fn methods_annotated_alone_differentiate() {
        let s = Cubic { k: 2.0, k3: 0.5 };
        let (f, (ds, dx)) = s.force_vjp(1.5, 1.0);
        assert_eq!(f, s.force(1.5));
        assert_eq!((ds.k, ds.k3), (1.5, 1.5f64.powi(3)));
        assert!((dx - s.stiffness(1.5)).abs() < 1e-12);
        let (_, (ds, _, dv)) = s.energy_rate_vjp(1.5, 2.0, 1.0);
        assert_eq!(dv, s.force(1.5));
        assert_eq!(ds.k, 3.0);
    }
}
