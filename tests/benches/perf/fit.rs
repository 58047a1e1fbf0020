//! A fit's Jacobian two ways: forward columns (one run, a sensitivity
//! direction per free parameter) against adjoint rows (one run, then a
//! backward sweep per residual), on the sedan's 4° step sampled 150 times
//! in yaw rate and lateral velocity: 300 residuals.

use super::{Table, Targets};
use adrift::Tangent;
use adrift::fit::{Channel, Free, Jacobian, Problem, residuals};
use adrift::ode::{Method, Options};
use adrift_tests::bench::Interleaved;
use adrift_vehicle::manoeuvre::{StepSteer, StepSteerModel};
use adrift_vehicle::single_track::Vehicle;
use std::hint::black_box;

fn yaw_rate(_t: f64, x: &[f64; 2], _p: &StepSteer) -> (f64, [f64; 2], StepSteer) {
    (x[1], [0.0, 1.0], StepSteer::zero())
}

fn lateral_velocity(_t: f64, x: &[f64; 2], _p: &StepSteer) -> (f64, [f64; 2], StepSteer) {
    (x[0], [1.0, 0.0], StepSteer::zero())
}

fn problem(n: usize, jacobian: Jacobian) -> Problem<'static, StepSteerModel, 2> {
    let times: Vec<f64> = (1..=150).map(|i| 0.02 * i as f64).collect();
    let channel = |name: &str, output: adrift::fit::Output<'static, 2, StepSteer>| Channel {
        name: name.into(),
        output,
        data: vec![0.0; times.len()],
        weight: 1.0,
    };
    Problem {
        model: &StepSteerModel,
        span: (0.0, 3.0),
        x0: [0.0; 2],
        events: vec![],
        marks: vec![],
        channels: vec![
            channel("yaw_rate", &yaw_rate),
            channel("lateral_velocity", &lateral_velocity),
        ],
        times,
        free: (adrift::names::<StepSteer>("").into_iter().take(n))
            .map(|name| Free { name, bounds: None })
            .collect(),
        method: Method::Dopri5,
        options: Options {
            rtol: 1e-9,
            atol: 1e-11,
            ..Options::default()
        },
        jacobian,
    }
}

/// The rows, and the target that forward columns are the cheaper way to a
/// fit's Jacobian at every parameter count measured.
pub fn rows(rounds: usize, table: &mut Table, targets: &mut Targets) {
    table.section("a fit's Jacobian, 300 residuals (sedan 4° step, 150 samples × 2 channels)");
    let p = StepSteer {
        car: Vehicle::sedan(),
        steer: 4f64.to_radians(),
    };
    let counts = [3, 15];
    let problems: Vec<_> = (counts.iter())
        .flat_map(|&n| [problem(n, Jacobian::Forward), problem(n, Jacobian::Adjoint)])
        .collect();
    let mut rows = Interleaved::default();
    for (pr, what) in problems
        .iter()
        .zip(["forward columns", "adjoint rows"].iter().cycle())
    {
        let name = format!("{} parameters: {what}", pr.free.len());
        rows.add(&name, || {
            black_box(residuals(pr, black_box(&p)).unwrap());
        });
    }
    let r = rows.run(rounds);
    for pair in r.chunks(2) {
        table.row(&pair[0].0, pair[0].1, None);
        table.row(&pair[1].0, pair[1].1, Some(pair[0].1));
    }
    let ratios: Vec<f64> = (r.chunks(2))
        .map(|pair| pair[1].1.as_secs_f64() / pair[0].1.as_secs_f64())
        .collect();
    targets.check(
        format!(
            "a fit's Jacobian: forward columns cheaper than adjoint rows at 3 and 15 parameters: adjoint {:.0}× and {:.0}× forward",
            ratios[0], ratios[1]
        ),
        ratios.iter().all(|&q| q > 1.0),
    );
}
