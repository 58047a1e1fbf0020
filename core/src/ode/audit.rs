//! The audit of a derivative: the same pass on a run at a tenth of the
//! tolerances, and the two results compared.
//!
//! A frozen-step derivative is exact for the steps taken; it is the
//! solution's only as far as those steps resolve the tangents, and the
//! step controller watches the state and one probe tangent (probe.rs), not
//! the parameters' own. Where a tangent grows by a large factor and
//! shrinks again — through the jump of a relaxation oscillation it is
//! `ẋ` times the jump's shift in time, 10⁴–10⁷ against its final size — its
//! final value is a difference of large numbers, each held to the
//! tolerances: Van der Pol at μ = 1000 over 900 time units had d x₀/dμ
//! 410× off at rtol 1e-4 and 5e-5 off at 1e-8, by both passes, while the
//! state was right to the tolerances. Nothing on the run's own steps
//! measures that error (the probe's growth says where to look, not how far
//! off the result is: the adjoint's own cancellation read only 1.6–3.9
//! there), so the audit measures it: the
//! global error of a derivative moves with the tolerance as the
//! solution's does, and the move from a run at a tenth of the tolerances
//! estimated the error of the looser run to within 2× on the problems of
//! `tests/tests/audit.rs` (a lightly damped oscillator at rest under
//! KenCarp4, the seed's car, the braking car, Van der Pol — there 6×
//! under at rtol 1e-8).
//!
//! The move is an estimate, not a bound: it read the error of the looser
//! run to within 2× on most problems, 2–3× under on a FitzHugh–Nagumo
//! adjoint and an oscillator with events, and 2× over on a lightly damped
//! oscillator under Dopri5. Held to [`AUDIT_RTOLS`]` · rtol`, a returned
//! derivative was within 300·rtol of the solution's on every problem
//! measured; holding the move to a third of that refused right derivatives
//! (the oscillator's, 29×rtol off, at rtol 1e-6).
//!
//! Each derivative is measured against its own size (a gradient's entry,
//! a sensitivity), and a forward tangent against the largest of its
//! component over the run's outputs and events (it may pass through zero
//! on the way): against the largest of all, a wheel's speed derivative
//! 150× off beside a body's larger one passed. Below ten times its floor
//! (the state's tolerance, for a change of the inputs by their own size,
//! [`FLOOR_TIMES`]) a derivative is zero to the tolerance and not held to
//! its digits.

use super::Problem;
use super::Rhs;
use super::options::{Audit, Method};
use super::solution::Solution;
use crate::error::Error;

/// The probe's gain ([`Solution::probe_gain`]) past which
/// [`Audit::Auto`] audits a run's derivatives: the seed's step steer and
/// the trimmed braking car read 1 (their tangents grow to their end), Van
/// der Pol through a jump 7·10³ at rtol 1e-4 and 4·10⁶ from 1e-6 on.
pub const AUDIT_GAIN: f64 = 100.0;

/// How many times `rtol` (at least 1e-8) a derivative may move, relative
/// to its own size (beyond [`FLOOR_TIMES`] its floor), when the run is
/// repeated at a tenth of its tolerances (or ten times the state's own
/// move, if larger): the accuracy a state run at `rtol` has over a long
/// span.
pub const AUDIT_RTOLS: f64 = 100.0;

/// The tightest `rtol` the allowance follows: below it the audit's two
/// runs differ by their round-off as much as by their truncation (a
/// decay's fit at rtol 1e-12 moved 2.3e-7 between them), and a
/// derivative to `AUDIT_RTOLS · 1e-8` = 1e-6 of its size is
/// not refused.
const ROUND_OFF: f64 = 1e-8;

/// The audit's run is at the tolerances over this.
const TIGHTER: f64 = 10.0;

/// The smallest relative tolerance the audit's run takes: below it the
/// audit would compare round-off with round-off.
const FLOOR: f64 = 1e-14;

