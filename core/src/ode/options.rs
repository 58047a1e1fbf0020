//! What a run is asked to do and what it cost: the method, the tolerances
//! and limits ([`Options`], checked by [`Options::validate`]), and the
//! counts that pin a run's cost ([`Stats`]).

use crate::error::{Error, num};

/// A Runge–Kutta method.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Forward Euler, fixed step `Options::step`.
    Euler,
    /// Heun (explicit trapezoidal), fixed step.
    Heun,
    /// Classical RK4, fixed step.
    Rk4,
    /// Dormand–Prince 5(4) with error control and dense output.
    Dopri5,
    /// For stiff problems: Kennedy & Carpenter's ESDIRK4(3)6L\[2\]SA (the
    /// implicit half of KenCarp4), L-stable, with error control and a
    /// cubic Hermite dense output. Each implicit stage is solved by Newton's
    /// method on the model's exact Jacobian (from its JVP), and the
    /// derivative passes differentiate the converged stages by the implicit
    /// function theorem: the model needs forward mode (`rhs!` gives it).
    KenCarp4,
    /// Dopri5 where it is cheaper, KenCarp4 where the run is stiff, switched
    /// part-way (auto.rs). Where the stability limit would hold Dopri5 to
    /// more than [`AUTO_STEPS`](super::AUTO_STEPS) steps — by the modes of
    /// `∂f/∂x` at `t0`, or by Dopri5's probe finding it at the limit for
    /// [`AUTO_STREAK`](super::AUTO_STREAK) steps on the way — a trial of a
    /// few KenCarp4 steps decides, and the run goes on with KenCarp4 if its
    /// steps are longer than Dopri5's by more than its cost a step; a
    /// KenCarp4 piece goes back to Dopri5 where the modes no longer hold
    /// Dopri5 back. The steps taken are kept, [`Solution::switches`] says
    /// where the method changed, and the derivative passes chain the
    /// pieces: the derivatives are those of the steps each method took.
    /// `max_steps` is the whole run's budget over its pieces (the trials'
    /// steps are counted apart, in `Stats::discarded_steps`). The choice
    /// is a measured heuristic: where it misses a stiffness (steps held
    /// below 80 % of Dopri5's limit, `Stats::stiff_steps` low, many steps
    /// for a smooth solution), name `Method::KenCarp4`.
    /// KenCarp4 needs the model's forward mode (`rhs!`); a model without
    /// it runs Dopri5.
    ///
    /// [`Solution::switches`]: super::Solution::switches
    Auto,
}

impl Method {
    /// Whether the method has a dense output (output times, events).
    pub fn has_dense(self) -> bool {
        matches!(self, Method::Dopri5 | Method::KenCarp4 | Method::Auto)
    }
}

/// When a derivative pass checks its result against the same pass on a run
/// at a tenth of the tolerances ([`Options::audit`]; audit.rs).
///
/// ```
/// # use adrift::{differentiable, rhs};
/// use adrift::ode::{Audit, Options, Problem, Seed};
/// # #[differentiable]
/// # fn decay(t: f64, x: [f64; 1], k: &f64) -> [f64; 1] {
/// #     [-k * x[0]]
/// # }
/// # rhs!(Decay = decay; 1, f64);
/// let always = Options { audit: Audit::Always, ..Options::default() };
/// let run = Problem::new(&Decay, (0.0, 1.0), [1.0], 1.0).options(always).solve().unwrap();
/// // d x(1)/d k = −e^{−1}: the audit's run agrees, so the pass returns it.
/// let g = run.adjoint(Seed::final_state([1.0])).unwrap();
/// assert!((g.p + (-1.0_f64).exp()).abs() < 1e-5);
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Audit {
    /// Where the run shows a sign that its derivatives may not be the
    /// solution's: the probe's tangent grew more than
    /// [`AUDIT_GAIN`](super::AUDIT_GAIN) times past its final size
    /// ([`Solution::probe_gain`](super::Solution::probe_gain): a jump of a
    /// relaxation oscillation, a transient that cancels), or some of the
    /// steps were implicit (KenCarp4's error estimate weighs a
    /// parameter's tangent through the probe alone; on a lightly damped
    /// oscillator at rest its derivative was 3700× rtol off), or
    /// [`AUTO_STREAK`](super::AUTO_STREAK) or more of Dopri5's steps were
    /// held by its stability limit rather than by the state's error
    /// (`Stats::stiff_steps`: there the tangent of a fast, lightly damped
    /// mode the state does not excite goes unresolved — a quarter car's
    /// wheel hop at rest, 23× off; a car's step steer has a few such steps
    /// as it settles, and is not audited), or the pass's own derivatives
    /// cancel: a parameter's tangent peaks far above its final size, or
    /// the adjoint's parts outweigh its gradient, past
    /// [`AUDIT_GAIN`](super::AUDIT_GAIN) in the audit's terms (a quarter
    /// car over a bump, its wheel's derivative in its mass 3340·rtol off;
    /// [`Seed::wanted`](super::Seed::wanted) names the entries a caller
    /// takes).
    #[default]
    Auto,
    /// On every derivative pass of an adaptive run.
    Always,
    /// On every derivative pass of an adaptive run, accepting a result that
    /// moves by up to this much of its size (each derivative's own, a
    /// forward tangent's largest over the run), beyond the same
    /// floor as `Auto`'s (a move that changes the state by less than its
    /// tolerance for a change of the inputs by their own size) (where the
    /// derivative's error does not fall with the tolerance — through a
    /// relaxation oscillation's jumps it fell 100× slower than the
    /// state's — and a derivative to a few digits is what is wanted).
    Within(f64),
    /// Never: the passes return the derivative of the steps taken as it
    /// is (check it against central differences of whole re-runs).
    Off,
}

