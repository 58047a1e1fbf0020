//! A solved trajectory ([`Solution`]): the accepted step sequence, the
//! stored states or checkpoints, the outputs, the events that fired, and
//! what the derivative passes need to take the run's steps again.
//!
//! A [`Method::Auto`] run that switched method is a chain of pieces, each
//! one method's run from where the last one ended ([`Switch`]): the
//! solution shows them joined, and keeps each piece whole for the
//! derivative passes, which chain them (the tangents at a switch are the
//! next piece's initial tangents, its adjoint the last one's final
//! cotangent), so the derivatives are exact for the switched run.

use super::Rhs;
use super::breaks::Breaks;
use super::cursor::Cursor;
use super::events::EventHit;
use super::options::{Method, Options, Stats};
use super::probe::{Forcing, Growth, Probed};
use super::problem::Problem;
use crate::error::{Error, num};

/// Where a [`Method::Auto`] run changed method: at the node `t` after
/// `step` accepted steps it went on with `to`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Switch {
    pub t: f64,
    pub step: usize,
    pub to: Method,
}

/// What a piece of a run that ends at a switch hands the next one.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Next<const N: usize> {
    pub method: Method,
    /// The next piece's first trial step.
    pub h0: f64,
    /// Dopri5's stability step by the fastest mode there (∞: none known).
    pub stable_step: f64,
    /// The probe's tangent and forcing, carried on.
    pub probe: Option<([f64; N], Forcing<N>)>,
}

/// A solved trajectory: the accepted step sequence and the outputs.
#[derive(Clone, Debug)]
pub struct Solution<const N: usize> {
    /// The method of the first step (`Method::Auto` resolved); where the
    /// run changed method, [`switches`](Solution::switches) says to what.
    pub method: Method,
    /// Where a `Method::Auto` run changed method, in time order (empty:
    /// one method throughout).
    pub switches: Vec<Switch>,
    pub span: (f64, f64),
    /// The step boundaries: `t[0] = t0`, …, `t[last] = t1`. With
    /// `Options::max_checkpoints`, empty: the reverse pass recomputes them
    /// from the checkpoints, so memory does not grow with the step count.
    pub t: Vec<f64>,
    /// The exact step sizes taken (`t[n+1]` may differ from `t[n] + h[n]`
    /// in the last bit; the adjoint needs the `h` the stages used). Empty
    /// with `Options::max_checkpoints`, like `t`.
    pub h: Vec<f64>,
    /// The stored states: all step boundaries by default (`x[n]` at `t[n]`),
    /// or, with `Options::max_checkpoints`, only checkpoints, at the step
    /// indices `x_steps`.
    pub x: Vec<[f64; N]>,
    /// The step indices of the stored states.
    pub x_steps: Vec<usize>,
    /// The requested output times.
    pub output_times: Vec<f64>,
    /// The states at the requested output times (dense output).
    pub outputs: Vec<[f64; N]>,
    pub final_state: [f64; N],
    pub stats: Stats,
    /// Where each output fell: the step and θ inside it (`None`: at `t0`).
    pub(crate) output_steps: Vec<Option<(usize, f64)>>,
    /// With a checkpoint budget, the controller's state at each checkpoint
    /// (parallel to `x_steps`), from which the step sequence is replayed.
    pub(crate) cursors: Vec<Cursor<N>>,
    pub(crate) opts: Options,
    /// The primal's controller reproduces the steps (not so when the
    /// tangents took part in error control).
    pub(crate) replayable: bool,
    /// The breakpoints the run stepped onto.
    pub(crate) breaks: Breaks,
    /// The events that fired, in time order; with a
    /// terminal one, it is the last, and the run ended there.
    pub events: Vec<EventHit<N>>,
    /// With a terminal event: the end of the whole step it fell in (the
    /// step's own computation, which a replay reproduces).
    pub(crate) stop_end: Option<(f64, [f64; N])>,
    /// Whether the probe checked the steps (probe.rs).
    pub(crate) probed: Probed,
    /// A watched run (`Method::Auto`, auto.rs) ended here, at `span.1`, to
    /// go on with another method.
    pub(crate) switch: Option<Next<N>>,
    /// The end the step controller was heading for (the problem's `t1`):
    /// past `span.1` for a piece that ended at a switch.
    pub(crate) target: f64,
    /// A switched run's pieces, each one method's (empty: one method).
    pub(crate) pieces: Vec<Solution<N>>,
    /// An implicit method's stage slopes, `S` per accepted step (none with
    /// a checkpoint budget): the reverse pass reads them instead of solving
    /// each step's stages again, which cost it a Jacobian and the Newton
    /// iterations of the forward run (`S·N·8` bytes a step).
    pub(crate) stages: Vec<[f64; N]>,
    /// How far the probe grew ([`Solution::probe_gain`]).
    pub(crate) probe_growth: Growth<N>,
}

