//! The stiff solver (`Method::KenCarp4`, an L-stable ESDIRK with Newton on
//! the model's exact Jacobian): reference solutions of the Bari test set
//! (Robertson's kinetics, Van der Pol at μ = 1000), and on every problem
//! forward ≡ adjoint to round-off and both equal to central differences of
//! the frozen discrete map (`Run::replay`), with the costs pinned by counts.

// Index loops over states and parameters read as the formulas they check.
#![allow(clippy::needless_range_loop)]

use adrift::ode::{Audit, Method, Options, Problem, Seed};
use adrift::{Tangent, differentiable, rhs};

/// Checks a run's gradients: forward along every parameter and initial
/// state against the adjoint of `w·x(t1) + Σ wₖ·y(τₖ)` (round-off), and
/// against central differences of the frozen map.
fn check_gradients<M, P: Tangent + Copy, const N: usize>(
    m: &M,
    span: (f64, f64),
    x0: [f64; N],
    p: &P,
    opts: &Options,
    outs: &[f64],
    fd_rel: f64,
) where
    M: adrift::ode::RhsJvp<N, P = P> + adrift::ode::RhsVjp<N, P = P>,
{
    let dim = P::DIM;
    let mut dirs: Vec<([f64; N], P)> = (0..dim)
        .map(|j| {
            let mut e = vec![0.0; dim];
            e[j] = 1.0;
            ([0.0; N], P::read_flat(&e))
        })
        .collect();
    for j in 0..N {
        let mut e = [0.0; N];
        e[j] = 1.0;
        dirs.push((e, P::zero()));
    }
    let (sol, tan) = Problem::new(m, span, x0, *p)
        .method(Method::KenCarp4)
        .options(opts)
        .outputs(outs)
        .solve_jvp(&dirs)
        .unwrap();
    let w: [f64; N] = std::array::from_fn(|i| 1.0 + i as f64);
    let wo: Vec<[f64; N]> = (0..outs.len())
        .map(|k| std::array::from_fn(|i| 0.5 - (i + k) as f64))
        .collect();
    let g = sol.adjoint(Seed::final_state(w).outputs(&wo)).unwrap();
    let gp = adrift::flatten(&g.p);
    let flat = adrift::flatten(p);
    for (d, _) in dirs.iter().enumerate() {
        let mut fwd = 0.0;
        for i in 0..N {
            fwd += w[i] * tan.final_state[d][i];
            for k in 0..outs.len() {
                fwd += wo[k][i] * tan.outputs[d][k][i];
            }
        }
        let rev = if d < dim { gp[d] } else { g.x0[d - dim] };
        // Round-off, which the solves with I − hγJ and its transpose scale
        // by its condition number: hγ·10⁶ ≈ 10⁴ on the two-mode system
        // (1.5e-12 measured there, below 1.3e-13 on the other problems).
        assert!(
            (fwd - rev).abs() <= 1e-11 * fwd.abs().max(rev.abs()).max(1e-300),
            "direction {d}: forward {fwd} vs adjoint {rev}"
        );
        // Central differences of the frozen map, relative steps.
        let at = |e: f64| {
            let (mut q, mut x) = (flat.clone(), x0);
            let step = if d < dim {
                let s = e * q[d].abs().max(1e-8);
                q[d] += s;
                s
            } else {
                let s = e * x[d - dim].abs().max(1e-3);
                x[d - dim] += s;
                s
            };
            let (xf, o) = sol
                .replay(x, &P::read_flat(&q))
                .map(|(x, outs, _)| (x, outs))
                .unwrap();
            let mut v = 0.0;
            for i in 0..N {
                v += w[i] * xf[i];
                for k in 0..outs.len() {
                    v += wo[k][i] * o[k][i];
                }
            }
            (v, step)
        };
        let ((vp, sp), (vm, sm)) = (at(1e-6), at(-1e-6));
        let fd = (vp - vm) / (sp - sm);
        // A derivative far below the output's size is measured against the
        // difference quotient's own round-off.
        let noise = 1e-10 * vp.abs().max(vm.abs()) / sp.abs();
        assert!(
            (fd - fwd).abs() <= fd_rel * fwd.abs().max(fd.abs()) + noise,
            "direction {d}: central difference {fd} vs {fwd} (v {vp}, step {sp})"
        );
    }
    // The replay is the run.
    let x = sol.replay(x0, p).map(|r| r.0).unwrap();
    for i in 0..N {
        assert!((x[i] - sol.final_state[i]).abs() <= 1e-14 * x[i].abs().max(1e-300));
    }
}

