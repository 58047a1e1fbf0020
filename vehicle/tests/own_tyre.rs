//! The single-track car on a tyre model of one's own: a user implements
//! [`LateralTyre`] for a brush-like tyre, puts it on the car
//! (`Vehicle<Brush>`), and gets the right-hand side's derivatives to
//! second order and a step steer's design sensitivities from the
//! integrator — d(yaw rate at 3 s)/d(rear tyre stiffness) by the adjoint,
//! against central differences of whole re-runs.

use adrift::ode::{Options, Problem, Seed};
use adrift::{Tangent, differentiable, rhs};
use adrift_vehicle::single_track::{self, Vehicle};
use adrift_vehicle::tyre::LateralTyre;

/// A tyre linear in slip up to a friction limit, smoothed by `tanh`.
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct Brush {
    /// Cornering stiffness, N/rad.
    pub stiffness: f64,
    /// Friction coefficient.
    pub mu: f64,
}

#[differentiable]
impl LateralTyre for Brush {
    #[differentiable(order = 2)]
    fn fy(&self, alpha: f64, fz: f64) -> f64 {
        let limit = self.mu * fz;
        -limit * (self.stiffness * alpha / limit).tanh()
    }
}

/// The step steer of the car on brush tyres.
#[derive(Clone, Copy, Debug, Tangent)]
pub struct Step {
    pub car: Vehicle<Brush>,
    pub steer: f64,
}

#[differentiable]
pub fn step(_t: f64, x: [f64; 2], p: &Step) -> [f64; 2] {
    single_track::rhs(x, p.steer, &p.car)
}
rhs!(StepModel = step; 2, Step);

fn brush_car() -> Vehicle<Brush> {
    let front = Brush {
        stiffness: 80_000.0,
        mu: 1.0,
    };
    let rear = Brush {
        stiffness: 110_000.0,
        mu: 1.0,
    };
    Vehicle {
        front_tyre: front,
        rear_tyre: rear,
        ..Vehicle::sedan().with_tyres(front)
    }
}

/// The step steer for 3 s at tight tolerances.
fn run(p: Step) -> adrift::ode::Run<'static, StepModel, 2> {
    let opts = Options {
        rtol: 1e-10,
        atol: 1e-12,
        ..Options::default()
    };
    Problem::new(&StepModel, (0.0, 3.0), [0.0; 2], p)
        .options(opts)
        .solve()
        .unwrap()
}

fn yaw_rate_at_3s(p: Step) -> f64 {
    run(p).final_state[1]
}

#[test]
fn a_step_steers_design_sensitivity_is_that_of_whole_re_runs() {
    let p = Step {
        car: brush_car(),
        steer: 1f64.to_radians(),
    };
    let g = run(p).adjoint(Seed::final_state([0.0, 1.0])).unwrap();
    let (k, h) = (p.car.rear_tyre.stiffness, 10.0);
    let at = |s: f64| {
        let mut q = p;
        q.car.rear_tyre.stiffness = k + s;
        yaw_rate_at_3s(q)
    };
    let fd = (at(h) - at(-h)) / (2.0 * h);
    let adj = g.p.car.rear_tyre.stiffness;
    // A stiffer rear tyre: more understeer, less yaw rate.
    assert!(adj < 0.0);
    assert!(
        (adj - fd).abs() <= 1e-6 * fd.abs(),
        "adjoint {adj} against central differences {fd}"
    );
    // And the front friction, which a 1° step barely reaches.
    let mu = |s: f64| {
        let mut q = p;
        q.car.front_tyre.mu = 1.0 + s;
        yaw_rate_at_3s(q)
    };
    let fd = (mu(1e-4) - mu(-1e-4)) / 2e-4;
    let adj = g.p.car.front_tyre.mu;
    assert!((adj - fd).abs() <= 1e-6 * fd.abs().max(1e-9), "{adj} {fd}");
}

#[test]
fn the_right_hand_side_has_second_derivatives_in_the_tyre() {
    let car = brush_car();
    let x = [-0.3, 0.12];
    let mut dcar = <Vehicle<Brush>>::zero();
    dcar.front_tyre.stiffness = 1000.0;
    // H·v for a direction in the front stiffness, against differences of
    // the gradient of ṙ.
    let (_, (hx, _, hcar)) = single_track::rhs_hvp(x, 0.02, &car, [0.0; 2], 0.0, &dcar, [0.0, 1.0]);
    let grad = |s: f64| {
        let mut c = car;
        c.front_tyre.stiffness += s * 1000.0;
        single_track::rhs_vjp(x, 0.02, &c, [0.0, 1.0]).1
    };
    let (a, b) = (grad(1e-3), grad(-1e-3));
    let fd = |u: f64, v: f64| (u - v) / 2e-3;
    for (i, h) in hx.iter().enumerate() {
        let want = fd(a.0[i], b.0[i]);
        assert!(
            (h - want).abs() <= 1e-6 * want.abs().max(1e-12),
            "{i}: {h} {want}"
        );
    }
    let want = fd(a.2.front_tyre.mu, b.2.front_tyre.mu);
    assert!((hcar.front_tyre.mu - want).abs() <= 1e-6 * want.abs().max(1e-12));
}
