//! Fitting a car to measured data (`adrift::fit`): noiseless data give the
//! true parameters back to 1e-8; noisy data within two standard errors;
//! a pair the data cannot tell apart is flagged.

use adrift::fit::{Channel, Fitted, Free, Jacobian, Problem, fit, residuals};
use adrift::ode::{self, Method, Options};
use adrift::{Tangent, differentiable};
use adrift_vehicle::manoeuvre::{StepSteer, StepSteerModel};
use adrift_vehicle::single_track::{self, Vehicle};

/// The lateral acceleration `v̇ + U r`, a measured channel.
#[differentiable]
fn lateral_accel(_t: f64, x: [f64; 2], p: &StepSteer) -> f64 {
    let f = single_track::rhs(x, p.steer, &p.car);
    f[0] + p.car.speed * x[1]
}

fn yaw_rate(_t: f64, x: &[f64; 2], _p: &StepSteer) -> (f64, [f64; 2], StepSteer) {
    (x[1], [0.0, 1.0], StepSteer::zero())
}

fn ay(t: f64, x: &[f64; 2], p: &StepSteer) -> (f64, [f64; 2], StepSteer) {
    let (y, (_, gx, gp)) = lateral_accel_vjp(t, *x, p, 1.0);
    (y, gx, gp)
}

fn opts() -> Options {
    Options {
        rtol: 1e-12,
        atol: 1e-14,
        ..Options::default()
    }
}

/// Samples of the true car's yaw rate and lateral acceleration, with
/// Gaussian noise of `sigma` (a fixed-seed generator: the same data every run).
fn measure(truth: &StepSteer, times: &[f64], sigma: [f64; 2], seed: u64) -> [Vec<f64>; 2] {
    let sol = ode::Problem::new(&StepSteerModel, (0.0, 3.0), [0.0; 2], *truth)
        .method(Method::Dopri5)
        .options(opts())
        .outputs(times)
        .solve()
        .unwrap();
    let mut state = seed;
    let mut uniform = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    let mut gauss = || (-2.0 * uniform().ln()).sqrt() * (std::f64::consts::TAU * uniform()).cos();
    let r = (sol.outputs.iter())
        .map(|x| x[1] + sigma[0] * gauss())
        .collect();
    let a = (sol.outputs.iter().zip(times))
        .map(|(x, &t)| lateral_accel(t, *x, truth) + sigma[1] * gauss())
        .collect();
    [r, a]
}

/// The fit of `free` (each with its bounds) to the true car's data with
/// `noise`, each channel weighted by `1/sigma`.
fn problem(
    truth: &StepSteer,
    free: &[(&str, (f64, f64))],
    (noise, sigma): ([f64; 2], [f64; 2]),
    seed: u64,
) -> Problem<'static, StepSteerModel, 2> {
    let times: Vec<f64> = (1..=150).map(|i| 0.02 * i as f64).collect();
    let [r, a] = measure(truth, &times, noise, seed);
    Problem {
        model: &StepSteerModel,
        span: (0.0, 3.0),
        x0: [0.0; 2],
        events: vec![],
        marks: vec![],
        times,
        channels: vec![
            Channel {
                name: "yaw_rate".into(),
                output: &yaw_rate,
                data: r,
                weight: 1.0 / sigma[0],
            },
            Channel {
                name: "lateral_accel".into(),
                output: &ay,
                data: a,
                weight: 1.0 / sigma[1],
            },
        ],
        free: (free.iter())
            .map(|(n, b)| Free {
                name: n.to_string(),
                bounds: Some(*b),
            })
            .collect(),
        method: Method::Dopri5,
        options: opts(),
        jacobian: Jacobian::Forward,
    }
}

/// Fits `free` from `start` (bounds 1e-3 to 1e5).
fn run_fit(
    truth: &StepSteer,
    start: &StepSteer,
    free: &[&str],
    noise_sigma: ([f64; 2], [f64; 2]),
    seed: u64,
) -> Fitted<StepSteer> {
    let free: Vec<(&str, (f64, f64))> = free.iter().map(|n| (*n, (1e-3, 1e5))).collect();
    fit(&problem(truth, &free, noise_sigma, seed), start).unwrap()
}

