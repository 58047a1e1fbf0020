//! The adjoint's memory and recompute cost against the step count, with
//! and without a checkpoint budget: `cargo bench -p adrift-tests --bench memory`.
//! The seed's 1° step steer is forced to take 10³…10⁶ equal Dopri5 steps;
//! bytes are the peak held from the start of `solve` to the end of the
//! adjoint (a counting allocator), the recompute factor is the right-hand
//! sides the reverse pass evaluated to replay steps over those of the
//! forward run.

use adrift_tests::alloc::Counting;
use adrift_tests::bench::adjoint_memory;

#[global_allocator]
static ALLOC: Counting = Counting;

fn main() {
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
            let r = adjoint_memory(steps, budget);
            println!(
                "| {steps} | {} | {} | {:.1} | {:.2} | {:.1} ms |",
                budget.map_or("none".to_string(), |b| b.to_string()),
                r.peak_bytes,
                r.peak_bytes as f64 / steps as f64,
                r.replay_factor,
                r.seconds * 1e3
            );
        }
    }
}
