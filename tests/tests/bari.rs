//! The Bari test set's stiff problems (`adrift_tests::bari`, the models the
//! work-precision bench runs): KenCarp4 reaches each published reference
//! to its tolerance, and its derivatives along a random direction of the
//! rate constants agree with the adjoint (the dot-product identity) and
//! with central differences of whole re-runs.

use adrift::Tangent;
use adrift::ode::{Method, Options, Problem, RhsJvp, RhsVjp, Seed};
use adrift_tests::bari::{self, Case};
use adrift_tests::direction;

fn opts<const N: usize, P>(pr: &Case<N, P>, rtol: f64) -> Options {
    Options {
        rtol,
        atol: rtol * pr.atol_per_rtol,
        ..Options::default()
    }
}

/// The final state's error at rtol 1e-8 (measured 4e-10 to 1.4e-8), and
/// the derivatives of `w·x(T)` along a random relative direction `v` of
/// the rate constants: forward and adjoint agree to round-off (`dot_rel`:
/// amplified by the condition of `I − hγJ`), and central differences of
/// whole re-runs to `fd_rel`.
fn check<M, const N: usize>(m: &M, pr: &Case<N, M::P>, dot_rel: f64, fd_rel: f64)
where
    M: RhsJvp<N> + RhsVjp<N>,
    M::P: Tangent + Copy,
{
    let o = opts(pr, 1e-8);
    let sol = Problem::new(m, pr.span, pr.x0, pr.p)
        .method(Method::KenCarp4)
        .options(&o)
        .solve()
        .unwrap();
    let err = bari::error(&sol.final_state, &pr.reference, 1e-6);
    assert!(err < 1e-7, "{}: error {err:.1e} at rtol 1e-8", pr.name);

    let scale = pr.reference.iter().fold(0.0_f64, |a, v| a.max(v.abs())) * 1e-6;
    let w: [f64; N] = std::array::from_fn(|i| 1.0 / pr.reference[i].abs().max(scale));
    let v = direction(&pr.p, 7);
    let (_, tan) = Problem::new(m, pr.span, pr.x0, pr.p)
        .method(Method::KenCarp4)
        .options(&o)
        .solve_jvp(&[([0.0; N], v)])
        .unwrap();
    let fwd: f64 = (0..N).map(|i| w[i] * tan.final_state[0][i]).sum();
    let g = sol.adjoint(Seed::final_state(w)).unwrap();
    let (gf, vf) = (adrift::flatten(&g.p), adrift::flatten(&v));
    let rev: f64 = gf.iter().zip(&vf).map(|(a, b)| a * b).sum();
    assert!(
        (fwd - rev).abs() <= dot_rel * fwd.abs(),
        "{}: forward {fwd} vs adjoint {rev}",
        pr.name
    );
    let at = |e: f64| {
        let q: Vec<f64> = (adrift::flatten(&pr.p).iter().zip(&vf))
            .map(|(p, d)| p + e * d)
            .collect();
        let q = M::P::read_flat(&q);
        let x = Problem::new(m, pr.span, pr.x0, q)
            .method(Method::KenCarp4)
            .options(&o)
            .solve()
            .unwrap()
            .final_state;
        (0..N).map(|i| w[i] * x[i]).sum::<f64>()
    };
    let e = 1e-5;
    let fd = (at(e) - at(-e)) / (2.0 * e);
    eprintln!(
        "{}: forward {fwd:.10e} adjoint {:.1e} off, re-runs {fd:.10e}, error {err:.1e}",
        pr.name,
        (fwd - rev).abs() / fwd.abs()
    );
    assert!(
        (fd - fwd).abs() <= fd_rel * fwd.abs(),
        "{}: central differences {fd} vs {fwd}",
        pr.name
    );
}

#[test]
fn hires() {
    // Measured: forward ≡ adjoint to 2e-16, differences 8e-7.
    check(&bari::Hires, &bari::hires_problem(), 1e-12, 1e-5);
}

#[test]
fn pollution() {
    // Measured: forward ≡ adjoint to 7e-16, differences 7e-8.
    check(&bari::Pollu, &bari::pollution(), 1e-12, 1e-5);
}

#[test]
fn robertson() {
    // To t = 1e11 the steps reach 1e10 on a mode of |λ| ≈ 1e4: I − hγJ's
    // condition grows past 1e13, and forward and adjoint, each exact,
    // agree to 1.2e-10.
    check(&bari::Rober, &bari::robertson(), 1e-9, 1e-5);
}