impl<const N: usize> Solution<N> {
    /// This run, with `steps` of a discarded attempt counted.
    pub(crate) fn with_discarded(mut self, steps: usize) -> Solution<N> {
        self.stats.discarded_steps += steps;
        self
    }

    /// The methods the run took, in order: one, unless a `Method::Auto`
    /// run switched ([`switches`](Solution::switches) says where).
    ///
    /// ```
    /// # use adrift::{differentiable, rhs};
    /// use adrift::ode::{Method, Problem};
    /// # #[differentiable]
    /// # fn decay(t: f64, x: [f64; 1], k: &f64) -> [f64; 1] {
    /// #     [-k * x[0]]
    /// # }
    /// # rhs!(Decay = decay; 1, f64);
    /// // A slow decay is not stiff: Dopri5 throughout.
    /// let run = Problem::new(&Decay, (0.0, 1.0), [1.0], 1.0).method(Method::Auto).solve().unwrap();
    /// assert_eq!(run.methods(), [Method::Dopri5]);
    /// assert!(run.switches.is_empty());
    /// ```
    pub fn methods(&self) -> Vec<Method> {
        std::iter::once(self.method)
            .chain(self.switches.iter().map(|s| s.to))
            .collect()
    }

    /// How far the probe's tangent grew at its largest against its size at
    /// the end, each component weighed by the state's largest size over
    /// the run (1 where the probe was not carried):
    /// a parameter's tangent that grows by this much and shrinks again
    /// ends as a difference of large numbers, so its accuracy is the
    /// tolerances' times about this gain — what makes the derivative
    /// passes audit themselves under [`Audit::Auto`](super::Audit::Auto).
    /// The tangent through the jump of a relaxation oscillation grows by
    /// 7·10³ to 4·10⁶; a car's step steer, and a trimmed car's braking run,
    /// by 1 (their tangents grow until the end).
    ///
    /// ```
    /// # use adrift::{differentiable, rhs};
    /// use adrift::ode::Problem;
    /// # #[differentiable]
    /// # fn decay(t: f64, x: [f64; 1], k: &f64) -> [f64; 1] {
    /// #     [-k * x[0]]
    /// # }
    /// # rhs!(Decay = decay; 1, f64);
    /// let run = Problem::new(&Decay, (0.0, 1.0), [1.0], 1.0).solve().unwrap();
    /// assert!(run.probe_gain() >= 1.0 && run.probe_gain() < 10.0);
    /// ```
    pub fn probe_gain(&self) -> f64 {
        (self.probe_growth).gain(super::probe::floor(self.opts.rtol, self.opts.atol))
    }

