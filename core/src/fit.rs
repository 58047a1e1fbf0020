//! Fitting a simulation's parameters to sampled outputs: Levenberg–Marquardt
//! (MINPACK's, from the `levenberg-marquardt` crate) fed by exact
//! Jacobians of the residuals.
//!
//! Each evaluation is one run with forward sensitivities in every free
//! parameter ([`Problem::solve_jvp`](crate::ode::Problem::solve_jvp), the
//! directions in one pass): the outputs `y_c(t_i, x(t_i), p)` at the sample times come
//! from the dense output, and `∂y/∂θ = ∂y/∂x · ∂x/∂θ + ∂y/∂p · ∂p/∂θ`.
//! The derivatives are those of the discrete solution — what the solver
//! computed — so the Jacobian is exact, not a finite difference.
//!
//! Why forward mode by default: Levenberg–Marquardt needs the whole
//! `m × n` Jacobian. Forward sensitivities give it a column per parameter,
//! all in one run; the discrete adjoint gives a row per residual, one
//! backward sweep of the whole run each ([`Jacobian::Adjoint`]). A fit has
//! more residuals than parameters (`m > n`, or there are no standard
//! errors), so columns are the cheaper way to `J` whatever `n` is, and the
//! adjoint's cost grows with `m`: `cargo bench -p adrift-tests --bench
//! perf` measures both on the sedan's 300-residual fit, the adjoint rows
//! costing 136 times the forward columns at 3 parameters and 86 times at
//! 15 (about 0.16 ms a sweep there). The adjoint rows are exact too and
//! agree with the columns to round-off — which checks the implementation
//! of the two passes against each other, not that either is the
//! solution's derivative: both differentiate the same frozen steps, so
//! they agree even when both are wrong. That the steps are ones on which
//! the derivative is the solution's is the probe's work
//! ([`Options::probe`](crate::ode::Options::probe)) and the audit's
//! ([`Options::audit`](crate::ode::Options::audit)), and only central
//! differences of whole re-runs check it from outside. The audit checks
//! the Jacobian at the fit, which the standard errors are read from; the
//! trial points on the way take the frozen steps' Jacobian as it is (it
//! only steers the steps: a decay's fit from far off passed through
//! points where the state fell far below `atol` and the Jacobian moved
//! 4e-4 between the audit's runs, and still converged to 1e-8). The adjoint's own
//! place is the gradient of one scalar in every parameter at once, which
//! is what [`crate::optimise`] consumes.
//!
//! A trial step at which the model cannot be run (the run fails, or a
//! residual is not finite) is rejected as a step that raised the cost would
//! be: the trust region shrinks and the fit goes on from the last good
//! point ([`Fitted::rejected`] counts them). A start that cannot be run is
//! an error at once; so is a fit that stops where a Gauss–Newton step
//! would still remove more than 1e-6 of the cost (against such trials, or
//! where the data do not bound the parameters and the cost falls on
//! forever): a point on a slope is not a fit.
//!
//! Bounds are a change of variable (as in [`crate::optimise`]: a parameter
//! in `[lo, hi]` is `lo + (hi − lo)(1 + sin z)/2` of an unbounded `z`; a
//! bound is reached, never crossed, and a start on one is moved 1e-6 of
//! the range inside; a parameter a bound holds, within 1e-4 of the range
//! from it with the cost still falling outward, is named). At the solution, with `r` the weighted residuals, `J` their
//! Jacobian in the parameters themselves and `m` residuals, the standard
//! errors are the square roots of the diagonal of `s² (JᵀJ)⁺`,
//! `s² = rᵀr/(m − rank J)`, and a pair whose correlation passes 0.95 in
//! magnitude is not identifiable from these data. `JᵀJ` is taken with its
//! columns scaled to unit norm, so that whether a parameter counts as
//! determined (a singular value above 1e-13 of the largest) does not
//! depend on its units.

use crate::Tangent;
use crate::bounds::{inverse, on_bound, transform};
use crate::ode::{self, Audit, Event, Method, Options, RhsJvp, RhsVjp, Seed, Solution};
use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt, TerminationReason};
use nalgebra::{DMatrix, DVector, Dyn, Owned};
use std::cell::RefCell;

/// A channel's output `y(t, x, p)` with its gradient `(∂y/∂x, ∂y/∂p)` —
/// from a `#[differentiable]` function's `_vjp` with weight 1, whose
/// `(y, (∂y/∂t, ∂y/∂x, ∂y/∂p))` it takes without `∂y/∂t` (the sample times
/// are fixed): `|t, x, p| { let (y, (_, dx, dp)) = f_vjp(t, *x, p, 1.0); (y, dx, dp) }`.
pub type Output<'a, const N: usize, P> = &'a dyn Fn(f64, &[f64; N], &P) -> (f64, [f64; N], P);

/// One measured channel: a model output and its samples.
pub struct Channel<'a, const N: usize, P> {
    pub name: String,
    pub output: Output<'a, N, P>,
    /// One measured value per sample time.
    pub data: Vec<f64>,
    /// The residuals' weight (`1/σ` of the channel's noise: the channels'
    /// units then cancel).
    pub weight: f64,
}

/// An output at an event `y(t*, x*, p)` with its gradient
/// `(y, ∂y/∂t, ∂y/∂x, ∂y/∂p)`. The time enters too: an event's time moves
/// with the parameters, so a `∂y/∂t` left at 0 for an output that depends
/// on `t` gives a wrong Jacobian row that both modes agree on. Take it
/// from a `#[differentiable]` function's `_vjp` at weight 1, which
/// returns `(y, (∂y/∂t, ∂y/∂x, ∂y/∂p))`:
///
/// ```
/// use adrift::{differentiable, Tangent};
/// #[derive(Clone, Copy, Tangent)]
/// struct Car { v0: f64 }
/// /// The mean deceleration to a stop at `t`.
/// #[differentiable]
/// fn mean_decel(t: f64, _x: [f64; 2], p: &Car) -> f64 {
///     p.v0 / t
/// }
/// let output = |t: f64, x: &[f64; 2], p: &Car| {
///     let (y, (dt, dx, dp)) = mean_decel_vjp(t, *x, p, 1.0);
///     (y, dt, dx, dp)
/// };
/// let hit: adrift::fit::HitOutput<2, Car> = &output;
/// let (y, dt, _, dp) = hit(2.0, &[0.0; 2], &Car { v0: 20.0 });
/// assert_eq!((y, dt, dp.v0), (10.0, -5.0, 0.5));
/// ```
pub type HitOutput<'a, const N: usize, P> =
    &'a dyn Fn(f64, &[f64; N], &P) -> (f64, f64, [f64; N], P);

/// What a [`Mark`] measured at its event.
pub enum Quantity<'a, const N: usize, P> {
    /// The event's time `t*` (a stopping time, the moment a wheel locks).
    Time,
    /// An output of the event state (a stopping distance).
    Output(HitOutput<'a, N, P>),
}