/// Solver options; `Options::default()` gives rtol 1e-6, atol 1e-9.
///
/// ```
/// # use adrift::{differentiable, rhs};
/// use adrift::ode::{Method, Options, Problem};
/// # #[differentiable]
/// # fn decay(t: f64, x: [f64; 1], k: &f64) -> [f64; 1] {
/// #     [-k * x[0]]
/// # }
/// # rhs!(Decay = decay; 1, f64);
/// let run = |method, opts: &Options| Problem::new(&Decay, (0.0, 1.0), [1.0], 1.0).method(method).options(opts).solve();
/// // Tighter tolerances, more Dopri5 steps:
/// let tight = Options { rtol: 1e-10, atol: 1e-12, ..Options::default() };
/// let (a, b) = (run(Method::Dopri5, &tight), run(Method::Dopri5, &Options::default()));
/// assert!(a.unwrap().steps() > b.unwrap().steps());
/// // The fixed-step methods take `step`:
/// let rk4 = Options { step: 0.1, ..Options::default() };
/// assert_eq!(run(Method::Rk4, &rk4).unwrap().steps(), 10);
/// // Invalid options are an error, not a panic:
/// let bad = Options { rtol: -1.0, ..Options::default() };
/// assert!(matches!(run(Method::Dopri5, &bad), Err(adrift::Error::InvalidOption(_))));
/// ```
#[derive(Clone, Debug)]
pub struct Options {
    pub rtol: f64,
    pub atol: f64,
    /// The step of the fixed-step methods (the last one shortened to end
    /// exactly at `t1`, or stretched to it where less than 1 % of a step
    /// would be left; likewise onto each breakpoint).
    pub step: f64,
    /// The first step of the adaptive methods (`None`: Hairer's initial step
    /// selection).
    pub h0: Option<f64>,
    pub max_step: f64,
    pub min_step: f64,
    pub max_steps: usize,
    /// What one KenCarp4 step of a [`Method::Auto`] run counts for against
    /// `max_steps` (1 by default: a step is a step; at least 1). A caller
    /// holding a run to a budget of work sets it to KenCarp4's cost a step
    /// over Dopri5's (3–7× with the adjoint gradient), so that a run that
    /// switches spends no more than one that does not. A Dopri5 attempt
    /// that runs out before Auto's watch decides hands the run to KenCarp4
    /// from `t0` with `max_steps` of its own, so such a run's worst is
    /// twice that work.
    pub stiff_step_weight: f64,
    pub safety: f64,
    pub min_factor: f64,
    pub max_factor: f64,
    /// In forward sensitivity runs, let the tangents join the error norm
    /// (as SciML does by default): steps are then chosen so that the
    /// sensitivities, not only the states, meet the tolerances. Off by
    /// default, so a sensitivity run takes the primal's steps.
    pub tangent_error_control: bool,
    /// Store at most this many states for the adjoint (≥ 2), thinning them
    /// online (the step count is not known in advance): the reverse pass
    /// recomputes the rest (see adjoint.rs). `None`: store every state. A
    /// budget so small that the reverse pass would replay a step more than
    /// [`MAX_REPLAYS`](super::MAX_REPLAYS) times (and over
    /// [`MAX_REPLAYED`](super::MAX_REPLAYED) steps in all) is refused by
    /// the adjoint, with the budget that would do.
    pub max_checkpoints: Option<usize>,
    /// The most bytes [`Problem::solve_adjoint`](super::Problem::solve_adjoint)
    /// keeps of the stages' pullbacks from the forward pass; a run that
    /// would need more recomputes them in the reverse pass instead, as
    /// [`Run::adjoint`](super::Run::adjoint) does.
    pub max_tape_bytes: usize,
    /// Carry a probe tangent through every step and hold its error to the
    /// tolerances too, so that the steps the derivative passes freeze
    /// resolve every mode of `∂f/∂x`, not only those the state excites
    /// (see the guide, "Derivatives that are the solution's"): for Dopri5
    /// and KenCarp4 it joins the step controller; for the fixed-step
    /// methods it watches for a step past a mode's stability limit, and
    /// the derivative passes are then refused ([`Error::UnstableStep`]).
    /// On by default; it needs [`Rhs::state_jvp`](super::Rhs::state_jvp)
    /// (`rhs!` models have it; without it the derivative passes return
    /// [`Error::UncheckedSteps`]). Its cost: on a non-stiff car, 1.12× the
    /// gradient; KenCarp4's primal takes a Jacobian per stage for it. Off,
    /// the derivative passes return the exact derivative of the discrete
    /// map, which where the steps are limited by stability rather than
    /// accuracy (a model started at an equilibrium of a fast mode) can be
    /// far from the solution's.
    pub probe: bool,
    /// Whether a derivative pass of an adaptive run ([`Audit`]) repeats
    /// itself on a run at a tenth of `rtol` and `atol` and compares: a
    /// result that moves by more than the run's tolerance
    /// ([`AUDIT_RTOLS`](super::AUDIT_RTOLS)` · rtol` of its largest
    /// component, or ten times the primal's own move, whichever is larger,
    /// beyond a floor that changes the state by less than that for a
    /// change of the inputs by their own size) is not the solution's
    /// derivative, and the pass returns [`Error::UnresolvedDerivative`]
    /// with the move it measured and a tolerance to try. The audit's run is
    /// kept with the [`Run`](super::Run), for its other passes. Where it
    /// runs it costs that run and its pass (a solve and its gradient took
    /// 2.3–2.6× their time without it); [`Audit::Auto`] (the default) runs
    /// it only where the run shows a risk.
    pub audit: Audit,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            rtol: 1e-6,
            atol: 1e-9,
            step: 1e-2,
            h0: None,
            max_step: f64::INFINITY,
            min_step: 0.0,
            max_steps: 1_000_000,
            stiff_step_weight: 1.0,
            safety: 0.9,
            min_factor: 0.2,
            max_factor: 10.0,
            tangent_error_control: false,
            max_checkpoints: None,
            max_tape_bytes: 64 << 20,
            probe: true,
            audit: Audit::Auto,
        }
    }
}

