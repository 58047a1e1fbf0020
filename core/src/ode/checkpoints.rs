//! Visiting the steps of a run last to first, for the reverse pass: from
//! the stored states, or, under a checkpoint budget, by replaying segments
//! from the controller states stored at checkpoints with binomial
//! checkpointing (Revolve) in between.

use super::Rhs;
use super::cursor::Cursor;
use super::explicit::Primal;
use super::options::Stats;
use super::solution::Solution;
use super::tableau::Tableau;
use crate::error::Error;

pub(crate) fn replayable<const N: usize>(sol: &Solution<N>) -> Result<(), Error> {
    if sol.replayable {
        Ok(())
    } else {
        Err(Error::InvalidOption(
            "a checkpointed run whose steps the tangents controlled cannot be replayed: \
             take the adjoint's forward run from `solve`"
                .into(),
        ))
    }
}

/// Calls `f(n, tₙ, hₙ, tₙ₊₁, xₙ)` for every step `n`, last to first. Without a
/// budget they are all stored. With a budget `b`, each segment between
/// checkpoints is replayed from the controller state stored there (the
/// same operations on the same values, so bit-for-bit the forward run's
/// steps, rejected trials included), with at most `b` further states held
/// at once, placed by binomial checkpointing (Griewank & Walther's
/// Revolve): with `s` free slots and at most `r` replays of each step,
/// `β(s, r) = C(s + r, s)` steps can be reversed. Memory: at most `b`
/// states besides the `b` checkpoints, whatever the step count;
/// recompute: each step at most `r` times, the least `r` with
/// `C(b + r, b) ≥ L` for a segment of `L` steps between checkpoints (the
/// online thinning keeps them evenly spaced, `L ≤ 2M/b` for `M` steps).
/// `stats` counts the recomputation.
pub(crate) fn for_each_step_rev<M: Rhs<N>, const N: usize, const S: usize>(
    m: &M,
    tab: &Tableau<S>,
    sol: &Solution<N>,
    p: &M::P,
    stats: &mut Stats,
    mut f: impl FnMut(usize, f64, f64, f64, &[f64; N]) -> Result<(), Error>,
) -> Result<(), Error> {
    let steps = sol.steps();
    if sol.cursors.is_empty() {
        for n in (0..steps).rev() {
            f(n, sol.t[n], sol.h[n], sol.t[n + 1], &sol.x[n])?;
        }
        return Ok(());
    }
    replayable(sol)?;
    // A budget beyond the step count holds every state: cap it there, so
    // the slot arithmetic below stays far from overflow.
    let budget = sol
        .opts
        .max_checkpoints
        .unwrap_or(2)
        .clamp(2, steps.saturating_add(2));
    // Refused up front, not after minutes: a budget so small for the run
    // that the reverse pass would replay each step more than MAX_REPLAYS
    // times, and more than MAX_REPLAYED steps in all (two checkpoints over
    // 480 000 steps: about 980 replays of each).
    let longest = (sol.cursors.iter().map(|c| c.n))
        .chain(std::iter::once(steps))
        .collect::<Vec<_>>()
        .windows(2)
        .map(|w| w[1] - w[0])
        .max()
        .unwrap_or(0);
    let replays = replays_for(budget, longest);
    if replays > MAX_REPLAYS && replays.saturating_mul(steps) > MAX_REPLAYED {
        let need = (budget..)
            .find(|&b| replays_for(b, (2 * steps).div_ceil(b)) <= MAX_REPLAYS)
            .unwrap_or(steps);
        return Err(Error::InvalidOption(format!(
            "max_checkpoints = {budget} over {steps} steps would replay each step up to \
             {replays} times in the reverse pass (at most {MAX_REPLAYS}): raise max_checkpoints \
             to {need} or more"
        )));
    }
    for i in (0..sol.cursors.len()).rev() {
        let (b, expect) = match sol.cursors.get(i + 1) {
            Some(c) => (c.n, (c.t, c.x)),
            None => (steps, sol.last_node()),
        };
        let end = segment(m, tab, sol, p, sol.cursors[i], b, budget, stats, &mut f)?;
        if end.n != b || (end.t, end.x) != expect {
            return Err(Error::ReplayMismatch { t: end.t });
        }
    }
    Ok(())
}