/// One measured event: when, or in what state, the run reached it — a
/// measured stop, say, as a terminal event of [`Problem::events`]. Its
/// residual is `weight · (quantity − data)`, with the derivative of the
/// event's time and state by the implicit function theorem at the root.
///
/// ```
/// use adrift::fit::{fit, Free, Jacobian, Mark, Problem, Quantity};
/// use adrift::ode::{Direction, Event, Method, Options};
/// use adrift::{differentiable, event, rhs, Tangent};
///
/// #[derive(Clone, Copy, Debug, Tangent)]
/// struct Drop { g: f64, drag: f64 }
/// #[differentiable]
/// fn fall(_t: f64, x: [f64; 2], p: &Drop) -> [f64; 2] {
///     [x[1], -p.g + p.drag * x[1] * x[1]]
/// }
/// rhs!(Fall = fall; 2, Drop);
/// #[differentiable]
/// fn floor(_t: f64, x: [f64; 2], _p: &Drop) -> f64 {
///     x[0]
/// }
/// event!(Floor = floor; 2, Drop);
///
/// // Dropped from a height h: the measured impact time and speed.
/// let speed = |_t: f64, x: &[f64; 2], _p: &Drop| (x[1], 0.0, [0.0, 1.0], Drop::zero());
/// let mark = |quantity, data| Mark { name: "impact".into(), event: 0, occurrence: 0, quantity, data, weight: 1.0 };
/// let problem = |h: f64, t: f64, v: f64| Problem {
///     model: &Fall,
///     span: (0.0, 10.0),
///     x0: [h, 0.0],
///     times: vec![],
///     channels: vec![],
///     events: vec![Event::terminal(&Floor, Direction::Falling)],
///     marks: vec![mark(Quantity::Time, t), mark(Quantity::Output(&speed), v)],
///     free: vec![Free { name: "g".into(), bounds: None }],
///     method: Method::Dopri5,
///     options: Options { rtol: 1e-12, atol: 1e-12, ..Options::default() },
///     jacobian: Jacobian::Forward,
/// };
/// // Without drag, t* = √(2h/g) and v* = −√(2gh): g = 9.81 back from its marks.
/// let (h, g) = (2.0, 9.81_f64);
/// let f = fit(&problem(h, (2.0 * h / g).sqrt(), -(2.0 * g * h).sqrt()), &Drop { g: 5.0, drag: 0.0 }).unwrap();
/// assert!((f.values[0] - g).abs() < 1e-8);
/// ```
pub struct Mark<'a, const N: usize, P> {
    pub name: String,
    /// Which of [`Problem::events`] it is.
    pub event: usize,
    /// Which of that event's crossings, in time order (0: the first;
    /// only crossings in the event's [`Direction`](crate::ode::Direction)
    /// count, as only they fire).
    pub occurrence: usize,
    pub quantity: Quantity<'a, N, P>,
    /// The measured value.
    pub data: f64,
    /// `1/σ` of its noise.
    pub weight: f64,
}

/// A parameter to fit, by the name [`crate::names`] gives it, with optional
/// bounds.
#[derive(Clone, Debug, PartialEq)]
pub struct Free {
    pub name: String,
    pub bounds: Option<(f64, f64)>,
}

/// How a fit forms the residuals' Jacobian. Both ways are exact
/// derivatives of the discrete solution and agree to round-off.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Jacobian {
    /// A column per free parameter: one run carrying a forward-sensitivity
    /// direction for each. The cheaper way whenever there are more
    /// residuals than parameters, which a fit needs.
    #[default]
    Forward,
    /// A row per residual: one plain run, then one discrete-adjoint sweep
    /// of the whole run for each residual ([`Run::adjoint`](crate::ode::Run::adjoint)
    /// with the residual's cotangent at its sample). Its cost grows with the number
    /// of residuals `m`, and with what each sweep costs: the replays a
    /// `max_checkpoints` budget needs, a linear solve per stage for
    /// KenCarp4. Use it to check the forward Jacobian by an independent
    /// mode, on few samples.
    Adjoint,
}

/// What to fit: the model's run, the sample times, the channels, the
/// measured events and the free parameters; the rest of the parameters
/// stay as `start` has them.
pub struct Problem<'a, M: RhsJvp<N>, const N: usize> {
    pub model: &'a M,
    pub span: (f64, f64),
    pub x0: [f64; N],
    /// The sample times, increasing, inside `span` (and before a terminal
    /// event's stop: a run that stops before a sample cannot be compared
    /// with it, and is refused).
    pub times: Vec<f64>,
    pub channels: Vec<Channel<'a, N, M::P>>,
    /// The events the run watches; a terminal one ends it (a measured
    /// stop).
    pub events: Vec<Event<'a, N, M::P>>,
    /// The measured events, residuals after the channels'.
    pub marks: Vec<Mark<'a, N, M::P>>,
    pub free: Vec<Free>,
    pub method: Method,
    pub options: Options,
    /// Forward columns (the default) or adjoint rows.
    pub jacobian: Jacobian,
}

impl<'a, M: RhsJvp<N>, const N: usize> Problem<'a, M, N> {
    /// The run at parameters `p`: the model's, over the span, sampled at
    /// the sample times, watching the events.
    fn run_at(&self, p: &M::P, audit: Audit) -> ode::Problem<'a, M, N> {
        let options = Options {
            audit,
            ..self.options.clone()
        };
        ode::Problem::new(self.model, self.span, self.x0, *p)
            .method(self.method)
            .options(options)
            .outputs(&self.times)
            .events(&self.events)
    }
}

/// The fit and what it says about the data.
#[derive(Clone, Debug)]
pub struct Fitted<P> {
    /// The parameters with the fitted values in place.
    pub params: P,
    /// The free parameters' fitted values and standard errors, in order.
    pub values: Vec<f64>,
    pub standard_errors: Vec<f64>,
    /// Their correlation matrix: that of `(JᵀJ + εD²)⁻¹` as `ε → 0` (`D`
    /// the columns' norms), so defined for an exact fit and for parameters
    /// the data do not determine: ±1 between two determined only together
    /// (the sign of their trade-off: −1 for a product of two positive
    /// parameters), 0 between one of those and a determined one.
    pub correlation: Vec<Vec<f64>>,
    /// Pairs `(i, j, ρ)` with `|ρ| > 0.95`: not identifiable from these data.
    pub unidentifiable: Vec<(usize, usize, f64)>,
    /// Parameters the data do not determine, alone or with others (`JᵀJ`
    /// singular in their directions: their standard error is infinite).
    /// Two that the model uses only as a product are both here, and their
    /// pair is in `unidentifiable` with `ρ = ±1`.
    pub uninformed: Vec<usize>,
    /// Parameters a bound holds: within 1e-4 of the range from it, with the
    /// cost still falling outward (their standard error assumes them free,
    /// which they are not).
    pub at_bound: Vec<usize>,
    /// The unweighted residuals' RMS per channel, then each mark's
    /// unweighted misfit `|quantity − data|`.
    pub rms: Vec<f64>,
    /// `½ Σ r²` of the weighted residuals.
    pub cost: f64,
    /// Residual evaluations by Levenberg–Marquardt, rejected trials
    /// included: each one run with sensitivities ([`Jacobian::Forward`]),
    /// or one plain run and, where a step was accepted, a backward sweep
    /// per residual ([`Jacobian::Adjoint`]). The final evaluation at the
    /// fitted values, for the statistics, is not counted.
    pub evaluations: usize,
    /// Trial steps at which the model could not be run (a run that failed,
    /// or a residual that was not finite): rejected as a step that raised
    /// the cost would be, so the trust region shrinks away from them.
    pub rejected: usize,
    /// Why Levenberg–Marquardt stopped.
    pub termination: String,
}

