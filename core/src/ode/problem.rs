//! The integration problem as one value, and a run that keeps it.
//!
//! A [`Problem`] holds everything a run depends on — the model, span,
//! initial state, parameters, method, options, output times and events —
//! so that every pass reads them from one place. [`Problem::solve`] gives a
//! [`Run`], which keeps a copy of its problem: its derivative passes
//! ([`Run::adjoint`], [`Run::adjoint_integral`], [`Run::replay`]) take the
//! model, the parameters and the events from it, so they cannot be handed
//! another model or other parameters than the run used. A forward
//! sensitivity run ([`Problem::solve_jvp`]) and the recorded adjoint run
//! ([`Problem::solve_adjoint`]) are passes of the problem itself.
//!
//! ```
//! use adrift::{differentiable, rhs};
//! use adrift::ode::{Options, Problem, Seed};
//!
//! /// ẋ = −k x: decay.
//! #[differentiable]
//! fn decay(t: f64, x: [f64; 1], k: &f64) -> [f64; 1] {
//!     [-k * x[0]]
//! }
//! rhs!(Decay = decay; 1, f64);
//!
//! let opts = Options { rtol: 1e-10, atol: 1e-12, ..Options::default() };
//! let problem = Problem::new(&Decay, (0.0, 2.0), [1.0], 0.5).options(opts);
//! let run = problem.solve().unwrap();
//! assert!((run.final_state[0] - (-1.0_f64).exp()).abs() < 1e-9);
//! // d x(2) / d k = −2 e^{−1}, reverse and forward:
//! let g = run.adjoint(Seed::final_state([1.0])).unwrap();
//! assert!((g.p + 2.0 * (-1.0_f64).exp()).abs() < 1e-8);
//! let (_, tangents) = problem.solve_jvp(&[([0.0], 1.0)]).unwrap();
//! assert!((tangents.final_state[0][0] - g.p).abs() < 1e-14);
//! ```

use nalgebra::DMatrix;
use std::sync::OnceLock;

use super::adjoint::{self, Gradient};
use super::audit;
use super::engine;
use super::events::Event;
use super::options::{Method, Options, Stats};
use super::sens::{self, Tangents};
use super::solution::Solution;
use super::{CostVjp, Rhs, RhsJvp, RhsVjp};
use crate::error::Error;

/// `ẋ = f(t, x, p)` over `span` from `x0`: the model, its parameters, the
/// method and options, the output times and the events watched.
///
/// Built with [`Problem::new`] (the method [`Method::Auto`], default
/// [`Options`], no outputs, no events) and the setters below, or as a
/// struct literal: the fields are public.
///
/// ```
/// use adrift::{differentiable, event, rhs};
/// use adrift::ode::{Direction, Event, Method, Options, Problem};
///
/// /// A ball dropped from 1 m, and the floor.
/// #[differentiable]
/// fn fall(t: f64, x: [f64; 2], g: &f64) -> [f64; 2] {
///     [x[1], -g]
/// }
/// rhs!(Fall = fall; 2, f64);
/// #[differentiable]
/// fn floor(t: f64, x: [f64; 2], g: &f64) -> f64 {
///     x[0]
/// }
/// event!(Floor = floor; 2, f64);
///
/// let problem = Problem::new(&Fall, (0.0, 5.0), [1.0, 0.0], 9.81)
///     .method(Method::Dopri5)
///     .outputs(&[0.1, 0.2])
///     .events(&[Event::terminal(&Floor, Direction::Falling)]);
/// let run = problem.solve().unwrap();
/// let hit = run.stopped().unwrap();
/// assert!((hit.t - (2.0 / 9.81_f64).sqrt()).abs() < 1e-12); // Dopri5 is exact on a parabola
/// assert_eq!(run.outputs.len(), 2);
/// ```
pub struct Problem<'a, M: Rhs<N>, const N: usize> {
    pub model: &'a M,
    pub span: (f64, f64),
    pub x0: [f64; N],
    pub p: M::P,
    pub method: Method,
    pub options: Options,
    /// Sorted times in the span where the run gives the state (a dense
    /// output: Dopri5, KenCarp4 or Auto).
    pub outputs: Vec<f64>,
    /// The zero crossings watched in every pass ([`Event`]); a terminal
    /// one ends the run.
    pub events: Vec<Event<'a, N, M::P>>,
}

// By hand: derived, they would ask `M: Clone + Debug` of the model, which
// the problem only borrows.
impl<M: Rhs<N>, const N: usize> Clone for Problem<'_, M, N> {
    fn clone(&self) -> Self {
        Problem {
            outputs: self.outputs.clone(),
            events: self.events.clone(),
            options: self.options.clone(),
            ..*self
        }
    }
}

impl<M: Rhs<N>, const N: usize> std::fmt::Debug for Problem<'_, M, N>
where
    M::P: std::fmt::Debug,
{
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Problem")
            .field("span", &self.span)
            .field("x0", &self.x0)
            .field("p", &self.p)
            .field("method", &self.method)
            .field("options", &self.options)
            .field("outputs", &self.outputs)
            .field("events", &self.events)
            .finish_non_exhaustive()
    }
}

