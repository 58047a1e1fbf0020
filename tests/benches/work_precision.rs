//! Work against precision on stiff problems, primal and gradient, for
//! every adaptive method: the Bari test set's Robertson, Van der Pol
//! (μ = 1000), HIRES and Pollution against their published reference
//! solutions (`adrift_tests::bari`), and a user's trimmed braking car
//! (`adrift_tests::braking`) against a Dopri5 run at rtol 1e-13. Each
//! point is one tolerance: the final state's error against the reference
//! (the largest component error relative to the reference, components
//! below 1e-6 of the largest measured against that), and the median time
//! of the run and of the run plus its adjoint gradient (`Run::adjoint` of
//! a weighted sum of the final state, to every rate constant). The fixed
//! step methods have no tolerance to sweep and are left out. Runs an
//! explicit method cannot take in 2·10⁵ steps (its stability limit) are
//! marked as such.
//!
//! ```text
//! cargo bench -p adrift-tests --bench work_precision            # quick: about a minute
//! cargo bench -p adrift-tests --bench work_precision -- --full  # more rounds
//! ```
//!
//! It prints one table (markdown) and writes the diagram to
//! `docs/work_precision.svg`. If `tests/benches/work_precision_python.json`
//! exists (written by `work_precision_compare.py`, which runs the same
//! problems in CasADi's cvodes and diffrax's Kvaerno5 on the same machine),
//! a second table puts beside each of those runs the time of adrift's
//! `Method::Auto` at the same accuracy or better. The braking car's
//! reference goes to `work_precision_car_reference.json` for the script.

use adrift::Tangent;
use adrift::ode::{Method, Options, Problem, RhsVjp, Seed};
use adrift_tests::bari::{self, Case};
use adrift_tests::bench::Interleaved;
use adrift_tests::braking;
use plotters::prelude::*;
use std::hint::black_box;
use std::time::Duration;

const METHODS: [Method; 3] = [Method::Dopri5, Method::KenCarp4, Method::Auto];
const RTOLS: [f64; 7] = [1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10];
/// Below this fraction of the largest reference component, errors are
/// measured against it.
const FLOOR: f64 = 1e-6;
const MAX_STEPS: usize = 200_000;

/// One tolerance of one method on one problem.
struct Point {
    method: Method,
    rtol: f64,
    /// `None`: the run failed (for an explicit method, past `MAX_STEPS`).
    run: Option<Run>,
}

struct Run {
    /// The methods the run used, in order (`Auto`'s choice).
    used: Vec<Method>,
    steps: usize,
    error: f64,
    newton_per_stage: f64,
    primal: Duration,
    gradient: Duration,
}

fn options<const N: usize, P>(pr: &Case<N, P>, rtol: f64) -> Options {
    Options {
        rtol,
        atol: rtol * pr.atol_per_rtol,
        max_steps: MAX_STEPS,
        ..Options::default()
    }
}

fn sweep<M, const N: usize>(model: &M, pr: &Case<N, M::P>, rounds: usize) -> Vec<Point>
where
    M: RhsVjp<N>,
    M::P: Tangent + Copy,
{
    // The cotangent of the final state: each component in its own scale.
    let scale = pr.reference.iter().fold(0.0_f64, |m, v| m.max(v.abs())) * FLOOR;
    let w: [f64; N] = std::array::from_fn(|i| 1.0 / pr.reference[i].abs().max(scale));
    let mut points = Vec::new();
    let mut timer = Interleaved::default();
    let mut rows = Vec::new();
    for method in METHODS {
        for rtol in RTOLS {
            let o = options(pr, rtol);
            let run = Problem::new(model, pr.span, pr.x0, pr.p)
                .method(method)
                .options(&o)
                .solve();
            let Ok(sol) = run else {
                points.push(Point {
                    method,
                    rtol,
                    run: None,
                });
                continue;
            };
            if sol.adjoint(Seed::final_state(w)).is_err() {
                points.push(Point {
                    method,
                    rtol,
                    run: None,
                });
                continue;
            }
            let trials = (sol.stats.accepted + sol.stats.rejected).max(1);
            let implicit_stages = if sol.methods().contains(&Method::KenCarp4) {
                5
            } else {
                1
            };
            let (o1, o2) = (o.clone(), o.clone());
            let p = pr.p;
            let a = timer.add("primal", move || {
                black_box(
                    Problem::new(model, pr.span, pr.x0, p)
                        .method(method)
                        .options(&o1)
                        .solve()
                        .unwrap(),
                );
            });
            let b = timer.add("gradient", move || {
                let sol = Problem::new(model, pr.span, pr.x0, p)
                    .method(method)
                    .options(&o2)
                    .solve()
                    .unwrap();
                black_box(sol.adjoint(Seed::final_state(w)).unwrap());
            });
            rows.push((points.len(), a, b));
            points.push(Point {
                method,
                rtol,
                run: Some(Run {
                    used: sol.methods(),
                    steps: sol.steps(),
                    error: bari::error(&sol.final_state, &pr.reference, FLOOR),
                    newton_per_stage: sol.stats.newton_iterations as f64
                        / (implicit_stages * trials) as f64,
                    primal: Duration::ZERO,
                    gradient: Duration::ZERO,
                }),
            });
        }
    }
    let times = timer.run(rounds);
    for (i, a, b) in rows {
        if let Some(r) = &mut points[i].run {
            r.primal = times[a].1;
            r.gradient = times[b].1;
        }
    }
    points
}

