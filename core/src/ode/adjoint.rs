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
//! Memory and cost: the forward run stores each accepted step's start state
//! and step size, `(N + 2)·8` bytes per step; the reverse pass recomputes a
//! step's stages through the generated pullbacks (one primal evaluation per
//! needed stage, storing only that step's stage closures) and runs their
//! reverse sweeps. Checkpointing (a bounded number of stored states) is the
//! next step of this module.

use super::solve::{Solution, with_tableau};
use super::tableau::Tableau;
use super::{RhsVjp, combine};
use crate::Tangent;

/// The gradient of `L(x(t1))` with respect to `x0` and `p`, given
/// `bar = ∂L/∂x(t1)` and the forward run `sol` (from [`simulate`](super::simulate)
/// with the same model, parameters and method).
pub fn adjoint_final<M: RhsVjp<N>, const N: usize>(
    m: &M,
    sol: &Solution<N>,
    p: &M::P,
    bar: [f64; N],
) -> ([f64; N], M::P) {
    with_tableau(
        sol.method,
        |t| reverse(m, t, sol, p, bar),
        |t| reverse(m, t, sol, p, bar),
        |t| reverse(m, t, sol, p, bar),
        |t| reverse(m, t, sol, p, bar),
    )
}

fn reverse<M: RhsVjp<N>, const N: usize, const S: usize>(
    m: &M,
    tab: &Tableau<S>,
    sol: &Solution<N>,
    p: &M::P,
    bar: [f64; N],
) -> ([f64; N], M::P) {
    // Which stages carry a cotangent: those with a weight, or feeding a
    // later stage that does.
    let mut needed = [false; S];
    for i in (0..S).rev() {
        needed[i] = tab.b[i] != 0.0 || ((i + 1)..S).any(|j| needed[j] && tab.a[j][i] != 0.0);
    }
    let mut lam = bar;
    let mut bar_p = M::P::zero();
    for n in (0..sol.h.len()).rev() {
        let (t, h, x) = (sol.t[n], sol.h[n], &sol.x[n]);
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
            k[i] = ki;
            pbs[i] = Some(pb);
        }
        // Backward.
        let mut bar_k = [[0.0; N]; S];
        for i in 0..S {
            for d in 0..N {
                bar_k[i][d] = h * tab.b[i] * lam[d];
            }
        }
        let mut lam_n = lam;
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
    }
    (lam, bar_p)
}
