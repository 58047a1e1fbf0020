//! A model written the way a chassis engineer writes one, integrated through
//! `adrift::ode`: a four-wheel yaw-plane car whose tyre is a method of its
//! coefficient struct, whose wheels carry `steered` / `driven` flags and are
//! summed in an `enumerate` loop, whose drive force comes from an engine-map
//! lookup table, whose slip ratio is found by a Newton iteration that
//! `break`s when converged, and whose combined-slip weight is a closure.
//!
//! The gradient of the final yaw rate with respect to every parameter, by
//! the discrete adjoint and by forward sensitivities, agrees to round-off,
//! and with central differences of the whole simulation.

use adrift::ode::{Method, Options, Problem, Seed};
use adrift::{Tangent, differentiable, rhs};

/// Magic-formula coefficients; the forces are its methods.
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct Tyre {
    pub b: f64,
    pub c: f64,
    pub e: f64,
    pub mu: f64,
}

impl Tyre {
    /// Pure-slip force for a slip `s` (angle or ratio) and load `fz`.
    #[differentiable]
    pub fn pure(&self, s: f64, fz: f64) -> f64 {
        let x = self.b * s;
        self.mu * fz * (self.c * (x - self.e * (x - x.atan())).atan()).sin()
    }

    /// The slip ratio at which the pure longitudinal force meets `demand`:
    /// Newton from zero, stopping when the residual is at round-off.
    #[differentiable]
    pub fn slip_for(&self, demand: f64, fz: f64) -> f64 {
        let mut k = 0.0;
        for _ in 0..30 {
            let r = self.pure(k, fz) - demand;
            if r.abs() < 1e-12 * fz {
                break;
            }
            // The slope by the tyre's own JVP would be exact too; a secant
            // of the force keeps this an ordinary function.
            let h = 1e-7;
            let slope = (self.pure(k + h, fz) - self.pure(k - h, fz)) / (2.0 * h);
            k -= r / slope;
        }
        k
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct Wheel {
    /// Position ahead of the centre of mass (m) and to the left (m).
    pub x: f64,
    pub y: f64,
    pub steered: bool,
    pub driven: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct Car {
    pub wheels: [Wheel; 4],
    pub tyre: Tyre,
    pub mass: f64,
    pub inertia: f64,
    pub speed: f64,
    pub steer: f64,
    /// Engine speed (rpm) and the share of the map's torque used.
    pub rpm: f64,
    pub throttle: f64,
}

/// Engine torque (N m) every 1000 rpm.
const TORQUE: [f64; 7] = [0.0, 140.0, 220.0, 265.0, 280.0, 270.0, 240.0];
const GRAVITY: f64 = 9.81;

/// `[v̇, ṙ]` of the car at constant speed.
#[differentiable]
pub fn double_track(_t: f64, x: [f64; 2], car: &Car) -> [f64; 2] {
    let [v, r] = x;
    let u = car.speed;
    // The engine map: the index is a decision, the weight carries the derivative.
    let z = (car.rpm / 1000.0).clamp(0.0, 5.999);
    let i = z.floor() as usize;
    let torque = TORQUE[i] + (z - i as f64) * (TORQUE[i + 1] - TORQUE[i]);
    let drive = car.throttle * torque * 8.0 / 0.3; // gear × final drive over radius
    let n_driven = car
        .wheels
        .iter()
        .map(|w| if w.driven { 1.0 } else { 0.0 })
        .sum::<f64>();
    // Combined slip: the lateral force falls with the slip ratio.
    let t = car.tyre;
    let weight = |k: f64| (1.2 * (6.0 * k).atan()).cos();
    let wheelbase = car.wheels[0].x - car.wheels[2].x;
    let mut fy_sum = 0.0;
    let mut mz = 0.0;
    for (i, w) in car.wheels.iter().enumerate() {
        // Static load from the axle positions, split left/right.
        let share = if i < 2 {
            -car.wheels[2].x
        } else {
            car.wheels[0].x
        } / wheelbase;
        let fz = 0.5 * car.mass * GRAVITY * share;
        let delta = if w.steered { car.steer } else { 0.0 };
        let alpha = (v + w.x * r).atan2(u - w.y * r) - delta;
        let kappa = if w.driven {
            t.slip_for(drive / n_driven, fz)
        } else {
            0.0
        };
        let fy = -t.pure(alpha, fz) * weight(kappa);
        fy_sum += fy;
        mz += w.x * fy;
    }
    [fy_sum / car.mass - u * r, mz / car.inertia]
}
rhs!(pub NaturalCar = double_track; 2, Car);

fn car() -> Car {
    let w = |x: f64, y: f64, front: bool| Wheel {
        x,
        y,
        steered: front,
        driven: !front,
    };
    Car {
        wheels: [
            w(1.2, 0.8, true),
            w(1.2, -0.8, true),
            w(-1.5, 0.8, false),
            w(-1.5, -0.8, false),
        ],
        tyre: Tyre {
            b: 10.0,
            c: 1.9,
            e: 0.97,
            mu: 1.0,
        },
        mass: 1500.0,
        inertia: 2500.0,
        speed: 25.0,
        steer: 2f64.to_radians(),
        rpm: 3300.0,
        throttle: 0.4,
    }
}

#[test]
fn natural_model_gradients_adjoint_forward_and_fd() {
    let p = car();
    let opts = Options {
        rtol: 1e-10,
        atol: 1e-12,
        ..Options::default()
    };
    let t_end = 0.8;
    let solve = |p: &Car| {
        Problem::new(&NaturalCar, (0.0, t_end), [0.0; 2], *p)
            .method(Method::Dopri5)
            .options(&opts)
            .solve()
    };
    let sol = solve(&p).unwrap();
    let r_end = sol.final_state[1];
    assert!(r_end.abs() > 1e-3, "the car turns: r = {r_end}");
    let adj = sol.adjoint(Seed::final_state([0.0, 1.0])).unwrap().p;
    let n = Car::DIM;
    // The flags are configuration: no slots (4 wheels × 2 + 4 + 6).
    assert_eq!(n, 18);
    let directions: Vec<([f64; 2], Car)> = (0..n)
        .map(|i| {
            let mut e = vec![0.0; n];
            e[i] = 1.0;
            ([0.0; 2], Car::read_flat(&e))
        })
        .collect();
    let (_, tan) = Problem::new(&NaturalCar, (0.0, t_end), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve_jvp(&directions)
        .unwrap();
    let adj = adrift::flatten(&adj);
    let names = adrift::names::<Car>("");
    let largest = adj.iter().fold(0.0f64, |m, g| m.max(g.abs()));
    for i in 0..n {
        let fwd = tan.final_state[i][1];
        assert!(
            (adj[i] - fwd).abs() <= 1e-10 * largest,
            "{}: adjoint {} vs forward {fwd}",
            names[i],
            adj[i]
        );
        // Central differences of the whole run, along the slot (the flags
        // stay as they are: accumulate keeps the primal's passive fields).
        let base = adrift::flatten(&p)[i];
        let h = 1e-5 * base.abs().max(1e-2);
        let at = |s: f64| {
            let mut q = p;
            let mut d = directions[i].1;
            d.scale(s);
            q.accumulate(&d);
            solve(&q).unwrap().final_state[1]
        };
        let fd = (at(h) - at(-h)) / (2.0 * h);
        assert!(
            (adj[i] - fd).abs() <= 1e-6 * largest,
            "{}: adjoint {} vs central difference {fd}",
            names[i],
            adj[i]
        );
    }
    // The configuration matters: with the front wheels driven instead, the
    // same parameters give another yaw rate.
    let mut fwd_drive = p;
    for w in fwd_drive.wheels.iter_mut() {
        w.driven = !w.driven;
    }
    let other = solve(&fwd_drive).unwrap().final_state[1];
    assert!(
        (other - r_end).abs() > 1e-6 * r_end.abs(),
        "{other} vs {r_end}"
    );
    // The throttle reaches the yaw rate only through the Newton slip solve and
    // the combined-slip closure: its derivative is nonzero and was checked above.
    let throttle = names.iter().position(|n| n == "throttle").unwrap();
    assert!(adj[throttle].abs() > 1e-9, "{}", adj[throttle]);
}