fn cars() -> (StepSteer, StepSteer) {
    let truth = StepSteer {
        car: Vehicle::sedan(),
        steer: 4f64.to_radians(),
    };
    let mut start = truth;
    start.car.rear_tyre.b *= 1.3;
    start.car.front_tyre.mu *= 0.85;
    start.car.yaw_inertia *= 1.25;
    (truth, start)
}

const FREE: [&str; 3] = ["car.rear_tyre.b", "car.front_tyre.mu", "car.yaw_inertia"];

#[test]
fn noiseless_data_give_the_true_parameters_back() {
    let (truth, start) = cars();
    let f = run_fit(&truth, &start, &FREE, ([0.0; 2], [1e-3, 1e-2]), 1);
    for (k, name) in FREE.iter().enumerate() {
        let want = adrift::get(&truth, name).unwrap();
        assert!(
            (f.values[k] / want - 1.0).abs() < 1e-8,
            "{name}: {} vs {want}",
            f.values[k]
        );
    }
    eprintln!(
        "noiseless: {} evaluations, {}",
        f.evaluations, f.termination
    );
    // Said in words, not the crate's Debug text (`Converged { ftol: true, .. }`).
    assert!(
        f.termination.starts_with("the ") && !f.termination.contains('{'),
        "{}",
        f.termination
    );
}

#[test]
fn noisy_data_give_them_back_within_two_standard_errors() {
    let (truth, start) = cars();
    let sigma = [2e-3, 0.05];
    let f = run_fit(&truth, &start, &FREE, (sigma, sigma), 7);
    for (k, name) in FREE.iter().enumerate() {
        let want = adrift::get(&truth, name).unwrap();
        let (got, se) = (f.values[k], f.standard_errors[k]);
        assert!(se > 0.0 && se.is_finite());
        assert!(
            (got - want).abs() <= 2.0 * se,
            "{name}: {got} ± {se} vs {want}"
        );
        eprintln!("{name}: true {want}, fitted {got:.6}, standard error {se:.3e}");
    }
    // The residuals are the noise: RMS near sigma.
    for (c, s) in sigma.iter().enumerate() {
        assert!(
            (f.rms[c] / s - 1.0).abs() < 0.2,
            "channel {c}: RMS {} vs σ {s}",
            f.rms[c]
        );
    }
    for i in 0..3 {
        assert_eq!(f.correlation[i][i], 1.0);
        for j in 0..3 {
            assert!((f.correlation[i][j] - f.correlation[j][i]).abs() < 1e-12);
        }
    }
    eprintln!(
        "correlation {:?}; flagged {:?}",
        f.correlation, f.unidentifiable
    );
}

/// In the linear range the front tyre acts through its cornering stiffness
/// B·C·μ·F_z alone: B and C cannot be told apart from a small step steer.
#[test]
fn a_pair_the_data_cannot_tell_apart_is_flagged() {
    let truth = StepSteer {
        car: Vehicle::sedan(),
        steer: 0.2f64.to_radians(),
    };
    let mut start = truth;
    start.car.front_tyre.b *= 1.1;
    let f = run_fit(
        &truth,
        &start,
        &["car.front_tyre.b", "car.front_tyre.c"],
        ([1e-4, 1e-3], [1e-4, 1e-3]),
        3,
    );
    assert_eq!(f.unidentifiable.len(), 1, "{:?}", f.correlation);
    let (i, j, rho) = f.unidentifiable[0];
    assert_eq!((i, j), (0, 1));
    assert!(rho < -0.95, "{rho}");
    // B and C end within 1e-4 of their wide range (1e-3 to 1e5) from the
    // lower bound, at an interior minimum: no bound holds them.
    assert!(f.at_bound.is_empty(), "{:?} at {:?}", f.at_bound, f.values);
}

