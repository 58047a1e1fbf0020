//! The adjoint's memory, pinned by byte counts: without a budget it grows
//! with the step count; with `max_checkpoints` it does not (binomial
//! checkpointing holds at most the checkpoints and as many slots), and the
//! gradient is the same.

use adrift::ode::{Method, Options, adjoint_final, simulate};
use adrift_tests::alloc::{Counting, measure};
use adrift_tests::models::{StepSteer, StepSteerModel};
use adrift_vehicle::single_track::Vehicle;

#[global_allocator]
static ALLOC: Counting = Counting;

/// The seed's 1° step steer forced to take `steps` equal steps; returns the
/// gradient of the final yaw rate and the peak bytes of forward + reverse.
fn run(steps: usize, budget: Option<usize>) -> (Vec<f64>, usize) {
    let p = StepSteer {
        car: Vehicle::sedan(),
        steer: 1.0_f64.to_radians(),
    };
    let t1 = 4.0;
    let h = t1 / steps as f64;
    let opts = Options {
        rtol: 1e-6,
        atol: 1e-8,
        h0: Some(h),
        max_step: h,
        max_steps: 2 * steps,
        max_checkpoints: budget,
        ..Options::default()
    };
    let (grad, usage) = measure(|| {
        let sol = simulate(
            &StepSteerModel,
            (0.0, t1),
            [0.0; 2],
            &p,
            Method::Dopri5,
            &opts,
            &[],
        )
        .unwrap();
        assert!(sol.steps().abs_diff(steps) <= 1, "{} steps", sol.steps());
        adjoint_final(&StepSteerModel, &sol, &p, [0.0, 1.0]).unwrap()
    });
    (adrift::flatten(&grad.p), usage.peak_bytes)
}

#[test]
fn checkpoint_budget_bounds_memory() {
    let (g4, full4) = run(10_000, None);
    let (g5, full5) = run(100_000, None);
    let (b4_grad, b4) = run(10_000, Some(32));
    let (b5_grad, b5) = run(100_000, Some(32));
    eprintln!("full {full4} / {full5}, budget 32: {b4} / {b5} bytes");
    assert_eq!(g4, b4_grad);
    assert_eq!(g5, b5_grad);
    // Full memory: about (N + 2)·8 = 32 bytes per step, growing with the steps.
    assert!(full5 >= 32 * 100_000, "{full5} bytes");
    assert!(full5 >= 5 * full4, "{full4} → {full5} bytes");
    // With 32 checkpoints: 2·32 states of the controller and the replay,
    // a few KiB, the same for ten times the steps.
    assert!(b5 <= 8 * 1024, "{b5} bytes");
    assert!(b5 <= b4 + 256, "{b4} → {b5} bytes");
}