/// Why Levenberg–Marquardt stopped, in words.
fn termination(t: &TerminationReason) -> String {
    use TerminationReason as T;
    match t {
        T::ResidualsZero => "the residuals are zero (the model reproduces the data exactly)".into(),
        T::Orthogonal => "the residuals are orthogonal to every parameter direction (gtol)".into(),
        T::Converged { ftol, xtol } => match (ftol, xtol) {
            (true, true) => "the cost and the step both stopped changing (ftol and xtol)".into(),
            (true, false) => "the cost stopped changing (ftol)".into(),
            _ => "the step stopped changing the parameters (xtol)".into(),
        },
        T::NoImprovementPossible(what) => {
            format!("no further improvement is possible in f64 ({what})")
        }
        T::LostPatience => "the evaluation limit was reached before convergence".into(),
        T::Numerical(what) => format!("a residual or its Jacobian became not finite ({what})"),
        T::User(what) => format!("the model could not be evaluated ({what})"),
        T::NoParameters => "there is no parameter to fit".into(),
        T::NoResiduals => "there is no residual".into(),
        T::WrongDimensions(what) => format!("the Jacobian has the wrong shape ({what})"),
    }
}

/// The weighted residuals and their Jacobian in the parameters `θ`.
struct Evaluated {
    r: DVector<f64>,
    j: DMatrix<f64>,
}

/// A run at some parameters: the residuals, and the Jacobian when the run
/// gave it (forward mode) or the solution to sweep back through for it
/// (adjoint mode, only where it is asked for: a rejected trial needs none).
struct Point<'a, M: RhsJvp<N>, const N: usize> {
    r: DVector<f64>,
    derivatives: Derivatives<'a, M, N>,
}

enum Derivatives<'a, M: RhsJvp<N>, const N: usize> {
    /// Forward mode: the Jacobian itself.
    Columns(DMatrix<f64>),
    /// Adjoint mode: the run its rows are swept back through.
    Run(Box<ode::Run<'a, M, N>>),
}

fn units<M: RhsJvp<N>, const N: usize>(pr: &Problem<'_, M, N>) -> Result<Vec<M::P>, crate::Error> {
    (pr.free.iter())
        .map(|f| crate::unit::<M::P>(&f.name))
        .collect()
}

/// The rows of the residuals: the channels' (each over the sample times),
/// then the marks'.
fn rows<M: RhsJvp<N>, const N: usize>(pr: &Problem<'_, M, N>) -> usize {
    pr.times.len() * pr.channels.len() + pr.marks.len()
}

/// How the run ended, for a message: at its span's end, or at a terminal
/// event's crossing.
fn ended<const N: usize>(sol: &Solution<N>) -> String {
    match sol.stopped() {
        Some(hit) => format!(
            "ended at t = {}, on terminal event {}",
            crate::num(hit.t),
            hit.event
        ),
        None => format!("ran to t = {}", crate::num(sol.span.1)),
    }
}

/// Where in `sol.events` a mark's crossing is, or why the run has none.
fn hit_of<const N: usize, P>(
    sol: &Solution<N>,
    mark: &Mark<'_, N, P>,
) -> Result<usize, crate::Error> {
    let mut hits = (sol.events.iter().enumerate()).filter(|(_, h)| h.event == mark.event);
    let fired = hits.clone().count();
    hits.nth(mark.occurrence).map(|(j, _)| j).ok_or_else(|| {
        crate::Error::InvalidArgument(format!(
            "mark `{}` is crossing {} of event {}, but the run {} and crossed it {fired} time{}",
            mark.name,
            mark.occurrence,
            mark.event,
            ended(sol),
            plural(fired)
        ))
    })
}

/// A mark's value at its crossing `(t*, x*)`, with `(∂/∂t, ∂/∂x, ∂/∂p)`.
fn mark_value<const N: usize, P: Tangent>(
    mark: &Mark<'_, N, P>,
    t: f64,
    x: &[f64; N],
    p: &P,
) -> (f64, f64, [f64; N], P) {
    match mark.quantity {
        Quantity::Time => (t, 1.0, [0.0; N], P::zero()),
        Quantity::Output(y) => y(t, x, p),
    }
}

/// The channels' and marks' derivatives are written by hand (or taken from
/// a `_vjp`): checked by central differences at `p`, since a wrong one
/// gives a Jacobian both modes agree on, and a fit that stops where the
/// cost is not stationary. A channel is checked at up to three samples
/// spread over the record (a quarter in, half-way, the last) and refused
/// only where it disagrees at each of them: a wrong formula is wrong
/// almost everywhere, while an output's kink (`max(x, 0)` at a state at
/// rest, often the first sample's) sits at a point. A mark is checked at
/// its crossing.
fn check_partials<M: RhsJvp<N> + RhsVjp<N>, const N: usize>(
    pr: &Problem<'_, M, N>,
    p: &M::P,
) -> Result<(), crate::Error> {
    let sol = pr.run_at(p, pr.options.audit).solve()?;
    let n = sol.outputs.len();
    let mut samples: Vec<usize> = [n / 4, n / 2, n.saturating_sub(1)]
        .into_iter()
        .filter(|&i| i < n)
        .collect();
    samples.dedup();
    for ch in &pr.channels {
        let y = |t: f64, x: &[f64; N], p: &M::P| (ch.output)(t, x, p).0;
        let mut last = None;
        for &i in &samples {
            let (t, x) = (pr.times[i], sol.outputs[i]);
            let (_, gx, gp) = (ch.output)(t, &x, p);
            match partials_agree(&y, (t, &x, p), (None, &gx, &gp)) {
                Ok(()) => {
                    last = None;
                    break;
                }
                Err(e) => last = Some((t, e)),
            }
        }
        if let Some((t, (what, given, fd))) = last {
            return Err(crate::Error::InvalidArgument(format!(
                "channel `{}`'s {what} is {} at t = {}, where central differences of its value \
                 give {} (and it disagrees at each sample checked): check the output's \
                 derivatives (or take them from a #[differentiable] function's _vjp)",
                ch.name,
                crate::num(given),
                crate::num(t),
                crate::num(fd)
            )));
        }
    }
    for mark in &pr.marks {
        let Quantity::Output(out) = mark.quantity else {
            continue;
        };
        let Ok(j) = hit_of(&sol, mark) else {
            continue;
        };
        let (t, x) = (sol.events[j].t, sol.events[j].x);
        let (_, gt, gx, gp) = out(t, &x, p);
        let y = |t: f64, x: &[f64; N], p: &M::P| out(t, x, p).0;
        partials_agree(&y, (t, &x, p), (Some(gt), &gx, &gp)).map_err(|(what, given, fd)| {
            crate::Error::InvalidArgument(format!(
                "mark `{}`'s {what} is {} at its crossing (t = {}), where central differences \
                 of its value give {}: check the output's derivatives (∂y/∂t too: the crossing \
                 moves with the parameters)",
                mark.name,
                crate::num(given),
                crate::num(t),
                crate::num(fd)
            ))
        })?;
    }
    Ok(())
}