/// The most steps [`Options::max_steps`] may allow: a run that needs more is
/// a problem to rescale or a stiff one, and a larger cap only turns an
/// error into a wait measured in hours.
pub const MAX_STEPS_LIMIT: usize = 100_000_000;

/// The largest accepted relative tolerance (exclusive): a relative error
/// of 100 % or more resolves nothing.
pub const RTOL_LIMIT: f64 = 1.0;

/// The largest accepted absolute tolerance, in the state's own units: a
/// larger one switches error control off for any state of ordinary size
/// (rescale the state instead).
pub const ATOL_LIMIT: f64 = 1e6;

impl Options {
    /// Checks the options: `0 ≤ rtol < 1`, `0 ≤ atol ≤ 1e6`, not both 0;
    /// `1 ≤ max_steps ≤ 10⁸`; positive steps; `max_checkpoints ≥ 2` (any
    /// larger budget works: beyond the step count it stores every state).
    ///
    /// ```
    /// use adrift::ode::Options;
    /// assert!(Options::default().validate().is_ok());
    /// assert!(Options { rtol: 1e300, atol: 1e300, ..Options::default() }.validate().is_err());
    /// assert!(Options { max_steps: usize::MAX, ..Options::default() }.validate().is_err());
    /// use adrift::ode::Audit;
    /// assert!(Options { audit: Audit::Within(f64::NAN), ..Options::default() }.validate().is_err());
    /// // atol = 0 is pure relative error control:
    /// assert!(Options { atol: 0.0, ..Options::default() }.validate().is_ok());
    /// ```
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |what: String| Err(Error::InvalidOption(what));
        if !(self.rtol >= 0.0 && self.rtol < RTOL_LIMIT) {
            return bad(format!("rtol must be in [0, 1) (got {})", num(self.rtol)));
        }
        if !(self.atol >= 0.0 && self.atol <= ATOL_LIMIT) {
            return bad(format!("atol must be in [0, 1e6] (got {})", num(self.atol)));
        }
        if self.rtol + self.atol <= 0.0 {
            return bad("rtol and atol must not both be zero".into());
        }
        if !(self.step.is_finite() && self.step > 0.0) {
            return bad(format!(
                "step must be finite and positive (got {})",
                num(self.step)
            ));
        }
        if let Some(h) = self.h0
            && !(h.is_finite() && h > 0.0)
        {
            return bad(format!("h0 must be finite and positive (got {})", num(h)));
        }
        if !(self.max_step > 0.0) || !(self.min_step >= 0.0) || self.min_step > self.max_step {
            return bad("need 0 <= min_step <= max_step and max_step > 0".into());
        }
        if !(0.0 < self.safety
            && self.safety <= 1.0
            && 0.0 < self.min_factor
            && self.min_factor <= 1.0
            && self.max_factor >= 1.0
            && self.max_factor.is_finite())
        {
            return bad("need 0 < safety <= 1, 0 < min_factor <= 1 <= max_factor < inf".into());
        }
        if self.max_steps == 0 || self.max_steps > MAX_STEPS_LIMIT {
            return bad(format!(
                "max_steps must be in [1, {MAX_STEPS_LIMIT}] (got {})",
                self.max_steps
            ));
        }
        if !(1.0..=1e6).contains(&self.stiff_step_weight) {
            return bad(format!(
                "stiff_step_weight is what a KenCarp4 step counts for in Dopri5 steps, in [1, 1e6] \
                 (got {})",
                num(self.stiff_step_weight)
            ));
        }
        if self.max_checkpoints.is_some_and(|b| b < 2) {
            return bad("max_checkpoints must be at least 2".into());
        }
        // An infinite move accepts anything at the audit's cost: that is
        // Audit::Off, and says so.
        if let Audit::Within(tol) = self.audit
            && !(tol.is_finite() && tol >= 0.0)
        {
            return bad(format!(
                "Audit::Within takes the move a derivative may make, a finite number >= 0 (got \
                 {}); Audit::Off takes no audit",
                num(tol)
            ));
        }
        Ok(())
    }
}