fn fmt(t: Duration) -> String {
    let s = t.as_secs_f64();
    if s < 1e-3 {
        format!("{:.1} µs", s * 1e6)
    } else if s < 1.0 {
        format!("{:.2} ms", s * 1e3)
    } else {
        format!("{s:.2} s")
    }
}

fn main() {
    let full = std::env::args().any(|a| a == "--full");
    let rounds = if full { 9 } else { 3 };
    let car = Case {
        name: "braking car",
        span: braking::SPAN,
        x0: braking::trim(),
        p: braking::car(),
        reference: {
            let o = Options {
                rtol: 1e-13,
                atol: 1e-15,
                ..Options::default()
            };
            let (x0, p) = (braking::trim(), braking::car());
            Problem::new(&braking::BrakingCar, braking::SPAN, x0, p)
                .method(Method::Dopri5)
                .options(&o)
                .solve()
                .expect("the braking car's reference run")
                .final_state
        },
        atol_per_rtol: 1e-2,
    };
    let here = concat!(env!("CARGO_MANIFEST_DIR"), "/benches");
    let car_ref = format!("{here}/work_precision_car_reference.json");
    if let Err(e) = std::fs::write(
        &car_ref,
        serde_json::to_string(&car.reference.to_vec()).unwrap_or_default(),
    ) {
        eprintln!("cannot write {car_ref}: {e}");
    }
    let rober = bari::robertson();
    let vdp = bari::van_der_pol();
    let hires = bari::hires_problem();
    let pollu = bari::pollution();
    let results: Vec<(&str, Vec<Point>)> = vec![
        (car.name, sweep(&braking::BrakingCar, &car, rounds)),
        (rober.name, sweep(&bari::Rober, &rober, rounds)),
        (vdp.name, sweep(&bari::Vdp, &vdp, rounds)),
        (hires.name, sweep(&bari::Hires, &hires, rounds)),
        (pollu.name, sweep(&bari::Pollu, &pollu, rounds)),
    ];
    println!("| problem | method | rtol | steps | error | Newton / stage | primal | gradient |");
    println!("|---|---|---:|---:|---:|---:|---:|---:|");
    for (name, points) in &results {
        for pt in points {
            match &pt.run {
                Some(r) => println!(
                    "| {name} | {} | {:.0e} | {} | {:.1e} | {} | {} | {} |",
                    if r.used == [pt.method] {
                        format!("{:?}", pt.method)
                    } else {
                        let used: Vec<String> = r.used.iter().map(|m| format!("{m:?}")).collect();
                        format!("{:?} → {}", pt.method, used.join(" + "))
                    },
                    pt.rtol,
                    r.steps,
                    r.error,
                    if r.used.contains(&Method::KenCarp4) {
                        format!("{:.2}", r.newton_per_stage)
                    } else {
                        "—".into()
                    },
                    fmt(r.primal),
                    fmt(r.gradient)
                ),
                None => println!(
                    "| {name} | {:?} | {:.0e} | > {MAX_STEPS} | — | — | — | — |",
                    pt.method, pt.rtol
                ),
            }
        }
    }
    // The braking car's targets: the stiff method and the automatic choice
    // against Dopri5 (whose probe holds its steps where its derivatives are
    // right).
    let car_points = &results[0].1;
    for rtol in [1e-6, 1e-10] {
        let at = |m: Method| {
            car_points
                .iter()
                .find(|p| p.method == m && p.rtol == rtol)
                .and_then(|p| p.run.as_ref())
                .map(|r| r.gradient.as_secs_f64())
        };
        if let (Some(d), Some(k), Some(a)) =
            (at(Method::Dopri5), at(Method::KenCarp4), at(Method::Auto))
        {
            println!(
                "braking car, rtol {rtol:.0e}: primal + gradient, Dopri5 / KenCarp4 = {:.2}, \
                 Dopri5 / Auto = {:.2}",
                d / k,
                d / a
            );
        }
    }
    compare(&results, &format!("{here}/work_precision_python.json"));
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/work_precision.svg");
    match draw(&results) {
        Ok(svg) => match std::fs::write(path, svg) {
            Ok(()) => println!("wrote {path}"),
            Err(e) => eprintln!("cannot write {path}: {e}"),
        },
        Err(e) => eprintln!("cannot draw the diagram: {e}"),
    }
}