/// A start on a bound leaves it (it starts just inside the logistic's
/// range); a fit that ends on a bound says so.
#[test]
fn a_start_on_a_bound_moves_and_an_end_on_one_is_named() {
    let (truth, _) = cars();
    let mut start = truth;
    start.car.rear_tyre.b = 10.0;
    let weights = ([0.0; 2], [1e-3, 1e-2]);
    let f = fit(
        &problem(&truth, &[("car.rear_tyre.b", (10.0, 20.0))], weights, 1),
        &start,
    )
    .unwrap();
    assert!((f.values[0] - 12.0).abs() < 1e-8, "{}", f.values[0]);
    assert!(f.at_bound.is_empty());
    // The truth outside the bounds: the fit stops on the nearer one and says so.
    let f = fit(
        &problem(&truth, &[("car.rear_tyre.b", (4.0, 11.0))], weights, 1),
        &start,
    )
    .unwrap();
    assert!(
        (f.values[0] - 11.0).abs() < 1e-5 && f.at_bound == [0],
        "{:?}",
        f.values
    );
}

/// Two parameters the model only ever uses as a product (the rear force is
/// rear_scale · μ_r · …): the data carry no information on either alone,
/// said as such (an infinite standard error, and the pair flagged), not as
/// a NaN.
#[test]
fn an_exactly_degenerate_pair_is_uninformed_not_nan() {
    let (truth, _) = cars();
    let free = [
        ("car.rear_scale", (0.5, 2.0)),
        ("car.rear_tyre.mu", (0.5, 2.0)),
    ];
    let mut start = truth;
    start.car.rear_scale = 1.1;
    let f = fit(&problem(&truth, &free, ([0.0; 2], [1e-3, 1e-2]), 1), &start).unwrap();
    assert_eq!(f.uninformed, [0, 1]);
    assert!(f.standard_errors.iter().all(|s| *s == f64::INFINITY));
    assert!(f.values.iter().all(|v| v.is_finite()));
    // Determined only together: the pair is flagged, correlated as a product.
    assert!(
        f.correlation.concat().iter().all(|r| r.is_finite()),
        "{:?}",
        f.correlation
    );
    assert_eq!(f.unidentifiable.len(), 1, "{:?}", f.correlation);
    let (i, j, rho) = f.unidentifiable[0];
    assert!((i, j) == (0, 1) && rho < -0.999, "{rho}");
}

/// A parameter named twice is refused by name.
#[test]
fn a_parameter_named_twice_is_refused() {
    let (truth, _) = cars();
    let free = [("car.mass", (1.0, 1e4)), ("car.mass", (1.0, 1e4))];
    let err = fit(&problem(&truth, &free, ([0.0; 2], [1e-3, 1e-2]), 1), &truth).unwrap_err();
    assert!(err.to_string().contains("twice"), "{err}");
}

/// `problem` on every `every`-th sample only: the adjoint rows cost a sweep
/// each.
fn thinned(
    mut p: Problem<'static, StepSteerModel, 2>,
    every: usize,
) -> Problem<'static, StepSteerModel, 2> {
    let keep = |v: &[f64]| v.iter().step_by(every).copied().collect::<Vec<f64>>();
    p.times = keep(&p.times);
    for ch in &mut p.channels {
        ch.data = keep(&ch.data);
    }
    p
}