// ---- A stiff linear system: two modes 1 and 10⁶ apart.

#[derive(Clone, Copy, Debug, Tangent)]
struct Modes {
    slow: f64,
    fast: f64,
    coupling: f64,
}

#[differentiable]
fn modes(t: f64, x: [f64; 2], p: &Modes) -> [f64; 2] {
    [
        -p.slow * x[0] + p.coupling * x[1] + (0.5 * t).sin(),
        -p.fast * (x[1] - x[0].cos()),
    ]
}
rhs!(ModesModel = modes; 2, Modes);

#[test]
fn a_stiff_system_takes_few_steps_with_exact_gradients() {
    let p = Modes {
        slow: 1.0,
        fast: 1e6,
        coupling: 0.3,
    };
    let opts = Options {
        rtol: 1e-8,
        atol: 1e-10,
        ..Options::default()
    };
    let sol = Problem::new(&ModesModel, (0.0, 10.0), [1.0, 0.0], p)
        .method(Method::KenCarp4)
        .options(&opts)
        .solve()
        .unwrap();
    eprintln!("KenCarp4: {:?}", sol.stats);
    // 430 measured: the probe (Options::probe) resolves the tangents
    // transients as well as the state's.
    assert!(sol.steps() < 600, "{} steps", sol.steps());
    check_gradients(
        &ModesModel,
        (0.0, 10.0),
        [1.0, 0.0],
        &p,
        &opts,
        &[0.5, 3.0, 7.0],
        1e-6,
    );
    // d x(t1)/d t1 of the implicit last step, against the frozen-map difference.
    let dt = sol.d_final_d_t_end().unwrap();
    let f = adrift::ode::Rhs::eval(&ModesModel, 10.0, &sol.final_state, &p);
    assert!(
        (dt[0] - f[0]).abs() < 1e-5 * f[0].abs().max(1.0),
        "{dt:?} vs {f:?}"
    );
}

// ---- Robertson's chemical kinetics (Bari test set ROBER).

#[derive(Clone, Copy, Debug, Tangent)]
struct Rates {
    k1: f64,
    k2: f64,
    k3: f64,
}

#[differentiable]
fn rober(_t: f64, y: [f64; 3], k: &Rates) -> [f64; 3] {
    let a = k.k1 * y[0];
    let b = k.k3 * y[1] * y[2];
    let c = k.k2 * y[1] * y[1];
    [-a + b, a - b - c, c]
}
rhs!(Rober = rober; 3, Rates);

const RATES: Rates = Rates {
    k1: 0.04,
    k2: 3e7,
    k3: 1e4,
};

#[test]
fn robertson_matches_the_reference_to_1e11() {
    // RADAU5 at rtol 1.1e-18 (Mazzia & Magherini, Test Set for IVP Solvers).
    let want = [
        2.083340149701255e-8,
        8.333360770334713e-14,
        0.999_999_979_166_505,
    ];
    let opts = Options {
        rtol: 1e-8,
        atol: 1e-20,
        ..Options::default()
    };
    let sol = Problem::new(&Rober, (0.0, 1e11), [1.0, 0.0, 0.0], RATES)
        .method(Method::KenCarp4)
        .options(&opts)
        .solve()
        .unwrap();
    eprintln!("ROBER: {:?}", sol.stats);
    for i in 0..3 {
        let rel = (sol.final_state[i] - want[i]).abs() / want[i];
        assert!(
            rel < 1e-5,
            "y{i}: {} vs {} ({rel:.1e})",
            sol.final_state[i],
            want[i]
        );
    }
    // A run an explicit method cannot take: at the stability limit of the
    // fast mode (|λ| ≈ 1e4 at t = 40), Dopri5 needs millions of steps.
    // (1047 measured with the probe, 929 without.)
    assert!(sol.steps() < 1200, "{} steps", sol.steps());
    let explicit = Options {
        max_steps: 100_000,
        ..opts.clone()
    };
    assert!(
        Problem::new(&Rober, (0.0, 1e11), [1.0, 0.0, 0.0], RATES)
            .method(Method::Dopri5)
            .options(&explicit)
            .solve()
            .is_err()
    );
}