/// `Err((which, given, central difference))` for the first partial of `y`
/// at `(t, x, p)` that central differences contradict: each scaled by its
/// variable's size (`∂y/∂v · (|v| + 1)`, the change of `y` for a relative
/// change of `v`) and compared against the largest of them, at 1e-3, above
/// the differences' round-off (`|y|` times 1e-9 in those units: an output
/// with a large offset, a position of 1e9 m, has differences good to only
/// a few digits) — a missing or mistyped term, not the differences' own
/// error.
#[allow(clippy::type_complexity)]
fn partials_agree<const N: usize, P: Tangent>(
    y: &dyn Fn(f64, &[f64; N], &P) -> f64,
    (t, x, p): (f64, &[f64; N], &P),
    (gt, gx, gp): (Option<f64>, &[f64; N], &P),
) -> Result<(), (String, f64, f64)> {
    let central = |v: f64, at: &dyn Fn(f64) -> f64| {
        let e = 1e-6 * (v.abs() + 1.0);
        (at(v + e) - at(v - e)) / (2.0 * e)
    };
    // (name, variable's value, given, central difference)
    let mut all: Vec<(String, f64, f64, f64)> = Vec::new();
    if let Some(gt) = gt {
        all.push(("∂y/∂t".into(), t, gt, central(t, &|s| y(s, x, p))));
    }
    for d in 0..N {
        let at = |v: f64| {
            let mut z = *x;
            z[d] = v;
            y(t, &z, p)
        };
        all.push((format!("∂y/∂x[{d}]"), x[d], gx[d], central(x[d], &at)));
    }
    let (flat, given) = (crate::flatten(p), crate::flatten(gp));
    let names = crate::names::<P>("");
    for c in 0..flat.len() {
        let at = |v: f64| {
            let (mut q, mut w) = (*p, flat.clone());
            w[c] = v;
            q.assign_flat(&w);
            y(t, x, &q)
        };
        let name = names.get(c).filter(|n| !n.is_empty()).cloned();
        let name = name.map_or_else(|| "∂y/∂p".to_string(), |n| format!("∂y/∂p.{n}"));
        all.push((name, flat[c], given[c], central(flat[c], &at)));
    }
    let size = |(_, v, a, b): &(String, f64, f64, f64)| (a.abs().max(b.abs())) * (v.abs() + 1.0);
    let scale = all.iter().map(size).fold(0.0, f64::max);
    let round_off = 1e-9 * y(t, x, p).abs();
    for (name, v, given, fd) in all {
        if !fd.is_finite() || !given.is_finite() {
            continue;
        }
        if (given - fd).abs() * (v.abs() + 1.0) > 1e-3 * scale + round_off {
            return Err((name, given, fd));
        }
    }
    Ok(())
}

/// A run that stopped (a terminal event) before the last sample time.
fn check_samples<M: RhsJvp<N>, const N: usize>(
    pr: &Problem<'_, M, N>,
    sol: &Solution<N>,
) -> Result<(), crate::Error> {
    if sol.outputs.len() < pr.times.len() {
        return Err(crate::Error::InvalidArgument(format!(
            "the run {}, before the sample at t = {}: sample only up to the stop (the stop \
             itself is a mark)",
            ended(sol),
            crate::num(pr.times[sol.outputs.len()])
        )));
    }
    Ok(())
}

/// The weighted residuals `r` (channel by channel, each over the sample
/// times, then the marks) at `p`, with their Jacobian in forward mode.
fn run<'a, M: RhsJvp<N> + RhsVjp<N>, const N: usize>(
    pr: &Problem<'a, M, N>,
    p: &M::P,
    audit: Audit,
) -> Result<Point<'a, M, N>, crate::Error> {
    let units = units(pr)?;
    let n_t = pr.times.len();
    let n_c = n_t * pr.channels.len();
    let mut r = DVector::zeros(rows(pr));
    let point = match pr.jacobian {
        Jacobian::Forward => {
            let dirs: Vec<([f64; N], M::P)> = units.iter().map(|u| ([0.0; N], *u)).collect();
            let (sol, tan) = pr.run_at(p, audit).solve_jvp(&dirs)?;
            check_samples(pr, &sol)?;
            let mut j = DMatrix::zeros(r.len(), units.len());
            for (c, ch) in pr.channels.iter().enumerate() {
                for (i, &t) in pr.times.iter().enumerate() {
                    let row = c * n_t + i;
                    let (y, gx, gp) = (ch.output)(t, &sol.outputs[i], p);
                    r[row] = ch.weight * (y - ch.data[i]);
                    for (k, u) in units.iter().enumerate() {
                        let dx = tan.outputs[k][i];
                        let d = gx.iter().zip(&dx).map(|(a, b)| a * b).sum::<f64>() + gp.dot(u);
                        j[(row, k)] = ch.weight * d;
                    }
                }
            }
            for (q, mark) in pr.marks.iter().enumerate() {
                let row = n_c + q;
                let hit = hit_of(&sol, mark)?;
                let (t, x) = (sol.events[hit].t, sol.events[hit].x);
                let (y, gt, gx, gp) = mark_value(mark, t, &x, p);
                r[row] = mark.weight * (y - mark.data);
                for (k, u) in units.iter().enumerate() {
                    let (dt, dx) = tan.events[k][hit];
                    let d =
                        gt * dt + gx.iter().zip(&dx).map(|(a, b)| a * b).sum::<f64>() + gp.dot(u);
                    j[(row, k)] = mark.weight * d;
                }
            }
            Point {
                r,
                derivatives: Derivatives::Columns(j),
            }
        }
        Jacobian::Adjoint => {
            let sol = pr.run_at(p, audit).solve()?;
            check_samples(pr, &sol)?;
            for (c, ch) in pr.channels.iter().enumerate() {
                for (i, &t) in pr.times.iter().enumerate() {
                    let (y, _, _) = (ch.output)(t, &sol.outputs[i], p);
                    r[c * n_t + i] = ch.weight * (y - ch.data[i]);
                }
            }
            for (q, mark) in pr.marks.iter().enumerate() {
                let hit = &sol.events[hit_of(&sol, mark)?];
                r[n_c + q] = mark.weight * (mark_value(mark, hit.t, &hit.x, p).0 - mark.data);
            }
            Point {
                r,
                derivatives: Derivatives::Run(Box::new(sol)),
            }
        }
    };
    if let Some(row) = point.r.iter().position(|v| !v.is_finite()) {
        return Err(crate::Error::InvalidArgument(if row < n_c {
            let (c, i) = (row / n_t, row % n_t);
            format!(
                "channel `{}`'s residual at t = {} is {}",
                pr.channels[c].name,
                crate::num(pr.times[i]),
                point.r[row]
            )
        } else {
            format!(
                "mark `{}`'s residual is {}",
                pr.marks[row - n_c].name,
                point.r[row]
            )
        }));
    }
    // A trial whose derivatives are not finite is rejected like one that
    // cannot be run (the crate asks for the Jacobian only where it has
    // accepted the step, too late to reject it).
    if let Derivatives::Columns(j) = &point.derivatives {
        finite_jacobian(j)?;
    }
    Ok(point)
}