/// Forward columns and adjoint rows are two independent modes through the
/// same discrete solution: they agree to round-off (entry by entry and by
/// the dot-product identity), and both match central differences of the
/// residuals.
#[test]
fn forward_columns_and_adjoint_rows_agree() {
    let (truth, start) = cars();
    let free: Vec<(&str, (f64, f64))> = [
        "car.rear_tyre.b",
        "car.front_tyre.mu",
        "car.yaw_inertia",
        "car.speed",
    ]
    .iter()
    .map(|n| (*n, (1e-3, 1e5)))
    .collect();
    let mut pr = thinned(problem(&truth, &free, ([1e-3, 1e-2], [1e-3, 1e-2]), 3), 5);
    let fwd = residuals(&pr, &start).unwrap();
    pr.jacobian = Jacobian::Adjoint;
    let adj = residuals(&pr, &start).unwrap();
    assert_eq!(fwd.r.len(), 60);
    assert_eq!(fwd.r, adj.r, "the same run, the same residuals");
    // The dot-product identity ⟨J_fwd·v, w⟩ = ⟨v, J_adjᵀ·w⟩ for unrelated v, w.
    let v: Vec<f64> = (0..free.len())
        .map(|k| (0.7 * k as f64 + 0.3).sin())
        .collect();
    let w: Vec<f64> = (0..fwd.r.len())
        .map(|i| (1.3 * i as f64 + 0.1).cos())
        .collect();
    let jv_w: f64 = (fwd.jacobian.iter().zip(&w))
        .map(|(row, wi)| wi * row.iter().zip(&v).map(|(a, b)| a * b).sum::<f64>())
        .sum();
    let v_jtw: f64 = (0..v.len())
        .map(|k| {
            v[k] * adj
                .jacobian
                .iter()
                .zip(&w)
                .map(|(row, wi)| row[k] * wi)
                .sum::<f64>()
        })
        .sum();
    let size: f64 = (fwd.jacobian.iter().zip(&w))
        .map(|(row, wi)| wi.abs() * row.iter().zip(&v).map(|(a, b)| (a * b).abs()).sum::<f64>())
        .sum();
    assert!((jv_w - v_jtw).abs() < 1e-13 * size, "{jv_w} vs {v_jtw}");
    for (k, (name, _)) in free.iter().enumerate() {
        let column = |j: &[Vec<f64>]| j.iter().map(|row| row[k]).collect::<Vec<f64>>();
        let (f, a) = (column(&fwd.jacobian), column(&adj.jacobian));
        let scale = f.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(scale > 0.0, "{name}: the residuals do not move");
        let worst = f
            .iter()
            .zip(&a)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        assert!(
            worst < 1e-12 * scale,
            "{name}: forward vs adjoint {worst:e} of {scale:e}"
        );
        // Central differences of the residuals themselves.
        let v = adrift::get(&start, name).unwrap();
        let h = 1e-6 * v.abs();
        let at = |x: f64| {
            let mut p = start;
            adrift::set(&mut p, name, x).unwrap();
            residuals(&pr, &p).unwrap().r
        };
        let (up, down) = (at(v + h), at(v - h));
        let fd_worst = (0..f.len()).fold(0.0f64, |m, i| {
            m.max(((up[i] - down[i]) / (2.0 * h) - a[i]).abs())
        });
        assert!(
            fd_worst < 1e-5 * scale,
            "{name}: adjoint vs central differences {fd_worst:e} of {scale:e}"
        );
    }
}

/// A fit by adjoint rows ends where the forward fit does. (Its path may
/// differ by a step: the Jacobians agree to round-off, not bit for bit.)
#[test]
fn a_fit_by_adjoint_rows_is_the_forward_fit() {
    let (truth, start) = cars();
    let free: Vec<(&str, (f64, f64))> = FREE.iter().map(|n| (*n, (1e-3, 1e5))).collect();
    let mut pr = thinned(problem(&truth, &free, ([0.0; 2], [1e-3, 1e-2]), 1), 5);
    let fwd = fit(&pr, &start).unwrap();
    pr.jacobian = Jacobian::Adjoint;
    let adj = fit(&pr, &start).unwrap();
    for (k, name) in FREE.iter().enumerate() {
        let want = adrift::get(&truth, name).unwrap();
        assert!(
            (adj.values[k] / want - 1.0).abs() < 1e-8,
            "{name}: {} vs {want}",
            adj.values[k]
        );
        assert!((adj.values[k] / fwd.values[k] - 1.0).abs() < 1e-10);
        // Noiseless data: a standard error is s·√((JᵀJ)⁻¹)ₖₖ with s from
        // round-off residuals, which differ with the path; the Jacobian's
        // part is what the two modes share.
        let s_ratio = (adj.cost / fwd.cost).sqrt();
        let ratio = adj.standard_errors[k] / fwd.standard_errors[k] / s_ratio;
        assert!((ratio - 1.0).abs() < 1e-6, "{name}: {ratio}");
    }
}

