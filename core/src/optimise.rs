//! Design optimisation under constraints: minimise or maximise an output
//! over bounded parameters, subject to inequality constraints on other
//! outputs, every one with its exact gradient.
//!
//! The method is an augmented Lagrangian (Powell–Hestenes–Rockafellar)
//! around argmin's L-BFGS with a Moré–Thuente line search. Why: the
//! outputs of a simulation are smooth but expensive, their gradients are
//! exact and cheap (one sensitivity run), and there are few constraints.
//! L-BFGS needs nothing but gradients and is argmin's most robust
//! gradient method; the augmented Lagrangian turns the constraints into a
//! short sequence of smooth unconstrained problems whose multipliers
//! converge to the KKT multipliers, without a pure penalty's
//! ill-conditioning. No maintained pure-Rust crate offers SQP or an
//! interior-point method for general nonlinear constraints (NLopt's SLSQP
//! needs a C build, COBYLA ignores gradients), so the outer loop — twenty
//! lines — is written here and the inner solver is argmin's.
//!
//! Scaling makes one tolerance meaningful for every problem:
//! - each parameter is measured in a unit `d`: its range where that is
//!   within [`WINDOW`] typical sizes of the start each side (the typical
//!   size is the start's magnitude, or 1 for a start below 1, and never
//!   more than the range), else the width of a window of that many
//!   typical sizes about the start. Bounds are a change of variable
//!   `θ = wlo + (whi − wlo)(1 + sin z)/2` over that window `[wlo, whi]`
//!   (a bound is reached at a finite `z`, never crossed: every design the
//!   model sees is inside its bounds). A window edge that is not a bound
//!   and holds the design back is moved out: the window becomes twenty
//!   times as wide, about the design (clipped to the box). Measured in its
//!   range, a variable in ±1e15 would have the whole feasible region of
//!   `x ≥ 1` within 1e-15 of a unit, and the sine could not even resolve
//!   `x` to 0.1;
//! - the objective is divided by its largest slope per unit `d` at the
//!   start (so the first gradient has ∞-norm 1), but not by less than
//!   1e-8 of its value (a flat objective's round-off is not a direction);
//! - a constraint `g ≤ b` becomes `(g − b)/σ ≤ 0` (`g ≥ b`: `(b − g)/σ`),
//!   with `σ = |b|`, but not less than 1e-3 of `|g|` and of its slope per
//!   unit `d` at the start (so a limit of 0 means what it says). `σ` is in
//!   the constraint's own units and does not grow with the box.
//! - these scales are the start's, and they say what is stationary only
//!   near it: from x = 5e8 in ±1e9, `(x − 0.5)²` has a slope of 1e9, and
//!   at x = 9.4, where its slope is 18, the scaled gradient was 2e-8 and
//!   passed. Where the design has gone a hundred times smaller (or larger)
//!   than its unit `d` (its own window, the one a start there would get,
//!   that much narrower or wider), or ten times and meets the conditions
//!   below, every
//!   scale is measured again there, as from a start there: the window and
//!   unit, `σ`, and the objective's scale, now not below what its
//!   curvature gives (its departure from its tangent over a step of a
//!   typical size, one more evaluation: the slope near an optimum is
//!   nearly 0 and would ask for round-off). The multipliers carry over and
//!   the search goes on; a result is returned only when it meets the
//!   conditions in the scales of a design within ten times its own size.
//! - a window narrower than its box in the direction the Lagrangian falls
//!   hides how far the design could go: started at 0 in [0, 1e7], a
//!   variable whose optimum is 1e6 had a slope of 1e-6 of its neighbour's
//!   in a window of 10. Before a design is returned the objective is
//!   evaluated there, a hundredth of the window out and then ten times further (to the
//!   bound), each design moved back onto the limits it left (`beyond`);
//!   a lower one that meets every constraint sets the candidate aside and
//!   the search goes on from it.
//!
//! The result is returned only when it satisfies the first-order (KKT)
//! conditions: every constraint met in its own units, from the values the
//! model returned (its excess over the limit at most `tolerance` times the
//! limit, or for a limit of 0 times the floor above but never more than 1:
//! a start far from the limit must not loosen it), the Lagrangian's
//! gradient (projected on the bounds) below `tolerance`, complementarity
//! to `tolerance`. Where the penalty has not yet pushed the design that
//! close, the outer iterations go on, the penalty growing. A limit far
//! below its constraint's size or slope (`1e6·x ≤ 1e-9`: `σ` is 2e4) is
//! met by the search only to its resolution at that size; there, and
//! before any verdict that the search stalled or ran out, Newton steps on
//! the constraints near their limits put them on the limits in their own
//! terms (`polish`), and the design they reach is returned if it passes
//! the same conditions. Otherwise an
//! error says which condition failed and where; a design the model cannot
//! evaluate (an error from `evaluate`) is reported with its parameters.

use crate::bounds::{inverse, transform};
use crate::{Error, num};
use argmin::core::{CostFunction, Executor, Gradient, State, TerminationReason};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;
use std::cell::{Cell, RefCell};

mod beyond;
mod polish;

/// Minimise or maximise the objective.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sense {
    Minimise,
    Maximise,
}

/// An inequality on a constrained output.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Limit {
    AtMost(f64),
    AtLeast(f64),
}

impl Limit {
    /// The limit's value.
    pub fn value(self) -> f64 {
        match self {
            Limit::AtMost(b) | Limit::AtLeast(b) => b,
        }
    }
}

impl std::fmt::Display for Limit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Limit::AtMost(b) => write!(f, "≤ {}", num(*b)),
            Limit::AtLeast(b) => write!(f, "≥ {}", num(*b)),
        }
    }
}

/// A design parameter: its name, start and bounds `(lo, hi)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Variable {
    pub name: String,
    pub start: f64,
    pub bounds: (f64, f64),
}

/// A constraint on an output, by the output's name.
#[derive(Clone, Debug, PartialEq)]
pub struct Constraint {
    pub name: String,
    pub limit: Limit,
}

/// What to optimise.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    /// The objective's name (for messages).
    pub objective: String,
    pub sense: Sense,
    pub variables: Vec<Variable>,
    pub constraints: Vec<Constraint>,
}

/// The outputs at one design, with their gradients with respect to the
/// variables (in the problem's order).
#[derive(Clone, Debug, PartialEq)]
pub struct Outputs {
    pub objective: f64,
    pub d_objective: Vec<f64>,
    /// One per constraint, in the problem's order.
    pub constraints: Vec<f64>,
    pub d_constraints: Vec<Vec<f64>>,
}

/// How many typical sizes of a variable (its start's magnitude, or 1) its
/// change of variable spans each side of the start, where the box is wider.
pub const WINDOW: f64 = 10.0;

/// The most L-BFGS correction pairs [`Settings::memory`] may ask for.
/// Beyond a few tens they no longer improve the steps, and each pair costs
/// two vectors of the variables' length.
pub const MAX_MEMORY: usize = 1000;

/// The method's settings.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// The first-order conditions' tolerance, 1e-10 to 1e-2: a
    /// constraint's excess over its limit relative to the limit (see the
    /// module doc for a limit of 0), and the projected gradient of the
    /// Lagrangian relative to the objective's in the scaled units above.
    pub tolerance: f64,
    /// Augmented-Lagrangian (outer) iterations at most.
    pub max_outer: usize,
    /// L-BFGS iterations per outer iteration at most.
    pub max_inner: u64,
    /// Evaluations of the outputs at most (each one model run with
    /// gradients): a bound on the cost, reported as an error when reached.
    pub max_evaluations: usize,
    /// L-BFGS's memory (correction pairs), 1 to [`MAX_MEMORY`]: a budget,
    /// not an allocation (a run of `k` iterations stores at most `k`).
    pub memory: usize,
}