fn finite_jacobian(j: &DMatrix<f64>) -> Result<(), crate::Error> {
    if j.iter().any(|v| !v.is_finite()) {
        return Err(crate::Error::InvalidArgument(
            "a residual's derivative is not finite at these parameters".into(),
        ));
    }
    Ok(())
}

/// The Jacobian at a point: the forward run's, or one adjoint sweep per
/// residual, whose only cotangent is at its sample (or its mark's
/// crossing).
fn jacobian_at<M: RhsJvp<N> + RhsVjp<N>, const N: usize>(
    pr: &Problem<'_, M, N>,
    p: &M::P,
    point: &Point<'_, M, N>,
) -> Result<DMatrix<f64>, crate::Error> {
    let j = match &point.derivatives {
        Derivatives::Columns(j) => j.clone(),
        Derivatives::Run(sol) => {
            let units = units(pr)?;
            let n_t = pr.times.len();
            let n_c = n_t * pr.channels.len();
            let mut j = DMatrix::zeros(point.r.len(), units.len());
            let mut bar = vec![[0.0; N]; sol.output_times.len()];
            let mut bar_events = vec![(0.0, [0.0; N]); sol.events.len()];
            let mut sweep = |row: usize,
                             bar: &[[f64; N]],
                             bar_events: &[(f64, [f64; N])],
                             weight: f64,
                             gp: &M::P|
             -> Result<(), crate::Error> {
                let through =
                    sol.adjoint(Seed::final_state([0.0; N]).outputs(bar).events(bar_events))?;
                for (k, u) in units.iter().enumerate() {
                    j[(row, k)] = through.p.dot(u) + weight * gp.dot(u);
                }
                Ok(())
            };
            for (c, ch) in pr.channels.iter().enumerate() {
                for (i, &t) in pr.times.iter().enumerate() {
                    let (_, gx, gp) = (ch.output)(t, &sol.outputs[i], p);
                    bar[i] = gx.map(|g| ch.weight * g);
                    sweep(c * n_t + i, &bar, &bar_events, ch.weight, &gp)?;
                    bar[i] = [0.0; N];
                }
            }
            for (q, mark) in pr.marks.iter().enumerate() {
                let at = hit_of(sol, mark)?;
                let hit = &sol.events[at];
                let (_, gt, gx, gp) = mark_value(mark, hit.t, &hit.x, p);
                bar_events[at] = (mark.weight * gt, gx.map(|g| mark.weight * g));
                sweep(n_c + q, &bar, &bar_events, mark.weight, &gp)?;
                bar_events[at] = (0.0, [0.0; N]);
            }
            j
        }
    };
    finite_jacobian(&j)?;
    Ok(j)
}

/// The residuals and their Jacobian at `p`, formed as `problem.jacobian`
/// says.
fn evaluate<M: RhsJvp<N> + RhsVjp<N>, const N: usize>(
    pr: &Problem<'_, M, N>,
    p: &M::P,
) -> Result<Evaluated, crate::Error> {
    let point = run(pr, p, pr.options.audit)?;
    let j = jacobian_at(pr, p, &point)?;
    Ok(Evaluated { r: point.r, j })
}

struct Lsq<'p, 'a, M: RhsJvp<N> + RhsVjp<N>, const N: usize> {
    problem: &'p Problem<'a, M, N>,
    start: M::P,
    z: DVector<f64>,
    at: Option<Point<'a, M, N>>,
    /// Why the model could not be run at the last trial where it could not.
    error: Option<crate::Error>,
    /// Why the Jacobian could not be formed, if it could not (the crate
    /// asks for it through `&self`).
    jacobian_error: RefCell<Option<crate::Error>>,
    evaluations: usize,
    rejected: usize,
}

impl<M: RhsJvp<N> + RhsVjp<N>, const N: usize> Lsq<'_, '_, M, N> {
    fn params_at(&self, theta: &[f64]) -> Result<M::P, crate::Error> {
        let mut p = self.start;
        for (f, &v) in self.problem.free.iter().zip(theta) {
            crate::set(&mut p, &f.name, v)?;
        }
        Ok(p)
    }

    fn theta(&self, z: &DVector<f64>) -> (Vec<f64>, Vec<f64>) {
        (self.problem.free.iter())
            .zip(z.iter())
            .map(|(f, &z)| transform(z, f.bounds))
            .unzip()
    }

    /// The Jacobian in `z` (the unbounded variables) at the current point.
    fn jacobian_z(&self) -> Result<DMatrix<f64>, crate::Error> {
        let (theta, dtheta) = self.theta(&self.z);
        let point = self.at.as_ref().ok_or_else(|| {
            crate::Error::InvalidArgument("no Jacobian where the model could not be run".into())
        })?;
        let mut j = jacobian_at(self.problem, &self.params_at(&theta)?, point)?;
        for (k, d) in dtheta.iter().enumerate() {
            j.column_mut(k).scale_mut(*d);
        }
        Ok(j)
    }
}

impl<M: RhsJvp<N> + RhsVjp<N>, const N: usize> LeastSquaresProblem<f64, Dyn, Dyn>
    for Lsq<'_, '_, M, N>
{
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, z: &DVector<f64>) {
        self.z = z.clone();
        let (theta, _) = self.theta(z);
        self.evaluations += 1;
        // A Jacobian only steers the steps, and the fit's end is judged by
        // its residuals and by the Jacobian formed there, which is audited
        // (`evaluate`): the trial points take the frozen steps' Jacobian.
        match (self.params_at(&theta)).and_then(|p| run(self.problem, &p, Audit::Off)) {
            Ok(point) => self.at = Some(point),
            Err(e) => {
                self.at = None;
                self.rejected += 1;
                self.error = Some(e);
            }
        }
    }

    fn params(&self) -> DVector<f64> {
        self.z.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        if let Some(point) = &self.at {
            return Some(point.r.clone());
        }
        // A trial the model cannot run: residuals whose norm overflows,
        // which the trust region takes for a rise in the cost, rejects and
        // shrinks from (the crate would stop at `None`). It asks for a
        // Jacobian only where it accepted a step.
        Some(DVector::from_element(rows(self.problem), f64::MAX))
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        self.jacobian_z()
            .map_err(|e| *self.jacobian_error.borrow_mut() = Some(e))
            .ok()
    }
}