#[derive(Clone, Copy, Debug, Tangent)]
struct Rate {
    k: f64,
}

#[differentiable]
fn decay(_t: f64, x: [f64; 1], p: &Rate) -> [f64; 1] {
    [-p.k * x[0]]
}
adrift::rhs!(Decay = decay; 1, Rate);

/// `√k · x`: no value for k < 0.
#[differentiable]
fn root_k_x(_t: f64, x: [f64; 1], p: &Rate) -> f64 {
    p.k.sqrt() * x[0]
}

fn root_k_channel(t: f64, x: &[f64; 1], p: &Rate) -> (f64, [f64; 1], Rate) {
    let (y, (_, gx, gp)) = root_k_x_vjp(t, *x, p, 1.0);
    (y, gx, gp)
}

/// `k` of the decay x′ = −kx, x(0) = 1, fitted to `data` at 40 samples
/// over 2 s through one channel.
fn rate_problem<'a>(
    output: adrift::fit::Output<'a, 1, Rate>,
    data: &[f64],
    jacobian: Jacobian,
) -> Problem<'a, Decay, 1> {
    Problem {
        model: &Decay,
        span: (0.0, 2.0),
        x0: [1.0],
        events: vec![],
        marks: vec![],
        times: rate_times(),
        channels: vec![Channel {
            name: "x".into(),
            output,
            data: data.to_vec(),
            weight: 1.0,
        }],
        free: vec![Free {
            name: "k".into(),
            bounds: None,
        }],
        method: Method::Dopri5,
        options: opts(),
        jacobian,
    }
}

fn rate_times() -> Vec<f64> {
    (1..=40).map(|i| 0.05 * i as f64).collect()
}

/// A trial step where the model cannot be run (here k < 0, where √k has
/// no value) is rejected like a step that raised the cost, and the fit
/// goes on from the last good point to the truth; it is counted.
#[test]
fn a_trial_step_the_model_cannot_run_is_rejected_not_fatal() {
    let truth = Rate { k: 4.0 };
    let data: Vec<f64> = (rate_times().iter())
        .map(|&t| root_k_x(t, [(-truth.k * t).exp()], &truth))
        .collect();
    for jacobian in [Jacobian::Forward, Jacobian::Adjoint] {
        let problem = rate_problem(&root_k_channel, &data, jacobian);
        // From k = 50 the first step overshoots below 0.
        let f = fit(&problem, &Rate { k: 50.0 }).unwrap();
        assert!(
            (f.values[0] - 4.0).abs() < 1e-8,
            "{jacobian:?}: {}",
            f.values[0]
        );
        assert!(
            f.rejected > 0,
            "{jacobian:?}: no trial step failed, the test shows nothing"
        );
    }
}

/// The decay's state, observed only while k ≤ `limit` (NaN beyond: a model
/// that cannot be run there).
fn observed_below(limit: f64) -> impl Fn(f64, &[f64; 1], &Rate) -> (f64, [f64; 1], Rate) {
    move |_t, x, p| {
        let y = if p.k <= limit { x[0] } else { f64::NAN };
        (y, [1.0], Rate::zero())
    }
}