impl Settings {
    /// Settings the method can run with: a tolerance in [1e-10, 1e-2],
    /// positive iteration limits, at least 2 evaluations and a memory of 1
    /// to [`MAX_MEMORY`] pairs.
    ///
    /// ```
    /// use adrift::optimise::Settings;
    /// assert!(Settings::default().validate().is_ok());
    /// let e = Settings { memory: usize::MAX, ..Settings::default() }.validate().unwrap_err();
    /// assert!(e.to_string().contains("memory must be in [1, 1000]"));
    /// ```
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |m: String| Err(Error::InvalidOption(m));
        // Finer than 1e-10 is below what simulated outputs resolve (their
        // round-off would be taken for a kink); coarser than 1e-2 would
        // call a design that misses its limits by a percent an optimum.
        if !(self.tolerance >= 1e-10 && self.tolerance <= 1e-2) {
            return bad(format!(
                "the tolerance must be in [1e-10, 1e-2] (got {})",
                num(self.tolerance)
            ));
        }
        if self.max_outer == 0 || self.max_inner == 0 || self.max_evaluations < 2 {
            return bad(
                "max_outer and max_inner must be positive, max_evaluations at least 2".into(),
            );
        }
        // argmin's L-BFGS reserves its memory up front: usize::MAX pairs
        // overflowed the capacity (a panic) and 2^40 aborted the process.
        if !(1..=MAX_MEMORY).contains(&self.memory) {
            return bad(format!(
                "memory must be in [1, {MAX_MEMORY}] L-BFGS correction pairs (got {})",
                self.memory
            ));
        }
        Ok(())
    }
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            tolerance: 1e-6,
            max_outer: 40,
            max_inner: 400,
            max_evaluations: 20_000,
            memory: 10,
        }
    }
}

/// A constraint at the optimum.
#[derive(Clone, Debug, PartialEq)]
pub struct ConstraintState {
    pub name: String,
    pub limit: Limit,
    pub value: f64,
    /// On its limit and holding the design back: its multiplier's pull,
    /// against the objective's gradient, above the tolerance.
    pub active: bool,
    /// The optimum's sensitivity to the limit, `d(objective*)/d(limit)` in
    /// the objective's units per the constraint's (the KKT multiplier; about
    /// 0 for an inactive constraint). `None` where it is not defined: an
    /// active constraint whose gradient vanishes there (`x² ≤ 0`).
    pub d_objective_d_limit: Option<f64>,
}

/// The optimum and how it was reached.
#[derive(Clone, Debug, PartialEq)]
pub struct Optimum {
    /// The variables' values at the optimum, in order.
    pub values: Vec<f64>,
    pub objective: f64,
    /// The objective at the start.
    pub start_objective: f64,
    /// The objective's gradient at the optimum.
    pub d_objective: Vec<f64>,
    pub constraints: Vec<ConstraintState>,
    /// Variables on a bound, with the bound: `(index, lo or hi)`.
    pub at_bound: Vec<(usize, f64)>,
    /// Augmented-Lagrangian iterations.
    pub outer_iterations: usize,
    /// L-BFGS iterations over all of them.
    pub iterations: u64,
    /// Evaluations of the outputs (each one run with gradients).
    pub evaluations: usize,
    /// The ∞-norm of the Lagrangian's gradient projected on the bounds, in
    /// the scaled units (measured again where the design went far from the
    /// start: the module doc), relative to the objective's scaled gradient
    /// there if that exceeds 1 (≤ `tolerance`).
    pub gradient_norm: f64,
    /// The largest constraint violation relative to its limit (for a limit
    /// of 0, to the floor of the module doc): ≤ `tolerance`.
    pub max_violation: f64,
}

/// The scalings and the variables' changes of variable.
struct Scaled<'p> {
    problem: &'p Problem,
    objective: f64,
    /// Per constraint, `σ`: its limit, or a floor, in its own units.
    constraints: Vec<f64>,
    /// Per constraint, what its excess over the limit is measured against
    /// for the result: the limit, or for a limit of (nearly) 0 the floor of
    /// `σ` but never more than 1, in the constraint's own units. (`σ`'s
    /// floor comes from the start, and a start far from the limit, x = 1e6
    /// for `x ≥ 1`, would loosen it a thousandfold.)
    allowances: Vec<f64>,
    /// Per variable, the unit `d` it is measured in (fixed at the start).
    units: Vec<f64>,
    /// Per variable, the window `[wlo, whi]` its `z` spans now.
    windows: Vec<(f64, f64)>,
}

impl Scaled<'_> {
    fn theta(&self, z: &[f64]) -> (Vec<f64>, Vec<f64>) {
        (self.windows.iter().zip(z))
            .map(|(w, &z)| transform(z, Some(*w)))
            .unzip()
    }

    /// Per variable, the unit `d` over its window's width: L-BFGS works in
    /// `y = z/a`, so that the Lagrangian's slope per unit `y` is its slope
    /// per unit `d` times `cos z / 2` whatever the window (in `z` it would
    /// grow with the window, and a window 1e14 times `d` asked for `z`
    /// within 1e-22 of a bound). 1 for a window that has not moved.
    fn stretch(&self) -> Vec<f64> {
        (self.units.iter().zip(&self.windows))
            .map(|(d, w)| d / (w.1 - w.0))
            .collect()
    }

    /// Moves out each window edge that is not a bound and holds the design
    /// back (the descent direction `−g` points out through it, the design
    /// within [`EDGE`] of the window's width from it), to twenty
    /// times the width about the design, and puts `z` where `theta` is in
    /// the new window. Whether any moved (the caller clears the cache: a
    /// `z` now means another design).
    fn widen(&mut self, z: &mut [f64], theta: &[f64], g: &[f64]) -> bool {
        let mut moved = false;
        for (k, v) in self.problem.variables.iter().enumerate() {
            let (lo, hi) = v.bounds;
            let (wlo, whi) = self.windows[k];
            let u = (theta[k] - wlo) / (whi - wlo);
            let out = (u <= EDGE && wlo > lo && g[k] > 0.0)
                || (u >= 1.0 - EDGE && whi < hi && g[k] < 0.0);
            if out {
                let half = 10.0 * (whi - wlo);
                self.windows[k] = ((theta[k] - half).max(lo), (theta[k] + half).min(hi));
                z[k] = inverse(theta[k], Some(self.windows[k]));
                moved = true;
            }
        }
        moved
    }

    /// Each constraint's excess over its limit in its own units, relative
    /// to `σ` (its limit, or the floor for a limit of 0): met to the
    /// tolerance when at most it.
    fn excess(&self, values: &[f64]) -> Vec<f64> {
        (self
            .problem
            .constraints
            .iter()
            .zip(values)
            .zip(&self.allowances))
        .map(|((k, &g), &allowance)| {
            let over = match k.limit {
                Limit::AtMost(b) => g - b,
                Limit::AtLeast(b) => b - g,
            };
            over / allowance
        })
        .collect()
    }

    fn sign(&self) -> f64 {
        match self.problem.sense {
            Sense::Minimise => 1.0,
            Sense::Maximise => -1.0,
        }
    }

    /// The scaled objective, scaled constraints (≤ 0 feasible) and their
    /// gradients per unit `d` of each variable.
    fn scaled(&self, o: &Outputs) -> (f64, Vec<f64>, Vec<f64>, Vec<Vec<f64>>) {
        let range = &self.units;
        let s = self.sign() / self.objective;
        let f = s * o.objective;
        let df = (o.d_objective.iter().zip(range))
            .map(|(d, r)| s * d * r)
            .collect();
        let (mut c, mut dc) = (Vec::new(), Vec::new());
        for ((k, value), grad) in self
            .problem
            .constraints
            .iter()
            .zip(&o.constraints)
            .zip(&o.d_constraints)
        {
            let i = c.len();
            let (sign, b) = match k.limit {
                Limit::AtMost(b) => (1.0, b),
                Limit::AtLeast(b) => (-1.0, b),
            };
            let sigma = self.constraints[i];
            c.push(sign * (value - b) / sigma);
            dc.push(
                grad.iter()
                    .zip(range)
                    .map(|(d, r)| sign * d * r / sigma)
                    .collect(),
            );
        }
        (f, df, c, dc)
    }
}

/// The last design evaluated: its `z`, parameters, `dθ/dz` and outputs
/// (which do not depend on the multipliers, so every subproblem reuses it).
struct Cached {
    z: Vec<f64>,
    theta: Vec<f64>,
    slope: Vec<f64>,
    outputs: Outputs,
}

/// One outer iteration's subproblem for argmin: the augmented Lagrangian in
/// `z`, evaluated once per point (cost and gradient share the run).
struct Subproblem<'s, 'p, F> {
    scaled: &'s Scaled<'p>,
    evaluate: &'s RefCell<F>,
    lambda: &'s [f64],
    rho: f64,
    /// Minimise the violation `½ Σ max(0, c)²` alone (a restoration).
    restore: bool,
    cache: &'s RefCell<Option<Cached>>,
    error: &'s RefCell<Option<Error>>,
    evaluations: &'s Cell<usize>,
    max_evaluations: usize,
    /// [`Scaled::stretch`], for the windows the subproblem runs in.
    stretch: Vec<f64>,
}

