//! The platoon model (a loop over cars in one annotated right-hand side,
//! state dimension `4·N` as a constant expression): its adjoint gradient
//! equals forward sensitivities, and a follower responds to the leader.

use adrift::Tangent;
use adrift::ode::{Method, Options, Problem, Seed};
use adrift_tests::models::{Platoon, platoon4, platoon16};
use adrift_tests::parameter_directions;

#[test]
fn platoon_adjoint_matches_forward() {
    let p = Platoon::sedan();
    let opts = Options {
        rtol: 1e-9,
        atol: 1e-11,
        ..Options::default()
    };
    const M: usize = 4 * platoon4::N;
    let sol = Problem::new(&platoon4::Model, (0.0, 4.0), [0.0; M], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve()
        .unwrap();
    // The last car's lateral position.
    let mut bar = [0.0; M];
    bar[M - 4] = 1.0;
    let g = sol.adjoint(Seed::final_state(bar)).unwrap();
    let names = adrift::names::<Platoon>("");
    let dirs = parameter_directions::<Platoon, M>(Platoon::DIM);
    let (_, t) = Problem::new(&platoon4::Model, (0.0, 4.0), [0.0; M], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve_jvp(&dirs)
        .unwrap();
    let adj = adrift::flatten(&g.p);
    let largest = adj.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    for (i, n) in names.iter().enumerate() {
        let fwd = t.final_state[i][M - 4];
        assert!(
            (fwd - adj[i]).abs() <= 1e-10 * largest,
            "{n}: {fwd} vs {}",
            adj[i]
        );
    }
    // The followers move, and depend on their gains.
    assert!(sol.final_state[M - 4].abs() > 1e-3);
    assert!(g.p.k_y != 0.0 && g.p.k_psi != 0.0);
}

#[test]
fn larger_platoons_integrate() {
    let p = Platoon::sedan();
    const M: usize = 4 * platoon16::N;
    let sol = Problem::new(&platoon16::Model, (0.0, 4.0), [0.0; M], p)
        .method(Method::Dopri5)
        .solve()
        .unwrap();
    // The first car of a 16-car platoon moves like the first of a 4-car one.
    let small = Problem::new(&platoon4::Model, (0.0, 4.0), [0.0; 16], p)
        .method(Method::Dopri5)
        .solve()
        .unwrap();
    assert!((sol.final_state[0] - small.final_state[0]).abs() < 1e-5 * small.final_state[0].abs());
}

/// The seed with 64 more parameters (a polynomial yaw moment, zero at the
/// nominal point): the run is the seed's, and the adjoint gradient with
/// respect to all 79 parameters equals forward sensitivities.
#[test]
fn many_parameters_adjoint_matches_forward() {
    use adrift_tests::models::{StepSteerModel, yaw_poly64};
    let p = yaw_poly64::Params::seed();
    let opts = Options {
        rtol: 1e-9,
        atol: 1e-11,
        ..Options::default()
    };
    let sol = Problem::new(&yaw_poly64::Model, (0.0, 4.0), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve()
        .unwrap();
    let seed = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p.base)
        .method(Method::Dopri5)
        .options(&opts)
        .solve()
        .unwrap();
    assert_eq!(sol.final_state, seed.final_state);
    let g = adrift::flatten(&sol.adjoint(Seed::final_state([0.0, 1.0])).unwrap().p);
    let dim = yaw_poly64::Params::DIM;
    assert_eq!(dim, 15 + 64);
    let dirs = parameter_directions::<yaw_poly64::Params, 2>(dim);
    let (_, t) = Problem::new(&yaw_poly64::Model, (0.0, 4.0), [0.0; 2], p)
        .method(Method::Dopri5)
        .options(&opts)
        .solve_jvp(&dirs)
        .unwrap();
    let largest = g.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    for (i, (fwd, adj)) in t.final_state.iter().zip(&g).enumerate() {
        assert!((fwd[1] - adj).abs() <= 1e-10 * largest, "parameter {i}");
    }
    // The first coefficient adds a yaw damping term c₀·s/I_z: raising it
    // raises the settled yaw rate's growth, so its derivative is non-zero.
    assert!(g[15] != 0.0);
}
