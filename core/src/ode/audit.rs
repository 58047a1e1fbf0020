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
//! Under `Audit::Auto` a pass audits where the run shows a risk (the
//! probe's growth, KenCarp4's steps, steps held by stability) or where
//! its own derivatives cancel: a parameter's tangent that peaks far above
//! its final size ([`tangent_gain`]), an adjoint whose parts outweigh its
//! gradient ([`Parts`]). A quarter car over a bump read 1.1 in the probe
//! and 3·10⁴ in its own tangent, its derivative 3340·rtol off.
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

/// The gain past which [`Audit::Auto`] audits a pass: the probe's
/// ([`Solution::probe_gain`]), or the pass's own — how far a derivative's
/// parts (a parameter's tangent at its peak; the adjoint's steps' parts,
/// each weighed by how far the loss's sensitivity has shrunk since) outweigh
/// the derivative, in the audit's terms (`rtol` times the parts against
/// the move it allows).
/// The seed's step steer reads 5 forward and 7–58 in the adjoint at rtol
/// 1e-9 to 1e-4 (its tangents grow to their end); Van der Pol's probe
/// through a jump 7·10³ at rtol 1e-4 and 4·10⁶ from 1e-6 on; a quarter
/// car over a bump, whose wheel's velocity derivative in its mass ends at
/// 1.7e-6 after a peak of 7e-2 over the bump, 3·10⁴ forward and 7·10² in
/// the adjoint, the derivative 3340·rtol off at rtol 1e-8.
pub const AUDIT_GAIN: f64 = crate::error::AUDIT_GAIN;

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

/// Whether a pass's derivatives on the run `sol` audit themselves, `gain`
/// the pass's own cancellation ([`tangent_gain`], [`Parts::gain`]).
pub(crate) fn wanted<const N: usize>(
    method: Method,
    opts_audit: Audit,
    sol: &Solution<N>,
    gain: f64,
) -> bool {
    if !matches!(method, Method::Dopri5 | Method::KenCarp4 | Method::Auto) {
        // The fixed-step methods differentiate the steps the user chose.
        return false;
    }
    match opts_audit {
        Audit::Off => false,
        Audit::Always | Audit::Within(_) => true,
        Audit::Auto => {
            sol.probe_gain().max(gain) > AUDIT_GAIN
                || sol.methods().contains(&Method::KenCarp4)
                || sol.stats.stiff_steps >= super::AUTO_STREAK
        }
    }
}

/// How far the parts of a derivative of size `size` (its floor `floor`),
/// the largest of them `peak`, outweigh it in the audit's terms: `rtol ·
/// peak`, the error the parts may carry to the result, against the move
/// the audit allows it, `AUDIT_RTOLS · max(rtol, ROUND_OFF) · size +
/// FLOOR_TIMES · floor`, times [`AUDIT_RTOLS`] — so that past
/// [`AUDIT_GAIN`] the parts may carry more error than the audit would
/// accept, and for a derivative above its floor at `rtol` ≥ 1e-8 the
/// gain is `peak / size`.
fn outweighs(peak: f64, size: f64, floor: f64, rtol: f64) -> f64 {
    let allowed = rtol.max(ROUND_OFF) * size.abs() + FLOOR_TIMES * floor / AUDIT_RTOLS;
    match (peak > 0.0, allowed > 0.0) {
        (false, _) => 0.0,
        (true, true) => rtol * peak / allowed,
        (true, false) => f64::INFINITY,
    }
}

/// A forward pass's gain ([`outweighs`]): over the directions that move a
/// parameter (`params[d]`) and each state component `i`, the tangent's
/// largest size over the run's steps (`peaks[d][i]`) against its size at
/// the results (`sizes[d][i]`: the final state's, or the largest over the
/// outputs and events) and its floor (`floors[d·N + i]`).
///
/// A parameter's tangent starts at zero: a peak far above its final size
/// is a transient whose parts cancel, and the final value carries the
/// error of the peak's — the tolerance's share of it, about `rtol` times
/// the peak (a tenth of it on the quarter car), where the steps resolve
/// the state and not that tangent. An initial state's tangent starts at
/// its size; its decay is the state's own and not a cancellation, so
/// those directions are not counted.
pub(crate) fn tangent_gain<const N: usize>(
    peaks: &[[f64; N]],
    sizes: &[[f64; N]],
    floors: &[f64],
    (params, rtol): (&[bool], f64),
) -> f64 {
    let mut gain = 0.0_f64;
    for (d, (peak, size)) in peaks.iter().zip(sizes).enumerate() {
        if !params.get(d).copied().unwrap_or(true) {
            continue;
        }
        for i in 0..N {
            let floor = floors.get(d * N + i).copied().unwrap_or(0.0);
            gain = gain.max(outweighs(peak[i], size[i], floor, rtol));
        }
    }
    gain
}

/// What a reverse pass's parameter cotangent was made of, step by step:
/// the adjoint's counterpart of a tangent's peak ([`tangent_gain`]).
///
/// A step's part of the gradient is `λₙ·∂stepₙ/∂p`; its error is the
/// tolerance's share of the largest the loss's sensitivity to the state
/// has been between that step and the end — `‖λ‖ = Σ |λᵢ|·(atol +
/// rtol·|xᵢ|)`, the loss's change for a state error at the tolerance —
/// not of its own: an error made where `λ` is large and carried back to
/// where the parameter acts, with `λ` small there, is the parameter's
/// tangent's error made at its peak and carried forward. So each part is
/// weighed by that largest `‖λ‖` over its own, and their sum against the
/// gradient measures how far the gradient cancels. (The partial sums
/// alone read 1–10 on the quarter car's wheel velocity, whose derivative
/// in the wheel's mass was 3000·rtol off.) A decay (`λ·x` constant) weighs
/// each part by 1.
#[derive(Clone, Debug)]
pub(crate) struct Parts {
    /// The largest `‖λ‖` from the end back to the current step.
    pub reach: f64,
    /// `‖λ‖` at the end of the step being reversed.
    at_end: f64,
    /// The parameter cotangent so far, flattened.
    last: Vec<f64>,
    /// Scratch: the cotangent at this step, flattened.
    now: Vec<f64>,
    /// Per parameter: the weighed sum of the steps' parts.
    weighed: Vec<f64>,
}