impl<'a, M: Rhs<N>, const N: usize> Problem<'a, M, N> {
    /// The problem with [`Method::Auto`], default [`Options`], no output
    /// times and no events.
    pub fn new(model: &'a M, span: (f64, f64), x0: [f64; N], p: M::P) -> Self {
        Problem {
            model,
            span,
            x0,
            p,
            method: Method::Auto,
            options: Options::default(),
            outputs: Vec::new(),
            events: Vec::new(),
        }
    }

    /// With `method`.
    pub fn method(mut self, method: Method) -> Self {
        self.method = method;
        self
    }

    /// With `options` (given or borrowed).
    pub fn options(mut self, options: impl std::borrow::Borrow<Options>) -> Self {
        self.options = options.borrow().clone();
        self
    }

    /// With the states at `times` (sorted, in the span) in the run's
    /// `outputs`.
    pub fn outputs(mut self, times: &[f64]) -> Self {
        self.outputs = times.to_vec();
        self
    }

    /// Watching `events` ([`Event`]).
    pub fn events(mut self, events: &[Event<'a, N, M::P>]) -> Self {
        self.events = events.to_vec();
        self
    }

    /// From another initial state (everything else the same).
    pub fn with_x0(&self, x0: [f64; N]) -> Self {
        Problem { x0, ..self.clone() }
    }

    /// With other parameters (everything else the same): for a sweep, or a
    /// central difference of whole re-runs.
    ///
    /// ```
    /// # use adrift::{differentiable, rhs};
    /// use adrift::ode::{Problem, Seed};
    /// # #[differentiable]
    /// # fn decay(t: f64, x: [f64; 1], k: &f64) -> [f64; 1] {
    /// #     [-k * x[0]]
    /// # }
    /// # rhs!(Decay = decay; 1, f64);
    /// let problem = Problem::new(&Decay, (0.0, 2.0), [1.0], 0.5);
    /// let at = |k: f64| problem.with_params(k).solve().unwrap().final_state[0];
    /// let fd = (at(0.5 + 1e-5) - at(0.5 - 1e-5)) / 2e-5;
    /// let g = problem.solve().unwrap().adjoint(Seed::final_state([1.0])).unwrap();
    /// assert!((g.p - fd).abs() < 1e-5);
    /// ```
    pub fn with_params(&self, p: M::P) -> Self {
        Problem { p, ..self.clone() }
    }

    /// Integrates the problem:
    /// the accepted steps, the outputs, the events that fired and the final
    /// state, in a [`Run`] that keeps the problem for its derivative passes.
    pub fn solve(&self) -> Result<Run<'a, M, N>, Error> {
        Ok(Run::new(self, engine::simulate(self)?))
    }

