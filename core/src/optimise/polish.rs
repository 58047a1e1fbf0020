//! The last step onto the limits: where the augmented Lagrangian has
//! brought the design to its constraints' limits as finely as their scale
//! in the search resolves (`σ`, set by their size and slope), but not in
//! the limits' own terms (`1e6·x ≤ 1e-9`: met to 1e-6 of `σ = 2e4`, a
//! million times over its limit of 1e-9), Newton steps on the constraints
//! themselves close the rest.
//!
//! Each step is the smallest move (measured in the variables' units `d`)
//! that takes every constraint near its limit onto it, to the first order:
//! the minimum-norm solution of `J δ = Δg`. A step that would leave the
//! box is clipped and those variables held on their bounds. The design
//! found is then checked as the outer loop checks its own: its multipliers
//! are the least-squares balance of the objective's gradient there (a
//! negative one drops its constraint, and the steps are taken again
//! without it), and it is returned only if every constraint is met in its
//! own terms and the Lagrangian's projected gradient is below the
//! tolerance, in scales that are the design's own (else the outer loop
//! measures them again first). A variable all but on a bound that the
//! objective pushes against is first put on it. Otherwise nothing is
//! returned and the search's own verdict stands: this can turn a refusal
//! into an optimum only where the first-order conditions hold.

use super::{CONFIRM, EDGE, Found, Outputs, Scaled, check_outputs, windows_about};
use crate::Error;
use nalgebra::{DMatrix, DVector};
use std::cell::{Cell, RefCell};

/// Why the steps found no optimum.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Short {
    /// No constraint near its limit, or the design the steps reached
    /// does not meet the first-order conditions: the search's verdict
    /// stands.
    Nothing,
    /// The step onto the limits leaves the box: to the first order they
    /// cannot be reached within the bounds from here.
    Blocked,
}

/// Newton steps on the constraints, at most this many: each halves what
/// is left of a quadratic's miss (`x² ≤ 1e-18` from 3e-6 takes 12).
const STEPS: usize = 40;

/// How close to its limit (in the scaled units, times the tolerance) a
/// constraint must be for the steps to put it on the limit.
pub(super) const NEAR: f64 = 10.0;

/// The model as the last steps see it: the search's scales, and each
/// evaluation counted against the budget.
pub(super) struct Probe<'a, 'p, F> {
    pub scaled: &'a Scaled<'p>,
    pub evaluate: &'a RefCell<F>,
    pub evaluations: &'a Cell<usize>,
    pub max_evaluations: usize,
}

impl<F: FnMut(&[f64]) -> Result<Outputs, Error>> Probe<'_, '_, F> {
    /// The model run at `theta` directly (not through the change of
    /// variable, which resolves `θ` only to round-off of its window),
    /// `None` where it cannot be, or where the evaluation budget is spent.
    pub fn at(&self, theta: &[f64]) -> Option<Outputs> {
        if self.evaluations.get() >= self.max_evaluations {
            return None;
        }
        self.evaluations.set(self.evaluations.get() + 1);
        let o = (self.evaluate.borrow_mut())(theta).ok()?;
        check_outputs(self.scaled.problem, theta, &o).ok()?;
        Some(o)
    }
}

