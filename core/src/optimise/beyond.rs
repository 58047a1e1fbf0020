//! Past the search window: a last look, before a design is returned, at
//! the room its variables' boxes leave beyond their windows.
//!
//! A variable's window (and the unit its gradient is measured in) comes
//! from the start's size. Started at 0 in a box of [0, 1e7], a variable the
//! objective needs at 1e6 is measured in a window of 10: its slope there,
//! 2e-6 per unit for `(y/1e6 − 1)²`, is 1e-6 of a neighbour's and passes
//! as stationary, though the objective would fall from 1 to 0 across the
//! box. No condition at one design tells that slope from round-off, so
//! where a box reaches past the window in the direction the Lagrangian
//! falls, the objective is evaluated there, from a hundredth of the window
//! out and ten times further each time (to the bound; a step that is
//! higher ends it, so at an optimum this costs one evaluation per such
//! variable): a design that meets every
//! constraint (after the smallest move back onto the limits it left) with
//! an objective lower by more than the tolerance says the candidate is not
//! the optimum, and the search goes on from it.

use super::Outputs;
use super::polish::{NEAR, Probe, onto_limits};
use crate::Error;

/// Rungs of the ladder at most (a hundredth of the window out, then ×10
/// each).
const RUNGS: usize = 14;

/// A better design past a window: the variable, its new window (about the
/// design, as wide as the distance it moved) and the design.
pub(super) struct Beyond {
    pub variable: usize,
    pub window: (f64, f64),
    pub theta: Vec<f64>,
}

/// Looks past each window edge that is not a bound and that the
/// Lagrangian's scaled gradient `g` points through, one variable at a time
/// from `theta` (outputs `o`); the first variable with a better design
/// there, or `None`.
pub(super) fn beyond<F: FnMut(&[f64]) -> Result<Outputs, Error>>(
    probe: &Probe<'_, '_, F>,
    theta: &[f64],
    o: &Outputs,
    g: &[f64],
    tol: f64,
) -> Option<Beyond> {
    let scaled = probe.scaled;
    let sign = scaled.sign();
    // The constraints on their limits here: a move along one keeps to it.
    let (_, _, c, _) = scaled.scaled(o);
    let on_limits: Vec<usize> = (0..c.len()).filter(|&i| c[i] >= -NEAR * tol).collect();
    for (k, v) in scaled.problem.variables.iter().enumerate() {
        if g[k] == 0.0 {
            continue;
        }
        let (lo, hi) = v.bounds;
        let (wlo, whi) = scaled.windows[k];
        let (up, edge, bound) = if g[k] < 0.0 {
            (1.0, whi, hi)
        } else {
            (-1.0, wlo, lo)
        };
        if edge == bound {
            continue;
        }
        let room = (bound - theta[k]).abs();
        let mut step = 0.01 * (whi - wlo);
        let mut best: Option<Vec<f64>> = None;
        let mut lowest = sign * o.objective;
        for _ in 0..RUNGS {
            step = step.min(room);
            let mut design = theta.to_vec();
            design[k] = (theta[k] + up * step).clamp(lo, hi);
            let Some(mut p) = probe.at(&design) else {
                break;
            };
            // The move is followed by the smallest move back onto the
            // limits the design was on and onto those it now violates:
            // along an active constraint the way on lies in several
            // variables at once (`(a x)² + (y/a)²` with `a x + y/a ≥ 2`:
            // y up, x down with it).
            let met = |p: &Outputs| scaled.excess(&p.constraints).iter().all(|e| *e <= tol);
            let (_, _, c, _) = scaled.scaled(&p);
            let held: Vec<usize> = (0..c.len())
                .filter(|&i| on_limits.contains(&i) || c[i] >= -NEAR * tol)
                .collect();
            if !held.is_empty() {
                // Onto them closely: the move's gain is of the order of
                // the slack it leaves, and that is what is compared.
                match onto_limits(probe, &design, &p, &held, tol, 1e-3) {
                    Ok((t, q)) => (design, p) = (t, q),
                    Err(_) => break,
                }
            }
            // Higher (or infeasible) ends the ladder; lower within the
            // tolerance climbs on (a hundredth of a window along a
            // valley 1e6 long changes nothing yet); lower beyond it is
            // the best so far.
            let f = sign * p.objective;
            if !met(&p) || f > lowest {
                break;
            }
            if f < lowest - tol * lowest.abs() {
                (best, lowest) = (Some(design), f);
            }
            if step >= room {
                break;
            }
            step *= 10.0;
        }
        if let Some(design) = best {
            let half = (design[k] - theta[k]).abs().max(whi - wlo);
            let window = ((design[k] - half).max(lo), (design[k] + half).min(hi));
            return Some(Beyond {
                variable: k,
                window,
                theta: design,
            });
        }
    }
    None
}
