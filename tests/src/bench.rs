//! Helpers of the benchmarks: a round-robin median-of-batches timer, the adjoint
//! memory measurement the memory and perf benches share, and a
//! deterministic sampler of random vehicles.

use crate::alloc::measure;
use crate::models::{StepSteer, StepSteerModel};
use crate::uniform_stream;
use adrift::ode::{Method, Options, Problem, Seed};
use adrift_vehicle::single_track::Vehicle;
use adrift_vehicle::tyre::Tyre;
use std::time::{Duration, Instant};

/// Timings taken round-robin: each round times one batch (≥ 2 ms) of every
/// row in turn, and a row's result is its median over the rounds. A burst
/// of load on a shared machine then spreads over all rows instead of
/// inflating whichever row it hit, so ratios between rows stay honest.
#[derive(Default)]
pub struct Interleaved<'a> {
    rows: Vec<Row<'a>>,
}

struct Row<'a> {
    name: String,
    f: Box<dyn FnMut() + 'a>,
    batch: u32,
    times: Vec<Duration>,
}

impl<'a> Interleaved<'a> {
    /// Adds a row; `f` runs once to warm up and once to size its batch.
    pub fn add(&mut self, name: &str, mut f: impl FnMut() + 'a) -> usize {
        f();
        let start = Instant::now();
        f();
        let once = start.elapsed().max(Duration::from_nanos(1));
        let batch =
            (Duration::from_millis(2).as_nanos() / once.as_nanos()).clamp(1, 1 << 24) as u32;
        self.rows.push(Row {
            name: name.to_string(),
            f: Box::new(f),
            batch,
            times: Vec::new(),
        });
        self.rows.len() - 1
    }

    /// Runs `rounds` rounds and returns each row's name and median time.
    pub fn run(mut self, rounds: usize) -> Vec<(String, Duration)> {
        for _ in 0..rounds.max(1) {
            for r in &mut self.rows {
                let start = Instant::now();
                for _ in 0..r.batch {
                    (r.f)();
                }
                r.times.push(start.elapsed() / r.batch);
            }
        }
        self.rows
            .into_iter()
            .map(|mut r| {
                r.times.sort();
                (r.name, r.times[r.times.len() / 2])
            })
            .collect()
    }
}

/// One row of the adjoint memory table.
#[derive(Clone, Debug)]
pub struct MemoryRow {
    pub steps: usize,
    pub budget: Option<usize>,
    /// Peak bytes held from the start of `solve` to the end of the adjoint.
    pub peak_bytes: usize,
    /// Right-hand sides the reverse pass evaluated to replay steps, over
    /// those of the forward run.
    pub replay_factor: f64,
    pub seconds: f64,
    /// The steps the forward run took (the requested count, ±1 for the
    /// last one) and the gradient of the final yaw rate.
    pub accepted: usize,
    pub gradient: Vec<f64>,
}

/// The seed's 1° step steer forced to take `steps` equal Dopri5 steps,
/// forward and adjoint, with at most `budget` checkpoints (needs
/// [`crate::alloc::Counting`] as the global allocator for the bytes).
pub fn adjoint_memory(steps: usize, budget: Option<usize>) -> MemoryRow {
    let p = StepSteer {
        car: Vehicle::sedan(),
        steer: 1.0_f64.to_radians(),
    };
    let h = 4.0 / steps as f64;
    let opts = Options {
        rtol: 1e-6,
        atol: 1e-8,
        h0: Some(h),
        max_step: h,
        max_steps: 2 * steps,
        max_checkpoints: budget,
        // The checkpoints' memory alone: with its steps forced, the
        // audit's run would take the same ones.
        audit: adrift::ode::Audit::Off,
        ..Options::default()
    };
    let start = Instant::now();
    let ((fwd, grad), usage) = measure(|| {
        let sol = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p)
            .method(Method::Dopri5)
            .options(&opts)
            .solve()
            .expect("forward run");
        let g = sol.adjoint(Seed::final_state([0.0, 1.0])).expect("adjoint");
        (sol.stats, g)
    });
    MemoryRow {
        steps,
        budget,
        peak_bytes: usage.peak_bytes,
        replay_factor: grad.stats.rhs_evals as f64 / fwd.rhs_evals as f64,
        seconds: start.elapsed().as_secs_f64(),
        accepted: fwd.accepted,
        gradient: adrift::flatten(&grad.p),
    }
}

/// A random car from a city car to a van at 10–40 m/s (the proptest
/// strategies' ranges, narrower in speed), deterministic in `seed`.
pub fn random_vehicle(seed: u64) -> Vehicle {
    let mut u = uniform_stream(seed);
    let mut between = |lo: f64, hi: f64| lo + (hi - lo) * 0.5 * (u() + 1.0);
    let mut tyre = || Tyre {
        b: between(4.0, 16.0),
        c: between(1.1, 1.9),
        e: between(-1.0, 1.0),
        mu: between(0.5, 1.3),
    };
    let (front_tyre, rear_tyre) = (tyre(), tyre());
    Vehicle {
        mass: between(800.0, 3000.0),
        yaw_inertia: between(800.0, 5000.0),
        lf: between(0.8, 2.0),
        lr: between(0.8, 2.0),
        speed: between(10.0, 40.0),
        front_tyre,
        rear_tyre,
        rear_scale: between(0.5, 2.0),
    }
}