    /// Integrates the problem with the tangents of `directions`, each
    /// `(dx0, dp)`: of the final state, of each output and of each event
    /// that fired ([`Tangents`]), on the run's own steps.
    ///
    /// ```
    /// # use adrift::{differentiable, rhs};
    /// use adrift::ode::Problem;
    /// # #[differentiable]
    /// # fn decay(t: f64, x: [f64; 1], k: &f64) -> [f64; 1] {
    /// #     [-k * x[0]]
    /// # }
    /// # rhs!(Decay = decay; 1, f64);
    /// // dx(1)/dx0 = e^{−k} and dx(1)/dk = −e^{−k}, at k = 1:
    /// let problem = Problem::new(&Decay, (0.0, 1.0), [1.0], 1.0);
    /// let (run, tan) = problem.solve_jvp(&[([1.0], 0.0), ([0.0], 1.0)]).unwrap();
    /// assert!((tan.final_state[0][0] - run.final_state[0]).abs() < 1e-12);
    /// assert!((tan.final_state[1][0] + (-1.0_f64).exp()).abs() < 1e-5);
    /// ```
    pub fn solve_jvp(
        &self,
        directions: &[([f64; N], M::P)],
    ) -> Result<(Run<'a, M, N>, Tangents<N>), Error>
    where
        M: RhsJvp<N>,
    {
        let (solution, tangents) = sens::simulate_jvp(self, directions)?;
        let run = Run::new(self, solution);
        let floors = self.tangent_floors(&run, directions, &tangents);
        let moves_p = |d: &([f64; N], M::P)| crate::Tangent::dot(&d.1, &d.1) != 0.0;
        let params: Vec<bool> = directions.iter().map(moves_p).collect();
        let rtol = self.options.rtol;
        let sizes = tangents.sizes();
        let gain = audit::tangent_gain(&tangents.peaks, &sizes, &floors, (&params, rtol));
        if let Some((tight, tp)) = run.auditor(gain) {
            let (ts, again) = audit::run_of(sens::simulate_jvp(&tp, directions))?;
            audit::compare(
                "solve_jvp",
                (self.options.rtol, self.options.audit, gain),
                &run,
                &ts,
                &tangents.flat(),
                &again.flat(),
                (&floors, audit::Scale::Groups(tangents.groups())),
            )?;
            let _ = tight.set(ts);
        }
        Ok((run, tangents))
    }

    /// The full sensitivity matrices of the final state: `∂x(t1)/∂x0`
    /// (N × N) and `∂x(t1)/∂p` (N × the parameters' count, columns in the
    /// order of [`names`](crate::names)), all in one pass over the steps.
    /// A problem with events or outputs is refused: take
    /// [`Problem::solve_jvp`] there.
    ///
    /// ```
    /// use adrift::{differentiable, rhs, Tangent};
    /// use adrift::ode::{Method, Options, Problem, Seed};
    ///
    /// #[derive(Clone, Copy, Tangent)]
    /// struct Spring { k: f64, c: f64 }
    /// #[differentiable]
    /// fn spring(t: f64, x: [f64; 2], p: &Spring) -> [f64; 2] {
    ///     [x[1], -p.k * x[0] - p.c * x[1]]
    /// }
    /// rhs!(SpringModel = spring; 2, Spring);
    ///
    /// let opts = Options { rtol: 1e-10, atol: 1e-12, ..Options::default() };
    /// let problem = Problem::new(&SpringModel, (0.0, 3.0), [1.0, 0.0], Spring { k: 4.0, c: 0.3 })
    ///     .method(Method::Dopri5)
    ///     .options(opts);
    /// let (run, dx0, dp) = problem.sensitivities().unwrap();
    /// assert_eq!((dx0.shape(), dp.shape()), ((2, 2), (2, 2)));
    /// assert_eq!(adrift::names::<Spring>(""), ["k", "c"]); // the columns of dp
    /// // Liouville: det(dx(T)/dx0) = exp(∫ tr ∂f/∂x dt) = exp(−c T).
    /// assert!((dx0.determinant() - (-0.3_f64 * 3.0).exp()).abs() < 1e-8);
    /// // Row 0 is the gradient of the final position, as one adjoint pass gives it:
    /// let g = run.adjoint(Seed::final_state([1.0, 0.0])).unwrap();
    /// assert!((dx0[(0, 0)] - g.x0[0]).abs() < 1e-10 && (dx0[(0, 1)] - g.x0[1]).abs() < 1e-10);
    /// assert!((dp[(0, 0)] - g.p.k).abs() < 1e-10 && (dp[(0, 1)] - g.p.c).abs() < 1e-10);
    /// ```
    pub fn sensitivities(&self) -> Result<(Run<'a, M, N>, DMatrix<f64>, DMatrix<f64>), Error>
    where
        M: RhsJvp<N>,
    {
        self.plain("sensitivities")?;
        let (solution, tangents) = sens::sensitivities(self)?;
        let (dx0, dp) = sens::matrices(&tangents);
        let run = Run::new(self, solution);
        let floors = self.matrix_floors(&run);
        let params: Vec<bool> = (0..tangents.final_state.len()).map(|d| d >= N).collect();
        let sizes: Vec<[f64; N]> = tangents
            .final_state
            .iter()
            .map(|x| x.map(f64::abs))
            .collect();
        let gain = audit::tangent_gain(
            &tangents.peaks,
            &sizes,
            &floors,
            (&params, self.options.rtol),
        );
        if let Some((tight, tp)) = run.auditor(gain) {
            let (ts, again) = audit::run_of(sens::sensitivities(&tp))?;
            let flat = |t: &Tangents<N>| t.final_state.concat();
            audit::compare(
                "sensitivities",
                (self.options.rtol, self.options.audit, gain),
                &run,
                &ts,
                &flat(&tangents),
                &flat(&again),
                (&floors, audit::Scale::Each),
            )?;
            let _ = tight.set(ts);
        }
        Ok((run, dx0, dp))
    }

    /// Integrates the problem and returns the gradient of `L(x(t1))`
    /// (`bar = ∂L/∂x(t1)`) with the run: [`Run::adjoint`]'s gradient, to
    /// round-off, at less cost where the stages' pullbacks fit
    /// [`Options::max_tape_bytes`].
    /// A problem with events or outputs is refused: take
    /// [`Problem::solve`] and [`Run::adjoint`] there.
    ///
    /// ```
    /// # use adrift::{differentiable, rhs};
    /// use adrift::ode::{Method, Problem, Seed};
    /// # #[differentiable]
    /// # fn decay(t: f64, x: [f64; 1], k: &f64) -> [f64; 1] {
    /// #     [-k * x[0]]
    /// # }
    /// # rhs!(Decay = decay; 1, f64);
    /// let problem = Problem::new(&Decay, (0.0, 1.0), [1.0], 1.0).method(Method::Dopri5);
    /// let (run, g) = problem.solve_adjoint([1.0]).unwrap();
    /// let again = run.adjoint(Seed::final_state([1.0])).unwrap();
    /// assert!((g.p - again.p).abs() < 1e-14);
    /// ```
    pub fn solve_adjoint(&self, bar: [f64; N]) -> Result<(Run<'a, M, N>, Gradient<N, M::P>), Error>
    where
        M: RhsVjp<N>,
    {
        self.plain("solve_adjoint")?;
        let (solution, g) = super::tape::adjoint_run(self, bar)?;
        let run = Run::new(self, solution);
        let floors = self.gradient_floors(self.loss_tolerance(&bar, &run.final_state));
        let gain = g.gain(&floors, self.options.rtol);
        if let Some((tight, tp)) = run.auditor(gain) {
            let (ts, again) = audit::run_of(super::tape::adjoint_run(&tp, bar))?;
            audit::compare(
                "solve_adjoint",
                (self.options.rtol, self.options.audit, gain),
                &run,
                &ts,
                &g.flat(),
                &again.flat(),
                (&floors, audit::Scale::Each),
            )?;
            let _ = tight.set(ts);
        }
        Ok((run, g))
    }

    /// The tolerance of a loss with cotangent `bar` at the state `x`
    /// (audit.rs).
    fn loss_tolerance(&self, bar: &[f64; N], x: &[f64; N]) -> f64 {
        audit::loss_tolerance(bar, x, self.options.rtol, self.options.atol)
    }

    /// The size of each initial state and parameter, that a relative
    /// change is of: `|x0ᵢ| + atol` and `|pⱼ|` (1 where that is zero:
    /// a unit change).
    fn input_sizes(&self) -> (Vec<f64>, Vec<f64>) {
        let unit = |v: f64| if v > 0.0 { v } else { 1.0 };
        let x0 = self
            .x0
            .iter()
            .map(|v| unit(v.abs() + self.options.atol))
            .collect();
        let p = crate::flatten(&self.p)
            .iter()
            .map(|v| unit(v.abs()))
            .collect();
        (x0, p)
    }

    /// The audit's floors of a gradient (`x0`'s cotangent, then `p`'s) of a
    /// loss held to `loss_tol`.
    fn gradient_floors(&self, loss_tol: f64) -> Vec<f64> {
        let (x0, p) = self.input_sizes();
        (x0.iter().chain(&p))
            .map(|&size| audit::gradient_floor(size, loss_tol))
            .collect()
    }

    /// The audit's floors of the tangents of `directions`, in the order of
    /// [`Tangents::flat`].
    fn tangent_floors(
        &self,
        sol: &Solution<N>,
        directions: &[([f64; N], M::P)],
        tangents: &Tangents<N>,
    ) -> Vec<f64> {
        let (x0, p) = self.input_sizes();
        let (rtol, atol) = (self.options.rtol, self.options.atol);
        let tol = |x: &[f64; N]| audit::tolerances(x, rtol, atol);
        let sigma = |(dx0, dp): &([f64; N], M::P)| {
            let dp = crate::flatten(dp);
            (dx0.iter().zip(&x0))
                .chain(dp.iter().zip(&p))
                .fold(0.0_f64, |m, (d, size)| m.max(d.abs() / size))
        };
        let sigmas: Vec<f64> = directions.iter().map(sigma).collect();
        let mut v = Vec::new();
        for s in &sigmas {
            v.extend(audit::tangent_floor(*s, &tol(&sol.final_state)));
        }
        for (s, outs) in sigmas.iter().zip(&tangents.outputs) {
            for y in sol.outputs.iter().take(outs.len()) {
                v.extend(audit::tangent_floor(*s, &tol(y)));
            }
        }
        for (s, evs) in sigmas.iter().zip(&tangents.events) {
            for hit in sol.events.iter().take(evs.len()) {
                // The event's time is held to its own digits.
                v.push(0.0);
                v.extend(audit::tangent_floor(*s, &tol(&hit.x)));
            }
        }
        v
    }

    /// The audit's floors of the sensitivity matrices, column by column.
    fn matrix_floors(&self, sol: &Solution<N>) -> Vec<f64> {
        let (x0, p) = self.input_sizes();
        let tol = audit::tolerances(&sol.final_state, self.options.rtol, self.options.atol);
        (x0.iter().chain(&p))
            .flat_map(|size| audit::tangent_floor(1.0 / size, &tol))
            .collect()
    }

    /// Refuses a pass that gives only the final state's derivatives on a
    /// problem with outputs or events, which it would drop.
    fn plain(&self, pass: &str) -> Result<(), Error> {
        if self.outputs.is_empty() && self.events.is_empty() {
            return Ok(());
        }
        Err(Error::InvalidArgument(format!(
            "{pass} gives the final state's derivatives only, and this problem has {} output \
             times and {} events: take solve() and Run::adjoint, or solve_jvp",
            self.outputs.len(),
            self.events.len()
        )))
    }
}

/// The cotangents of a loss `L` with respect to a run's results, for
/// [`Run::adjoint`]: `∂L/∂x(t_end)`, and, where the loss depends on them,
/// one `∂L/∂y(τₖ)` per output time and one `(∂L/∂t*ⱼ, ∂L/∂x*ⱼ)` per event
/// that fired (`run.events[j]`). Leaving the outputs or the events out says
/// the loss does not depend on them; giving them takes one for each (an
/// empty list for a run with outputs is an error, not zeros).
///
/// With a terminal event the final state is the event's state, and its
/// cotangent includes the motion of the stop time. `Seed::default()` is
/// the zero seed, to start a loss of the outputs or the events alone:
/// `Seed::default().events(&bars)`.
///
/// ```
/// use adrift::ode::Seed;
/// let bars = [[0.5], [1.0]];
/// let seed = Seed::default().outputs(&bars); // a loss of two outputs alone
/// assert_eq!((seed.final_state, seed.events.is_none()), ([0.0], true));
/// ```
#[derive(Clone, Copy, Debug)]
pub struct Seed<'s, const N: usize> {
    pub final_state: [f64; N],
    pub outputs: Option<&'s [[f64; N]]>,
    pub events: Option<&'s [(f64, [f64; N])]>,
    /// The parameters' entries (flattened, in the order of
    /// [`names`](crate::names)) the caller takes from the gradient, where
    /// it takes only some ([`Seed::wanted`]); `None`: all of them.
    pub wanted: Option<&'s [usize]>,
}

// By hand: `[f64; N]` has no `Default` for every `N`.
impl<const N: usize> Default for Seed<'_, N> {
    fn default() -> Self {
        Seed::final_state([0.0; N])
    }
}

impl<'s, const N: usize> Seed<'s, N> {
    /// A loss of the final state alone, `bar = ∂L/∂x(t_end)`.
    pub fn final_state(bar: [f64; N]) -> Self {
        Seed {
            final_state: bar,
            outputs: None,
            events: None,
            wanted: None,
        }
    }