/// The largest share of the cost a Gauss–Newton step may still remove at a
/// fit: round-off at a converged one is far below it, a stop on a slope far
/// above.
const STATIONARY: f64 = 1e-6;

/// `‖v‖₂` without overflow or underflow in the squares.
fn norm<'v>(v: impl Iterator<Item = &'v f64> + Clone) -> f64 {
    let top = v.clone().fold(0.0f64, |m, x| m.max(x.abs()));
    if top == 0.0 || !top.is_finite() {
        return top;
    }
    top * v.map(|x| (x / top).powi(2)).sum::<f64>().sqrt()
}

fn plural(k: usize) -> &'static str {
    if k == 1 { "" } else { "s" }
}

/// `JᵀJ` of some of `J`'s columns, each scaled to unit norm (so that
/// whether a direction counts as seen by the data does not depend on the
/// parameters' units), through its SVD.
struct Gram {
    /// The columns' norms (0 for a column the residuals do not depend on,
    /// which stays 0).
    scale: Vec<f64>,
    /// The scaled columns.
    js: DMatrix<f64>,
    /// `(JᵀJ)⁺` in the scaled columns, singular values below 1e-13 of the
    /// largest taken as zero.
    pinv: DMatrix<f64>,
    /// The projector onto the directions the data never see, from the
    /// singular vectors below that cutoff (not `I − JᵀJ(JᵀJ)⁺`, whose
    /// round-off grows with the condition number and called determined
    /// parameters undetermined).
    unseen: DMatrix<f64>,
    rank: usize,
}

impl Gram {
    fn of(j: &DMatrix<f64>, cols: &[usize]) -> Result<Gram, crate::Error> {
        let scale: Vec<f64> = cols.iter().map(|&k| norm(j.column(k).iter())).collect();
        let columns: Vec<DVector<f64>> = (cols.iter().zip(&scale))
            .map(|(&k, &d)| {
                let c = j.column(k).into_owned();
                if d > 0.0 { c / d } else { c }
            })
            .collect();
        let n = cols.len();
        if n == 0 {
            // nalgebra has no SVD of an empty matrix.
            return Ok(Gram {
                scale,
                js: DMatrix::zeros(j.nrows(), 0),
                pinv: DMatrix::zeros(0, 0),
                unseen: DMatrix::zeros(0, 0),
                rank: 0,
            });
        }
        let js = DMatrix::from_columns(&columns);
        let jtj = js.transpose() * &js;
        // Through the SVD: a parameter the data do not move (a zero or
        // vanishing singular value) has an infinite variance, not a NaN.
        // nalgebra's loops forever on a NaN; the columns are finite and at
        // most 1 here, and the iterations are bounded besides.
        let svd =
            nalgebra::SVD::try_new(jtj, true, true, f64::EPSILON, 10_000).ok_or_else(|| {
                crate::Error::InvalidArgument(
                    "the standard errors could not be computed: JᵀJ's SVD did not converge".into(),
                )
            })?;
        let top = svd.singular_values.iter().fold(0.0f64, |m, v| m.max(*v));
        let cutoff = 1e-13 * top;
        let rank = svd.singular_values.iter().filter(|v| **v > cutoff).count();
        let mut unseen = DMatrix::zeros(n, n);
        if let Some(v_t) = &svd.v_t {
            for (i, sv) in svd.singular_values.iter().enumerate() {
                if *sv <= cutoff {
                    let v = v_t.row(i);
                    unseen += v.transpose() * v;
                }
            }
        }
        let pinv = svd
            .pseudo_inverse(cutoff)
            .unwrap_or_else(|_| DMatrix::zeros(n, n));
        Ok(Gram {
            scale,
            js,
            pinv,
            unseen,
            rank,
        })
    }

    /// The share of `‖r‖²` a Gauss–Newton step in these columns would
    /// remove: `r̂ᵀ J (JᵀJ)⁺ Jᵀ r̂` for `r̂ = r/‖r‖` (0 at a minimum in them).
    fn gauss_newton_share(&self, r: &DVector<f64>) -> f64 {
        let r_norm = norm(r.iter());
        if r_norm == 0.0 || self.scale.is_empty() {
            return 0.0;
        }
        let g = self.js.transpose() * (r / r_norm);
        (g.transpose() * &self.pinv * &g)[(0, 0)]
    }
}

/// The problem's data and names, before any run.
fn check<M: RhsJvp<N>, const N: usize>(problem: &Problem<'_, M, N>) -> Result<(), crate::Error> {
    let bad = |m: String| Err(crate::Error::InvalidArgument(m));
    if problem.free.is_empty() {
        return bad("no parameter to fit".into());
    }
    let n_t = problem.times.len();
    if (n_t == 0 || problem.channels.is_empty()) && problem.marks.is_empty() {
        return bad("no data to fit (no sample time or no channel, and no mark)".into());
    }
    if n_t == 0 && !problem.channels.is_empty() {
        return bad("channels need sample times (there are none)".into());
    }
    if problem
        .times
        .windows(2)
        .any(|w| w[0].is_nan() || w[0] >= w[1])
        || problem.times.iter().any(|t| !t.is_finite())
    {
        return bad("the sample times must be finite and increasing".into());
    }
    for ch in &problem.channels {
        if ch.data.len() != n_t {
            return bad(format!(
                "channel `{}` has {} values for {} sample times",
                ch.name,
                ch.data.len(),
                n_t
            ));
        }
        if let Some(i) = ch.data.iter().position(|v| !v.is_finite()) {
            return bad(format!("channel `{}` value {i} is not finite", ch.name));
        }
        if !(ch.weight.is_finite() && ch.weight > 0.0) {
            return bad(format!("channel `{}` needs a positive weight", ch.name));
        }
    }
    for mark in &problem.marks {
        if mark.event >= problem.events.len() {
            return bad(format!(
                "mark `{}` is at event {}, but the problem has {} event{} (0-based)",
                mark.name,
                mark.event,
                problem.events.len(),
                plural(problem.events.len())
            ));
        }
        if !mark.data.is_finite() {
            return bad(format!("mark `{}`'s value is not finite", mark.name));
        }
        if !(mark.weight.is_finite() && mark.weight > 0.0) {
            return bad(format!("mark `{}` needs a positive weight", mark.name));
        }
    }
    for (k, f) in problem.free.iter().enumerate() {
        if problem.free[..k].iter().any(|g| g.name == f.name) {
            return bad(format!("`{}` is a free parameter twice", f.name));
        }
    }
    Ok(())
}

/// The weighted residuals of `problem` at `p` and their Jacobian in its
/// free parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct Residuals {
    /// `wᶜ (yᶜ(tᵢ) − dataᶜᵢ)`, channel by channel, each over the sample
    /// times, then each mark's `w (y − data)`.
    pub r: Vec<f64>,
    /// `∂rₖ/∂θⱼ`: a row per residual, a column per free parameter.
    pub jacobian: Vec<Vec<f64>>,
}