// By hand: a derive would ask `F: Clone`, and only references are copied.
impl<F> Clone for Subproblem<'_, '_, F> {
    fn clone(&self) -> Self {
        Subproblem {
            stretch: self.stretch.clone(),
            ..*self
        }
    }
}

/// Runs the model at `z` and checks what it returns.
fn run<F: FnMut(&[f64]) -> Result<Outputs, Error>>(
    scaled: &Scaled<'_>,
    evaluate: &RefCell<F>,
    evaluations: &Cell<usize>,
    z: &[f64],
) -> Result<(Vec<f64>, Vec<f64>, Outputs), Error> {
    let (theta, slope) = scaled.theta(z);
    evaluations.set(evaluations.get() + 1);
    let o = (evaluate.borrow_mut())(&theta).map_err(|e| {
        Error::InvalidArgument(format!(
            "the model cannot be evaluated at {}: {e}; narrow the bounds to designs it can run",
            describe(scaled.problem, &theta)
        ))
    })?;
    check_outputs(scaled.problem, &theta, &o)?;
    Ok((theta, slope, o))
}

impl<F: FnMut(&[f64]) -> Result<Outputs, Error>> Subproblem<'_, '_, F> {
    /// The subproblem and its gradient at L-BFGS's `y` (`z = a y`,
    /// [`Scaled::stretch`]).
    fn at(&self, y: &[f64]) -> Result<(f64, Vec<f64>), argmin::core::Error> {
        // L-BFGS's update divides by the curvature sᵀy, which a stationary
        // point on a bound can make 0: its step is then not a number. That
        // ends the inner iteration at its last good point (the next outer
        // one starts afresh); the model never sees it.
        if y.iter().any(|v| !v.is_finite()) {
            return Err(argmin::core::Error::msg("a non-finite L-BFGS step"));
        }
        let a = &self.stretch;
        let z: Vec<f64> = y.iter().zip(a).map(|(y, a)| y * a).collect();
        let z = z.as_slice();
        let hit = self.cache.borrow().as_ref().is_some_and(|c| c.z == z);
        if !hit && self.evaluations.get() >= self.max_evaluations {
            return Err(argmin::core::Error::msg("the evaluation limit"));
        }
        if !hit {
            match run(self.scaled, self.evaluate, self.evaluations, z) {
                Ok((theta, slope, outputs)) => {
                    *self.cache.borrow_mut() = Some(Cached {
                        z: z.to_vec(),
                        theta,
                        slope,
                        outputs,
                    });
                }
                Err(e) => {
                    let text = e.to_string();
                    *self.error.borrow_mut() = Some(e);
                    return Err(argmin::core::Error::msg(text));
                }
            }
        }
        let cache = self.cache.borrow();
        let c = cache.as_ref().expect("filled above");
        let (f, df, cs, dc) = self.scaled.scaled(&c.outputs);
        let (l, gu) = if self.restore {
            let zero = vec![0.0; df.len()];
            let none = vec![0.0; cs.len()];
            let (l, g) = lagrangian(0.0, &zero, &cs, &dc, &none, 1.0);
            (l, g)
        } else {
            lagrangian(f, &df, &cs, &dc, self.lambda, self.rho)
        };
        // Per unit d to per unit y: the slope dθ/dz over d, times a.
        let gy: Vec<f64> = (gu.iter().zip(&c.slope).zip(&self.scaled.units).zip(a))
            .map(|(((g, s), r), a)| g * s / r * a)
            .collect();
        Ok((l, gy))
    }
}

impl<F: FnMut(&[f64]) -> Result<Outputs, Error>> CostFunction for Subproblem<'_, '_, F> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, z: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        self.at(z).map(|a| a.0)
    }
}

impl<F: FnMut(&[f64]) -> Result<Outputs, Error>> Gradient for Subproblem<'_, '_, F> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;
    fn gradient(&self, z: &Vec<f64>) -> Result<Vec<f64>, argmin::core::Error> {
        self.at(z).map(|a| a.1)
    }
}

/// `L = f + Σ ρ/2 [max(0, c + λ/ρ)² − (λ/ρ)²]` and its gradient
/// `∇f + Σ max(0, λ + ρc) ∇c`.
fn lagrangian(
    f: f64,
    df: &[f64],
    c: &[f64],
    dc: &[Vec<f64>],
    lambda: &[f64],
    rho: f64,
) -> (f64, Vec<f64>) {
    let mut l = f;
    let mut g = df.to_vec();
    for ((&ci, dci), &li) in c.iter().zip(dc).zip(lambda) {
        let shifted = (ci + li / rho).max(0.0);
        l += rho / 2.0 * (shifted * shifted - (li / rho) * (li / rho));
        let w = (li + rho * ci).max(0.0);
        for (gk, d) in g.iter_mut().zip(dci) {
            *gk += w * d;
        }
    }
    (l, g)
}

/// Minimises one subproblem from `z` (left at the best point found): the
/// L-BFGS iterations taken, and the model's error if it ended in one.
///
/// A line search that steps to a design the model cannot run (an unstable
/// car, where a metric is undefined) ends L-BFGS at its last good point.
/// It is restarted there with the step capped at a quarter of the last cap
/// (a trust region, in effect), in short runs after each of which the cap
/// grows fourfold again; twelve failures in a row and the error is what to
/// report. A capped step can miss the curvature condition, leaving L-BFGS
/// a direction that does not descend: that too ends a run, and the next
/// starts with a fresh memory.
fn minimise_subproblem<F: FnMut(&[f64]) -> Result<Outputs, Error>>(
    sub: &Subproblem<'_, '_, F>,
    z: &mut Vec<f64>,
    settings: &Settings,
    first_cap: f64,
) -> Result<(u64, Option<Error>), Error> {
    let y0: Vec<f64> = z.iter().zip(&sub.stretch).map(|(z, a)| z / a).collect();
    let mut y = y0.clone();
    let result = minimise_in_y(sub, &mut y, settings, first_cap);
    // Unmoved, `z` is left as it was to the bit (y·a need not be): the
    // outer loop takes the same design three times running for a stall.
    if y != y0 {
        *z = y.iter().zip(&sub.stretch).map(|(y, a)| y * a).collect();
    }
    result
}

/// Whether the scaled violation `½ Σ max(0, cᵢ)²` at `theta` would fall
/// by half or more along its own slope before the bounds stop it (each
/// variable's room to its bound in the descent direction, in its unit):
/// the first-order test that a design is not a local minimum of the
/// violation.
fn violation_falls(scaled: &Scaled<'_>, theta: &[f64], c: &[f64], dc: &[Vec<f64>]) -> bool {
    let violation: f64 = c.iter().map(|ci| 0.5 * ci.max(0.0).powi(2)).sum();
    let mut fall = 0.0;
    for (k, (&t, &(lo, hi))) in theta
        .iter()
        .zip(scaled.problem.variables.iter().map(|v| &v.bounds))
        .enumerate()
    {
        let slope: f64 = (c.iter().zip(dc)).map(|(ci, d)| ci.max(0.0) * d[k]).sum();
        // Descent moves against the slope.
        let room = if slope > 0.0 { t - lo } else { hi - t };
        fall += slope.abs() * room.max(0.0) / scaled.units[k];
    }
    violation > 0.0 && fall.is_finite() && fall >= violation
}

