//! What a gradient costs, in one run and one table: generated kernels
//! against their primals, the seed's gradient problem (1° step steer,
//! 25 m/s, 0–4 s, Dopri5 at rtol 1e-9, atol 1e-11) by forward mode, the
//! adjoint, finite differences and num-dual dual numbers, scaling in the
//! parameter count and (a platoon of N cars) in the state dimension, the
//! adjoint's memory with and without a checkpoint budget, the first
//! gradient of a fresh process, throughput on all cores, and a fit's
//! Jacobian by forward columns against adjoint rows.
//!
//! ```text
//! cargo bench -p adrift-tests --bench perf            # quick: about 10 s
//! cargo bench -p adrift-tests --bench perf -- --full  # more samples, 10⁶-step memory row
//! ```
//!
//! Every ratio divides two medians measured in this run. If
//! `tests/benches/perf/python.json` exists (written by
//! `tests/benches/perf/compare.py`, which times diffrax and CasADi on the
//! same problem on the same machine), its medians join the table.

mod dual;
mod fit;
mod solver;
// (Only the companions of most of these are timed.)
#[allow(dead_code)]
mod loops;

use adrift::Tangent;
use adrift::ode::{Method, Options, Problem, Seed};
use adrift_tests::alloc::Counting;
use adrift_tests::bench::{Interleaved, adjoint_memory, random_vehicle};
use adrift_tests::models::{
    Platoon, StepSteer, StepSteerModel, platoon1, platoon4, platoon16, platoon64, yaw_poly16,
    yaw_poly64, yaw_poly256,
};
use adrift_tests::parameter_directions;
use adrift_vehicle::single_track::{self, Vehicle};
use adrift_vehicle::tyre::{self, Tyre};
use rayon::prelude::*;
use std::hint::black_box;
use std::time::{Duration, Instant};

#[global_allocator]
static ALLOC: Counting = Counting;

const T_END: f64 = 4.0;

fn seed() -> StepSteer {
    StepSteer {
        car: Vehicle::sedan(),
        steer: 1.0_f64.to_radians(),
    }
}

fn opts() -> Options {
    Options {
        rtol: 1e-9,
        atol: 1e-11,
        ..Options::default()
    }
}

/// One gradient of the seed problem (all parameters, by the adjoint).
fn try_gradient(p: &StepSteer) -> Result<StepSteer, adrift::Error> {
    gradient_with(p, &opts())
}

/// The seed's gradient with the given options.
fn gradient_with(p: &StepSteer, o: &Options) -> Result<StepSteer, adrift::Error> {
    let sol = Problem::new(&StepSteerModel, (0.0, T_END), [0.0; 2], *p)
        .method(Method::Dopri5)
        .options(o)
        .solve()?;
    Ok(sol.adjoint(Seed::final_state([0.0, 1.0]))?.p)
}

/// The seed's gradient on steps chosen without the probe (what the
/// gradient cost before the probe joined the error control).
fn unprobed_gradient(p: &StepSteer) -> StepSteer {
    let o = Options {
        probe: false,
        ..opts()
    };
    gradient_with(p, &o).expect("the seed problem has a gradient")
}

/// The seed's gradient with every pass audited (`Audit::Auto` does not
/// audit the seed: its probe's gain is 1, under `AUDIT_GAIN`).
fn audited_gradient(p: &StepSteer) -> StepSteer {
    let o = Options {
        audit: adrift::ode::Audit::Always,
        ..opts()
    };
    gradient_with(p, &o).expect("the seed problem has a gradient")
}

/// The seed's gradient by `solve_adjoint` (the forward pass keeps the stages'
/// pullbacks).
fn taped(p: &StepSteer) -> StepSteer {
    Problem::new(&StepSteerModel, (0.0, T_END), [0.0; 2], *p)
        .method(Method::Dopri5)
        .options(opts())
        .solve_adjoint([0.0, 1.0])
        .expect("the seed problem has a gradient")
        .1
        .p
}

