//! The adjoint's memory, pinned by byte counts: without a budget it grows
//! with the step count; with `max_checkpoints` it does not (binomial
//! checkpointing holds at most the checkpoints and as many slots), and the
//! gradient is the same.

use adrift_tests::alloc::Counting;
use adrift_tests::bench::adjoint_memory;

#[global_allocator]
static ALLOC: Counting = Counting;

/// The seed's 1° step steer forced to take `steps` equal steps; returns the
/// gradient of the final yaw rate and the peak bytes of forward + reverse.
fn run(steps: usize, budget: Option<usize>) -> (Vec<f64>, usize) {
    let r = adjoint_memory(steps, budget);
    assert!(r.accepted.abs_diff(steps) <= 1, "{} steps", r.accepted);
    (r.gradient, r.peak_bytes)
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