/// The least-squares (minimum-norm) solution of `a x = b`.
fn solve(a: DMatrix<f64>, b: DVector<f64>) -> Option<DVector<f64>> {
    let svd = a.svd(true, true);
    let top = svd.singular_values.max();
    if top <= 0.0 || !top.is_finite() {
        return None;
    }
    let x = svd.solve(&b, 1e-12 * top).ok()?;
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Tries to finish the search from `theta` (outputs `o`): `Ok` only for a
/// design that meets the first-order conditions to `tol`.
pub(super) fn polish<F: FnMut(&[f64]) -> Result<Outputs, Error>>(
    probe: &Probe<'_, '_, F>,
    theta: &[f64],
    o: &Outputs,
    tol: f64,
) -> Result<Found, Short> {
    let scaled = probe.scaled;
    let (_, df, c, _) = scaled.scaled(o);
    let mut held: Vec<usize> = (0..c.len()).filter(|&i| c[i] >= -NEAR * tol).collect();
    // A variable all but on a bound, with the objective falling out
    // through it, is put on it: the change of variable flattens towards a
    // bound, and `(x − 3)²` on [3, 1e6] stalled at 3.00003, its slope
    // pointing out and vanishing as the design neared the bound.
    let mut snapped = theta.to_vec();
    for (k, v) in scaled.problem.variables.iter().enumerate() {
        let (lo, hi) = v.bounds;
        let (wlo, whi) = scaled.windows[k];
        let near = EDGE * (whi - wlo);
        if wlo <= lo && theta[k] - lo <= near && df[k] >= 0.0 {
            snapped[k] = lo;
        } else if whi >= hi && hi - theta[k] <= near && df[k] <= 0.0 {
            snapped[k] = hi;
        }
    }
    let start = if snapped != theta {
        let p = probe.at(&snapped).ok_or(Short::Nothing)?;
        Some((snapped, p))
    } else {
        None
    };
    let (theta, o) = start
        .as_ref()
        .map_or((theta, o), |(t, p)| (t.as_slice(), p));
    loop {
        let (theta, o) = onto_limits(probe, theta, o, &held, tol, 0.4)?;
        let (_, df, c, dc) = scaled.scaled(&o);
        let n = theta.len();
        let on_bound = |k: usize| {
            let (lo, hi) = scaled.problem.variables[k].bounds;
            theta[k] <= lo || theta[k] >= hi
        };
        // The multipliers that best balance the objective's gradient over
        // the variables free to move: min ‖∇f + Σ μᵢ ∇cᵢ‖ on them.
        let free: Vec<usize> = (0..n).filter(|&k| !on_bound(k)).collect();
        let mu = if free.is_empty() || held.is_empty() {
            DVector::zeros(held.len())
        } else {
            let a = DMatrix::from_fn(free.len(), held.len(), |r, j| dc[held[j]][free[r]]);
            let b = DVector::from_fn(free.len(), |r, _| -df[free[r]]);
            solve(a, b).ok_or(Short::Nothing)?
        };
        // A constraint the objective pulls off its limit holds nothing:
        // the steps are taken again without it.
        let (worst, lowest) = (mu.iter().enumerate())
            .fold((0, 0.0f64), |w, (j, m)| if *m < w.1 { (j, *m) } else { w });
        if lowest < -tol {
            held.remove(worst);
            continue;
        }
        let mut multipliers = vec![0.0; c.len()];
        for (j, &i) in held.iter().enumerate() {
            multipliers[i] = mu[j].max(0.0);
        }
        let mut g = df.clone();
        for (m, d) in multipliers.iter().zip(&dc) {
            for (gk, dk) in g.iter_mut().zip(d) {
                *gk += m * dk;
            }
        }
        // On a bound, a gradient pointing out of the box is held by it.
        let mut at_bound = Vec::new();
        for (k, v) in scaled.problem.variables.iter().enumerate() {
            let (lo, hi) = v.bounds;
            if theta[k] <= lo && g[k] >= 0.0 {
                g[k] = 0.0;
                at_bound.push((k, lo));
            } else if theta[k] >= hi && g[k] <= 0.0 {
                g[k] = 0.0;
                at_bound.push((k, hi));
            }
        }
        let size = df.iter().fold(1.0f64, |v, d| v.max(d.abs()));
        let gradient_norm = g.iter().fold(0.0f64, |v, gk| v.max(gk.abs())) / size;
        let violation = (scaled.excess(&o.constraints).iter()).fold(0.0f64, |v, e| v.max(*e));
        // Conditions met in the scales of a start ten times larger (or
        // smaller) than the design say little of it (from (1e6, −2e6) they passed at
        // 3e-5 from the optimum): the outer loop measures them again
        // there first, as it does its own. (A variable held on a bound is
        // held in any scale.)
        let own = windows_about(scaled.problem, &theta);
        let far = (own.iter().zip(&scaled.units).enumerate()).any(|(k, (w, d))| {
            !on_bound(k) && (CONFIRM * (w.1 - w.0) <= *d || w.1 - w.0 >= CONFIRM * d)
        });
        if far || !(gradient_norm <= tol && violation <= tol) {
            return Err(Short::Nothing);
        }
        return Ok(Found {
            theta,
            outputs: o,
            multipliers,
            df,
            dc,
            at_bound,
            gradient_norm,
            violation,
        });
    }
}

/// Newton steps that put each of the `held` constraints just inside its
/// limit (half the tolerance in its own terms, to `aim` of it), or why
/// not: a step that stops closing the gap, or one the bounds hold back
/// entirely.
pub(super) fn onto_limits<F: FnMut(&[f64]) -> Result<Outputs, Error>>(
    probe: &Probe<'_, '_, F>,
    theta: &[f64],
    o: &Outputs,
    held: &[usize],
    tol: f64,
    aim: f64,
) -> Result<(Vec<f64>, Outputs), Short> {
    let scaled = probe.scaled;
    let problem = scaled.problem;
    let n = theta.len();
    // How far each held constraint is from its target, in its own terms.
    let miss = |o: &Outputs| -> Vec<f64> {
        let e = scaled.excess(&o.constraints);
        held.iter().map(|&i| e[i] + 0.5 * tol).collect()
    };
    let worst = |m: &[f64]| m.iter().fold(0.0f64, |v, x| v.max(x.abs()));
    let (mut theta, mut o) = (theta.to_vec(), o.clone());
    let mut m = miss(&o);
    for _ in 0..STEPS {
        if worst(&m) <= aim * tol {
            return Ok((theta, o));
        }
        // The change each constraint needs, in its own units: its excess
        // is (g − b)/allowance for `≤` and (b − g)/allowance for `≥`.
        let dg: Vec<f64> = (held.iter().zip(&m))
            .map(|(&i, mi)| {
                let s = match problem.constraints[i].limit {
                    super::Limit::AtMost(_) => 1.0,
                    super::Limit::AtLeast(_) => -1.0,
                };
                -s * mi * scaled.allowances[i]
            })
            .collect();
        // Variables held on a bound by an earlier clip drop out of the
        // step; a clip this time drops them and the step is solved again.
        let mut fixed = vec![false; n];
        let next = loop {
            let a = DMatrix::from_fn(held.len(), n, |j, k| {
                if fixed[k] {
                    0.0
                } else {
                    o.d_constraints[held[j]][k] * scaled.units[k]
                }
            });
            let u = solve(a, DVector::from_vec(dg.clone())).ok_or(Short::Nothing)?;
            let mut next = theta.clone();
            let mut clipped = false;
            for (k, v) in problem.variables.iter().enumerate() {
                let (lo, hi) = v.bounds;
                let t = theta[k] + u[k] * scaled.units[k];
                next[k] = t.clamp(lo, hi);
                if t != next[k] && !fixed[k] {
                    fixed[k] = true;
                    clipped = true;
                }
            }
            if !clipped || fixed.iter().all(|f| *f) {
                break next;
            }
        };
        if next == theta {
            return Err(if fixed.iter().any(|f| *f) {
                Short::Blocked
            } else {
                Short::Nothing
            });
        }
        // Newton on a smooth constraint more than halves the miss near
        // its root (exactly on a linear one); a step that does not close
        // at least a tenth of it is halved until it does (from far off a
        // curved constraint, `x² ≥ 1e18` from x = 10, the full step
        // overshoots by a hundredfold), and one that never does is not
        // converging.
        let mut step = 1.0;
        let (next, p, mp) = loop {
            let at: Vec<f64> = (theta.iter().zip(&next))
                .map(|(t, n)| t + step * (n - t))
                .collect();
            let p = probe.at(&at).ok_or(Short::Nothing)?;
            let mp = miss(&p);
            if worst(&mp) <= 0.9 * worst(&m) {
                break (at, p, mp);
            }
            // The bounds hold the design short of the limits only where
            // the full step, clipped, leaves every held constraint still
            // violated (a step that overshoots past its limit is not held
            // back by them).
            if step == 1.0 && fixed.iter().any(|f| *f) {
                let e = scaled.excess(&p.constraints);
                if held.iter().all(|&i| e[i] > tol) {
                    return Err(Short::Blocked);
                }
            }
            step *= 0.5;
            if step < 1e-6 {
                return Err(Short::Nothing);
            }
        };
        (theta, o, m) = (next, p, mp);
    }
    if worst(&m) <= aim * tol {
        Ok((theta, o))
    } else {
        Err(Short::Nothing)
    }
}
