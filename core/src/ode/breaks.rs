//! Breakpoints: the times where the right-hand side has a kink or a jump
//! in `t` ([`Rhs::breakpoints`]), which the engine steps onto (the
//! guide's "Inputs and breakpoints").
//!
//! - Every breakpoint inside the span is a node of the step sequence: the
//!   step before it is shortened to end exactly there, and its stages are
//!   evaluated strictly before it (at most at the float just below), so a
//!   model that picks its input's segment by `t ≥ τ` sees one formula per
//!   step and each step is a smooth map.
//! - The step after it restarts: no FSAL stage from the other side, and the
//!   step size the controller wanted before it had to shorten the last one.
//! - A breakpoint that moves with the parameters moves its node: the steps
//!   on either side change size, `hₙ = tₙ₊₁ − tₙ`, and the derivative
//!   passes carry `dtₙ` and `dhₙ` through the stages (the jump term of the
//!   notes), while every other node stays frozen.

use super::Rhs;
use crate::error::{Error, num};

/// The breakpoints a run stepped onto, sorted and distinct, in `(t0, t1)`,
/// with their place in the model's list (whose derivatives are in that order).
#[derive(Clone, Debug, Default)]
pub(crate) struct Breaks {
    pub times: Vec<f64>,
    /// `index[j]`: the position of `times[j]` in the model's list.
    pub index: Vec<usize>,
    /// For each node, the other breakpoints of the list at exactly its
    /// time (coincident breakpoints are one node).
    pub also: Vec<Vec<usize>>,
    /// The length of the model's list.
    pub len: usize,
    /// `t1`, if a breakpoint falls exactly on it: the last step's stages stay
    /// before it, but the end of the run does not move with it (the run is
    /// asked for at `t1`).
    pub end: Option<f64>,
}

impl Breaks {
    /// The model's breakpoints at `p` inside `span` (those at or before
    /// `t0` only decide the first segment; those after `t1` are not reached).
    pub fn of<M: Rhs<N>, const N: usize>(m: &M, p: &M::P, span: (f64, f64)) -> Result<Self, Error> {
        Self::from_list(&m.breakpoints(p), span)
    }

    pub fn from_list(list: &[f64], (t0, t1): (f64, f64)) -> Result<Self, Error> {
        if let Some(i) = list.iter().position(|v| !v.is_finite()) {
            return Err(Error::InvalidInput(format!(
                "breakpoint {i} is {}, not a finite time (an input signal built field by field \
                 with invalid parameters has NaN breakpoints: its check() says which)",
                num(list[i])
            )));
        }
        let mut inside: Vec<(f64, usize)> = (list.iter().copied().enumerate())
            .filter(|&(_, b)| b > t0 && b < t1)
            .map(|(i, b)| (b, i))
            .collect();
        inside.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        // Coincident breakpoints are one node; it moves with them as long
        // as they move together (the derivative passes check it).
        let mut out = Breaks {
            len: list.len(),
            end: list.contains(&t1).then_some(t1),
            ..Breaks::default()
        };
        for (b, i) in inside {
            if out.times.last() == Some(&b) {
                if let Some(also) = out.also.last_mut() {
                    also.push(i);
                }
                continue;
            }
            out.times.push(b);
            out.index.push(i);
            out.also.push(Vec::new());
        }
        Ok(out)
    }

    /// The breakpoint at exactly `t`.
    pub fn at(&self, t: f64) -> Option<usize> {
        self.times.binary_search_by(|b| b.total_cmp(&t)).ok()
    }

    /// The latest stage time of a step ending at `tn`: just below `tn` if
    /// it is a breakpoint (the stages belong to the segment before it).
    pub fn limit(&self, tn: f64) -> f64 {
        if self.at(tn).is_some() || self.end == Some(tn) {
            tn.next_down()
        } else {
            f64::INFINITY
        }
    }

    /// Per node, its value in `all` (a list in the model's order, e.g. the
    /// breakpoints' tangents).
    pub fn pick(&self, all: &[f64]) -> Vec<f64> {
        self.index.iter().map(|&i| all[i]).collect()
    }

    /// Coincident breakpoints must move together: where `moves(i)` (the
    /// motion of breakpoint `i` along the derivative's direction) differs
    /// within a node, the node would split, and the discrete solution has
    /// no derivative there (only one-sided ones).
    pub fn check_together(
        &self,
        relevant: impl Fn(usize) -> bool,
        mut moves: impl FnMut(usize) -> Vec<f64>,
    ) -> Result<(), Error> {
        for (j, also) in self.also.iter().enumerate() {
            if also.is_empty() || !relevant(j) {
                continue;
            }
            let first = moves(self.index[j]);
            for &i in also {
                if moves(i) != first {
                    return Err(Error::InvalidInput(format!(
                        "breakpoints {} and {i} coincide at t = {} but move apart with the \
                         parameters: the node splits and the run has only one-sided derivatives \
                         there; separate them",
                        self.index[j],
                        num(self.times[j])
                    )));
                }
            }
        }
        Ok(())
    }

    /// The inverse of [`Breaks::pick`] for cotangents: back to the model's
    /// order, zeros for breakpoints outside the span.
    pub fn scatter(&self, bar: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.len];
        for (&i, b) in self.index.iter().zip(bar) {
            out[i] += b;
        }
        out
    }
}

/// Where a trial step sits among the breakpoints: the latest time its
/// stages may use, and the breakpoints (indices into [`Breaks::times`]) at
/// its start and at its end, whose moving moves the step.
#[derive(Clone, Copy, Debug)]
pub(crate) struct StepAt {
    pub lim: f64,
    pub start: Option<usize>,
    pub end: Option<usize>,
}

impl StepAt {
    /// The step from `t` to `tn` among `breaks`.
    pub fn of(breaks: &Breaks, t: f64, tn: f64) -> StepAt {
        StepAt {
            lim: breaks.limit(tn),
            start: breaks.at(t),
            end: breaks.at(tn),
        }
    }

    /// The tangents `(dt, dh)` of the step's start and size, given the
    /// nodes' tangents `dtau` (per breakpoint; other nodes are frozen).
    pub fn moved(&self, dtau: &[f64]) -> (f64, f64) {
        let dt = self.start.map_or(0.0, |j| dtau[j]);
        let dtn = self.end.map_or(0.0, |j| dtau[j]);
        (dt, dtn - dt)
    }

    /// Whether either end is a breakpoint.
    pub fn touches(&self) -> bool {
        self.start.is_some() || self.end.is_some()
    }

    /// Adds the step's cotangents of its start time and size to its nodes'
    /// breakpoints (`tₙ` moves the start, `tₙ₊₁ = tₙ + hₙ` the end).
    pub fn close(&self, bar_t: f64, bar_h: f64, bar_tau: &mut [f64]) {
        if let Some(j) = self.start {
            bar_tau[j] += bar_t - bar_h;
        }
        if let Some(j) = self.end {
            bar_tau[j] += bar_h;
        }
    }
}
