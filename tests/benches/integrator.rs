//! The cost of a gradient through a whole simulation, against the primal
//! run: the seed's 1° step steer at 25 m/s, 0–4 s, Dopri5 at rtol 1e-9,
//! atol 1e-11. Run with `cargo bench -p adrift-tests --bench integrator`.

use adrift::Tangent;
use adrift::ode::{Method, Options, adjoint_final, simulate, simulate_jvp};
use adrift_tests::models::{StepSteer, StepSteerModel};
use adrift_vehicle::single_track::Vehicle;
use criterion::{Criterion, black_box, criterion_group, criterion_main};

fn integrator(c: &mut Criterion) {
    let p = StepSteer {
        car: Vehicle::sedan(),
        steer: 1.0_f64.to_radians(),
    };
    let opts = Options {
        rtol: 1e-9,
        atol: 1e-11,
        ..Options::default()
    };
    let mut dp = StepSteer::zero();
    dp.car.rear_scale = 1.0;
    let mut g = c.benchmark_group("step_steer");
    g.bench_function("primal", |b| {
        b.iter(|| {
            simulate(
                &StepSteerModel,
                (0.0, 4.0),
                [0.0; 2],
                black_box(&p),
                Method::Dopri5,
                &opts,
                &[],
            )
            .unwrap()
        })
    });
    g.bench_function("forward_1_direction", |b| {
        b.iter(|| {
            simulate_jvp(
                &StepSteerModel,
                (0.0, 4.0),
                [0.0; 2],
                black_box(&p),
                &[([0.0; 2], dp)],
                Method::Dopri5,
                &opts,
                &[],
            )
            .unwrap()
        })
    });
    g.bench_function("adjoint_all_parameters", |b| {
        b.iter(|| {
            let sol = simulate(
                &StepSteerModel,
                (0.0, 4.0),
                [0.0; 2],
                black_box(&p),
                Method::Dopri5,
                &opts,
                &[],
            )
            .unwrap();
            adjoint_final(&StepSteerModel, &sol, &p, [0.0, 1.0]).unwrap()
        })
    });
    g.bench_function("adjoint_all_parameters_budget_8", |b| {
        let o = Options {
            max_checkpoints: Some(8),
            ..opts.clone()
        };
        b.iter(|| {
            let sol = simulate(
                &StepSteerModel,
                (0.0, 4.0),
                [0.0; 2],
                black_box(&p),
                Method::Dopri5,
                &o,
                &[],
            )
            .unwrap();
            adjoint_final(&StepSteerModel, &sol, &p, [0.0, 1.0]).unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, integrator);
criterion_main!(benches);