/// [`minimise_subproblem`] in L-BFGS's variables `y`.
fn minimise_in_y<F: FnMut(&[f64]) -> Result<Outputs, Error>>(
    sub: &Subproblem<'_, '_, F>,
    y: &mut Vec<f64>,
    settings: &Settings,
    first_cap: f64,
) -> Result<(u64, Option<Error>), Error> {
    const CAPPED_RUN: u64 = 25;
    let (mut cap, mut failures, mut taken) = (first_cap, 0, 0u64);
    let mut last_error = None;
    while taken < settings.max_inner {
        let search = if cap.is_finite() {
            MoreThuenteLineSearch::new().with_bounds(f64::EPSILON.sqrt() * cap, cap)
        } else {
            Ok(MoreThuenteLineSearch::new())
        };
        let budget = settings.max_inner - taken;
        let run_for = if cap.is_finite() {
            budget.min(CAPPED_RUN)
        } else {
            budget
        };
        // A run of k iterations keeps at most k pairs, and argmin reserves
        // all of its memory up front: the memory is a budget, not a size.
        let memory = settings
            .memory
            .min(usize::try_from(run_for).unwrap_or(usize::MAX));
        let lbfgs = search
            .map(|ls| LBFGS::new(ls, memory))
            .and_then(|s| s.with_tolerance_grad(1e-2 * settings.tolerance))
            .and_then(|s| s.with_tolerance_cost(0.0))
            .map_err(|e| Error::InvalidArgument(format!("L-BFGS settings: {e}")))?;
        if sub.evaluations.get() >= sub.max_evaluations {
            // The caller reports the limit.
            return Ok((taken, None));
        }
        let before = sub.at(y).map(|a| a.0).map_err(|_| {
            sub.error.borrow_mut().take().unwrap_or_else(|| {
                Error::InvalidArgument("the subproblem cannot be evaluated at its start".into())
            })
        })?;
        let start = y.clone();
        let result = Executor::new(sub.clone(), lbfgs)
            .configure(|s| s.param(start).max_iters(run_for))
            .timer(false)
            .run();
        let state = match result {
            Ok(r) => r.state,
            // At the start point itself: nothing to restart from.
            Err(e) => {
                return Err(sub
                    .error
                    .borrow_mut()
                    .take()
                    .unwrap_or_else(|| Error::InvalidArgument(format!("L-BFGS failed: {e}"))));
            }
        };
        taken += state.get_iter();
        if let Some(best) = state.get_best_param() {
            y.clone_from(best);
        }
        let progress = state.get_best_cost() < before - 1e-15 * before.abs();
        if let Some(e) = sub.error.borrow_mut().take() {
            failures += 1;
            if failures >= 12 {
                return Ok((taken, Some(e)));
            }
            cap = if cap.is_finite() { cap / 4.0 } else { 0.25 };
            last_error = (!progress).then_some(e);
            continue;
        }
        failures = 0;
        // No decrease at all: a kink (a minimum over cases), a gradient
        // that does not match its function, or the edge of what the model
        // can run (`last_error`). The outer loop decides.
        if !progress {
            return Ok((taken, last_error));
        }
        last_error = None;
        let converged = matches!(
            state.get_termination_reason(),
            Some(TerminationReason::SolverConverged)
        );
        if converged && !cap.is_finite() {
            break;
        }
        if state.get_iter() == 0 && !cap.is_finite() {
            // No progress and nothing to relax: the outer loop decides.
            break;
        }
        cap = if cap >= 64.0 {
            f64::INFINITY
        } else {
            4.0 * cap
        };
    }
    Ok((taken, None))
}

/// The start, for the result: its outputs, its constraints' scaled
/// gradients (in the scales the result is measured in) and its design.
struct Start<'a> {
    outputs: &'a Outputs,
    dc: &'a [Vec<f64>],
    theta: &'a [f64],
}

/// A design that meets the first-order conditions, with what they were
/// measured from: the outer loop's, or [`polish`]'s.
struct Found {
    theta: Vec<f64>,
    outputs: Outputs,
    /// Per constraint, its multiplier in the scaled units.
    multipliers: Vec<f64>,
    /// The scaled objective's and constraints' gradients at `theta`.
    df: Vec<f64>,
    dc: Vec<Vec<f64>>,
    at_bound: Vec<(usize, f64)>,
    gradient_norm: f64,
    violation: f64,
}

impl Found {
    /// The Lagrangian's scaled gradient, 0 where a bound holds the design.
    fn projected_gradient(&self) -> Vec<f64> {
        let mut g = self.df.clone();
        for (m, d) in self.multipliers.iter().zip(&self.dc) {
            for (gk, dk) in g.iter_mut().zip(d) {
                *gk += m * dk;
            }
        }
        for (k, _) in &self.at_bound {
            g[*k] = 0.0;
        }
        g
    }

    /// The result: each constraint's state and multiplier in its own
    /// units. `counts` are the outer iterations, L-BFGS iterations and
    /// evaluations.
    fn optimum(
        self,
        scaled: &Scaled<'_>,
        start: Start<'_>,
        counts: (usize, u64, usize),
        tol: f64,
    ) -> Optimum {
        let (o0, dc0) = (start.outputs, start.dc);
        let norm = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let norm2 = |v: &mut dyn Iterator<Item = f64>| v.map(|x| x * x).sum::<f64>().sqrt();
        // How far the design went from the start, in the units `d`.
        let went = norm2(
            &mut (self.theta.iter().zip(start.theta).zip(&scaled.units))
                .map(|((t, t0), d)| (t - t0) / d),
        );
        let (df, dc, next) = (&self.df, &self.dc, &self.multipliers);
        let sign = scaled.sign();
        let constraints = (scaled.problem.constraints.iter().enumerate())
            .map(|(i, k)| {
                // d f̃*/d b = λ ∂c̃/∂b, with c̃ = ±(g − b)/σ.
                let dc_db = match k.limit {
                    Limit::AtMost(_) => -1.0,
                    Limit::AtLeast(_) => 1.0,
                } / scaled.constraints[i];
                // Active: its pull on the design, against the
                // objective's, is above the tolerance (a multiplier of
                // 1e-13 is a constraint that merely touches its limit).
                let pull = next[i] * norm(&dc[i]) / norm(df).max(f64::MIN_POSITIVE);
                // A constraint whose gradient vanishes on its limit
                // (x² ≤ 0: an equality in disguise) holds the design
                // with an unbounded multiplier: its slope in the limit
                // is not a number to print. Its gradient turns so fast
                // that it changes by a tenth or more within the band the
                // limit is met to: its bend between the start and here,
                // times that band, against its slope squared. (A small
                // gradient alone is no sign: `xy ≤ 1e-12` at (1e-6,
                // 1e-6) has a slope 1e-6 of the start's and a multiplier
                // of 1e6.)
                let slope = norm2(&mut dc[i].iter().copied());
                let bend = if went > 0.0 {
                    norm2(&mut dc[i].iter().zip(&dc0[i]).map(|(a, b)| a - b)) / went
                } else {
                    0.0
                };
                let band = tol * scaled.allowances[i] / scaled.constraints[i];
                let degenerate = pull > tol && bend * band > 0.1 * slope * slope;
                ConstraintState {
                    name: k.name.clone(),
                    limit: k.limit,
                    value: self.outputs.constraints[i],
                    active: pull > tol,
                    // `+ 0.0`: an inactive constraint's is 0, not −0.
                    d_objective_d_limit: (!degenerate)
                        .then(|| sign * scaled.objective * next[i] * dc_db + 0.0),
                }
            })
            .collect();
        let (outer_iterations, iterations, evaluations) = counts;
        Optimum {
            values: self.theta,
            objective: self.outputs.objective,
            start_objective: o0.objective,
            d_objective: self.outputs.d_objective,
            constraints,
            at_bound: self.at_bound,
            outer_iterations,
            iterations,
            evaluations,
            gradient_norm: self.gradient_norm,
            max_violation: self.violation,
        }
    }
}

/// What is said of constraints met only to the search's resolution: that
/// the steps onto their limits leave the bounds, where they did, else
/// that it is below what the search resolves.
fn unresolved(blocked: bool) -> &'static str {
    if blocked {
        "the step onto the limits from there leaves the bounds, so within them they cannot be \
         met, to the first order (widen the bounds or move the limits)"
    } else {
        "whether it can be met is below what the search resolves, and steps onto the limits \
         from there found no design that meets the first-order conditions (state the constraint \
         in units nearer its limit's size, or loosen the tolerance)"
    }
}

fn describe(problem: &Problem, theta: &[f64]) -> String {
    (problem.variables.iter().zip(theta))
        .map(|(v, t)| format!("{} = {}", v.name, num(*t)))
        .collect::<Vec<_>>()
        .join(", ")
}

