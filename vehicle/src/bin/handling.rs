//! `handling`: the yaw-plane handling study on the built-in sedan.
//!
//! Until the integrator lands this is a demonstration of the derivative
//! machinery on the study's model: the cornering stiffnesses by forward
//! mode, linear understeer theory, and the Jacobian and parameter gradient
//! of the single-track right-hand side by forward and reverse mode.

use adrift::Tangent;
use adrift_vehicle::single_track::{self, Vehicle};
use adrift_vehicle::tyre::{self, Tyre};
use std::process::ExitCode;

fn main() -> ExitCode {
    if std::env::args().len() > 1 {
        eprintln!("handling: this demonstration takes no arguments");
        return ExitCode::from(2);
    }
    let car = Vehicle::sedan();
    let l = car.lf + car.lr;
    println!("adrift handling demonstration — the seed study's sedan");
    println!(
        "  mass {} kg, yaw inertia {} kg m², lf {} m, lr {} m, speed {} m/s",
        car.mass, car.yaw_inertia, car.lf, car.lr, car.speed
    );

    // Cornering stiffness = -dFy/dalpha at zero slip, by forward mode.
    let stiffness = |fz: f64, t: &Tyre| -tyre::pacejka_jvp(0.0, fz, t, 1.0, 0.0, &Tyre::ZERO).1;
    let (fz_f, fz_r) = (car.front_axle_load(), car.rear_axle_load());
    let c_f = stiffness(fz_f, &car.front_tyre);
    let c_r = car.rear_scale * stiffness(fz_r, &car.rear_tyre);
    println!("\ncornering stiffness by forward mode (B·C·μ·Fz in brackets):");
    println!(
        "  front {c_f:.0} N/rad [{:.0}], rear {c_r:.0} N/rad [{:.0}]",
        car.front_tyre.b * car.front_tyre.c * car.front_tyre.mu * fz_f,
        car.rear_tyre.b * car.rear_tyre.c * car.rear_tyre.mu * fz_r
    );
    let k_us = car.mass / l * (car.lr / c_f - car.lf / c_r);
    let kind = if k_us > 0.0 {
        "understeer"
    } else {
        "oversteer"
    };
    println!("  understeer gradient K_us = {k_us:.5} rad/(m/s²) -> {kind}");
    let u = car.speed;
    println!(
        "  linear steady yaw-rate gain U/(L + K_us U²) = {:.3} 1/s",
        u / (l + k_us * u * u)
    );

    // The right-hand side at rest with 1° of steer: Jacobian by JVP columns
    // and by VJP rows, which must be transposes of each other.
    let x = [0.0, 0.0];
    let steer = 1.0_f64.to_radians();
    let mut jac = [[0.0; 2]; 2];
    for (j, col) in (0..2).map(|j| {
        let mut e = [0.0; 2];
        e[j] = 1.0;
        (
            j,
            single_track::rhs_jvp(x, steer, &car, e, 0.0, &Vehicle::zero()).1,
        )
    }) {
        jac[0][j] = col[0];
        jac[1][j] = col[1];
    }
    let mut worst: f64 = 0.0;
    for (i, row) in jac.iter().enumerate() {
        let mut w = [0.0; 2];
        w[i] = 1.0;
        let (_, (bar_x, _, _)) = single_track::rhs_vjp(x, steer, &car, w);
        for j in 0..2 {
            worst = worst.max((bar_x[j] - row[j]).abs());
        }
    }
    println!("\nJacobian of [dv/dt, dr/dt] w.r.t. [v, r] at rest, 1° steer (forward mode):");
    for row in &jac {
        println!("  [{:>10.4} {:>10.4}]", row[0], row[1]);
    }
    println!("  reverse mode gives its transpose to {worst:.1e}");

    // d(dr/dt)/d(every parameter) in one reverse pass.
    let (_, (_, d_steer, d_car)) = single_track::rhs_vjp(x, steer, &car, [0.0, 1.0]);
    let names = adrift::names::<Vehicle>("");
    let values = adrift::flatten(&d_car);
    println!("\nd(dr/dt)/d(parameter) at the start of a 1° step steer (one reverse pass):");
    println!("  {:<14} {:>12.5e}", "steer", d_steer);
    for (n, v) in names.iter().zip(&values) {
        println!("  {n:<14} {v:>12.5e}");
    }
    debug_assert_eq!(values.len(), Vehicle::DIM);
    ExitCode::SUCCESS
}