#[test]
fn robertson_gradients_are_exact() {
    let opts = Options {
        rtol: 1e-6,
        atol: 1e-14,
        ..Options::default()
    };
    check_gradients(
        &Rober,
        (0.0, 40.0),
        [1.0, 0.0, 0.0],
        &RATES,
        &opts,
        &[1.0, 10.0],
        1e-6,
    );
}

// ---- Van der Pol at μ = 1000 (Bari test set VDPOL in classical form).

#[differentiable]
fn vdp(_t: f64, x: [f64; 2], mu: &f64) -> [f64; 2] {
    [x[1], mu * (1.0 - x[0] * x[0]) * x[1] - x[0]]
}
rhs!(Vdp = vdp; 2, f64);

#[test]
fn van_der_pol_at_mu_1000_matches_the_reference() {
    // VDPOL (ε = 1e-6, t = 2) is this at s = 2000: y scaled by 1/μ.
    let want = [1.706167732170483, -0.8928097010247975e-3];
    let opts = Options {
        rtol: 1e-9,
        atol: 1e-12,
        ..Options::default()
    };
    let sol = Problem::new(&Vdp, (0.0, 2000.0), [2.0, 0.0], 1000.0)
        .method(Method::KenCarp4)
        .options(&opts)
        .solve()
        .unwrap();
    eprintln!("VDPOL: {:?}", sol.stats);
    for i in 0..2 {
        let rel = (sol.final_state[i] - want[i]).abs() / want[i].abs();
        assert!(
            rel < 1e-5,
            "x{i}: {} vs {} ({rel:.1e})",
            sol.final_state[i],
            want[i]
        );
    }
    // Gradients along the slow manifold (the first 800 time units, 82
    // steps where Dopri5 needs 4·10⁵): exact, forward ≡ adjoint to 1e-12.
    let g_opts = Options {
        rtol: 1e-6,
        atol: 1e-9,
        ..Options::default()
    };
    check_gradients(
        &Vdp,
        (0.0, 800.0),
        [2.0, 0.0],
        &1000.0,
        &g_opts,
        &[400.0],
        1e-6,
    );
    // Through the fast jump (x from +1 to −2 within a few time units) the
    // linearised dynamics grow like e^{μ(1−x²)t} before they decay, and
    // round-off is amplified with them: forward and adjoint then agree to
    // about 3e-8 (measured; Dopri5 on the same span agrees no better, and
    // its frozen-step gradients, taken at its stability limit, are ~1e39).
    // These are the frozen steps' derivatives, which the audit refuses as
    // the solution's (tests/tests/audit.rs): taken here with it off.
    let through = Problem::new(&Vdp, (0.0, 900.0), [2.0, 0.0], 1000.0).method(Method::KenCarp4);
    assert!(matches!(
        through
            .clone()
            .options(&g_opts)
            .solve_jvp(&[([0.0, 0.0], 1.0)]),
        Err(adrift::Error::UnresolvedDerivative { .. })
    ));
    let frozen = Options {
        audit: Audit::Off,
        ..g_opts.clone()
    };
    let run = through.clone().options(&frozen).solve().unwrap();
    let (_, tan) = through
        .options(&frozen)
        .solve_jvp(&[([0.0, 0.0], 1.0)])
        .unwrap();
    let g = run.adjoint(Seed::final_state([1.0, 0.0])).unwrap();
    let fwd = tan.final_state[0][0];
    assert!((fwd - g.p).abs() < 1e-6 * fwd.abs(), "{fwd} vs {}", g.p);
    // Against central differences of whole re-runs at a tight tolerance
    // (the phase through the jumps, -6.33462e-4, the same for steps of 1e-1
    // to 1e-3 in mu): the tangent through each jump is amplified as the
    // linearised dynamics are, and the probe, which holds the steps where
    // the tangents are resolved, gets it to 1e-4 at rtol 1e-10 (0.8 % at
    // 1e-8; at 1e-6 it is still 2.4x off, and without the probe it had the
    // wrong sign there).
    let tight = Options {
        rtol: 1e-10,
        atol: 1e-13,
        audit: Audit::Off,
        ..Options::default()
    };
    let at = |mu: f64| {
        Problem::new(&Vdp, (0.0, 900.0), [2.0, 0.0], mu)
            .method(Method::KenCarp4)
            .options(&tight)
            .solve()
            .unwrap()
    };
    let fd = (at(1000.0 + 1e-2).final_state[0] - at(1000.0 - 1e-2).final_state[0]) / 2e-2;
    let g_tight = (at(1000.0)).adjoint(Seed::final_state([1.0, 0.0])).unwrap();
    assert!(
        (g_tight.p - fd).abs() < 1e-3 * fd.abs(),
        "{} vs {fd}",
        g_tight.p
    );
    assert!(g.stats.factorizations > 0);
}

