//! The discrete adjoint: the gradient of a function of the final state,
//! chained backwards through the stages of every accepted step.
//!
//! For a step `xₙ₊₁ = xₙ + h Σ bᵢ kᵢ`, `kᵢ = f(tₙ + cᵢh, Xᵢ, p)`,
//! `Xᵢ = xₙ + h Σⱼ<ᵢ aᵢⱼ kⱼ`, and `λ = ∂L/∂xₙ₊₁`, the reverse step is
//! ```text
//! k̄ᵢ = h bᵢ λ                          (all i)
//! for i = s … 1:  (X̄ᵢ, p̄ᵢ) = kᵢ's pullback(k̄ᵢ);  k̄ⱼ += h aᵢⱼ X̄ᵢ (j < i)
//! λₙ = λ + Σᵢ X̄ᵢ,   p̄ += Σᵢ p̄ᵢ
//! ```
//! with the step sizes of the forward run (frozen). Stages that feed neither
//! the solution nor a later stage — Dopri5's FSAL stage, whose weight is 0 —
//! get no cotangent and are not recomputed; that is how FSAL is handled
//! correctly: the value is the next step's first stage, which that step
//! differentiates.
//!
//! Memory and cost: by default the forward run stores each accepted step's
//! start state and step size, `(N + 2)·8` bytes per step; the reverse pass
//! recomputes a step's stages through the generated pullbacks (one primal
//! evaluation per needed stage, storing only that step's stage closures)
//! and runs their reverse sweeps.
//!
//! With `Options::max_checkpoints = Some(b)` the forward run keeps at most
//! `b` states, thinned online (every other one dropped when full, so they
//! stay evenly spaced without knowing the step count), plus the step times
//! and sizes (2 numbers per step). The reverse pass recomputes the states
//! of each segment between checkpoints from the checkpoint with the same
//! operations (so the gradient is bit-for-bit the full-memory one), holding
//! at most `b` of them at a time and recursing into sub-segments when a
//! segment is longer than `b`: for `M` steps, at most `b·(1 + ⌈log_b(M/b)⌉)`
//! states are held, and each step is recomputed about `⌈log_b(M/b)⌉ + 1`
//! times (one primal evaluation per stage each time).

use super::solve::{Solution, Stats, dispatch, for_each_state_rev};
use super::tableau::{DOPRI5_DENSE, Tableau};
use super::{RhsVjp, combine, first_non_finite};
use crate::Tangent;
use crate::error::Error;

/// The gradient of a loss with respect to the initial state and the
/// parameters, with what the reverse pass cost.
#[derive(Clone, Debug)]
pub struct Gradient<const N: usize, P> {
    pub x0: [f64; N],
    pub p: P,
    /// `vjp_evals`: stage pullbacks run; `rhs_evals`: right-hand sides
    /// evaluated to recompute states between checkpoints.
    pub stats: Stats,
}

impl<const N: usize, P> Gradient<N, P> {
    /// `(x0, p)`.
    pub fn into_parts(self) -> ([f64; N], P) {
        (self.x0, self.p)
    }
}

/// The gradient of `L(x(t1))` with respect to `x0` and `p`, given
/// `bar = ∂L/∂x(t1)` and the forward run `sol` (from [`simulate`](super::simulate)
/// with the same model, parameters and method).
pub fn adjoint_final<M: RhsVjp<N>, const N: usize>(
    m: &M,
    sol: &Solution<N>,
    p: &M::P,
    bar: [f64; N],
) -> Result<Gradient<N, M::P>, Error> {
    adjoint(m, sol, p, bar, &[])
}

/// The gradient of `L(x(t1), y(τ₁), …, y(τₖ))` with respect to `x0` and
/// `p`, where `y(τ)` are the run's dense outputs (`sol.outputs`): `bar` is
/// `∂L/∂x(t1)` and `bar_outputs[k]` is `∂L/∂y(τₖ)` — e.g. for a least-squares
/// fit to a measured trace, `2 (y(τₖ) − yₖ)`. The outputs are differentiated
/// through Dopri5's continuous extension, which also uses the step's last
/// (FSAL) stage.
pub fn adjoint_outputs<M: RhsVjp<N>, const N: usize>(
    m: &M,
    sol: &Solution<N>,
    p: &M::P,
    bar: [f64; N],
    bar_outputs: &[[f64; N]],
) -> Result<Gradient<N, M::P>, Error> {
    if bar_outputs.len() != sol.output_times.len() {
        return Err(Error::InvalidOption(format!(
            "{} output cotangents for {} output times",
            bar_outputs.len(),
            sol.output_times.len()
        )));
    }
    adjoint(m, sol, p, bar, bar_outputs)
}

