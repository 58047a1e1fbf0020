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
    // (A cursor holds the state, the FSAL stage, and the probe: its
    // tangent, forcing and first stage, and the fixed-step watch's last two
    // probe values.)
    assert!(b5 <= 20 * 1024, "{b5} bytes");
    assert!(b5 <= b4 + 256, "{b4} → {b5} bytes");
}

/// A budget far too small for the run is refused by the adjoint at once,
/// with the budget that would do, instead of replaying each step hundreds
/// of times (two checkpoints over 480 000 steps ran past 30 s).
#[test]
fn a_budget_too_small_for_the_run_is_refused_up_front() {
    use adrift::ode::{MAX_REPLAYS, Method, Options, Problem, Seed};
    use adrift_tests::models::{StepSteer, StepSteerModel};
    use adrift_vehicle::single_track::Vehicle;
    let p = StepSteer {
        car: Vehicle::sedan(),
        steer: 0.01,
    };
    let h = 4.0 / 200_000.0;
    let opts = Options {
        h0: Some(h),
        max_step: h,
        max_checkpoints: Some(2),
        ..Options::default()
    };
    let sol = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve()
        .unwrap();
    let err = sol.adjoint(Seed::final_state([0.0, 1.0])).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("raise max_checkpoints to"), "{msg}");
    assert!(msg.contains(&format!("at most {MAX_REPLAYS}")), "{msg}");
    // The budget it names works, within the replay limit.
    let need: usize = msg
        .split("raise max_checkpoints to ")
        .nth(1)
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    let sol = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(&Options {
            max_checkpoints: Some(need),
            ..opts
        })
        .solve()
        .unwrap();
    let g = sol.adjoint(Seed::final_state([0.0, 1.0])).unwrap();
    assert!(g.stats.rhs_evals <= MAX_REPLAYS * sol.stats.rhs_evals);
}
