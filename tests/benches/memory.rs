//! The adjoint's memory and recompute cost against the step count, with
//! and without a checkpoint budget: `cargo bench -p adrift-tests --bench memory`.
//! The seed's 1° step steer is forced to take 10³…10⁶ equal Dopri5 steps;
//! bytes are the peak held from the start of `simulate` to the end of the
//! adjoint (a counting allocator), the recompute factor is the right-hand
//! sides the reverse pass evaluated to replay steps over those of the
//! forward run.

use adrift::ode::{Method, Options, adjoint_final, simulate};
use adrift_tests::alloc::{Counting, measure};
use adrift_tests::models::{StepSteer, StepSteerModel};
use adrift_vehicle::single_track::Vehicle;
use std::time::Instant;

#[global_allocator]
static ALLOC: Counting = Counting;

fn main() {
    let p = StepSteer {
        car: Vehicle::sedan(),
        steer: 1.0_f64.to_radians(),
    };
    let quick = std::env::args().any(|a| a == "--quick");
    let sizes: &[usize] = if quick {
        &[1_000, 10_000, 100_000]
    } else {
        &[1_000, 10_000, 100_000, 1_000_000]
    };
    println!("| steps | budget | peak bytes | bytes/step | replay factor | forward+adjoint |");
    println!("|---:|---:|---:|---:|---:|---:|");
    for &steps in sizes {
        for budget in [None, Some(32), Some(256)] {
            let h = 4.0 / steps as f64;
            let opts = Options {
                rtol: 1e-6,
                atol: 1e-8,
                h0: Some(h),
                max_step: h,
                max_steps: 2 * steps,
                max_checkpoints: budget,
                ..Options::default()
            };
            let start = Instant::now();
            let ((fwd, grad), usage) = measure(|| {
                let sol = simulate(
                    &StepSteerModel,
                    (0.0, 4.0),
                    [0.0; 2],
                    &p,
                    Method::Dopri5,
                    &opts,
                    &[],
                )
                .expect("forward run");
                let g = adjoint_final(&StepSteerModel, &sol, &p, [0.0, 1.0]).expect("adjoint");
                (sol.stats, g.stats)
            });
            let secs = start.elapsed().as_secs_f64();
            println!(
                "| {steps} | {} | {} | {:.1} | {:.2} | {:.1} ms |",
                budget.map_or("none".to_string(), |b| b.to_string()),
                usage.peak_bytes,
                usage.peak_bytes as f64 / steps as f64,
                grad.rhs_evals as f64 / fwd.rhs_evals as f64,
                secs * 1e3
            );
        }
    }
}