/// Whether the run's derivative passes audit themselves.
pub(crate) fn wanted<const N: usize>(method: Method, opts_audit: Audit, sol: &Solution<N>) -> bool {
    if !matches!(method, Method::Dopri5 | Method::KenCarp4 | Method::Auto) {
        // The fixed-step methods differentiate the steps the user chose.
        return false;
    }
    match opts_audit {
        Audit::Off => false,
        Audit::Always | Audit::Within(_) => true,
        Audit::Auto => {
            sol.probe_gain() > AUDIT_GAIN
                || sol.methods().contains(&Method::KenCarp4)
                || sol.stats.stiff_steps >= super::AUTO_STREAK
        }
    }
}

/// The problem at a tenth of the tolerances, its step budget doubled (a
/// tenth asks 1.6× the steps of Dopri5, 1.8× those of KenCarp4); `None`
/// where the run's tolerances are already at [`FLOOR`].
pub(crate) fn tighter<'a, M: Rhs<N>, const N: usize>(
    pr: &Problem<'a, M, N>,
) -> Option<Problem<'a, M, N>> {
    let o = &pr.options;
    if o.rtol <= FLOOR && o.atol <= FLOOR {
        return None;
    }
    let mut t = o.clone();
    t.rtol = (o.rtol / TIGHTER).max(FLOOR.min(o.rtol));
    t.atol = (o.atol / TIGHTER).max(FLOOR.min(o.atol));
    t.max_steps = o.max_steps.saturating_mul(2).min(super::MAX_STEPS_LIMIT);
    t.audit = Audit::Off;
    Some(pr.clone().options(t))
}

/// How far `a` moved from `b`: the largest component of `|a − b|` beyond
/// its own floor (`floors`: a move too small to matter in the state's
/// units), against the larger of their largest components (0 where
/// nothing moved past its floor; ∞ where they differ in length or either
/// is not finite).
fn relative_move(a: &[f64], b: &[f64], floors: &[f64]) -> f64 {
    grouped_move(a, b, floors, &Scale::Largest)
}

/// What each result of a pass is measured against.
pub(crate) enum Scale {
    /// The largest of all (the state's results).
    Largest,
    /// Its own size: each entry is a derivative of its own (a gradient, a
    /// sensitivity matrix), and one 150× off beside a larger one is wrong
    /// however small it is.
    Each,
    /// The largest of its group (`groups[k]` for entry `k`): a tangent
    /// component over the run's outputs and events, which may pass
    /// through zero on the way.
    Groups(Vec<usize>),
}

/// How many times its floor a derivative may move beside the allowance
/// on its own size: a derivative near zero (d/d λ of a state that has
/// reached its equilibrium) moves by its round-off, a few times the floor,
/// and was refused against its own size; at ten times, an initial
/// deflection's derivative 66 % off (six times the floor's move beyond
/// its own) is still refused.
pub const FLOOR_TIMES: f64 = 10.0;

/// [`relative_move`] with each entry against its `scale`, and beyond
/// [`FLOOR_TIMES`] its floor.
fn grouped_move(a: &[f64], b: &[f64], floors: &[f64], scale: &Scale) -> f64 {
    if a.len() != b.len() || a.iter().chain(b).any(|v| !v.is_finite()) {
        return f64::INFINITY;
    }
    let size = |k: usize| a[k].abs().max(b[k].abs());
    let mut group_sizes: Vec<f64> = Vec::new();
    if let Scale::Groups(groups) = scale {
        for (k, &g) in groups.iter().enumerate().take(a.len()) {
            if group_sizes.len() <= g {
                group_sizes.resize(g + 1, 0.0);
            }
            group_sizes[g] = group_sizes[g].max(size(k));
        }
    }
    let largest = (0..a.len()).fold(0.0_f64, |m, k| m.max(size(k)));
    let of = |k: usize| match scale {
        Scale::Largest => largest,
        Scale::Each => size(k),
        Scale::Groups(groups) => groups.get(k).map_or(largest, |&g| group_sizes[g]),
    };
    let times = match scale {
        Scale::Largest => 1.0,
        _ => FLOOR_TIMES,
    };
    // And never below round-off against the largest result: under pure
    // relative control (atol = 0) a state of zeros has no tolerance, and
    // d/d λ of a state at 0 was held to the digits of its round-off.
    let floor = |k: usize| (times * floors.get(k).copied().unwrap_or(0.0)).max(1e-12 * largest);
    (0..a.len()).fold(0.0_f64, |m, k| {
        let beyond = (a[k] - b[k]).abs() - floor(k);
        if beyond <= 0.0 {
            m
        } else {
            m.max(beyond / of(k))
        }
    })
}