fn adjoint<M: RhsVjp<N>, const N: usize>(
    m: &M,
    sol: &Solution<N>,
    p: &M::P,
    bar: [f64; N],
    bar_outputs: &[[f64; N]],
) -> Result<Gradient<N, M::P>, Error> {
    let t1 = sol.t.last().copied().unwrap_or(0.0);
    let bad = |what, c| Error::NotFinite {
        what,
        t: t1,
        component: c,
    };
    if let Some(c) = first_non_finite(&bar) {
        return Err(bad("cotangent", c));
    }
    if let Some(c) = bar_outputs.iter().find_map(first_non_finite) {
        return Err(bad("output cotangent", c));
    }
    // Which step each output fell in, as the forward run assigned them
    // (`None`: at t0, the initial state itself).
    let mut per_step: Vec<Vec<(f64, [f64; N])>> = vec![Vec::new(); sol.h.len()];
    let mut at_start = [0.0; N];
    let mut n = 0;
    for (k, &tau) in sol.output_times.iter().enumerate().take(bar_outputs.len()) {
        if tau <= sol.t[0] {
            for d in 0..N {
                at_start[d] += bar_outputs[k][d];
            }
            continue;
        }
        while n + 1 < sol.h.len() && tau > sol.t[n + 1] {
            n += 1;
        }
        per_step[n].push(((tau - sol.t[n]) / sol.h[n], bar_outputs[k]));
    }
    let mut stats = Stats::default();
    let (mut lam, bar_p) = dispatch!(sol.method, |t| reverse(
        m, t, sol, p, bar, &per_step, &mut stats
    ));
    for d in 0..N {
        lam[d] += at_start[d];
    }
    let t0 = sol.t[0];
    if let Some(c) = first_non_finite(&lam) {
        return Err(Error::NotFinite {
            what: "gradient (initial state)",
            t: t0,
            component: c,
        });
    }
    if let Some(c) = crate::flatten(&bar_p).iter().position(|v| !v.is_finite()) {
        return Err(Error::NotFinite {
            what: "gradient (parameters)",
            t: t0,
            component: c,
        });
    }
    Ok(Gradient {
        x0: lam,
        p: bar_p,
        stats,
    })
}

/// The coefficients of Dopri5's continuous extension at θ, as a linear map
/// `y = (1 − c)·xₙ + c·xₙ₊₁ + h Σ wᵢ kᵢ` (expanding the form in tableau.rs).
fn dense_weights(theta: f64) -> (f64, [f64; 7]) {
    let th1 = 1.0 - theta;
    let (a, b, c, d) = (
        theta,
        theta * th1,
        theta * theta * th1,
        theta * theta * th1 * th1,
    );
    let mut w = [0.0; 7];
    for (i, di) in DOPRI5_DENSE.iter().enumerate() {
        w[i] = d * di;
    }
    w[0] += b - c;
    w[6] -= c;
    (a - b + 2.0 * c, w)
}

fn reverse<M: RhsVjp<N>, const N: usize, const S: usize>(
    m: &M,
    tab: &Tableau<S>,
    sol: &Solution<N>,
    p: &M::P,
    bar: [f64; N],
    outputs: &[Vec<(f64, [f64; N])>],
    stats: &mut Stats,
) -> ([f64; N], M::P) {
    // Which stages carry a cotangent: those with a weight, or feeding a
    // later stage that does.
    let needed_for = |dense: bool| {
        let mut needed = [false; S];
        for i in (0..S).rev() {
            needed[i] = tab.b[i] != 0.0
                || (dense && S == 7)
                || ((i + 1)..S).any(|j| needed[j] && tab.a[j][i] != 0.0);
        }
        needed
    };
    let (plain, with_dense) = (needed_for(false), needed_for(true));
    let mut lam = bar;
    let mut bar_p = M::P::zero();
    let mut recomputed = 0;
    for_each_state_rev(m, tab, sol, p, &mut recomputed, |n, x| {
        let (t, h) = (sol.t[n], sol.h[n]);
        let outs = &outputs[n];
        let needed = if outs.is_empty() { plain } else { with_dense };
        // Outputs inside this step: their cotangents reach xₙ, xₙ₊₁ and the stages.
        let mut lam_extra = [0.0; N];
        let mut bar_k_dense = [[0.0; N]; S];
        for (theta, ybar) in outs {
            let (c, w) = dense_weights(*theta);
            for d in 0..N {
                lam_extra[d] += (1.0 - c) * ybar[d];
                lam[d] += c * ybar[d];
                for i in 0..S.min(7) {
                    bar_k_dense[i][d] += h * w[i] * ybar[d];
                }
            }
        }
        // Forward through the stages, keeping their pullbacks.
        let mut k = [[0.0; N]; S];
        let mut xs = [[0.0; N]; S];
        let mut pbs: [Option<_>; S] = [const { None }; S];
        for i in 0..S {
            if !needed[i] {
                continue;
            }
            xs[i] = combine(x, h, &tab.a[i][..i], &k[..i]);
            let (ki, pb) = m.pullback(t + tab.c[i] * h, &xs[i], p);
            stats.vjp_evals += 1;
            k[i] = ki;
            pbs[i] = Some(pb);
        }
        // Backward.
        let mut bar_k = bar_k_dense;
        for i in 0..S {
            for d in 0..N {
                bar_k[i][d] += h * tab.b[i] * lam[d];
            }
        }
        let mut lam_n = lam;
        for d in 0..N {
            lam_n[d] += lam_extra[d];
        }
        for i in (0..S).rev() {
            let Some(pb) = pbs[i].take() else {
                continue;
            };
            let (_, bx, bp) = pb(bar_k[i]);
            for d in 0..N {
                lam_n[d] += bx[d];
            }
            bar_p.accumulate(&bp);
            for j in 0..i {
                let c = h * tab.a[i][j];
                if c != 0.0 {
                    for d in 0..N {
                        bar_k[j][d] += c * bx[d];
                    }
                }
            }
        }
        lam = lam_n;
    });
    stats.rhs_evals += recomputed;
    (lam, bar_p)
}