    /// With the outputs' cotangents, one per output time.
    pub fn outputs(mut self, bars: &'s [[f64; N]]) -> Self {
        self.outputs = Some(bars);
        self
    }

    /// With the events' cotangents, one per event that fired.
    pub fn events(mut self, bars: &'s [(f64, [f64; N])]) -> Self {
        self.events = Some(bars);
        self
    }

    /// With the parameters' entries the caller takes from the gradient
    /// (flattened, in the order of [`names`](crate::names)) and the
    /// initial state's, which are always taken: the audit holds these
    /// alone. The others are still computed, on the same steps, but not
    /// audited, so a caller that drops them is not refused for them — a
    /// steer's start time whose derivative is a cancellation to zero
    /// (the test's metrics move with it), say.
    ///
    /// ```
    /// use adrift::ode::Seed;
    /// let seed = Seed::final_state([1.0, 0.0]).wanted(&[0, 2]);
    /// assert_eq!(seed.wanted, Some(&[0, 2][..]));
    /// ```
    pub fn wanted(mut self, entries: &'s [usize]) -> Self {
        self.wanted = Some(entries);
        self
    }
}

impl<const N: usize> From<[f64; N]> for Seed<'_, N> {
    /// A loss of the final state alone ([`Seed::final_state`]).
    fn from(bar: [f64; N]) -> Self {
        Seed::final_state(bar)
    }
}