/// Each component's tolerance at the state `x`, `atol + rtol·|xᵢ|`: the
/// error a run at these options holds it to, in its own units (a
/// component 100× smaller than another is held to its own size, as the
/// error norm holds it: against the largest, a mount's deflection beside
/// its 20 N preload let an adjoint 2600·rtol off through).
pub(crate) fn tolerances<const N: usize>(x: &[f64; N], rtol: f64, atol: f64) -> [f64; N] {
    x.map(|v| atol + rtol * v.abs())
}

/// The tolerance of a loss with cotangent `bar` at the state `x`:
/// `Σ |barᵢ|·(atol + rtol·|xᵢ|)`.
pub(crate) fn loss_tolerance<const N: usize>(
    bar: &[f64; N],
    x: &[f64; N],
    rtol: f64,
    atol: f64,
) -> f64 {
    let tol = tolerances(x, rtol, atol);
    (0..N).map(|i| bar[i].abs() * tol[i]).sum()
}

/// The floor of a tangent along a direction of relative size `sigma` (its
/// largest `|dpⱼ|/|pⱼ|` or `|dx0ᵢ|/(|x0ᵢ| + atol)`): a move below it changes
/// the state, for a change of the inputs by their own size, by less than
/// the state's tolerance — a derivative that is zero to that tolerance is
/// not held to its own digits.
pub(crate) fn tangent_floor<const N: usize>(sigma: f64, tol: &[f64; N]) -> [f64; N] {
    tol.map(|t| t * sigma)
}

/// The floor of a gradient component for an input of size `size`: a move
/// below it changes the loss, for a change of that input by its own size,
/// by less than the loss's tolerance `loss_tol`.
pub(crate) fn gradient_floor(size: f64, loss_tol: f64) -> f64 {
    if size > 0.0 { loss_tol / size } else { 0.0 }
}

/// The state's results of a run in one list: the final state, the outputs
/// and each event's time and state.
fn results<const N: usize>(sol: &Solution<N>) -> Vec<f64> {
    let mut v: Vec<f64> = sol.final_state.to_vec();
    v.extend(sol.outputs.iter().flatten());
    for e in &sol.events {
        v.push(e.t);
        v.extend(e.x);
    }
    v
}

/// Compares a pass's result `got` on the run `sol` with the same pass's
/// `again` on the audit's run `tight`, and refuses a result that moved by
/// more than the run's tolerance.
pub(crate) fn compare<const N: usize>(
    pass: &'static str,
    (rtol, audit): (f64, Audit),
    sol: &Solution<N>,
    tight: &Solution<N>,
    got: &[f64],
    again: &[f64],
    (floors, scale): (&[f64], Scale),
) -> Result<(), Error> {
    let events = (sol.events.len(), tight.events.len());
    let outputs = (sol.outputs.len(), tight.outputs.len());
    let state = relative_move(&results(sol), &results(tight), &[]);
    let allowed = match audit {
        Audit::Within(tol) => tol,
        _ => (AUDIT_RTOLS * rtol.max(ROUND_OFF)).max(10.0 * state),
    };
    let moved = if events.0 != events.1 || outputs.0 != outputs.1 {
        f64::INFINITY
    } else {
        grouped_move(got, again, floors, &scale)
    };
    if moved <= allowed {
        return Ok(());
    }
    Err(Error::UnresolvedDerivative {
        pass,
        moved,
        allowed,
        rtol,
        gain: sol.probe_gain(),
        events,
        stiff: sol.methods().contains(&Method::KenCarp4),
    })
}