fn check_outputs(problem: &Problem, theta: &[f64], o: &Outputs) -> Result<(), Error> {
    let n = problem.variables.len();
    let bad = |m: String| Err(Error::InvalidArgument(m));
    if o.d_objective.len() != n
        || o.constraints.len() != problem.constraints.len()
        || o.d_constraints.len() != problem.constraints.len()
        || o.d_constraints.iter().any(|d| d.len() != n)
    {
        return bad(format!(
            "the outputs have the wrong shape: the problem has {n} variable(s) and {} \
             constraint(s), and the objective and each constraint need a gradient of {n} entries",
            problem.constraints.len()
        ));
    }
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    if !(o.objective.is_finite() && finite(&o.d_objective)) {
        return bad(format!(
            "{} or its gradient is not finite at {}",
            problem.objective,
            describe(problem, theta)
        ));
    }
    for (k, (v, d)) in problem
        .constraints
        .iter()
        .zip(o.constraints.iter().zip(&o.d_constraints))
    {
        if !(v.is_finite() && finite(d)) {
            return bad(format!(
                "{} or its gradient is not finite at {}",
                k.name,
                describe(problem, theta)
            ));
        }
    }
    Ok(())
}

/// The objective's departure from its tangent over one step of a typical
/// size from `theta` (each variable's window width over `2 WINDOW`, into
/// the box): `|f(θ + Δ) − f(θ) − ∇f·Δ|`, at the cost of one evaluation. 0
/// where the model cannot be run there, or the evaluation limit is reached
/// (the slope alone then sets the scale).
fn curvature<F: FnMut(&[f64]) -> Result<Outputs, Error>>(
    problem: &Problem,
    evaluate: &RefCell<F>,
    evaluations: &Cell<usize>,
    max_evaluations: usize,
    theta: &[f64],
    o: &Outputs,
    windows: &[(f64, f64)],
) -> f64 {
    if evaluations.get() >= max_evaluations {
        return 0.0;
    }
    let step: Vec<f64> = (problem.variables.iter().zip(theta).zip(windows))
        .map(|((v, &t), w)| {
            let d = (w.1 - w.0) / (2.0 * WINDOW);
            if t + d <= v.bounds.1 { d } else { -d }
        })
        .collect();
    let at: Vec<f64> = theta.iter().zip(&step).map(|(t, d)| t + d).collect();
    evaluations.set(evaluations.get() + 1);
    match (evaluate.borrow_mut())(&at) {
        Ok(p) if check_outputs(problem, &at, &p).is_ok() => {
            let tangent: f64 = o.d_objective.iter().zip(&step).map(|(g, d)| g * d).sum();
            let c = (p.objective - o.objective - tangent).abs();
            if c.is_finite() { c } else { 0.0 }
        }
        _ => 0.0,
    }
}

/// How many times the scales may be measured again where the design has
/// gone (each time they change at least tenfold).
const MAX_RESCALES: usize = 20;

/// How near a window edge that is not a bound (in its width) a design
/// the gradient pushes through it must be for the edge to move out. Not
/// nearer: the change of variable flattens towards an edge (`dθ/dz → 0`),
/// and L-BFGS stalled 1e-7 short of one with the slope pointing out
/// (`(x/1e9 − 2)²` from 0, at x = 10 in a window of [0, 10]).
const EDGE: f64 = 1e-4;

/// How many times a candidate may be set aside for a better design past
/// its search window ([`beyond`]).
const PROBES: usize = 8;

/// How many times narrower (or wider) than its unit `d` a variable's own
/// window (the one a start at the design would get) must be before the
/// scales are measured again there: the design has moved far from the
/// start, towards an answer much smaller (or larger) than it.
const RESCALE: f64 = 100.0;

/// How many times narrower (or wider) than its unit a variable's own
/// window must be for a design that meets the first-order conditions in the start's
/// scales to be measured again before it is returned: met there too, it
/// is; else the search goes on in them.
const CONFIRM: f64 = 10.0;

/// Each variable's window about `theta`: its box, unless that is wider
/// than [`WINDOW`] typical sizes each side of `theta` (then that much of it).
fn windows_about(problem: &Problem, theta: &[f64]) -> Vec<(f64, f64)> {
    (problem.variables.iter().zip(theta))
        .map(|(v, &t)| {
            let (lo, hi) = v.bounds;
            let half = WINDOW * t.abs().max(1.0).min(hi - lo);
            ((t - half).max(lo), (t + half).min(hi))
        })
        .collect()
}

/// The objective's scale and each constraint's `σ` and allowance, for the
/// variables measured in `units`, from the outputs `o` at one design (the
/// start, or where the scales are measured again). `curvature` is the
/// objective's departure from its tangent over a step of a typical size
/// (0 at the start, which is not probed).
fn measure(
    problem: &Problem,
    units: &[f64],
    o: &Outputs,
    curvature: f64,
) -> (f64, Vec<f64>, Vec<f64>) {
    let slope_scale = |d: &[f64]| {
        (d.iter().zip(units))
            .map(|(d, u)| (d * u).abs())
            .fold(0.0f64, f64::max)
    };
    let positive = |x: f64| (x > 0.0 && x.is_finite()).then_some(x);
    // The objective's slope per unit d, but not below 1e-8 of its value:
    // an objective flat in these parameters (a slope of round-off) must
    // not have its noise scaled up into a direction to follow. Where it
    // was probed, not below the slope its curvature gives at a typical
    // size from here: a design measured again near its optimum, where
    // the slope is nearly 0, must not be asked for one of round-off.
    let objective = positive(
        slope_scale(&o.d_objective)
            .max(1e-8 * o.objective.abs())
            .max(4.0 * WINDOW * curvature),
    )
    .unwrap_or(1.0);
    // A constraint's scale is its limit, but not less than 1e-3 of its
    // value and of its slope per unit d at the start: a limit of 0 (or
    // 1e-9) then means what it says without the violation being divided
    // by nothing. Its slope over the whole box would not do: a box of
    // ±1e9 made the scale of `x ≥ 1` 2e6, and x = 0.506 met it to 1e-6.
    let (constraints, allowances) = (problem
        .constraints
        .iter()
        .zip(&o.constraints)
        .zip(&o.d_constraints))
    .map(|((c, g), d)| {
        let floor = 1e-3 * g.abs().max(slope_scale(d));
        let b = c.limit.value().abs();
        // What "met to `tolerance`" is measured in: the limit itself, and
        // only a limit of 0 the floor (at most 1). Against the floor, `x ≤
        // −1e-9` from x = 5 was met at x = 1.9e-10, 19 % over its limit.
        let allowance = if b > 0.0 { b } else { floor.min(1.0) };
        (
            positive(b.max(floor)).unwrap_or(1.0),
            positive(allowance).unwrap_or(1.0),
        )
    })
    .unzip();
    (objective, constraints, allowances)
}

fn validate(problem: &Problem, settings: &Settings) -> Result<(), Error> {
    let bad = |m: String| Err(Error::InvalidArgument(m));
    if problem.variables.is_empty() {
        return bad("no design variable to optimise".into());
    }
    for (k, v) in problem.variables.iter().enumerate() {
        if problem.variables[..k].iter().any(|w| w.name == v.name) {
            return bad(format!("`{}` is a design variable twice", v.name));
        }
        let (lo, hi) = v.bounds;
        if !(lo.is_finite() && hi.is_finite() && lo < hi && (hi - lo).is_finite()) {
            return bad(format!(
                "`{}` needs finite bounds lo < hi (got [{}, {}])",
                v.name,
                num(lo),
                num(hi)
            ));
        }
        if !(v.start >= lo && v.start <= hi) {
            return bad(format!(
                "`{}` starts at {}, outside its bounds [{}, {}]",
                v.name,
                num(v.start),
                num(lo),
                num(hi)
            ));
        }
    }
    for (k, c) in problem.constraints.iter().enumerate() {
        if problem.constraints[..k]
            .iter()
            .any(|d| d.name == c.name && d.limit == c.limit)
        {
            return bad(format!(
                "the constraint `{} {}` is given twice",
                c.name, c.limit
            ));
        }
        if !c.limit.value().is_finite() {
            return bad(format!("the limit on `{}` is not finite", c.name));
        }
    }
    settings.validate()
}