/// Lifts the audit's floor of each parameter entry the caller does not
/// take (`wanted`; `None`: it takes all), in a gradient's flat order
/// (`x0`'s `N` first): such an entry is held to nothing.
fn unwanted<const N: usize>(floors: &mut [f64], wanted: Option<&[usize]>) {
    let Some(wanted) = wanted else { return };
    for (j, floor) in floors.iter_mut().enumerate().skip(N) {
        if !wanted.contains(&(j - N)) {
            *floor = f64::INFINITY;
        }
    }
}

/// A solved [`Problem`]: its [`Solution`] (read through `Deref`: `run.t`,
/// `run.final_state`, `run.events`, …) and a copy of the problem it
/// solved, which the derivative passes read (the model and the events
/// stay borrowed).
///
/// Under `Method::Auto` (the default) a run may switch between Dopri5 and
/// KenCarp4 part-way ([`Solution::methods`], [`Solution::switches`]);
/// every pass — [`Run::adjoint`], [`Problem::solve_jvp`],
/// [`Problem::solve_adjoint`], [`Run::replay`], [`Run::d_final_d_t_end`]
/// — follows the pieces, so its derivatives are the switched run's
/// exactly. Central differences of whole re-runs may see the steps and the
/// switches move with the parameters, as any adaptive run's steps do.
pub struct Run<'a, M: Rhs<N>, const N: usize> {
    problem: Problem<'a, M, N>,
    solution: Solution<N>,
    /// The audit's run at a tenth of the tolerances (audit.rs), solved by
    /// the first pass that audits and kept for the others.
    audit: OnceLock<Solution<N>>,
}

impl<M: Rhs<N>, const N: usize> Clone for Run<'_, M, N> {
    fn clone(&self) -> Self {
        Run {
            problem: self.problem.clone(),
            solution: self.solution.clone(),
            audit: self.audit.clone(),
        }
    }
}