/// The most times a reverse pass replays a step from its checkpoints
/// (when it would replay more than [`MAX_REPLAYED`] steps in all): the
/// reverse pass then costs at most that many forward runs.
pub const MAX_REPLAYS: usize = 16;

/// Replayed steps that are cheap whatever the replays per step.
pub const MAX_REPLAYED: usize = 1_000_000;

/// The least `r` with `β(slots, r) ≥ len`: the replays of each step that
/// reversing a segment of `len` steps takes.
fn replays_for(slots: usize, len: usize) -> usize {
    let mut r = 1;
    while beta(slots, r) < len as u128 {
        r += 1;
    }
    r
}

/// `β(s, r) = C(s + r, s)`, saturating: the most steps `s` slots reverse
/// with at most `r` replays of each.
fn beta(s: usize, r: usize) -> u128 {
    let mut c: u128 = 1;
    for i in 1..=s.min(r) as u128 {
        // C(n, i) = C(n, i−1)·(n − i + 1)/i, exact at every step.
        let n = (s + r) as u128;
        c = match c.checked_mul(n - i + 1) {
            Some(v) => v / i,
            None => return u128::MAX,
        };
    }
    c
}

/// Replays steps `cur.n .. b` with `slots` states to spare, visiting them
/// last to first; returns the cursor at `b`.
#[allow(clippy::too_many_arguments)]
fn segment<M: Rhs<N>, const N: usize, const S: usize>(
    m: &M,
    tab: &Tableau<S>,
    sol: &Solution<N>,
    p: &M::P,
    cur: Cursor<N>,
    b: usize,
    slots: usize,
    stats: &mut Stats,
    f: &mut impl FnMut(usize, f64, f64, f64, &[f64; N]) -> Result<(), Error>,
) -> Result<Cursor<N>, Error> {
    let (a, t1, opts) = (cur.n, sol.target, &sol.opts);
    let len = b.saturating_sub(a);
    let mut primal = Primal::new(m, tab, p, &sol.opts);
    let mut c = cur;
    // Few enough steps to hold them all: `slots` states besides `cur`,
    // whose step is replayed from `cur` itself (β(s, 1) = s + 1). With no
    // slot left the split below never hands over more than one step; the
    // `slots == 0` test keeps an impossible longer segment from looping.
    if slots == 0 || len <= slots.saturating_add(1) {
        let mut steps = Vec::with_capacity(len);
        while c.n < b && c.t < t1 {
            let st = c.step(tab, t1, &sol.breaks, opts, &mut primal, stats)?;
            steps.push((st.t, st.h, st.tn, st.x));
        }
        for (j, (t, h, tn, x)) in steps.iter().enumerate().rev() {
            f(a + j, *t, *h, *tn, x)?;
        }
        return Ok(c);
    }
    // β(s, r) = β(s − 1, r) + β(s, r − 1): the last β(s − 1, r) steps are
    // reversed from a new checkpoint with one slot less, then the first
    // ones from `cur` with all slots again.
    let mut r = 1;
    while beta(slots, r) < len as u128 {
        r += 1;
    }
    let right = beta(slots - 1, r).min(len as u128 - 1) as usize;
    let mid = a + (len - right);
    while c.n < mid && c.t < t1 {
        c.step(tab, t1, &sol.breaks, opts, &mut primal, stats)?;
    }
    // A replay that ends early has departed from the forward run.
    if c.n < mid {
        return Err(Error::ReplayMismatch { t: c.t });
    }
    let end = segment(m, tab, sol, p, c, b, slots - 1, stats, f)?;
    segment(m, tab, sol, p, cur, mid, slots, stats, f)?;
    Ok(end)
}