/// The residuals and their exact Jacobian at `p`, by the mode
/// `problem.jacobian` names: to check a model's fit Jacobian one mode
/// against the other, or to feed another least-squares method. The
/// Jacobian is in the parameters themselves: the free parameters' bounds
/// play no part here (nor are they checked; [`fit`] checks them).
///
/// ```
/// use adrift::fit::{residuals, Channel, Free, Jacobian, Problem};
/// use adrift::ode::{Method, Options};
/// use adrift::{differentiable, rhs, Tangent};
///
/// #[derive(Clone, Copy, Tangent)]
/// struct Rate { k: f64 }
/// #[differentiable]
/// fn decay(_t: f64, x: [f64; 1], p: &Rate) -> [f64; 1] {
///     [-p.k * x[0]]
/// }
/// rhs!(Decay = decay; 1, Rate);
///
/// let state = |_t: f64, x: &[f64; 1], _p: &Rate| (x[0], [1.0], Rate::zero());
/// let mut problem = Problem {
///     model: &Decay,
///     span: (0.0, 1.0),
///     x0: [1.0],
///     events: vec![],
///     marks: vec![],
///     times: vec![0.5, 1.0],
///     channels: vec![Channel { name: "x".into(), output: &state, data: vec![0.0, 0.0], weight: 1.0 }],
///     free: vec![Free { name: "k".into(), bounds: None }],
///     method: Method::Dopri5,
///     options: Options { rtol: 1e-12, atol: 1e-14, ..Options::default() },
///     jacobian: Jacobian::Forward,
/// };
/// let forward = residuals(&problem, &Rate { k: 2.0 }).unwrap();
/// problem.jacobian = Jacobian::Adjoint;
/// let adjoint = residuals(&problem, &Rate { k: 2.0 }).unwrap();
/// // x(t) = e^{−kt}, so ∂x/∂k = −t e^{−kt}: both modes give it.
/// for (i, t) in [0.5f64, 1.0].iter().enumerate() {
///     let exact = -t * (-2.0 * t).exp();
///     assert!((forward.jacobian[i][0] - exact).abs() < 1e-9);
///     assert!((forward.jacobian[i][0] - adjoint.jacobian[i][0]).abs() < 1e-14);
/// }
/// ```
pub fn residuals<M: RhsJvp<N> + RhsVjp<N>, const N: usize>(
    problem: &Problem<'_, M, N>,
    p: &M::P,
) -> Result<Residuals, crate::Error> {
    check(problem)?;
    let e = evaluate(problem, p)?;
    check_partials(problem, p)?;
    Ok(Residuals {
        r: e.r.iter().copied().collect(),
        jacobian: e
            .j
            .row_iter()
            .map(|row| row.iter().copied().collect())
            .collect(),
    })
}