impl<M: Rhs<N>, const N: usize> std::fmt::Debug for Run<'_, M, N> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Run")
            .field("solution", &self.solution)
            .finish_non_exhaustive()
    }
}

impl<M: Rhs<N>, const N: usize> std::ops::Deref for Run<'_, M, N> {
    type Target = Solution<N>;
    fn deref(&self) -> &Solution<N> {
        &self.solution
    }
}

impl<'a, M: Rhs<N>, const N: usize> Run<'a, M, N> {
    fn new(problem: &Problem<'a, M, N>, solution: Solution<N>) -> Self {
        Run {
            problem: problem.clone(),
            solution,
            audit: OnceLock::new(),
        }
    }

    /// Where this run's derivative passes audit themselves (audit.rs): the
    /// slot that keeps the audit's run, and its problem.
    fn auditor(&self, gain: f64) -> Option<(&OnceLock<Solution<N>>, Problem<'a, M, N>)> {
        let pr = &self.problem;
        if !audit::wanted(pr.method, pr.options.audit, &self.solution, gain) {
            return None;
        }
        audit::tighter(pr).map(|tp| (&self.audit, tp))
    }

    /// The audit's run, solved once and kept (`None`: not audited), for a
    /// pass whose own cancellation is `gain`.
    fn audit_run(&self, gain: f64) -> Result<Option<(Problem<'a, M, N>, &Solution<N>)>, Error> {
        let Some((slot, tp)) = self.auditor(gain) else {
            return Ok(None);
        };
        if slot.get().is_none() {
            let _ = slot.set(audit::run_of(engine::simulate(&tp))?);
        }
        Ok(slot.get().map(|ts| (tp, ts)))
    }

    /// The counts of the audit's run at a tenth of the tolerances, once a
    /// derivative pass has made it (`None`: no pass has audited): what
    /// the audit cost beside [`Solution::stats`], for a caller that holds
    /// its work to a budget.
    ///
    /// ```
    /// # use adrift::{differentiable, rhs};
    /// use adrift::ode::{Audit, Options, Problem, Seed};
    /// #[differentiable]
    /// fn decay(_t: f64, x: [f64; 1], k: &f64) -> [f64; 1] {
    ///     [-k * x[0]]
    /// }
    /// rhs!(Decay = decay; 1, f64);
    /// let opts = Options { audit: Audit::Always, ..Options::default() };
    /// let run = Problem::new(&Decay, (0.0, 1.0), [1.0], 2.0).options(&opts).solve().unwrap();
    /// assert!(run.audit_stats().is_none());
    /// run.adjoint(Seed::final_state([1.0])).unwrap();
    /// assert!(run.audit_stats().unwrap().accepted > run.stats.accepted);
    /// ```
    pub fn audit_stats(&self) -> Option<Stats> {
        self.audit.get().map(|s| s.stats)
    }