/// Counts that pin the cost of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stats {
    pub accepted: usize,
    pub rejected: usize,
    pub rhs_evals: usize,
    pub jvp_evals: usize,
    pub vjp_evals: usize,
    /// Implicit methods: Jacobians formed (`N` JVPs each, counted in
    /// `jvp_evals`), LU factorisations, and Newton iterations.
    pub jacobians: usize,
    pub factorizations: usize,
    pub newton_iterations: usize,
    /// The probe's JVPs (and, for an implicit method, the `N` of each
    /// stage's Jacobian), counted apart from the passes' own.
    pub probe_evals: usize,
    /// Accepted explicit steps near the edge of the method's stability
    /// region by the last two stages of the probe or of the state
    /// (`h‖Δk‖/‖ΔY‖ > 0.8 × 3.3`, the estimate of Hairer's dopri5.f, at no
    /// cost), or by the fastest mode at `t0` (`h|λ|` within 10 % of the
    /// 3.0 the probe holds the steps to, [`Options::probe`]): most of the
    /// steps there means a stiff run —
    /// take KenCarp4 or `Method::Auto` (or, with a mode at rest and no
    /// derivative to take, the probe off).
    pub stiff_steps: usize,
    /// [`Method::Auto`]'s lost work: the KenCarp4 steps of its trials
    /// (tried or accepted), and the steps of a Dopri5 attempt that ran out
    /// of `max_steps` before its watch decided (KenCarp4 then runs from
    /// `t0`). Not in the other
    /// counts, which are the returned run's.
    pub discarded_steps: usize,
    /// The steps (accepted and rejected) taken by KenCarp4, of those in
    /// `accepted` and `rejected`: a switched run's share of the costlier
    /// method.
    pub implicit_steps: usize,
}

impl Stats {
    /// The counts of two runs (or two pieces of one) together.
    pub(crate) fn add(&mut self, o: &Stats) {
        self.accepted += o.accepted;
        self.rejected += o.rejected;
        self.rhs_evals += o.rhs_evals;
        self.jvp_evals += o.jvp_evals;
        self.vjp_evals += o.vjp_evals;
        self.jacobians += o.jacobians;
        self.factorizations += o.factorizations;
        self.newton_iterations += o.newton_iterations;
        self.probe_evals += o.probe_evals;
        self.stiff_steps += o.stiff_steps;
        self.discarded_steps += o.discarded_steps;
        self.implicit_steps += o.implicit_steps;
    }
}