/// A fit the trust region cannot finish because the minimum lies where the
/// model cannot be run stops short of it: an error that says so, not the
/// edge passed off as a fit; and a start that cannot be run is named.
#[test]
fn a_fit_stopped_short_by_points_the_model_cannot_run_is_an_error() {
    let data: Vec<f64> = rate_times().iter().map(|t| (-4.0 * t).exp()).collect();
    let channel = observed_below(3.9);
    let problem = rate_problem(&channel, &data, Jacobian::Forward);
    let e = fit(&problem, &Rate { k: 1.0 }).unwrap_err().to_string();
    assert!(
        e.contains("where the cost still falls")
            && e.contains("could not be run, the last")
            && !e.contains('\n'),
        "{e}"
    );
    let e = fit(&problem, &Rate { k: 5.0 }).unwrap_err().to_string();
    assert!(
        e.starts_with(
            "the model cannot be run at the start: channel `x`'s residual at t = 0.05 is NaN"
        ),
        "{e}"
    );
    // With the minimum where the model runs, the same guard is no obstacle.
    let channel = observed_below(4.05);
    let problem = rate_problem(&channel, &data, Jacobian::Forward);
    let f = fit(&problem, &Rate { k: 1.0 }).unwrap();
    assert!((f.values[0] - 4.0).abs() < 1e-8, "{}", f.values[0]);
}

#[derive(Clone, Copy, Debug, Tangent)]
struct Offset {
    k: f64,
    d: f64,
}

#[differentiable]
fn decay_offset(_t: f64, x: [f64; 1], p: &Offset) -> [f64; 1] {
    [-p.k * x[0]]
}
adrift::rhs!(DecayOffset = decay_offset; 1, Offset);

/// Whether a parameter is determined does not depend on its units: an
/// offset entering as `s·d` has the standard error `σ_d(1)/s` for s from 1
/// to 1e-9, and its correlations do not move.
#[test]
fn a_parameters_units_do_not_decide_whether_it_is_determined() {
    let times: Vec<f64> = (1..=40).map(|i| 0.05 * i as f64).collect();
    let mut seed = 5u64;
    let data: Vec<f64> = (times.iter())
        .map(|t| {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
            (-2.0 * t).exp() + 0.3 + 1e-3 * (((seed >> 11) as f64) / (1u64 << 53) as f64 - 0.5)
        })
        .collect();
    let at_scale = |s: f64| {
        let output = move |_t: f64, x: &[f64; 1], p: &Offset| {
            (x[0] + s * p.d, [1.0], Offset { k: 0.0, d: s })
        };
        let problem = Problem {
            model: &DecayOffset,
            span: (0.0, 2.0),
            x0: [1.0],
            events: vec![],
            marks: vec![],
            times: times.clone(),
            channels: vec![Channel {
                name: "y".into(),
                output: &output,
                data: data.clone(),
                weight: 1e3,
            }],
            free: vec![
                Free {
                    name: "k".into(),
                    bounds: None,
                },
                Free {
                    name: "d".into(),
                    bounds: None,
                },
            ],
            method: Method::Dopri5,
            options: opts(),
            jacobian: Jacobian::Forward,
        };
        fit(&problem, &Offset { k: 1.0, d: 0.1 / s }).unwrap()
    };
    let one = at_scale(1.0);
    assert!(one.uninformed.is_empty());
    for s in [1e-4, 1e-7, 1e-9] {
        let f = at_scale(s);
        assert!(
            f.uninformed.is_empty(),
            "s = {s:e}: {:?}",
            f.standard_errors
        );
        assert!(
            (f.standard_errors[1] * s / one.standard_errors[1] - 1.0).abs() < 1e-5,
            "s = {s:e}"
        );
        assert!(
            (f.standard_errors[0] / one.standard_errors[0] - 1.0).abs() < 1e-5,
            "s = {s:e}"
        );
        assert!(
            (f.correlation[0][1] - one.correlation[0][1]).abs() < 1e-6,
            "s = {s:e}"
        );
    }
}

#[derive(Clone, Copy, Debug, Tangent)]
struct Mix {
    a: f64,
    b: f64,
    c: f64,
    d: f64,
}

#[differentiable]
fn mix_decay(_t: f64, x: [f64; 1], p: &Mix) -> [f64; 1] {
    [-p.a * x[0]]
}
adrift::rhs!(MixDecay = mix_decay; 1, Mix);