    /// The problem this run solved.
    pub fn problem(&self) -> &Problem<'a, M, N> {
        &self.problem
    }

    /// The solution.
    pub fn solution(&self) -> &Solution<N> {
        &self.solution
    }

    /// The solution, without the problem.
    pub fn into_solution(self) -> Solution<N> {
        self.solution
    }

    /// The gradient of a loss of the run's results with respect to `x0`
    /// and `p` ([`Gradient`]), by the discrete adjoint of the steps taken:
    /// the seed ([`Seed`]) gives the loss's cotangents of the final state,
    /// and of the outputs and the events where it depends on them.
    ///
    /// ```
    /// use adrift::{differentiable, event, rhs};
    /// use adrift::ode::{Direction, Event, Options, Problem, Seed};
    ///
    /// #[differentiable]
    /// fn decay(t: f64, x: [f64; 1], k: &f64) -> [f64; 1] {
    ///     [-k * x[0]]
    /// }
    /// rhs!(Decay = decay; 1, f64);
    /// #[differentiable]
    /// fn half(t: f64, x: [f64; 1], k: &f64) -> f64 {
    ///     x[0] - 0.5
    /// }
    /// event!(Half = half; 1, f64);
    ///
    /// // The half-life t* = ln 2 / k, so d t* / d k = −ln 2 / k².
    /// let k = 1.5;
    /// let opts = Options { rtol: 1e-10, atol: 1e-12, ..Options::default() };
    /// let problem = Problem::new(&Decay, (0.0, 2.0), [1.0], k)
    ///     .options(opts)
    ///     .events(&[Event::new(&Half, Direction::Falling)]);
    /// let run = problem.solve().unwrap();
    /// let g = run.adjoint(Seed::final_state([0.0]).events(&[(1.0, [0.0])])).unwrap();
    /// assert!((g.p + 2f64.ln() / (k * k)).abs() < 1e-9);
    /// // A seed must give one cotangent per event that fired, when it gives any:
    /// assert!(run.adjoint(Seed::final_state([0.0]).events(&[])).is_err());
    /// ```
    ///
    /// A loss of the dense outputs, differentiated through the method's
    /// interpolant (Dopri5's continuous extension, KenCarp4's Hermite):
    ///
    /// ```
    /// # use adrift::{differentiable, rhs};
    /// # #[differentiable]
    /// # fn decay(t: f64, x: [f64; 1], k: &f64) -> [f64; 1] {
    /// #     [-k * x[0]]
    /// # }
    /// # rhs!(Decay = decay; 1, f64);
    /// use adrift::ode::{Options, Problem, Seed};
    ///
    /// // Fit k to a trace measured with k = 0.6: L = Σ (y(τ) − data)².
    /// let times = [0.5, 1.0, 1.5];
    /// let data = times.map(|t: f64| (-0.6 * t).exp());
    /// let opts = Options { rtol: 1e-10, atol: 1e-12, ..Options::default() };
    /// let problem = Problem::new(&Decay, (0.0, 2.0), [1.0], 0.5).options(opts).outputs(&times);
    /// let run = problem.solve().unwrap();
    /// let bar: Vec<[f64; 1]> = run.outputs.iter().zip(&data).map(|(y, d)| [2.0 * (y[0] - d)]).collect();
    /// let g = run.adjoint(Seed::default().outputs(&bar)).unwrap();
    /// assert!(g.p < 0.0); // k is too small: raising it lowers the misfit
    /// // The same derivative by forward mode through the dense outputs:
    /// let (_, tan) = problem.solve_jvp(&[([0.0], 1.0)]).unwrap();
    /// let fwd: f64 = tan.outputs[0].iter().zip(&bar).map(|(dy, b)| dy[0] * b[0]).sum();
    /// assert!((g.p - fwd).abs() < 1e-12);
    /// ```
    pub fn adjoint(&self, seed: Seed<'_, N>) -> Result<Gradient<N, M::P>, Error>
    where
        M: RhsVjp<N>,
    {
        let zeros_out;
        let outputs = match seed.outputs {
            Some(bars) => bars,
            None => {
                zeros_out = vec![[0.0; N]; self.output_times.len()];
                &zeros_out
            }
        };
        let zeros_ev;
        let events = match seed.events {
            Some(bars) => bars,
            None => {
                zeros_ev = vec![(0.0, [0.0; N]); self.solution.events.len()];
                &zeros_ev
            }
        };
        let g = adjoint::adjoint_events(
            &self.problem,
            &self.solution,
            seed.final_state,
            outputs,
            events,
        )?;
        // The loss's tolerance, each cotangent at its own state (an
        // event's time cotangent held to its digits).
        let loss_tol = self
            .problem
            .loss_tolerance(&seed.final_state, &self.final_state)
            + (outputs.iter().zip(&self.outputs))
                .map(|(b, y)| self.problem.loss_tolerance(b, y))
                .sum::<f64>()
            + (events.iter().zip(&self.events))
                .map(|((_, b), hit)| self.problem.loss_tolerance(b, &hit.x))
                .sum::<f64>();
        let mut floors = self.problem.gradient_floors(loss_tol);
        unwanted::<N>(&mut floors, seed.wanted);
        let gain = g.gain(&floors, self.problem.options.rtol);
        if let Some((tp, ts)) = self.audit_run(gain)? {
            let again = if ts.events.len() == events.len() && ts.outputs.len() == outputs.len() {
                adjoint::adjoint_events(&tp, ts, seed.final_state, outputs, events)?.flat()
            } else {
                Vec::new()
            };
            let rtol = (self.problem.options.rtol, self.problem.options.audit, gain);
            let (got, again) = (g.flat(), again);
            audit::compare(
                "adjoint",
                rtol,
                &self.solution,
                ts,
                &got,
                &again,
                (&floors, audit::Scale::Each),
            )?;
        }
        Ok(g)
    }

    /// An integral cost `Q = ∫ g(t, x, p) dt` over the run (a
    /// [`cost!`](crate::cost) function) and the gradient of `Q + L(x(t1))`
    /// (`bar = ∂L/∂x(t1)`, or a [`Seed`] of the final state with the
    /// entries wanted, [`Seed::wanted`]; a loss of outputs or events goes
    /// through [`Run::adjoint`]).
    pub fn adjoint_integral<'s, G: CostVjp<N, P = M::P>>(
        &self,
        g: &G,
        seed: impl Into<Seed<'s, N>>,
    ) -> Result<(f64, Gradient<N, M::P>), Error>
    where
        M: RhsVjp<N>,
    {
        let seed = seed.into();
        if seed.outputs.is_some() || seed.events.is_some() {
            return Err(Error::InvalidArgument(
                "adjoint_integral takes the final state's cotangent alone: add a loss of the \
                 outputs or the events with Run::adjoint, whose gradient sums with this one"
                    .into(),
            ));
        }
        let bar = seed.final_state;
        let (q, grad) = adjoint::adjoint_integral(&self.problem, g, &self.solution, bar)?;
        let o = &self.problem.options;
        let span = (self.span.1 - self.span.0).abs();
        let q_tol = o.rtol * q.abs() + o.atol * span;
        let loss_tol = self.problem.loss_tolerance(&bar, &self.final_state) + q_tol;
        let mut floors = self.problem.gradient_floors(loss_tol);
        unwanted::<N>(&mut floors, seed.wanted);
        let gain = grad.gain(&floors, o.rtol);
        if let Some((tp, ts)) = self.audit_run(gain)? {
            let (q_again, again) = adjoint::adjoint_integral(&tp, g, ts, bar)?;
            let (mut got, mut want) = (grad.flat(), again.flat());
            got.push(q);
            want.push(q_again);
            let rtol = (self.problem.options.rtol, self.problem.options.audit, gain);
            floors.push(q_tol);
            audit::compare(
                "adjoint_integral",
                rtol,
                &self.solution,
                ts,
                &got,
                &want,
                (&floors, audit::Scale::Each),
            )?;
        }
        Ok((q, grad))
    }

    /// The run's step sequence replayed (its exact step sizes, no error
    /// control) from `x0` with parameters `p`: the discrete map whose
    /// exact derivatives the passes compute, for checking them by finite
    /// differences with frozen steps.
    /// Gives the final state, the outputs and each event's `(t*, x*)`.
    ///
    /// ```
    /// # use adrift::{differentiable, rhs};
    /// use adrift::ode::{Problem, Seed};
    /// # #[differentiable]
    /// # fn decay(t: f64, x: [f64; 1], k: &f64) -> [f64; 1] {
    /// #     [-k * x[0]]
    /// # }
    /// # rhs!(Decay = decay; 1, f64);
    /// let problem = Problem::new(&Decay, (0.0, 2.0), [1.0], 0.5);
    /// let run = problem.solve().unwrap();
    /// assert_eq!(run.replay([1.0], &0.5).unwrap().0, run.final_state);
    /// let x_at = |k: f64| run.replay([1.0], &k).unwrap().0[0];
    /// let fd = (x_at(0.5 + 1e-6) - x_at(0.5 - 1e-6)) / 2e-6;
    /// let g = run.adjoint(Seed::final_state([1.0])).unwrap();
    /// assert!((fd - g.p).abs() < 1e-8);
    /// ```
    #[allow(clippy::type_complexity)]
    pub fn replay(
        &self,
        x0: [f64; N],
        p: &M::P,
    ) -> Result<([f64; N], Vec<[f64; N]>, Vec<(f64, [f64; N])>), Error> {
        super::replay::replay(&self.problem, &self.solution, x0, p)
    }

    /// `∂x(t1)/∂t1` of the discrete solution: the earlier steps frozen, the
    /// last step's size (and its stage times) moving with `t1`. For a loss
    /// `L(x(t1))`, `dL/dt1 = ∂L/∂x(t1) · d_final_d_t_end()`. A run a
    /// terminal event stopped is refused (its end is the event's).
    ///
    /// ```
    /// # use adrift::{differentiable, rhs};
    /// use adrift::ode::{Method, Problem};
    /// # #[differentiable]
    /// # fn decay(t: f64, x: [f64; 1], k: &f64) -> [f64; 1] {
    /// #     [-k * x[0]]
    /// # }
    /// # rhs!(Decay = decay; 1, f64);
    /// let run = Problem::new(&Decay, (0.0, 1.0), [1.0], 2.0).method(Method::Rk4).solve().unwrap();
    /// // dx/dt1 = ẋ(t1) = −k x(t1), to the method's accuracy.
    /// let dx = run.d_final_d_t_end().unwrap();
    /// assert!((dx[0] + 2.0 * run.final_state[0]).abs() < 1e-6);
    /// ```
    pub fn d_final_d_t_end(&self) -> Result<[f64; N], Error>
    where
        M: RhsJvp<N>,
    {
        let dx = sens::d_final_d_t_end(&self.problem, &self.solution)?;
        // Its one step's size moves: no parts to cancel.
        if let Some((tp, ts)) = self.audit_run(0.0)? {
            let again = sens::d_final_d_t_end(&tp, ts)?;
            let rtol = (self.problem.options.rtol, self.problem.options.audit, 0.0);
            // The last step's derivative in its size is the slope to within
            // (order + 1) times its local error over its size: a move
            // below ten times that is the step's own resolution of t1.
            let span = (self.span.1 - self.span.0).abs();
            let last = (self.h.last().copied()).unwrap_or(span / self.steps().max(1) as f64);
            let o = &self.problem.options;
            let tol = audit::tolerances(&self.final_state, o.rtol, o.atol);
            let floor = audit::tangent_floor(10.0 / last, &tol);
            audit::compare(
                "d_final_d_t_end",
                rtol,
                &self.solution,
                ts,
                &dx,
                &again,
                (&floor, audit::Scale::Each),
            )?;
        }
        Ok(dx)
    }
}
