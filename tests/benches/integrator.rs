//! The cost of a gradient through a whole simulation, against the primal
//! run: the seed's 1° step steer at 25 m/s, 0–4 s, Dopri5 at rtol 1e-9,
//! atol 1e-11. Run with `cargo bench -p adrift-tests --bench integrator`.

use adrift::Tangent;
use adrift::ode::{Method, Options, Problem, Seed};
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
            Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], *(black_box(&p)))
                .method(Method::Dopri5)
                .options(&opts)
                .solve()
                .unwrap()
        })
    });
    g.bench_function("forward_1_direction", |b| {
        b.iter(|| {
            Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], *(black_box(&p)))
                .method(Method::Dopri5)
                .options(&opts)
                .solve_jvp(&[([0.0; 2], dp)])
                .unwrap()
        })
    });
    g.bench_function("adjoint_all_parameters", |b| {
        b.iter(|| {
            let sol = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], *(black_box(&p)))
                .method(Method::Dopri5)
                .options(&opts)
                .solve()
                .unwrap();
            sol.adjoint(Seed::final_state([0.0, 1.0])).unwrap()
        })
    });
    g.bench_function("adjoint_all_parameters_budget_8", |b| {
        let o = Options {
            max_checkpoints: Some(8),
            ..opts.clone()
        };
        b.iter(|| {
            let sol = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], *(black_box(&p)))
                .method(Method::Dopri5)
                .options(&o)
                .solve()
                .unwrap();
            sol.adjoint(Seed::final_state([0.0, 1.0])).unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, integrator);
criterion_main!(benches);