impl Parts {
    /// A pass over `dim` parameters whose loss's sensitivity has already
    /// reached `reach` at this pass's end (a later piece of a switched run).
    pub(crate) fn new(dim: usize, reach: f64) -> Self {
        Parts {
            reach,
            at_end: 0.0,
            last: vec![0.0; dim],
            now: vec![0.0; dim],
            weighed: vec![0.0; dim],
        }
    }

    /// Takes in a step reversed: `lam` the cotangent at its start `x`
    /// (`end`: the run's final state), `bar_p` the parameter cotangent
    /// with its part.
    pub(crate) fn step<const N: usize, P: crate::Tangent>(
        &mut self,
        lam: &[f64; N],
        (x, end): (&[f64; N], &[f64; N]),
        (rtol, atol): (f64, f64),
        bar_p: &P,
    ) {
        if self.now.is_empty() {
            return;
        }
        // Each component's tolerance at the step or at the end, whichever
        // is larger: a state that grows from rest (a step steer) has a
        // tolerance of atol at first, and `λ` would seem to shrink by the
        // tolerances' ratio, 30× at rtol 1e-6, where it only decays.
        let norm: f64 = (0..N)
            .map(|d| lam[d].abs() * (atol + rtol * x[d].abs().max(end[d].abs())))
            .sum();
        self.reach = self.reach.max(norm);
        // The step's part was made with `λ` between its two ends: a long
        // step over which `λ` decays is weighed by the larger.
        let at = norm.max(self.at_end);
        self.at_end = norm;
        let weight = if at > 0.0 { self.reach / at } else { 1.0 };
        bar_p.write_flat(&mut self.now);
        for ((w, now), last) in self.weighed.iter_mut().zip(&self.now).zip(&mut self.last) {
            *w += weight * (now - *last).abs();
            *last = *now;
        }
    }

    /// Takes in a part outside the steps (an event's, a breakpoint's), by
    /// its own size.
    pub(crate) fn once<P: crate::Tangent>(&mut self, part: &P) {
        if self.now.is_empty() {
            return;
        }
        part.write_flat(&mut self.now);
        for (w, v) in self.weighed.iter_mut().zip(&self.now) {
            *w += v.abs();
        }
    }

    /// A later piece's parts, which this one follows back in time.
    pub(crate) fn join(&mut self, later: &Parts) {
        for (w, l) in self.weighed.iter_mut().zip(&later.weighed) {
            *w += l;
        }
    }

    /// The gain ([`outweighs`]): each parameter's weighed parts against
    /// its gradient `p` and its floor (`floors`).
    pub(crate) fn gain(&self, p: &[f64], floors: &[f64], rtol: f64) -> f64 {
        let mut gain = 0.0_f64;
        for (j, (&w, g)) in self.weighed.iter().zip(p).enumerate() {
            let floor = floors.get(j).copied().unwrap_or(0.0);
            gain = gain.max(outweighs(w, *g, floor, rtol));
        }
        gain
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

/// The audit's run's result, its running out of steps named as its own:
/// its budget is twice the run's, and "raise max_steps" alone would not
/// say whose.
pub(crate) fn run_of<T>(r: Result<T, Error>) -> Result<T, Error> {
    r.map_err(|e| match e {
        Error::MaxSteps { max_steps, t } => Error::AuditMaxSteps { max_steps, t },
        e => e,
    })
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
    (rtol, audit, gain): (f64, Audit, f64),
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
        gain: sol.probe_gain().max(gain),
        events,
        stiff: sol.methods().contains(&Method::KenCarp4),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_audits_run_out_of_steps_is_named_as_its_own() {
        let e = run_of::<()>(Err(Error::MaxSteps {
            max_steps: 2000,
            t: 0.5,
        }))
        .unwrap_err();
        assert!(matches!(
            e,
            Error::AuditMaxSteps {
                max_steps: 2000,
                ..
            }
        ));
        assert!(e.to_string().contains("twice the run's max_steps"), "{e}");
        // Any other error passes as it is.
        let other = Error::InvalidArgument("x".into());
        assert_eq!(run_of::<()>(Err(other.clone())).unwrap_err(), other);
    }

    #[test]
    fn a_transient_that_cancels_outweighs_its_end() {
        // A peak 1e4 times the end, at rtol 1e-6: past AUDIT_GAIN.
        let gain = tangent_gain(&[[1e-2]], &[[1e-6]], &[0.0], (&[true], 1e-6));
        assert!((gain - 1e4).abs() < 1e-6 * 1e4, "{gain}");
        // An initial state's direction is not counted.
        assert_eq!(
            tangent_gain(&[[1e-2]], &[[1e-6]], &[0.0], (&[false], 1e-6)),
            0.0
        );
        // Below its floor a derivative is not held to its own size.
        let floored = tangent_gain(&[[1e-2]], &[[1e-6]], &[1e-6], (&[true], 1e-6));
        assert!(floored < AUDIT_GAIN, "{floored}");
    }
}