/// `b·x + c·(x + 0.1x²) + d`: four parameters, strongly correlated but all
/// determined (JᵀJ's condition number near 1e7 in unit columns). None is
/// called undetermined, and the standard errors and correlations are those
/// of `s² (JᵀJ)⁻¹` formed here independently.
#[test]
fn strongly_correlated_parameters_are_still_determined() {
    let times: Vec<f64> = (1..=20).map(|i| 0.1 * i as f64).collect();
    let output = |_t: f64, x: &[f64; 1], p: &Mix| {
        let x = x[0];
        let y = p.b * x + p.c * (x + 0.1 * x * x) + p.d;
        (
            y,
            [p.b + p.c * (1.0 + 0.2 * x)],
            Mix {
                a: 0.0,
                b: x,
                c: x + 0.1 * x * x,
                d: 1.0,
            },
        )
    };
    let mut seed = 11u64;
    let truth = Mix {
        a: 1.2,
        b: 0.7,
        c: 0.4,
        d: 0.1,
    };
    let data: Vec<f64> = (times.iter())
        .map(|t| {
            let x = (-truth.a * t).exp();
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
            output(*t, &[x], &truth).0 + 1e-4 * (((seed >> 11) as f64) / (1u64 << 53) as f64 - 0.5)
        })
        .collect();
    let problem = Problem {
        model: &MixDecay,
        span: (0.0, 2.0),
        x0: [1.0],
        events: vec![],
        marks: vec![],
        times,
        channels: vec![Channel {
            name: "y".into(),
            output: &output,
            data,
            weight: 1.0,
        }],
        free: ["a", "b", "c", "d"]
            .iter()
            .map(|n| Free {
                name: n.to_string(),
                bounds: None,
            })
            .collect(),
        method: Method::Dopri5,
        options: opts(),
        jacobian: Jacobian::Forward,
    };
    let f = fit(
        &problem,
        &Mix {
            a: 1.5,
            b: 0.5,
            c: 0.5,
            d: 0.0,
        },
    )
    .unwrap();
    assert!(f.uninformed.is_empty(), "{:?}", f.standard_errors);
    let at = residuals(&problem, &f.params).unwrap();
    let j = nalgebra::DMatrix::from_fn(20, 4, |i, k| at.jacobian[i][k]);
    let cov = (j.transpose() * &j).try_inverse().unwrap()
        * (at.r.iter().map(|r| r * r).sum::<f64>() / 16.0);
    for k in 0..4 {
        let se = cov[(k, k)].sqrt();
        assert!(
            (f.standard_errors[k] / se - 1.0).abs() < 1e-6,
            "{k}: {} vs {se}",
            f.standard_errors[k]
        );
        for i in 0..4 {
            let rho = cov[(i, k)] / (cov[(i, i)] * cov[(k, k)]).sqrt();
            assert!(
                (f.correlation[i][k] - rho).abs() < 1e-6,
                "{i}, {k}: {} vs {rho}",
                f.correlation[i][k]
            );
        }
    }
}

/// A trial whose residuals are finite but whose derivatives are not is
/// rejected like one the model cannot run (accepted, its Jacobian could not
/// be formed and the fit would end there).
#[test]
fn a_trial_with_non_finite_derivatives_is_rejected() {
    let data: Vec<f64> = rate_times().iter().map(|t| (-4.0 * t).exp()).collect();
    let channel = |_t: f64, x: &[f64; 1], p: &Rate| {
        let g = if p.k >= 3.9 { 1.0 } else { f64::NAN };
        (x[0], [g], Rate::zero())
    };
    // From k = 10 a trial overshoots below 3.9, where the derivative is NaN.
    let f = fit(
        &rate_problem(&channel, &data, Jacobian::Forward),
        &Rate { k: 10.0 },
    )
    .unwrap();
    assert!((f.values[0] - 4.0).abs() < 1e-8, "{}", f.values[0]);
    assert!(
        f.rejected > 0,
        "no trial went below 3.9: the test shows nothing"
    );
}