/// The peak bytes `solve_adjoint` holds for the seed problem beyond what
/// `solve` alone does (the counting allocator), and its steps.
fn tape_size(p: &StepSteer) -> (usize, usize) {
    let run = || {
        Problem::new(&StepSteerModel, (0.0, T_END), [0.0; 2], *p)
            .method(Method::Dopri5)
            .options(opts())
            .solve_adjoint([0.0, 1.0])
    };
    let (r, with) = adrift_tests::alloc::measure(run);
    let plain = || {
        Problem::new(&StepSteerModel, (0.0, T_END), [0.0; 2], *p)
            .method(Method::Dopri5)
            .options(opts())
            .solve()
    };
    let (_, without) = adrift_tests::alloc::measure(plain);
    let steps = r.map_or(1, |(sol, _)| sol.steps()).max(1);
    (with.peak_bytes.saturating_sub(without.peak_bytes), steps)
}

/// The seed's gradient, which the first-call row and the seed rows time.
fn gradient(p: &StepSteer) -> StepSteer {
    try_gradient(p).expect("the seed problem has a gradient")
}

struct Table {
    rows: Vec<(String, String, String)>,
}

impl Table {
    fn section(&mut self, name: &str) {
        self.rows
            .push((format!("**{name}**"), String::new(), String::new()));
    }
    fn row(&mut self, name: &str, t: Duration, reference: Option<Duration>) {
        let ratio = reference.map_or(String::new(), |r| {
            format!("{:.2}×", t.as_secs_f64() / r.as_secs_f64())
        });
        self.rows.push((name.to_string(), fmt(t), ratio));
    }
    fn text(&mut self, name: &str, value: String, note: String) {
        self.rows.push((name.to_string(), value, note));
    }
    fn print(&self) {
        println!("| run | median | vs reference |");
        println!("|---|---:|---:|");
        for (a, b, c) in &self.rows {
            println!("| {a} | {b} | {c} |");
        }
    }
}

fn fmt(t: Duration) -> String {
    let s = t.as_secs_f64();
    if s < 1e-6 {
        format!("{:.1} ns", s * 1e9)
    } else if s < 1e-3 {
        format!("{:.1} µs", s * 1e6)
    } else if s < 1.0 {
        format!("{:.2} ms", s * 1e3)
    } else {
        format!("{s:.2} s")
    }
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let date = std::process::Command::new("date")
        .args(["-u", "+%Y-%m-%d"])
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default();
    let rustc = std::process::Command::new("rustc")
        .arg("--version")
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default();
    format!("{date}, {cpu}, {cores} cores, {rustc}")
}

/// The parameter directions `e_0 … e_{k−1}` of the step-steer model.
fn directions(k: usize) -> Vec<([f64; 2], StepSteer)> {
    parameter_directions::<StepSteer, 2>(k)
}

struct Targets(Vec<(String, bool)>);