/// Optimises `problem` with `evaluate(θ)` giving the outputs and their
/// gradients at the design `θ` (the variables' values, in order).
///
/// ```
/// use adrift::optimise::{optimise, Constraint, Limit, Outputs, Problem, Sense, Settings, Variable};
/// // Minimise (x − 2)² + (y − 1)² with x + y ≤ 2: the optimum is (1.5, 0.5),
/// // and relaxing the limit by 1 lowers the minimum at the rate 1.
/// let problem = Problem {
///     objective: "distance²".into(),
///     sense: Sense::Minimise,
///     variables: vec![
///         Variable { name: "x".into(), start: 0.0, bounds: (-5.0, 5.0) },
///         Variable { name: "y".into(), start: 0.0, bounds: (-5.0, 5.0) },
///     ],
///     constraints: vec![Constraint { name: "x + y".into(), limit: Limit::AtMost(2.0) }],
/// };
/// let o = optimise(&problem, |v: &[f64]| {
///     let (x, y) = (v[0], v[1]);
///     Ok(Outputs {
///         objective: (x - 2.0).powi(2) + (y - 1.0).powi(2),
///         d_objective: vec![2.0 * (x - 2.0), 2.0 * (y - 1.0)],
///         constraints: vec![x + y],
///         d_constraints: vec![vec![1.0, 1.0]],
///     })
/// }, &Settings::default()).unwrap();
/// assert!((o.values[0] - 1.5).abs() < 1e-6 && (o.values[1] - 0.5).abs() < 1e-6);
/// assert!(o.constraints[0].active);
/// assert!((o.constraints[0].d_objective_d_limit.unwrap() + 1.0).abs() < 1e-5);
/// ```
pub fn optimise<F>(problem: &Problem, evaluate: F, settings: &Settings) -> Result<Optimum, Error>
where
    F: FnMut(&[f64]) -> Result<Outputs, Error>,
{
    validate(problem, settings)?;
    let tol = settings.tolerance;
    let evaluate = RefCell::new(evaluate);
    let evaluations = Cell::new(0usize);
    let windows = windows_about(
        problem,
        &(problem.variables.iter().map(|v| v.start)).collect::<Vec<_>>(),
    );
    let units: Vec<f64> = windows.iter().map(|w| w.1 - w.0).collect();
    let mut z: Vec<f64> = (problem.variables.iter().zip(&windows))
        .map(|(v, w)| inverse(v.start, Some(*w)))
        .collect();
    // The start as given (the first iterate may sit just inside a bound):
    // what the result reports as the start, and where the scales come from.
    let start: Vec<f64> = problem.variables.iter().map(|v| v.start).collect();
    evaluations.set(1);
    // Unwrapped: what fails at the start (a condition the model cannot be
    // run at) is said as the model says it, not as a design to avoid.
    let o0 = (evaluate.borrow_mut())(&start)?;
    check_outputs(problem, &start, &o0)?;
    let (objective, constraints, allowances) = measure(problem, &units, &o0, 0.0);
    let mut scaled = Scaled {
        problem,
        objective,
        constraints,
        allowances,
        units,
        windows,
    };
    // First multipliers from the start: a violated constraint's
    // least-squares balance of the objective's gradient, `λ = −∇f·∇c/|∇c|²`
    // (else 0). Without them the first subproblem minimises the objective
    // nearly alone and can run off to a corner where the violation is a
    // local minimum: an overshoot that falls again towards a stiff rear.
    let (_, df0, c0, mut dc0) = scaled.scaled(&o0);
    let mut lambda: Vec<f64> = (c0.iter().zip(&dc0))
        .map(|(ci, d)| {
            let dd: f64 = d.iter().map(|x| x * x).sum();
            let fd: f64 = d.iter().zip(&df0).map(|(a, b)| a * b).sum();
            if *ci > 0.0 && dd > 0.0 {
                (-fd / dd).max(0.0)
            } else {
                0.0
            }
        })
        .collect();
    let mut rho = 10.0;
    let mut last_violation = f64::INFINITY;
    let (mut last_z, mut stalled, mut failed_outers) = (None::<Vec<f64>>, 0, 0);
    let (z0, windows0, mut restored) = (z.clone(), scaled.windows.clone(), false);
    let mut iterations = 0u64;
    let cache = RefCell::new(None);
    let error = RefCell::new(None);
    let mut report = String::new();
    let mut violated: Vec<String> = Vec::new();
    // Whether every violated constraint is met to the search's resolution
    // (over its limit in its own terms only): then none of them says the
    // constraints may not be satisfiable.
    let mut unresolved_only = false;
    // Where the search ends short of an optimum, Newton steps on the
    // constraints near their limits may still reach one ([`polish`]):
    // tried where the violation is below the search's resolution (at
    // most three times), and before any verdict that the search stalled
    // or ran out.
    let mut polishes = 0;
    let mut probes = 0;
    let mut rescales = 0;
    // Whether the last such steps were held back by the bounds: the
    // limits cannot then be reached within them, to the first order.
    let mut blocked = false;
    let mut last: Option<(Vec<f64>, Outputs)> = None;
    // The search goes on from a better design found past a window
    // ([`beyond`]), the window moved out to it.
    macro_rules! go_on_from {
        ($b:expr, $outer:expr) => {{
            let b = $b;
            probes += 1;
            scaled.windows[b.variable] = b.window;
            z = (b.theta.iter().zip(&scaled.windows))
                .map(|(t, w)| inverse(*t, Some(*w)))
                .collect();
            *cache.borrow_mut() = None;
            (last_z, stalled, last_violation) = (None, 0, f64::INFINITY);
            report = format!(
                "after {} outer iterations: a better design lay past the search window at {}",
                $outer,
                describe(problem, &b.theta)
            );
        }};
    }
    // A polished design is looked past too, as the outer loop's own are:
    // where a better one lies beyond its windows, the search goes on from
    // it (`continue`, inside the loop) or the polish is given up (after
    // it).
    macro_rules! polished {
        (@better $b:expr, $outer:expr, continue) => {{
            go_on_from!($b, $outer);
            continue
        }};
        (@better $b:expr, $outer:expr,) => {{
            let _ = $b;
            polish::Short::Nothing
        }};
        ($theta:expr, $o:expr, $outer:expr $(, $go_on:tt)?) => {{
            let probe = polish::Probe {
                scaled: &scaled,
                evaluate: &evaluate,
                evaluations: &evaluations,
                max_evaluations: settings.max_evaluations,
            };
            match polish::polish(&probe, $theta, $o, tol) {
                Ok(found) => {
                    let past = (probes < PROBES)
                        .then(|| {
                            let g = found.projected_gradient();
                            beyond::beyond(&probe, &found.theta, &found.outputs, &g, tol)
                        })
                        .flatten();
                    match past {
                        Some(b) => polished!(@better b, $outer, $($go_on)?),
                        None => {
                            let counts = ($outer, iterations, evaluations.get());
                            let start = Start {
                                outputs: &o0,
                                dc: &dc0,
                                theta: &start,
                            };
                            return Ok(found.optimum(&scaled, start, counts, tol));
                        }
                    }
                }
                Err(short) => short,
            }
        }};
    }
    for outer in 1..=settings.max_outer {
        let sub = Subproblem {
            scaled: &scaled,
            evaluate: &evaluate,
            lambda: &lambda,
            rho,
            restore: false,
            cache: &cache,
            error: &error,
            evaluations: &evaluations,
            max_evaluations: settings.max_evaluations,
            stretch: scaled.stretch(),
        };
        let (inner, failed) = minimise_subproblem(&sub, &mut z, settings, f64::INFINITY)?;
        iterations += inner;
        if evaluations.get() >= settings.max_evaluations {
            // What the last outer iteration left unmet says more than
            // the count: a design held on a bound with its constraint
            // violated (an overshoot that falls out of the box) ran the
            // whole budget.
            let why = if violated.is_empty() {
                "near the edge of the designs the model can run, or with outputs that are not \
                 smooth, it can take that many"
                    .to_string()
            } else {
                format!(
                    "{} still violated there: the constraints may not be met from this start \
                     within the bounds (the method is local: start elsewhere or narrow the \
                     bounds), or near the edge of the designs the model can run it can take \
                     that many",
                    violated.join(", ")
                )
            };
            return Err(Error::InvalidArgument(format!(
                "the optimisation of {} reached its evaluation limit ({}, max_evaluations) before \
                 the first-order conditions held ({}); {why}",
                problem.objective,
                settings.max_evaluations,
                if report.is_empty() {
                    "in its first outer iteration"
                } else {
                    &report
                }
            )));
        }
        let cached = (cache.borrow().as_ref())
            .filter(|c| c.z == z)
            .map(|c| (c.theta.clone(), c.outputs.clone()));
        let (theta, o) = match cached {
            Some(v) => v,
            None => {
                let (theta, _, o) = run(&scaled, &evaluate, &evaluations, &z)?;
                (theta, o)
            }
        };
        let (_, df, c, dc) = scaled.scaled(&o);
        let next: Vec<f64> = (lambda.iter().zip(&c))
            .map(|(l, ci)| (l + rho * ci).max(0.0))
            .collect();
        // Met or not in the constraints' own units: the excess over each
        // limit against `tolerance` of the limit (or of the floor for a
        // limit of 0), from the values the model returned.
        let excess = scaled.excess(&o.constraints);
        let violation = excess.iter().fold(0.0f64, |v, e| v.max(*e));
        // A constraint over its limit in the limit's own terms but met in
        // the scale the search measures it in (a limit of 1e-9 on values
        // of order 1e3) is short of the search's resolution, not
        // infeasible: it says so.
        unresolved_only = (0..c.len()).any(|i| excess[i] > tol)
            && (0..c.len()).all(|i| excess[i] <= tol || c[i] <= tol);
        violated = (problem.constraints.iter().enumerate())
            .filter(|(i, _)| excess[*i] > tol)
            .map(|(i, k)| {
                if c[i] <= tol {
                    format!(
                        "`{} {}` (over its limit by {} of it, though met to the search's \
                         resolution at its scale, {})",
                        k.name,
                        k.limit,
                        num(excess[i]),
                        num(scaled.constraints[i])
                    )
                } else {
                    format!("`{} {}`", k.name, k.limit)
                }
            })
            .collect();
        // A multiplier measured against the objective's gradient (what it
        // balances: 1 when the constraint's pull matches it), so a
        // constraint just off its limit with a small but real multiplier
        // is not called complementary because the objective's scale came
        // from a steeper start; and either that pull or the slack is
        // small, not their product in the scaled units: from a start where
        // the objective is flat (x² from 0, x ≥ 1000) its scale is small,
        // the scaled multiplier large, and a slack of 2e-12 times it never
        // passed (20 000 evaluations at the optimum). The slack is also
        // taken in the limit's own terms: `1e6·x ≤ 1e-9` held at x =
        // 8.9e-16 is 11 % inside its limit, though within 1e-6 of it at
        // the search's scale (2e4).
        let norm = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let pulls: Vec<f64> = (next.iter().zip(&dc))
            .map(|(l, d)| l * norm(d) / norm(&df).max(f64::MIN_POSITIVE))
            .collect();
        let complementarity = (0..c.len()).fold(0.0f64, |v, i| {
            v.max(pulls[i].min(1.0).min(c[i].abs().max(excess[i].abs())))
        });
        // A constraint over its limit, or one that holds the design but
        // short of its limit, in its own terms but not at the search's
        // scale: Newton steps onto the limits may finish what the search
        // cannot resolve (at most three times).
        let short = (0..c.len()).any(|i| pulls[i] > tol && excess[i] < -tol && c[i].abs() <= tol);
        if (unresolved_only || short) && polishes < 3 {
            polishes += 1;
            blocked = polished!(&theta, &o, outer, continue) == polish::Short::Blocked;
        }
        last = Some((theta.clone(), o.clone()));
        let mut g = df.clone();
        for (w, d) in next.iter().zip(&dc) {
            for (gk, dk) in g.iter_mut().zip(d) {
                *gk += w * dk;
            }
        }
        // A window edge that is not a bound but holds the design back
        // (the design would go on past it) is moved out, and the outer
        // iteration is done again there: no multiplier or penalty learns
        // from a design that an edge of the search, not the problem, held.
        if scaled.widen(&mut z, &theta, &g) {
            // The cache is by z, and z now means another design.
            *cache.borrow_mut() = None;
            last_z = None;
            stalled = 0;
            report = format!(
                "after {outer} outer iterations: the search window moved out at {}",
                describe(problem, &theta)
            );
            continue;
        }
        let mut at_bound = Vec::new();
        for (k, v) in problem.variables.iter().enumerate() {
            let (lo, hi) = v.bounds;
            let (wlo, whi) = scaled.windows[k];
            let u = (theta[k] - wlo) / (whi - wlo);
            // On a bound the gradient may point out of the box. If it
            // points in, the change of variable hides it (dθ/dz = 0 there):
            // the next subproblem starts just inside, where it shows. (A
            // window edge that is not a bound holds nothing: `widen`.)
            if u <= 1e-8 && g[k] >= 0.0 && wlo <= lo {
                g[k] = 0.0;
                at_bound.push((k, lo));
            } else if u >= 1.0 - 1e-8 && g[k] <= 0.0 && whi >= hi {
                g[k] = 0.0;
                at_bound.push((k, hi));
            } else if u <= 1e-8 || u >= 1.0 - 1e-8 {
                z[k] = inverse(theta[k], Some(scaled.windows[k]));
            }
        }
        // Relative to the objective's own gradient where that has grown
        // past its start (near a fold of the model, say, where it is large
        // and known to fewer digits): stationarity means the terms cancel
        // to `tolerance` of their size.
        let size = df.iter().fold(1.0f64, |v, d| v.max(d.abs()));
        let gradient_norm = g.iter().fold(0.0f64, |v, gk| v.max(gk.abs())) / size;
        report = format!(
            "after {outer} outer iterations: largest scaled violation {}, projected gradient {}, \
             complementarity {} (tolerance {}) at {}",
            num(violation),
            num(gradient_norm),
            num(complementarity),
            num(tol),
            describe(problem, &theta)
        );
        // Far from the start, towards an answer much smaller than it (a
        // start of 5e8 in ±1e9 for an optimum of 1), the scales of the
        // start no longer say what is stationary: the objective's slope
        // per unit there was 1e9, and at x = 9.4, where it is 18, the
        // scaled gradient was 2e-8 of it. They are measured again where
        // the design is, as from a start there (its own window, the
        // objective's slope in it and its curvature over a typical size,
        // each constraint's σ), the multipliers carried over in the new
        // scales, and the outer iteration is done again. So is a design
        // that meets the conditions in the start's scales but is ten times
        // smaller than the start: it is returned only if it meets them in
        // its own. So, the other way, is a design far larger than the unit
        // its variable started in (from 0 in a box of [0, 1e7], a window
        // of 10 and an optimum of 1e6: measured in the start's unit the
        // slope there read 1e-6 at 0.5 % from the optimum). Each time the
        // units change at least tenfold, and they are measured again at
        // most `MAX_RESCALES` times, so this ends.
        let own = windows_about(problem, &theta);
        let apart = |by: f64| {
            (own.iter().zip(&scaled.units))
                .any(|(w, d)| by * (w.1 - w.0) <= *d || w.1 - w.0 >= by * d)
        };
        let passes = violation <= tol && gradient_norm <= tol && complementarity <= tol;
        if rescales < MAX_RESCALES && (apart(RESCALE) || (passes && apart(CONFIRM))) {
            rescales += 1;
            let units: Vec<f64> = own.iter().map(|w| w.1 - w.0).collect();
            let bend = curvature(
                problem,
                &evaluate,
                &evaluations,
                settings.max_evaluations,
                &theta,
                &o,
                &own,
            );
            let (objective, constraints, allowances) = measure(problem, &units, &o, bend);
            // The same d f / d c in the new scales: λ̃ = μ σ / S.
            lambda = (next.iter().enumerate())
                .map(|(i, l)| {
                    l * scaled.objective / objective * constraints[i] / scaled.constraints[i]
                })
                .collect();
            for (i, d) in dc0.iter_mut().enumerate() {
                for (k, dk) in d.iter_mut().enumerate() {
                    *dk *= units[k] / scaled.units[k] * scaled.constraints[i] / constraints[i];
                }
            }
            z = (theta.iter().zip(&own))
                .map(|(t, w)| inverse(*t, Some(*w)))
                .collect();
            (scaled.objective, scaled.constraints, scaled.allowances) =
                (objective, constraints, allowances);
            (scaled.units, scaled.windows) = (units, own);
            *cache.borrow_mut() = None;
            (rho, last_violation, last_z, stalled) = (10.0, f64::INFINITY, None, 0);
            polishes = 0;
            report = format!(
                "after {outer} outer iterations: the scales were measured again at {}",
                describe(problem, &theta)
            );
            continue;
        }
        // A box that reaches far past a window the design is measured in
        // may hold a better design than any gradient there shows
        // ([`beyond`]): looked at before a design is returned, and the
        // search goes on from a better one (each time lower, at most
        // `PROBES` times).
        if passes && probes < PROBES {
            let probe = polish::Probe {
                scaled: &scaled,
                evaluate: &evaluate,
                evaluations: &evaluations,
                max_evaluations: settings.max_evaluations,
            };
            let better = beyond::beyond(&probe, &theta, &o, &g, tol);
            if let Some(b) = better {
                go_on_from!(b, outer);
                continue;
            }
        }
        if passes {
            let found = Found {
                theta,
                outputs: o,
                multipliers: next,
                df,
                dc,
                at_bound,
                gradient_norm,
                violation,
            };
            let start = Start {
                outputs: &o0,
                dc: &dc0,
                theta: &start,
            };
            return Ok(found.optimum(&scaled, start, (outer, iterations, evaluations.get()), tol));
        }
        // Twelve capped retries still stepped out of what the model can
        // run, short of an optimum. The next outer iteration's multipliers
        // and penalty may pull the design back; a third time running, the
        // error is the answer.
        match failed {
            Some(e) if failed_outers >= 2 => {
                // With a constraint still unmet there, that is the verdict
                // to lead with: unmet among the designs the model can run.
                let unmet = if violated.is_empty() {
                    String::new()
                } else {
                    format!(
                        ", where {} still violated (it may not be met among the designs the \
                         model can run)",
                        violated.join(", ")
                    )
                };
                return Err(Error::InvalidArgument(format!(
                    "{} cannot be improved from {}{unmet} without leaving the designs the model \
                     can run: {e}",
                    problem.objective,
                    describe(problem, &theta)
                )));
            }
            Some(_) => failed_outers += 1,
            None => failed_outers = 0,
        }
        // The same design after three outer iterations, short of an
        // optimum: a kink (a metric that is a minimum over cases) or
        // gradients that do not match their values. More iterations would
        // only repeat it.
        // Only an unsolved subproblem stalls: a point that solves its
        // subproblem (on a bound, say) while a constraint is violated is
        // the outer loop's to move, by the multipliers and the penalty.
        stalled = if last_z.as_ref() == Some(&z) && gradient_norm > tol {
            stalled + 1
        } else {
            0
        };
        if stalled >= 2 {
            blocked = polished!(&theta, &o, outer, continue) == polish::Short::Blocked;
            let why = if violated.is_empty() && tol < 1e-8 {
                // Near an optimum the objective moves by the square of a
                // step: at a tolerance of 1e-10 its changes are below its
                // own round-off, and the line search cannot tell them.
                format!(
                    "a tolerance of {} is finer than the search resolves on these outputs (near \
                     an optimum the objective's changes fall below its round-off): try 1e-8; or \
                     the outputs are not smooth there, or their gradients do not match their values",
                    num(tol)
                )
            } else if violated.is_empty() {
                let grew = o.objective.abs() > 1e3 * o0.objective.abs().max(f64::MIN_POSITIVE);
                format!(
                    "its outputs are not smooth there (a minimum over cases has a kink), their \
                     gradients do not match their values, the tolerance is finer than their \
                     accuracy{}",
                    if grew {
                        format!(
                            ", or {} is unbounded (it went from {} to {})",
                            problem.objective,
                            num(o0.objective),
                            num(o.objective)
                        )
                    } else {
                        String::new()
                    }
                )
            } else if unresolved_only {
                format!("{}; {}", violated.join(", "), unresolved(blocked))
            } else {
                format!(
                    "{} still violated and the violation no longer falls: the constraints may \
                     not be satisfiable together within the bounds, or their gradients do not \
                     match their values",
                    violated.join(", ")
                )
            };
            return Err(Error::InvalidArgument(format!(
                "the optimisation of {} stalled ({report}): {why}",
                problem.objective
            )));
        }
        last_z = Some(z.clone());
        // Solved subproblems, a penalty grown a thousandfold, and the
        // violation the same to nine digits: a local minimum of the
        // violation, which no multiplier moves.
        if violation > tol
            && gradient_norm <= tol
            && rho >= 1e4
            && (violation - last_violation).abs() <= 1e-9 * violation
        {
            // Once: minimise the violation alone from the start, and if
            // that finds a design that meets every constraint, begin again
            // there (the objective had pulled the search over a hump of the
            // violation into a corner).
            if !restored {
                restored = true;
                let mut zr = z0.clone();
                scaled.windows.clone_from(&windows0);
                *cache.borrow_mut() = None;
                // Short steps first: the change of variable is periodic, and a
                // long one could carry the restoration over the hump again.
                // A window edge that holds it back is moved out, as above.
                let or = loop {
                    let sub = Subproblem {
                        scaled: &scaled,
                        evaluate: &evaluate,
                        lambda: &lambda,
                        rho,
                        restore: true,
                        cache: &cache,
                        error: &error,
                        evaluations: &evaluations,
                        max_evaluations: settings.max_evaluations,
                        stretch: scaled.stretch(),
                    };
                    let (inner, _) = minimise_subproblem(&sub, &mut zr, settings, 0.1)?;
                    iterations += inner;
                    let (theta_r, _, or) = run(&scaled, &evaluate, &evaluations, &zr)?;
                    // The violation's gradient, `Σ max(0, c) ∇c`.
                    let (_, _, cr, dcr) = scaled.scaled(&or);
                    let mut gr = vec![0.0; zr.len()];
                    for (ci, d) in cr.iter().zip(&dcr) {
                        for (gk, dk) in gr.iter_mut().zip(d) {
                            *gk += ci.max(0.0) * dk;
                        }
                    }
                    if !scaled.widen(&mut zr, &theta_r, &gr) {
                        break or;
                    }
                    *cache.borrow_mut() = None;
                };
                if scaled.excess(&or.constraints).iter().all(|e| *e <= tol) {
                    z = zr;
                    lambda = vec![0.0; lambda.len()];
                    rho = 100.0;
                    last_violation = f64::INFINITY;
                    (last_z, stalled, failed_outers) = (None, 0, 0);
                    continue;
                }
            }
            // Whether the violation's own slope says a move within the
            // bounds would still reduce it: from (0, 0), `x + y ≥ 1e8` on
            // ±1e9 has a slope of 1e-8 of its violation per unit, below
            // what the search follows, and was called a local minimum of
            // the violation.
            blocked = polished!(&theta, &o, outer, continue) == polish::Short::Blocked;
            if unresolved_only {
                return Err(Error::InvalidArgument(format!(
                    "{} at {} ({report}); {}",
                    violated.join(", "),
                    describe(problem, &theta),
                    unresolved(blocked)
                )));
            }
            if violation_falls(&scaled, &theta, &c, &dc) {
                return Err(Error::InvalidArgument(format!(
                    "{} still violated at {} ({report}): the violation falls towards the \
                     constraints' limits within the bounds, but too slowly in the search's \
                     scales for it to follow (a limit far from the start); start from a design \
                     nearer them",
                    violated.join(", "),
                    describe(problem, &theta)
                )));
            }
            return Err(Error::InvalidArgument(format!(
                "{} still violated at {}, where no move within the bounds reduces the violation \
                 ({report}): the constraints may be infeasible within the bounds, or feasible \
                 designs lie elsewhere (start from one, or narrow the bounds)",
                violated.join(", "),
                describe(problem, &theta)
            )));
        }
        if violation > 0.25 * last_violation {
            rho = (10.0 * rho).min(1e10);
        }
        last_violation = violation.min(last_violation);
        lambda = next;
    }
    if let Some((theta, o)) = &last {
        blocked = polished!(theta, o, settings.max_outer) == polish::Short::Blocked;
    }
    let what = if violated.is_empty() {
        "it needs more outer iterations (max_outer), or the outputs are not smooth enough there"
            .to_string()
    } else if unresolved_only {
        format!("{}; {}", violated.join(", "), unresolved(blocked))
    } else {
        format!(
            "{} still violated: the constraints may not be satisfiable together within the \
             bounds, or it needs more outer iterations (max_outer)",
            violated.join(", ")
        )
    };
    Err(Error::InvalidArgument(format!(
        "no optimum of {} found ({report}): {what}",
        problem.objective
    )))
}