/// The external runs of `work_precision_compare.py` beside adrift's Auto
/// at the same accuracy or better (its cheapest such run of the ladder).
fn compare(results: &[(&str, Vec<Point>)], path: &str) {
    let Ok(text) = std::fs::read_to_string(path) else {
        return;
    };
    let Ok(json) = serde_json::from_str::<serde_json::Value>(&text) else {
        eprintln!("{path}: not JSON");
        return;
    };
    println!();
    println!(
        "Beside {} ({}):",
        path,
        json["machine"].as_str().unwrap_or("?")
    );
    println!();
    println!(
        "| problem | tool | rtol | error | primal | gradient | adrift Auto at ≤ that error: primal | gradient |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|---:|");
    for r in json["runs"].as_array().into_iter().flatten() {
        let (Some(name), Some(tool), Some(rtol), Some(err), Some(tp), Some(tg)) = (
            r["problem"].as_str(),
            r["tool"].as_str(),
            r["rtol"].as_f64(),
            r["error"].as_f64(),
            r["primal_s"].as_f64(),
            r["gradient_s"].as_f64(),
        ) else {
            continue;
        };
        let ours = results
            .iter()
            .find(|(n, _)| *n == name)
            .and_then(|(_, pts)| {
                pts.iter()
                    .filter(|p| p.method == Method::Auto)
                    .filter_map(|p| p.run.as_ref())
                    .filter(|r| r.error <= err)
                    .min_by(|a, b| a.gradient.cmp(&b.gradient))
            });
        let (a, b) = match ours {
            Some(o) => (
                format!("{} ({:.2}×)", fmt(o.primal), o.primal.as_secs_f64() / tp),
                format!(
                    "{} ({:.2}×)",
                    fmt(o.gradient),
                    o.gradient.as_secs_f64() / tg
                ),
            ),
            None => ("— (not reached)".into(), "—".into()),
        };
        println!(
            "| {name} | {tool} | {rtol:.0e} | {err:.1e} | {} | {} | {a} | {b} |",
            fmt(Duration::from_secs_f64(tp)),
            fmt(Duration::from_secs_f64(tg)),
        );
    }
}

type Res = Result<(), Box<dyn std::error::Error>>;

fn draw(results: &[(&str, Vec<Point>)]) -> Result<String, Box<dyn std::error::Error>> {
    let mut out = String::new();
    draw_into(results, &mut out)?;
    Ok(out)
}

fn draw_into(results: &[(&str, Vec<Point>)], out: &mut String) -> Res {
    let root = SVGBackend::with_string(out, (1500, 900)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(
        "Work against precision: primal (solid) and primal + adjoint gradient (dashed)",
        ("sans-serif", 22),
    )?;
    let colours = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
    ];
    for (area, (name, points)) in root.split_evenly((2, 3)).iter().zip(results) {
        let runs: Vec<(&Point, &Run)> = points
            .iter()
            .filter_map(|p| p.run.as_ref().map(|r| (p, r)))
            .collect();
        if runs.is_empty() {
            continue;
        }
        let lo_hi = |it: &mut dyn Iterator<Item = f64>| {
            it.fold((f64::INFINITY, 0.0_f64), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            })
        };
        let (e_lo, e_hi) = lo_hi(&mut runs.iter().map(|(_, r)| r.error.max(1e-16)));
        let (t_lo, t_hi) = lo_hi(
            &mut runs
                .iter()
                .flat_map(|(_, r)| [r.primal.as_secs_f64(), r.gradient.as_secs_f64()]),
        );
        let mut chart = ChartBuilder::on(area)
            .caption(*name, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(64)
            .build_cartesian_2d(
                (e_lo / 3.0..e_hi * 3.0).log_scale(),
                (t_lo / 1.5..t_hi * 1.5).log_scale(),
            )?;
        chart
            .configure_mesh()
            .x_desc("error")
            .y_desc("time (s)")
            .light_line_style(WHITE)
            .x_labels(8)
            .y_labels(6)
            .x_label_formatter(&|v| format!("{v:.0e}"))
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .draw()?;
        for (m, colour) in METHODS.iter().zip(colours) {
            let of = |f: &dyn Fn(&Run) -> f64| -> Vec<(f64, f64)> {
                runs.iter()
                    .filter(|(p, _)| p.method == *m)
                    .map(|(_, r)| (r.error.max(1e-16), f(r)))
                    .collect()
            };
            let primal = of(&|r| r.primal.as_secs_f64());
            let gradient = of(&|r| r.gradient.as_secs_f64());
            if primal.is_empty() {
                continue;
            }
            chart
                .draw_series(LineSeries::new(primal.clone(), colour.stroke_width(2)))?
                .label(format!("{m:?}"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
            chart.draw_series(primal.iter().map(|p| Circle::new(*p, 3, colour.filled())))?;
            chart.draw_series(DashedLineSeries::new(
                gradient.clone(),
                6,
                4,
                colour.stroke_width(2),
            ))?;
            chart.draw_series(gradient.iter().map(|p| Circle::new(*p, 3, colour)))?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
    }
    root.present()?;
    Ok(())
}