impl Targets {
    fn check(&mut self, what: String, ok: bool) {
        self.0.push((what, ok));
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.iter().any(|a| a == "--first-gradient") {
        // A fresh process: the parent times spawn to exit.
        let g = gradient(&seed());
        std::process::exit(i32::from(!g.car.rear_scale.is_finite()));
    }
    let full = args.iter().any(|a| a == "--full");
    let rounds = if full { 61 } else { 21 };
    // The larger models' groups: fewer rounds, each batch is long already.
    let group_rounds = if full { 21 } else { 9 };
    let mut table = Table { rows: Vec::new() };
    let mut targets = Targets(Vec::new());
    println!("adrift perf: {}\n", machine());

    // 1. Kernels, timed round-robin (Interleaved) so that their ratios
    // share the machine's state.
    table.section("kernels");
    let t = Vehicle::sedan().front_tyre;
    let dt = Tyre {
        mu: 1.0,
        ..Tyre::ZERO
    };
    let car = Vehicle::sedan();
    let mut dcar = Vehicle::zero();
    dcar.rear_scale = 1.0;
    let x = [-0.2, 0.09];
    let mut kernels = Interleaved::default();
    kernels.add("`pacejka`", || {
        black_box(tyre::pacejka(
            black_box(0.05),
            black_box(4000.0),
            black_box(&t),
        ));
    });
    kernels.add("`pacejka_jvp`", || {
        black_box(tyre::pacejka_jvp(
            black_box(0.05),
            black_box(4000.0),
            black_box(&t),
            1.0,
            0.0,
            black_box(&dt),
        ));
    });
    kernels.add("`pacejka_vjp`", || {
        black_box(tyre::pacejka_vjp(
            black_box(0.05),
            black_box(4000.0),
            black_box(&t),
            black_box(1.0),
        ));
    });
    kernels.add("single-track `rhs`", || {
        black_box(single_track::rhs(
            black_box(x),
            black_box(0.0175),
            black_box(&car),
        ));
    });
    kernels.add("`rhs_jvp`", || {
        black_box(single_track::rhs_jvp(
            black_box(x),
            black_box(0.0175),
            black_box(&car),
            [0.0; 2],
            0.0,
            black_box(&dcar),
        ));
    });
    kernels.add("`rhs_vjp`", || {
        black_box(single_track::rhs_vjp(
            black_box(x),
            black_box(0.0175),
            black_box(&car),
            black_box([0.0, 1.0]),
        ));
    });
    let k = kernels.run(rounds);
    for (i, (name, t)) in k.iter().enumerate() {
        table.row(name, *t, Some(k[if i < 3 { 0 } else { 3 }].1));
    }
    let r = k[5].1.as_secs_f64() / k[3].1.as_secs_f64();
    targets.check(
        format!("`_vjp` of the right-hand side ≤ 2.5× the primal: {r:.2}×"),
        r <= 2.5,
    );

    // 1b. Loop tapes: the VJP of a 20-iteration loop by how its trip count
    // is known (literal, local, run-time, `break` out of 40).
    table.section("loop tapes: VJP of a 20-iteration loop");
    let lx = [0.3, -0.2, 0.5, 0.1];
    let mut lp = Interleaved::default();
    lp.add("primal (`0..20`)", || {
        black_box(loops::literal(black_box(lx), black_box(0.8)));
    });
    lp.add("`0..20` (literal bound)", || {
        black_box(loops::literal_vjp(black_box(lx), black_box(0.8), 1.0));
    });
    lp.add("`let n = 20; 0..n` (local bound to a literal)", || {
        black_box(loops::local_bound_vjp(black_box(lx), black_box(0.8), 1.0));
    });
    lp.add("`0..n` (run-time count)", || {
        black_box(loops::runtime_vjp(
            black_box(lx),
            black_box(0.8),
            black_box(20),
            1.0,
        ));
    });
    lp.add("`0..40` with `break` after 20", || {
        black_box(loops::with_break_vjp(black_box(lx), black_box(0.8), 1.0));
    });
    let lt = lp.run(rounds);
    for (name, t) in &lt {
        table.row(name, *t, Some(lt[0].1));
    }
    let r = lt[3].1.as_secs_f64() / lt[1].1.as_secs_f64();
    targets.check(
        format!("VJP of a run-time-count loop ≤ 1.5× the literal-bound loop: {r:.2}×"),
        r <= 1.5,
    );

    // 2. The seed's gradient problem, round-robin too.
    let p = seed();
    let o = opts();
    let solve = |q: &StepSteer| {
        Problem::new(&StepSteerModel, (0.0, T_END), [0.0; 2], *q)
            .method(Method::Dopri5)
            .options(&o)
            .solve()
            .unwrap()
    };
    let primal_sol = solve(&p);
    let steps = primal_sol.stats.accepted;
    table.section(&format!(
        "1° step steer, 0–4 s, rtol 1e-9 ({steps} steps, {} rhs evaluations)",
        primal_sol.stats.rhs_evals
    ));
    let mut dp = StepSteer::zero();
    dp.car.rear_scale = 1.0;
    let one = [([0.0; 2], dp)];
    let all = directions(StepSteer::DIM);
    let forward = |dirs: &[([f64; 2], StepSteer)]| {
        Problem::new(&StepSteerModel, (0.0, T_END), [0.0; 2], *(black_box(&p)))
            .method(Method::Dopri5)
            .options(&o)
            .solve_jvp(dirs)
            .unwrap()
    };
    let dual_p = dual::CarG::seeded_rear_scale(&p.car, p.steer);
    let dual_run = || {
        dual::dopri5_generic(
            |x| dual::rhs(x, black_box(&dual_p)),
            [num_dual::Dual64::from(0.0); 2],
            T_END,
            &o,
        )
    };
    let central = || {
        let base = adrift::flatten(&p);
        let mut g = [0.0; 15];
        for (i, gi) in g.iter_mut().enumerate() {
            let h = 1e-6 * base[i].abs().max(1e-3);
            let at = |d: f64| {
                let mut v = base.clone();
                v[i] += d;
                solve(&StepSteer::read_flat(&v)).final_state[1]
            };
            *gi = (at(h) - at(-h)) / (2.0 * h);
        }
        g
    };
    let mut seed_rows = Interleaved::default();
    seed_rows.add("primal `solve`", || {
        black_box(solve(black_box(&p)));
    });
    seed_rows.add("forward sensitivity, 1 direction (rear_scale)", || {
        black_box(forward(&one));
    });
    seed_rows.add(
        "forward sensitivities, all 15 parameters (one pass)",
        || {
            black_box(forward(&all));
        },
    );
    seed_rows.add("adjoint gradient, all 15 parameters", || {
        black_box(gradient(black_box(&p)));
    });
    seed_rows.add(
        "adjoint gradient, all 15 parameters, `solve_adjoint` (pullbacks kept)",
        || {
            black_box(taped(black_box(&p)));
        },
    );
    seed_rows.add(
        "adjoint gradient, all 15 parameters, without the probe (`Options::probe = false`)",
        || {
            black_box(unprobed_gradient(black_box(&p)));
        },
    );
    seed_rows.add(
        "adjoint gradient, all 15 parameters, audited (`Options::audit = Audit::Always`)",
        || {
            black_box(audited_gradient(black_box(&p)));
        },
    );
    seed_rows.add("central differences, all 15 parameters (30 runs)", || {
        black_box(central());
    });
    seed_rows.add("num-dual `Dual64`, 1 direction (generic Dopri5)", || {
        black_box(dual_run());
    });
    let sr = seed_rows.run(rounds);
    let (primal, fwd1, adj, taped_t, unprobed_t, dual_t) =
        (sr[0].1, sr[1].1, sr[3].1, sr[4].1, sr[5].1, sr[8].1);
    for (name, t) in &sr {
        table.row(name, *t, Some(primal));
    }
    let (dual_x, dual_steps) = dual_run();
    let (_, tan) = forward(&one);
    let g = gradient(&p);
    let agree = (dual_x[1].eps - tan.final_state[0][1]).abs() / tan.final_state[0][1].abs();
    table.text(
        "d r(4 s)/d rear_scale: adrift forward / adjoint / num-dual",
        format!(
            "{:.10e} / {:.10e} / {:.10e}",
            tan.final_state[0][1], g.car.rear_scale, dual_x[1].eps
        ),
        format!("num-dual {dual_steps} steps vs {steps}; rel. diff {agree:.1e}"),
    );
    let r1 = fwd1.as_secs_f64() / primal.as_secs_f64();
    targets.check(
        format!("forward, 1 direction ≤ 1.3× the primal: {r1:.2}×"),
        r1 <= 1.3,
    );
    let rd = fwd1.as_secs_f64() / dual_t.as_secs_f64();
    targets.check(
        format!("forward, 1 direction not slower than num-dual: {rd:.2}× num-dual's time"),
        rd <= 1.0,
    );
    let rg = adj.as_secs_f64() / unprobed_t.as_secs_f64();
    let unprobed_steps = Problem::new(&StepSteerModel, (0.0, T_END), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(&Options {
            probe: false,
            ..opts()
        })
        .solve()
        .expect("the seed problem runs")
        .stats
        .accepted;
    targets.check(
        format!(
            "the probe costs the gradient ≤ 1.3×: {rg:.2}× ({steps} steps against {unprobed_steps})"
        ),
        rg <= 1.3,
    );
    let ra = adj.as_secs_f64() / primal.as_secs_f64();
    targets.check(
        format!("adjoint, all parameters ≤ 3× the primal: {ra:.2}×"),
        ra <= 3.0,
    );
    let rt = taped_t.as_secs_f64() / primal.as_secs_f64();
    let (tape_bytes, tape_steps) = tape_size(&p);
    table.text(
        "`solve_adjoint` tape",
        format!("{} bytes per step", tape_bytes / tape_steps),
        format!(
            "{:.1} KB for {tape_steps} steps; without it (`Run::adjoint`): {}-byte states per step, {ra:.2}× the primal",
            tape_bytes as f64 / 1e3,
            8 * (2 + 3)
        ),
    );
    targets.check(
        format!("adjoint with the pullbacks kept (`solve_adjoint`) ≤ 2.0× the primal: {rt:.2}× (recomputed: {ra:.2}×)"),
        rt <= 2.0,
    );

    // 3a. Scaling in the parameter count.
    table.section("scaling in parameters (seed problem): forward grows, the adjoint does not");
    let dirs: Vec<_> = [1, 2, 4, 8, 15].iter().map(|&k| directions(k)).collect();
    let mut by_count = Interleaved::default();
    by_count.add("primal", || {
        black_box(solve(black_box(&p)));
    });
    for d in &dirs {
        let k = d.len();
        let name = format!("forward, {k} direction{}", if k == 1 { "" } else { "s" });
        by_count.add(&name, move || {
            black_box(forward(d));
        });
    }
    let bc = by_count.run(rounds);
    for (name, t) in &bc[1..] {
        table.row(name, *t, Some(bc[0].1));
    }
    table.row("adjoint, all 15 parameters", adj, Some(primal));
    table.section(
        "scaling in parameters: the seed with K more (a polynomial yaw moment), all 15 + K at once",
    );
    macro_rules! param_rows {
        ($($m:ident),*) => {$({
            type Pm = $m::Params;
            let pp = Pm::seed();
            let run = || Problem::new(&$m::Model, (0.0, T_END), [0.0; 2], pp).method(Method::Dopri5).options(&o).solve().unwrap();
            let dirs = parameter_directions::<Pm, 2>(Pm::DIM);
            let mut rows = Interleaved::default();
            rows.add("primal", || { black_box(run()); });
            rows.add("forward", || {
                black_box(Problem::new(&$m::Model, (0.0, T_END), [0.0; 2], pp).method(Method::Dopri5).options(&o).solve_jvp(&dirs).unwrap());
            });
            rows.add("adjoint", || {
                let s = run();
                black_box(s.adjoint(Seed::final_state([0.0, 1.0])).unwrap());
            });
            let r = rows.run(group_rounds);
            let (t_p, t_f, t_a) = (r[0].1, r[1].1, r[2].1);
            table.row(&format!("{} parameters: primal", Pm::DIM), t_p, None);
            table.row(&format!("{} parameters: forward, all directions", Pm::DIM), t_f, Some(t_p));
            table.row(&format!("{} parameters: adjoint", Pm::DIM), t_a, Some(t_p));
        })*};
    }
    param_rows!(yaw_poly16, yaw_poly64, yaw_poly256);

    // 3b. Scaling in the state dimension: a platoon of N cars.
    table.section("scaling in state (platoon of N cars, 4N states, 17 parameters, 0–4 s)");
    macro_rules! platoon_rows {
        ($($m:ident),*) => {$({
            const M: usize = 4 * $m::N;
            let pp = Platoon::sedan();
            let run = || Problem::new(&$m::Model, (0.0, T_END), [0.0; M], pp).method(Method::Dopri5).options(&o).solve().unwrap();
            let sol = run();
            let mut bar = [0.0; M];
            bar[M - 4] = 1.0;
            let d = Platoon { car: Vehicle::zero(), steer: 0.0, k_y: 1.0, k_psi: 0.0 };
            let dirs = [([0.0; M], d)];
            let mut rows = Interleaved::default();
            rows.add("primal", || { black_box(run()); });
            rows.add("forward", || {
                black_box(Problem::new(&$m::Model, (0.0, T_END), [0.0; M], pp).method(Method::Dopri5).options(&o).solve_jvp(&dirs).unwrap());
            });
            rows.add("adjoint", || {
                let s = run();
                black_box(s.adjoint(Seed::final_state(bar)).unwrap());
            });
            let r = rows.run(group_rounds);
            let (t_p, t_f, t_a) = (r[0].1, r[1].1, r[2].1);
            table.row(&format!("N = {} ({} steps): primal", $m::N, sol.stats.accepted), t_p, None);
            table.row(&format!("N = {}: forward, 1 direction (k_y)", $m::N), t_f, Some(t_p));
            table.row(&format!("N = {}: adjoint, all 17 parameters", $m::N), t_a, Some(t_p));
        })*};
    }
    platoon_rows!(platoon1, platoon4, platoon16, platoon64);

    // 4. Memory.
    table.section("adjoint memory (seed problem forced to equal steps), peak bytes");
    let sizes: &[usize] = if full {
        &[1_000, 10_000, 100_000, 1_000_000]
    } else {
        &[1_000, 10_000, 100_000]
    };
    let mut budgeted = Vec::new();
    for &s in sizes {
        for b in [None, Some(32)] {
            let m = adjoint_memory(s, b);
            if b.is_some() {
                budgeted.push(m.peak_bytes);
            }
            table.text(
                &format!(
                    "{s} steps, {}",
                    b.map_or("no budget".to_string(), |b| format!("budget {b}"))
                ),
                format!("{:.1} KB", m.peak_bytes as f64 / 1e3),
                format!(
                    "replay factor {:.2}, {:.1} ms",
                    m.replay_factor,
                    m.seconds * 1e3
                ),
            );
        }
    }
    // Binomial checkpointing holds at most the b checkpoints and b replay
    // slots whatever the step count.
    let growth = *budgeted.last().unwrap() as f64 / budgeted[0] as f64;
    targets.check(
        format!(
            "adjoint memory with a budget bounded independently of the step count: \
             {}× the steps, {growth:.2}× the bytes ({:.1} KB)",
            sizes.last().unwrap() / sizes[0],
            *budgeted.last().unwrap() as f64 / 1e3
        ),
        growth <= 1.05,
    );

    // 5. First call: a fresh process, start to first gradient.
    table.section("first gradient of a fresh process (spawn to exit)");
    let exe = std::env::current_exe().unwrap();
    let mut times: Vec<Duration> = (0..11)
        .map(|_| {
            let start = Instant::now();
            let st = std::process::Command::new(&exe)
                .arg("--first-gradient")
                .status()
                .expect("spawn");
            assert!(st.success());
            start.elapsed()
        })
        .collect();
    times.sort();
    let first = times[times.len() / 2];
    table.row("process start → first adjoint gradient → exit", first, None);
    targets.check(
        format!("first-call time under 10 ms: {}", fmt(first)),
        first < Duration::from_millis(10),
    );

    // 6. Throughput.
    let cores = rayon::current_num_threads();
    table.section(&format!(
        "throughput: 1000 random vehicles, one gradient each ({cores} threads)"
    ));
    let cars: Vec<StepSteer> = (0..1000u64)
        .map(|s| StepSteer {
            car: random_vehicle(s),
            steer: 1f64.to_radians(),
        })
        .collect();
    let one_grad = |q: &StepSteer| try_gradient(q).is_ok();
    let start = Instant::now();
    let ok1 = cars.iter().filter(|q| one_grad(q)).count();
    let serial = start.elapsed();
    let start = Instant::now();
    let okn = cars.par_iter().filter(|q| one_grad(q)).count();
    let parallel = start.elapsed();
    assert_eq!(ok1, okn);
    table.text(
        "one core",
        format!("{:.0} gradients/s", 1000.0 / serial.as_secs_f64()),
        format!("{ok1}/1000 succeeded, {}", fmt(serial)),
    );
    table.text(
        &format!("all {cores} threads (rayon)"),
        format!("{:.0} gradients/s", 1000.0 / parallel.as_secs_f64()),
        format!(
            "{:.2}× one core, {}",
            serial.as_secs_f64() / parallel.as_secs_f64(),
            fmt(parallel)
        ),
    );

    // 7. Manoeuvres and the stiff solver.
    table.section("manoeuvres: breakpoints, events, the stiff solver");
    let (crawl_adj, crawl_auto) = solver::rows(rounds, &mut table, &mut targets);
    fit::rows(group_rounds, &mut table, &mut targets);

    // 8. Side by side with diffrax and CasADi, if their run is at hand.
    let python = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/perf/python.json");
    if let Ok(text) = std::fs::read_to_string(python) {
        match serde_json::from_str::<serde_json::Value>(&text) {
            Ok(v) => {
                table.section(&format!(
                    "diffrax and CasADi, same problem and tolerances ({})",
                    v["machine"].as_str().unwrap_or("?")
                ));
                for (key, name) in [
                    ("diffrax_primal", "diffrax primal"),
                    ("diffrax_forward", "diffrax forward (jvp, 1 direction)"),
                    (
                        "diffrax_adjoint",
                        "diffrax gradient (checkpointed reverse mode)",
                    ),
                    ("casadi_primal", "CasADi cvodes primal"),
                    ("casadi_forward", "CasADi forward (1 direction)"),
                    ("casadi_adjoint", "CasADi reverse (gradient)"),
                    (
                        "diffrax_stiff_primal",
                        "stiff (crawl, 0.1 m/s): diffrax Kvaerno5 primal",
                    ),
                    (
                        "diffrax_stiff_adjoint",
                        "stiff (crawl, 0.1 m/s): diffrax Kvaerno5 gradient",
                    ),
                    (
                        "casadi_stiff_primal",
                        "stiff (crawl, 0.1 m/s): CasADi cvodes (BDF) primal",
                    ),
                    (
                        "casadi_stiff_adjoint",
                        "stiff (crawl, 0.1 m/s): CasADi cvodes (BDF) gradient",
                    ),
                ] {
                    if let Some(s) = v[key]["median_s"].as_f64() {
                        let t = Duration::from_secs_f64(s);
                        let first = v[key]["first_call_s"].as_f64().unwrap_or(f64::NAN);
                        // The stiff rows against adrift's stiff gradients:
                        // KenCarp4's and the default Auto's.
                        let against = if key.contains("stiff") {
                            format!(
                                "{:.1}× adrift's KenCarp4 adjoint, {:.1}× Auto's",
                                s / crawl_adj.as_secs_f64(),
                                s / crawl_auto.as_secs_f64()
                            )
                        } else {
                            format!("{:.1}× adrift's adjoint", s / adj.as_secs_f64())
                        };
                        table.text(
                            name,
                            fmt(t),
                            format!("{against}; first call {:.0} ms", first * 1e3),
                        );
                    }
                }
                if let Some(s) = v["casadi_stiff_adjoint"]["median_s"].as_f64() {
                    let r = s / crawl_auto.as_secs_f64();
                    targets.check(
                        format!(
                            "stiff (crawl): Auto's gradient ≥ 10× faster than CasADi cvodes' (BDF): \
                             {r:.1}× (KenCarp4 alone: {:.1}×)",
                            s / crawl_adj.as_secs_f64()
                        ),
                        r >= 10.0,
                    );
                }
                for (key, factor, name) in [
                    ("diffrax_adjoint", 10.0, "diffrax"),
                    ("casadi_adjoint", 5.0, "CasADi"),
                ] {
                    if let Some(s) = v[key]["median_s"].as_f64() {
                        let r = s / adj.as_secs_f64();
                        targets.check(
                            format!(
                                "adjoint ≥ {factor}× faster than {name}'s warm gradient: {r:.0}×"
                            ),
                            r >= factor,
                        );
                    }
                }
                if let Some(g) = v["gradient"].as_object() {
                    let (seed_rear, crawl_rear) =
                        (g_rear(&gradient(&p)), solver::crawl_rear(Method::KenCarp4));
                    let auto_rear = solver::crawl_rear(Method::Auto);
                    table.text(
                        "adrift Auto (crawl): d r(4 s)/d rear_scale",
                        format!("{auto_rear:.10e}"),
                        format!(
                            "rel. diff to KenCarp4's {:.1e}",
                            (auto_rear - crawl_rear).abs() / crawl_rear.abs()
                        ),
                    );
                    for (k, val) in g {
                        let ours = if k.contains("stiff") {
                            crawl_rear
                        } else {
                            seed_rear
                        };
                        if let Some(x) = val.as_f64() {
                            table.text(
                                &format!("{k}: d r(4 s)/d rear_scale"),
                                format!("{x:.10e}"),
                                format!(
                                    "rel. diff to adrift {:.1e}",
                                    (x - ours).abs() / ours.abs()
                                ),
                            );
                        }
                    }
                }
            }
            Err(e) => eprintln!("perf: {python}: {e}"),
        }
    }

    table.print();
    println!("\ntargets:");
    for (what, ok) in &targets.0 {
        println!("- [{}] {what}", if *ok { "x" } else { " " });
    }
}

fn g_rear(g: &StepSteer) -> f64 {
    g.car.rear_scale
}