/// Fits `problem`'s free parameters from `start`.
///
/// ```
/// use adrift::fit::{fit, Channel, Free, Jacobian, Problem};
/// use adrift::ode::{Method, Options};
/// use adrift::{differentiable, rhs, Tangent};
///
/// #[derive(Clone, Copy, Debug, Tangent)]
/// struct Decay { k: f64, gain: f64 }
/// #[differentiable]
/// fn decay(_t: f64, x: [f64; 1], p: &Decay) -> [f64; 1] {
///     [p.gain - p.k * x[0]]
/// }
/// rhs!(DecayModel = decay; 1, Decay);
///
/// // Samples of x(t) = (g/k)(1 − e^{−kt}) for k = 2, g = 3.
/// let times: Vec<f64> = (1..=20).map(|i| 0.1 * i as f64).collect();
/// let data = times.iter().map(|t| 1.5 * (1.0 - (-2.0 * t).exp())).collect();
/// let state = |_t: f64, x: &[f64; 1], _p: &Decay| (x[0], [1.0], Decay::zero());
/// let problem = Problem {
///     model: &DecayModel,
///     span: (0.0, 2.0),
///     x0: [0.0],
///     events: vec![],
///     marks: vec![],
///     times,
///     channels: vec![Channel { name: "x".into(), output: &state, data, weight: 1.0 }],
///     free: vec![
///         Free { name: "k".into(), bounds: Some((0.1, 10.0)) },
///         Free { name: "gain".into(), bounds: None },
///     ],
///     method: Method::Dopri5,
///     options: Options { rtol: 1e-12, atol: 1e-14, ..Options::default() },
///     jacobian: Jacobian::Forward,
/// };
/// let f = fit(&problem, &Decay { k: 1.0, gain: 1.0 }).unwrap();
/// assert!((f.values[0] - 2.0).abs() < 1e-6 && (f.values[1] - 3.0).abs() < 1e-6);
/// ```
pub fn fit<M: RhsJvp<N> + RhsVjp<N>, const N: usize>(
    problem: &Problem<'_, M, N>,
    start: &M::P,
) -> Result<Fitted<M::P>, crate::Error> {
    check(problem)?;
    let bad = |m: String| Err(crate::Error::InvalidArgument(m));
    let n_t = problem.times.len();
    let n_c = n_t * problem.channels.len();
    let m = rows(problem);
    let n = problem.free.len();
    if m <= n {
        return bad(format!(
            "{m} residuals cannot fit {n} parameters (standard errors need more data than parameters)"
        ));
    }
    let mut z0 = DVector::zeros(n);
    for (k, f) in problem.free.iter().enumerate() {
        let v = crate::get(start, &f.name).ok_or_else(|| {
            crate::unit::<M::P>(&f.name)
                .err()
                .unwrap_or(crate::Error::InvalidArgument(f.name.clone()))
        })?;
        if let Some((lo, hi)) = f.bounds
            && !(lo.is_finite()
                && hi.is_finite()
                && lo < hi
                && (hi - lo).is_finite()
                && v >= lo
                && v <= hi)
        {
            return bad(format!(
                "`{}` starts at {}, outside its bounds [{}, {}] (or the bounds are not an interval)",
                f.name,
                crate::num(v),
                crate::num(lo),
                crate::num(hi)
            ));
        }
        // On a bound the change of variable is stationary: `inverse`
        // moves the start just inside.
        z0[k] = inverse(v, f.bounds);
    }
    let mut lsq = Lsq {
        problem,
        start: *start,
        z: z0.clone(),
        at: None,
        error: None,
        jacobian_error: RefCell::new(None),
        evaluations: 0,
        rejected: 0,
    };
    lsq.set_params(&z0);
    if let (None, Some(e)) = (&lsq.at, lsq.error.take()) {
        return Err(crate::Error::InvalidArgument(format!(
            "the model cannot be run at the start: {e}"
        )));
    }
    check_partials(problem, &lsq.params_at(z0.as_slice())?)?;
    let (mut lsq, report) = LevenbergMarquardt::new()
        .with_ftol(1e-14)
        .with_xtol(1e-14)
        .with_gtol(0.0)
        .with_patience(200)
        .minimize(lsq);
    let failed = lsq.error.take();
    let rejected = match (&failed, lsq.rejected) {
        (_, 0) => String::new(),
        (Some(e), k) => format!(
            "; {k} trial step{} could not be run, the last: {e}",
            plural(k)
        ),
        (None, k) => format!("; {k} trial step{} could not be run", plural(k)),
    };
    if let Some(e) = lsq.jacobian_error.take() {
        return Err(crate::Error::InvalidArgument(format!(
            "the fit did not converge: the residuals' Jacobian could not be formed: {e}"
        )));
    }
    if !report.termination.was_successful() || lsq.at.is_none() {
        return Err(crate::Error::InvalidArgument(format!(
            "the fit did not converge: {}{rejected}",
            termination(&report.termination)
        )));
    }
    let (theta, _) = lsq.theta(&lsq.z.clone());
    let params = lsq.params_at(&theta)?;
    let at = evaluate(problem, &params).map_err(|e| match e {
        crate::Error::UnresolvedDerivative { .. } => crate::Error::InvalidArgument(format!(
            "the fit converged to [{}], but its Jacobian there (for the standard errors) is not \
             the solution's: {e}",
            (theta.iter().map(|v| crate::num(*v)))
                .collect::<Vec<_>>()
                .join(", ")
        )),
        e => e,
    })?;
    let r_norm = norm(at.r.iter());
    if !(r_norm * r_norm).is_finite() {
        return Err(crate::Error::InvalidArgument(format!(
            "the weighted residuals reach a norm of {}, whose square f64 cannot hold: lower the \
             weights (or the fit diverged from its start)",
            crate::num(r_norm)
        )));
    }
    // A parameter a bound holds: near it (within 1e-4 of the range) with
    // the cost still falling outward, by more than round-off (its own
    // Gauss–Newton share above the slope test's). Near a bound at an
    // interior minimum is not held: bounds of 1e-3 to 1e5 put B = 3.9
    // within 1e-4 of the range, with a slope of either sign at round-off.
    let at_bound: Vec<usize> = (0..n)
        .filter(|&k| {
            let Some((lo, hi)) = problem.free[k].bounds else {
                return false;
            };
            let column = at.j.column(k);
            let slope = column.dot(&at.r);
            let cosine = slope / norm(column.iter()) / r_norm;
            let outward = if theta[k] - lo < hi - theta[k] {
                slope > 0.0
            } else {
                slope < 0.0
            };
            on_bound(theta[k], Some((lo, hi)), 1e-4) && outward && cosine * cosine > STATIONARY
        })
        .collect();
    // At a least-squares minimum the residuals are orthogonal to every
    // direction the parameters can still move in (but those a bound
    // holds): the Gauss–Newton step there would remove nothing. The trust
    // region can also stop against trial steps the model cannot run, short
    // of the minimum; that is not a fit. (An exact fit's residuals are
    // round-off in no particular direction, so the test is for residuals
    // above round-off.)
    let interior: Vec<usize> = (0..n).filter(|k| !at_bound.contains(k)).collect();
    let share = Gram::of(&at.j, &interior)?.gauss_newton_share(&at.r);
    // The size of the weighted data and of the model's outputs, which
    // round-off in the residuals is relative to.
    let weighted = |row: usize, wd: f64| wd.abs().max((at.r[row] + wd).abs());
    let size = (problem.channels.iter().enumerate())
        .flat_map(|(c, ch)| {
            (ch.data.iter().enumerate()).map(move |(i, d)| weighted(c * n_t + i, ch.weight * d))
        })
        .chain(
            (problem.marks.iter().enumerate()).map(|(q, k)| weighted(n_c + q, k.weight * k.data)),
        )
        .fold(0.0f64, f64::max);
    if share > STATIONARY && r_norm > 1e-6 * size * (m as f64).sqrt() {
        return Err(crate::Error::InvalidArgument(format!(
            "the fit stopped at [{}] where the cost still falls (a Gauss–Newton step would remove \
             {:.1e} of it: the data do not bound it, trials the model cannot run block it, or the \
             model switches without an event){rejected}",
            (theta.iter().map(|v| crate::num(*v)))
                .collect::<Vec<_>>()
                .join(", "),
            share
        )));
    }
    let ssr = r_norm * r_norm;
    let all: Vec<usize> = (0..n).collect();
    let Gram {
        scale,
        pinv,
        unseen,
        rank,
        ..
    } = Gram::of(&at.j, &all)?;
    // The residual variance over the degrees of freedom the data leave.
    let s = r_norm / ((m - rank.min(m - 1)) as f64).sqrt();
    let uninformed: Vec<usize> = (0..n)
        .filter(|&k| {
            scale[k] == 0.0
                || unseen[(k, k)] > 1e-10
                || !(pinv[(k, k)].is_finite() && pinv[(k, k)] > 0.0)
        })
        .collect();
    let standard_errors: Vec<f64> = (0..n)
        .map(|k| {
            if uninformed.contains(&k) {
                f64::INFINITY
            } else {
                s / scale[k] * pinv[(k, k)].sqrt()
            }
        })
        .collect();
    let mut correlation = vec![vec![0.0; n]; n];
    let mut unidentifiable = Vec::new();
    for i in 0..n {
        for k in 0..n {
            // The limit of (JᵀJ + εD²)⁻¹'s correlation as ε → 0 (D the
            // column scales): between two determined parameters (JᵀJ)⁺'s,
            // which is the covariance's and defined for an exact fit
            // (s² = 0) too; between two that are not, the unseen
            // directions' (±1 for two used only as a product); between one
            // of each, 0.
            let informed = |j: usize| !uninformed.contains(&j);
            let ratio = |c: &DMatrix<f64>| {
                let d = (c[(i, i)] * c[(k, k)]).sqrt();
                if d > 0.0 {
                    (c[(i, k)] / d).clamp(-1.0, 1.0)
                } else {
                    0.0
                }
            };
            let rho = match (i == k, informed(i), informed(k)) {
                (true, _, _) => 1.0,
                (false, true, true) => ratio(&pinv),
                (false, false, false) => ratio(&unseen),
                _ => 0.0,
            };
            correlation[i][k] = rho;
            if i < k && rho.abs() > 0.95 {
                unidentifiable.push((i, k, rho));
            }
        }
    }
    let rms = (problem.channels.iter().enumerate())
        .map(|(c, ch)| {
            let s: f64 = (0..n_t)
                .map(|i| (at.r[c * n_t + i] / ch.weight).powi(2))
                .sum();
            (s / n_t as f64).sqrt()
        })
        .chain((problem.marks.iter().enumerate()).map(|(q, k)| (at.r[n_c + q] / k.weight).abs()))
        .collect();
    Ok(Fitted {
        params,
        values: theta,
        standard_errors,
        correlation,
        unidentifiable,
        uninformed,
        at_bound,
        rms,
        cost: 0.5 * ssr,
        evaluations: lsq.evaluations,
        rejected: lsq.rejected,
        termination: termination(&report.termination),
    })
}
