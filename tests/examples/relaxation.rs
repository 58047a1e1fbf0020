//! Another vehicle model on adrift, outside `adrift-vehicle`: the
//! single-track model with first-order tyre relaxation. Each axle's
//! lateral force lags its steady (magic-formula) value with relaxation
//! length σ, `σ/U · Ḟy = Fy_ss(α) − Fy`, so the state is
//! `[v, r, Fy_f, Fy_r]` and the relaxation lengths are design parameters
//! beside the vehicle's.
//!
//! The model is one annotated function that reuses the vehicle crate's
//! differentiable `pacejka`; one `rhs!` line hands it to the integrator,
//! which then gives the gradient of the final yaw rate with respect to
//! every parameter by the discrete adjoint, and by forward sensitivities.
//!
//! ```text
//! cargo run --release -p adrift-tests --example relaxation
//! ```

use adrift::ode::{Method, Options, Problem, Seed};
use adrift::{Tangent, differentiable, rhs};
use adrift_vehicle::GRAVITY;
use adrift_vehicle::manoeuvre::{Settings, step_steer};
use adrift_vehicle::single_track::Vehicle;
use adrift_vehicle::tyre;

/// The parameters: the vehicle, the held steer (rad) and the relaxation
/// lengths (m) of the front and rear tyres.
#[derive(Clone, Copy, Debug, Tangent)]
pub struct Relaxed {
    pub car: Vehicle,
    pub steer: f64,
    pub sigma_f: f64,
    pub sigma_r: f64,
}

/// `[v̇, ṙ, Ḟy_f, Ḟy_r]` under a held steer.
#[differentiable]
pub fn relaxed(_t: f64, x: [f64; 4], p: &Relaxed) -> [f64; 4] {
    let [v, r, fy_f, fy_r] = x;
    let l = p.car.lf + p.car.lr;
    let u = p.car.speed;
    let fz_f = p.car.mass * GRAVITY * p.car.lr / l;
    let fz_r = p.car.mass * GRAVITY * p.car.lf / l;
    let alpha_f = (v + p.car.lf * r).atan2(u) - p.steer;
    let alpha_r = (v - p.car.lr * r).atan2(u);
    let steady_f = tyre::pacejka(alpha_f, fz_f, &p.car.front_tyre);
    let steady_r = p.car.rear_scale * tyre::pacejka(alpha_r, fz_r, &p.car.rear_tyre);
    [
        (fy_f + fy_r) / p.car.mass - u * r,
        (p.car.lf * fy_f - p.car.lr * fy_r) / p.car.yaw_inertia,
        u / p.sigma_f * (steady_f - fy_f),
        u / p.sigma_r * (steady_r - fy_r),
    ]
}
rhs!(pub RelaxedModel = relaxed; 4, Relaxed);

/// What the example computes.
#[derive(Debug)]
pub struct Report {
    pub yaw_rate: f64,
    /// `d r(T)/d p` by the adjoint and by forward sensitivities, with
    /// central differences, for every parameter: `(name, adjoint, forward, fd)`.
    pub gradient: Vec<(String, f64, f64, f64)>,
    /// The same step steer on the unrelaxed model, and on this one with
    /// σ → 1 mm (which must approach it).
    pub unrelaxed_yaw_rate: f64,
    pub nearly_unrelaxed_yaw_rate: f64,
    pub steps: usize,
}

/// A 2° step steer on the sedan with 0.5 m (front) and 0.6 m (rear)
/// relaxation lengths, yaw rate at 0.5 s (mid-transient, where the lag
/// matters).
pub fn run() -> Result<Report, Box<dyn std::error::Error>> {
    let p = Relaxed {
        car: Vehicle::sedan(),
        steer: 2f64.to_radians(),
        sigma_f: 0.5,
        sigma_r: 0.6,
    };
    let t_end = 0.5;
    let opts = Options {
        rtol: 1e-10,
        atol: 1e-10,
        ..Options::default()
    };
    let solve = |p: &Relaxed| {
        Problem::new(&RelaxedModel, (0.0, t_end), [0.0; 4], *p)
            .method(Method::Dopri5)
            .options(&opts)
            .solve()
    };
    let sol = solve(&p)?;
    let adjoint = sol.adjoint(Seed::final_state([0.0, 1.0, 0.0, 0.0]))?.p;
    // Forward mode: every parameter direction in one pass over the steps.
    let names = adrift::names::<Relaxed>("");
    let base = adrift::flatten(&p);
    let directions: Vec<([f64; 4], Relaxed)> = (0..names.len())
        .map(|i| {
            let mut e = vec![0.0; names.len()];
            e[i] = 1.0;
            ([0.0; 4], Relaxed::read_flat(&e))
        })
        .collect();
    let (_, tangents) = Problem::new(&RelaxedModel, (0.0, t_end), [0.0; 4], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve_jvp(&directions)?;
    let mut gradient = Vec::new();
    for (i, (name, adj)) in names.iter().zip(adrift::flatten(&adjoint)).enumerate() {
        let h = 1e-5 * base[i].abs().max(1e-3);
        let at = |d: f64| -> Result<f64, adrift::Error> {
            let mut v = base.clone();
            v[i] += d;
            Ok(solve(&Relaxed::read_flat(&v))?.final_state[1])
        };
        let fd = (at(h)? - at(-h)?) / (2.0 * h);
        gradient.push((name.clone(), adj, tangents.final_state[i][1], fd));
    }
    let unrelaxed = step_steer(&p.car, p.steer, t_end, &Settings::default())?;
    let stiff = Relaxed {
        sigma_f: 1e-3,
        sigma_r: 1e-3,
        ..p
    };
    let nearly = solve(&stiff)?;
    Ok(Report {
        yaw_rate: sol.final_state[1],
        gradient,
        unrelaxed_yaw_rate: unrelaxed.yaw_rate,
        nearly_unrelaxed_yaw_rate: nearly.final_state[1],
        steps: sol.stats.accepted,
    })
}

#[allow(dead_code)] // the tests include this file for `run`
fn main() {
    let r = match run() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("relaxation: {e}");
            std::process::exit(2);
        }
    };
    println!(
        "2° step steer with tyre relaxation (σ_f 0.5 m, σ_r 0.6 m): yaw rate at 0.5 s {:.4} deg/s ({} steps)",
        r.yaw_rate.to_degrees(),
        r.steps
    );
    println!(
        "  without relaxation {:.4} deg/s; with σ = 1 mm {:.4} deg/s",
        r.unrelaxed_yaw_rate.to_degrees(),
        r.nearly_unrelaxed_yaw_rate.to_degrees()
    );
    println!("  d r(0.5 s) / d parameter:");
    println!(
        "    {:<18} {:>14} {:>14} {:>14}",
        "parameter", "adjoint", "forward", "central diff."
    );
    for (n, a, f, d) in &r.gradient {
        println!("    {n:<18} {a:>+14.6e} {f:>+14.6e} {d:>+14.6e}");
    }
}