// ---- The single-track car with first-order tyre relaxation at 0.1 m/s
// (tests/examples/relaxation.rs), and checkpointing.

#[path = "../examples/relaxation.rs"]
#[allow(dead_code)]
mod relaxation;

#[test]
fn the_relaxation_car_at_a_crawl_and_checkpointed_gradients() {
    let p = relaxation::Relaxed {
        car: adrift_vehicle::single_track::Vehicle {
            speed: 0.1,
            ..adrift_vehicle::single_track::Vehicle::sedan()
        },
        steer: 1f64.to_radians(),
        sigma_f: 0.5,
        sigma_r: 0.6,
    };
    // Consistency of the frozen map's passes (forward ≡ adjoint, central
    // differences of the frozen map, checkpoint replays): the audit, which
    // asks whether that map's derivative is the solution's, is another
    // question, answered below.
    let opts = Options {
        rtol: 1e-6,
        atol: 1e-9,
        audit: adrift::ode::Audit::Off,
        ..Options::default()
    };
    // It is not, to the promise: at rtol 1e-6 KenCarp4's gradient is 1.8e-3
    // off in d/d yaw_inertia and 2.1e-3 in d/d lr (against Dopri5 at 1e-12),
    // and the audit, each derivative against its own size, refuses it
    // (against the largest, 8.9e4 for x0's, it passed).
    let audited = Options {
        audit: adrift::ode::Audit::Auto,
        ..opts.clone()
    };
    let refused = Problem::new(&relaxation::RelaxedModel, (0.0, 2.0), [0.0; 4], p)
        .method(Method::KenCarp4)
        .options(&audited)
        .outputs(&[1.0])
        .solve()
        .and_then(|run| {
            run.adjoint(Seed::final_state([1.0, 2.0, 3.0, 4.0]).outputs(&[[0.5, -0.5, -1.5, -2.5]]))
        });
    assert!(
        matches!(refused, Err(adrift::Error::UnresolvedDerivative { .. })),
        "{refused:?}"
    );
    check_gradients(
        &relaxation::RelaxedModel,
        (0.0, 2.0),
        [0.0; 4],
        &p,
        &opts,
        &[1.0],
        1e-6,
    );
    // A checkpoint budget replays the implicit steps bit for bit.
    let full = Problem::new(&relaxation::RelaxedModel, (0.0, 2.0), [0.0; 4], p)
        .method(Method::KenCarp4)
        .options(&opts)
        .solve()
        .unwrap();
    let g = full
        .adjoint(Seed::final_state([0.0, 1.0, 0.0, 0.0]))
        .unwrap();
    // The run kept its stages: the reverse pass solves none again, and
    // forms only the Jacobian of each of the five implicit stages.
    assert_eq!(g.stats.newton_iterations, 0);
    assert_eq!(g.stats.jacobians, 5 * full.steps());
    for budget in [2, 5, 40] {
        let o = Options {
            max_checkpoints: Some(budget),
            ..opts.clone()
        };
        let sol = Problem::new(&relaxation::RelaxedModel, (0.0, 2.0), [0.0; 4], p)
            .method(Method::KenCarp4)
            .options(&o)
            .solve()
            .unwrap();
        let gc = sol
            .adjoint(Seed::final_state([0.0, 1.0, 0.0, 0.0]))
            .unwrap();
        assert_eq!(
            adrift::flatten(&gc.p),
            adrift::flatten(&g.p),
            "budget {budget}"
        );
        assert_eq!(gc.x0, g.x0);
        // From a checkpoint the stages are solved again.
        assert!(gc.stats.newton_iterations > 0);
    }
}