    /// The number of accepted steps.
    ///
    /// ```
    /// # use adrift::{differentiable, rhs};
    /// use adrift::ode::{Method, Options, Problem};
    /// # #[differentiable]
    /// # fn decay(t: f64, x: [f64; 1], k: &f64) -> [f64; 1] {
    /// #     [-k * x[0]]
    /// # }
    /// # rhs!(Decay = decay; 1, f64);
    /// let opts = Options { step: 0.25, ..Options::default() };
    /// let sol = Problem::new(&Decay, (0.0, 1.0), [1.0], 1.0).method(Method::Euler).options(&opts).solve().unwrap();
    /// assert_eq!(sol.steps(), 4);
    /// assert_eq!(sol.t, [0.0, 0.25, 0.5, 0.75, 1.0]);
    /// assert_eq!(sol.x.len(), sol.steps() + 1);
    /// // Euler on ẋ = −x: each step multiplies by 1 − h = 0.75 (exactly, here).
    /// assert_eq!(sol.final_state[0], 0.75_f64.powi(4));
    /// ```
    pub fn steps(&self) -> usize {
        self.stats.accepted
    }

    /// The model's breakpoints that the run stepped onto: those in
    /// `(t0, t1)`, sorted, each a node of the step sequence (in `t`); one
    /// exactly at `t1` only keeps the last step's stages before it.
    ///
    /// ```
    /// use adrift::{differentiable, rhs};
    /// use adrift::ode::input::Ramp;
    /// use adrift::ode::{Method, Problem};
    ///
    /// /// A first-order lag following a ramp that holds from 0.5 s on.
    /// #[differentiable]
    /// fn lag(t: f64, x: [f64; 1], u: &Ramp) -> [f64; 1] {
    ///     [u.at(t) - x[0]]
    /// }
    /// #[differentiable]
    /// fn lag_breaks(u: &Ramp) -> [f64; 2] {
    ///     u.breakpoints()
    /// }
    /// rhs!(Lag = lag; 1, Ramp; breakpoints = lag_breaks);
    ///
    /// let u = Ramp::new(0.0, 0.5, 2.0).unwrap();
    /// let run = Problem::new(&Lag, (0.0, 2.0), [0.0], u).method(Method::Dopri5).solve().unwrap();
    /// assert_eq!(run.breakpoints(), [0.5]); // the ramp's start is t0 itself
    /// assert!(run.t.contains(&0.5));
    /// ```
    pub fn breakpoints(&self) -> &[f64] {
        &self.breaks.times
    }

    /// The terminal event that ended the run, if one did: the run's end
    /// time is its `t` and the final state its `x`. (The step record still
    /// holds the whole step it fell in, whose interpolant gave them.)
    pub fn stopped(&self) -> Option<&EventHit<N>> {
        self.stop_end.and(self.events.last())
    }

    /// Refuses a derivative pass on steps the probe could not check.
    pub(crate) fn steps_checked(&self) -> Result<(), Error> {
        match self.probed {
            Probed::Yes | Probed::Off => Ok(()),
            Probed::NoJacobian => Err(Error::UncheckedSteps { lost_at: None }),
            Probed::Lost { t } => Err(Error::UncheckedSteps { lost_at: Some(t) }),
            Probed::Unstable {
                t,
                h,
                h_lambda,
                stable,
            } => Err(Error::UnstableStep {
                t,
                h,
                h_lambda,
                stable,
            }),
        }
    }

    /// The end `(t, x)` of the last step as the stepping computed it.
    pub(crate) fn last_node(&self) -> (f64, [f64; N]) {
        self.stop_end.unwrap_or((self.span.1, self.final_state))
    }

    /// The problem one piece of a switched run solved: from its start, with
    /// its method, options and outputs.
    pub(crate) fn piece_problem<'a, M: Rhs<N>>(&self, pr: &Problem<'a, M, N>) -> Problem<'a, M, N> {
        Problem {
            span: self.span,
            x0: self.x[0],
            method: self.method,
            options: self.opts.clone(),
            outputs: self.output_times.clone(),
            ..pr.clone()
        }
    }

    /// Refuses a derivative pass that cannot see a terminal event.
    pub(crate) fn not_stopped(&self, pass: &str) -> Result<(), Error> {
        match self.stopped() {
            Some(hit) => Err(Error::InvalidArgument(format!(
                "the run ended at a terminal event (t = {}), not at the span's end: {pass} needs \
                 a run that reaches it",
                num(hit.t)
            ))),
            None => Ok(()),
        }
    }
}
