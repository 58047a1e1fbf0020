//! The cost of generated derivatives relative to the primal kernels:
//! `pacejka` vs `pacejka_jvp` vs `pacejka_vjp`, and the single-track
//! right-hand side vs its JVP and VJP. Run with
//! `cargo bench -p adrift-tests --bench kernels`.

use adrift_vehicle::single_track::{self, Vehicle};
use adrift_vehicle::tyre::{self, Tyre};
use criterion::{Criterion, black_box, criterion_group, criterion_main};

fn kernels(c: &mut Criterion) {
    let t = Tyre {
        b: 8.0,
        c: 1.3,
        e: 0.97,
        mu: 1.0,
    };
    let dt = Tyre {
        b: 0.0,
        c: 0.0,
        e: 0.0,
        mu: 1.0,
    };
    let mut g = c.benchmark_group("pacejka");
    g.bench_function("primal", |b| {
        b.iter(|| tyre::pacejka(black_box(0.05), black_box(4000.0), black_box(&t)))
    });
    g.bench_function("jvp", |b| {
        b.iter(|| {
            tyre::pacejka_jvp(
                black_box(0.05),
                black_box(4000.0),
                black_box(&t),
                1.0,
                0.0,
                black_box(&dt),
            )
        })
    });
    g.bench_function("vjp", |b| {
        b.iter(|| {
            tyre::pacejka_vjp(
                black_box(0.05),
                black_box(4000.0),
                black_box(&t),
                black_box(1.0),
            )
        })
    });
    g.finish();

    let car = Vehicle::sedan();
    let mut dp = Vehicle::zero();
    dp.rear_scale = 1.0;
    let x = [-0.2, 0.09];
    let mut g = c.benchmark_group("single_track");
    g.bench_function("primal", |b| {
        b.iter(|| single_track::rhs(black_box(x), black_box(0.0175), black_box(&car)))
    });
    g.bench_function("jvp", |b| {
        b.iter(|| {
            single_track::rhs_jvp(
                black_box(x),
                black_box(0.0175),
                black_box(&car),
                [0.0; 2],
                0.0,
                black_box(&dp),
            )
        })
    });
    g.bench_function("vjp", |b| {
        b.iter(|| {
            single_track::rhs_vjp(
                black_box(x),
                black_box(0.0175),
                black_box(&car),
                black_box([0.0, 1.0]),
            )
        })
    });
    g.finish();
}

criterion_group!(benches, kernels);
criterion_main!(benches);