// ---- An integral cost under the implicit method.

#[differentiable]
fn modes_cost(t: f64, x: [f64; 2], p: &Modes) -> f64 {
    x[0] * x[0] + p.coupling * x[1] * t
}
adrift::cost!(ModesCost = modes_cost; 2, Modes);

#[test]
fn an_integral_cost_is_differentiated_through_implicit_stages() {
    let p = Modes {
        slow: 1.0,
        fast: 1e4,
        coupling: 0.3,
    };
    let opts = Options {
        rtol: 1e-11,
        atol: 1e-13,
        ..Options::default()
    };
    let q_at = |q: &Modes| {
        let sol = Problem::new(&ModesModel, (0.0, 2.0), [1.0, 0.0], *q)
            .method(Method::KenCarp4)
            .options(&opts)
            .solve()
            .unwrap();
        sol.adjoint_integral(&ModesCost, [0.0; 2]).unwrap()
    };
    let (q, g) = q_at(&p);
    // The method's quadrature against a fine trapezoid rule on the dense output.
    let ts: Vec<f64> = (0..=4000).map(|i| 2.0 * i as f64 / 4000.0).collect();
    let dense = Problem::new(&ModesModel, (0.0, 2.0), [1.0, 0.0], p)
        .method(Method::KenCarp4)
        .options(&opts)
        .outputs(&ts)
        .solve()
        .unwrap();
    let gs: Vec<f64> = ts
        .iter()
        .zip(&dense.outputs)
        .map(|(t, x)| modes_cost(*t, *x, &p))
        .collect();
    let trap: f64 = gs
        .windows(2)
        .map(|w| 0.5 * (w[0] + w[1]) * (2.0 / 4000.0))
        .sum();
    assert!((q - trap).abs() < 1e-6 * q.abs(), "{q} vs {trap}");
    let flat = adrift::flatten(&p);
    for j in 0..Modes::DIM {
        // Whole re-runs vary at the Newton tolerance (1 % of rtol, as the
        // stage iterations stop at different counts): a relative step of
        // 1e-4 keeps that noise two orders below the derivative's 1e-6,
        // with a truncation error of 1e-8.
        let e = 1e-4 * flat[j].abs();
        let at = |s: f64| {
            let mut v = flat.clone();
            v[j] += s;
            q_at(&Modes::read_flat(&v)).0
        };
        let fd = (at(e) - at(-e)) / (2.0 * e);
        let ad = adrift::flatten(&g.p)[j];
        assert!(
            (fd - ad).abs() <= 1e-6 * ad.abs().max(1e-6),
            "{j}: fd {fd} vs {ad}"
        );
    }
}

/// A first step so small that hγ is not a normal float: refused as a step
/// underflow, not as a bad Jacobian.
#[test]
fn a_subnormal_first_step_is_a_step_underflow() {
    let p = Modes {
        slow: 1.0,
        fast: 10.0,
        coupling: 0.3,
    };
    let opts = Options {
        h0: Some(5e-324),
        ..Options::default()
    };
    let err = Problem::new(&ModesModel, (0.0, 1.0), [1.0, 0.0], p)
        .method(Method::KenCarp4)
        .options(&opts)
        .solve()
        .unwrap_err();
    assert!(
        matches!(err, adrift::Error::StepSizeTooSmall { .. }),
        "{err}"
    );
    let fine = Options {
        h0: Some(1e-300),
        ..Options::default()
    };
    assert!(
        Problem::new(&ModesModel, (0.0, 1.0), [1.0, 0.0], p)
            .method(Method::KenCarp4)
            .options(&fine)
            .solve()
            .is_ok()
    );
}
