//! The errors of the integrator and solvers: typed, with the time or
//! component they concern, and never a panic. Numbers in messages are
//! printed by [`num`]: a few significant digits, never 300.

/// What went wrong, with where.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The solver took `max_steps` steps without reaching the end.
    #[error(
        "maximum number of steps ({max_steps}) reached at t = {}; raise `max_steps`, loosen the \
         tolerances, or (fixed steps) take a larger `step`",
        num(*t)
    )]
    MaxSteps { max_steps: usize, t: f64 },
    /// The audit's run at a tenth of the tolerances (`Options::audit`) took
    /// its `max_steps` steps, twice the run's own, without reaching the end.
    #[error(
        "the derivative audit's run at a tenth of the tolerances took its {max_steps} steps \
         (twice the run's max_steps) and stopped at t = {}: raise max_steps, or set \
         Options::audit = Audit::Off to take the frozen steps' derivative unaudited and check it \
         against central differences of whole re-runs",
        num(*t)
    )]
    AuditMaxSteps { max_steps: usize, t: f64 },
    /// The step the error control needs fell below what `t` resolves.
    #[error(
        "step size {} underflow at t = {}; below it t does not move (its spacing there is {}): \
         an undeclared jump in t (declare a breakpoint), a singularity, stiffness for an explicit \
         method (Method::KenCarp4), atol = 0 with a component that leaves exactly 0 (give atol \
         a floor), or a time origin too far from the span (shift it)",
        num(*h),
        num(*t),
        num(spacing(*t))
    )]
    StepSizeTooSmall { t: f64, h: f64 },
    /// The step the error control needs is below `Options::min_step`.
    #[error(
        "the step the error control needs at t = {} ({}) is below min_step ({}): lower min_step \
         or loosen the tolerances",
        num(*t),
        num(*h),
        num(*min_step)
    )]
    BelowMinStep { t: f64, h: f64, min_step: f64 },
    /// A state or derivative is NaN or infinite.
    #[error("non-finite {what} (component {component}) at t = {}", num(*t))]
    NotFinite {
        what: &'static str,
        t: f64,
        component: usize,
    },
    /// A parameter is NaN or infinite, named as [`crate::names`] names it
    /// (`car.rear_tyre.b`; empty for a bare `f64`).
    #[error("{} is {value}, not a finite number", parameter(name))]
    NotFiniteParameter { name: String, value: f64 },
    /// The options are inconsistent or out of range.
    #[error("invalid option: {0}")]
    InvalidOption(String),
    /// An input signal's parameters do not describe a signal (a negative
    /// rise time, break times out of order, a non-finite value).
    #[error("invalid input signal: {0}")]
    InvalidInput(String),
    /// A bad argument to a name lookup, a fit or a derivative pass (an
    /// unknown parameter name, a start outside its bounds, data that cannot
    /// be fitted, a seed with a cotangent too few, a pass the run cannot
    /// take).
    #[error("{0}")]
    InvalidArgument(String),
    /// The time span is empty, reversed or not finite.
    #[error(
        "invalid time span [{}, {}]: it must be finite with t1 > t0",
        num(*t0),
        num(*t1)
    )]
    InvalidSpan { t0: f64, t1: f64 },
    /// Newton's method did not converge.
    #[error(
        "Newton's method did not converge in {iterations} iterations (residual {}); try another start",
        num(*residual)
    )]
    NewtonFailed { iterations: usize, residual: f64 },
    /// The Jacobian is singular (no isolated steady state, or no gradient).
    #[error(
        "singular Jacobian (residual {}): the steady state is not isolated",
        num(*residual)
    )]
    SingularJacobian { residual: f64 },
    /// An output time lies outside the time span or the times are not sorted.
    #[error("{}", output_time(*t, *t0, *t1))]
    InvalidOutputTime { t: f64, t0: f64, t1: f64 },
    /// Recomputing the steps from a checkpoint did not reproduce the
    /// forward run: a model that does not give the same values for the
    /// same inputs.
    #[error(
        "recomputing from a checkpoint did not reproduce the forward run at t = {}; the model \
         must give the same values for the same inputs (no state kept between calls)",
        num(*t)
    )]
    ReplayMismatch { t: f64 },
    /// A replay at other parameters ([`Run::replay`](crate::ode::Run::replay))
    /// moved too far from the run for its frozen steps: a breakpoint past
    /// its step, an event out of its step, stage equations that no longer
    /// converge.
    #[error(
        "at these parameters {what} in the step at t = {}: replay the run with a smaller change",
        num(*t)
    )]
    ReplayTooFar { t: f64, what: &'static str },
    /// A derivative pass was given other parameters (or another time) than
    /// the run or steady state it differentiates: its result would be the
    /// derivative of nothing that was computed.
    #[error(
        "{what} component {component} is {} but the {of} was computed with {}; \
         pass the values that produced it",
        num(*given),
        num(*used)
    )]
    Mismatch {
        what: &'static str,
        of: &'static str,
        component: usize,
        given: f64,
        used: f64,
    },
    /// A derivative pass on a run whose steps the probe could not check
    /// (`Options::probe`): its frozen-step derivative may be the discrete
    /// map's and not the solution's, where the steps were limited by
    /// stability (a fast mode at rest).
    #[error("{}", unchecked(*lost_at))]
    UncheckedSteps {
        /// Where the probe's tangent stopped being finite (a model whose
        /// derivative is singular there); `None`: the model has no
        /// `state_jvp`.
        lost_at: Option<f64>,
    },
    /// A derivative pass on a fixed-step run whose step `h` is past the
    /// stability limit of a mode of `∂f/∂x` from `t` on (`h·|λ|` about
    /// `h_lambda`): the primal may look right (the mode at rest), but the
    /// frozen-step tangent of that mode grows.
    #[error("{}", unstable(*t, *h, *h_lambda, *stable))]
    UnstableStep {
        t: f64,
        h: f64,
        h_lambda: f64,
        /// A step at which that mode is stable.
        stable: f64,
    },
    /// A derivative pass whose result `moved` (its largest change, each
    /// derivative against its own size) by more than `allowed` when the audit
    /// repeated it on a run at a tenth of the tolerances (`Options::audit`):
    /// the steps at `rtol` do not resolve the tangents, so the frozen-step
    /// derivative is not the solution's to the run's tolerance. `gain` is
    /// how far the probe's tangent, or the pass's own derivatives' parts,
    /// outweighed their final size ([`AUDIT_GAIN`](crate::ode::AUDIT_GAIN));
    /// `events` the events that fired in the run and in the audit's run
    /// (a difference makes `moved` infinite); `stiff` whether some of the
    /// steps were KenCarp4's.
    #[error("{}", unresolved(pass, *moved, *allowed, *rtol, *gain, *events, *stiff))]
    UnresolvedDerivative {
        pass: &'static str,
        moved: f64,
        allowed: f64,
        rtol: f64,
        gain: f64,
        events: (usize, usize),
        stiff: bool,
    },
    /// A trim's equations do not determine its unknowns: `equations` (the
    /// states whose derivative is kept) depend on no unknown, or
    /// `unknowns` (free states and parameters, by name) enter no kept
    /// equation, at Newton's iterate `iteration` (0: the start).
    #[error("{}", trim_singular(equations, unknowns, *iteration))]
    TrimSingular {
        equations: Vec<usize>,
        unknowns: Vec<String>,
        iteration: usize,
    },
    /// A trim's Newton iteration did not converge; `drifting` is the
    /// unknown that moved most, relative to its size, in the last step,
    /// from `from` to `to`.
    #[error("{}", trim_failed(*iterations, *residual, drifting, *from, *to))]
    TrimFailed {
        iterations: usize,
        residual: f64,
        drifting: String,
        from: f64,
        to: f64,
    },
}

fn trim_singular(equations: &[usize], unknowns: &[String], iteration: usize) -> String {
    let mut parts = Vec::new();
    if !equations.is_empty() {
        let list: Vec<String> = equations.iter().map(|i| i.to_string()).collect();
        parts.push(format!(
            "the derivative of state {} depends on none of the unknowns, so nothing the trim \
             solves for can bring it to 0: declare the state ignorable (a distance or a \
             heading), or free a parameter it depends on",
            list.join(", ")
        ));
    }
    if !unknowns.is_empty() {
        parts.push(format!(
            "{} enters none of the kept equations, so the trim cannot use it to hold a state: \
             free another parameter (or hold that state)",
            unknowns.join(", ")
        ));
    }
    if parts.is_empty() {
        parts.push(
            "the Jacobian of its equations in its unknowns is singular there: the free \
             parameters cannot hold the held states independently, or the start is at a \
             saturation (start closer to the trim)"
                .into(),
        );
    }
    let at = if iteration > 0 {
        format!(
            " (at Newton's iterate {iteration}, not the start: a model saturated there, as a \
             tyre past its peak, reads so too, and a trim past what the car can hold ends so; \
             start closer, or approach it in steps)"
        )
    } else {
        String::new()
    };
    format!("trim: {}{at}", parts.join("; and "))
}

fn trim_failed(iterations: usize, residual: f64, drifting: &str, from: f64, to: f64) -> String {
    format!(
        "trim: Newton's method did not converge in {iterations} iterations (residual {}); \
         {drifting} moved most in the last step, from {from} to {to}: if it runs away, it \
         cannot hold the held states (free another parameter); if it creeps, the root may be \
         multiple (raise max_iterations); otherwise start closer to the trim",
        num(residual),
    )
}

fn unstable(t: f64, h: f64, h_lambda: f64, stable: f64) -> String {
    format!(
        "the fixed step {} is past the stability limit of a mode of the model's Jacobian from \
         t = {} (h·|λ| ≈ {}): there the frozen-step derivatives grow where the solution's decay; \
         take a step below {} (for that mode), or Method::Rk4 or Method::Dopri5, or set \
         Options::probe = false to take the discrete map's derivative as it is",
        num(h),
        num(t),
        num(h_lambda),
        num(stable)
    )
}

/// The audit's advice to hold the tangents themselves to the tolerances,
/// in a forward pass and in a reverse one.
const TANGENTS_IN_CONTROL: &str = "set Options::tangent_error_control = true (the tangents then \
                                       join the step control), ";
const TANGENTS_FORWARD: &str = "take the forward pass (solve_jvp) with \
                                    Options::tangent_error_control = true, ";

/// `ode::AUDIT_GAIN`'s value, here because the errors compile without the
/// integrator (the `ode` feature) and the message reads it: past it, a
/// refused pass's tangents or parts cancel.
pub(crate) const AUDIT_GAIN: f64 = 100.0;

fn unresolved(
    pass: &str,
    moved: f64,
    allowed: f64,
    rtol: f64,
    gain: f64,
    events: (usize, usize),
    stiff: bool,
) -> String {
    let check = "or set Options::audit = Audit::Off to take the frozen steps' derivative as it is \
                 and check it against central differences of whole re-runs";
    if events.0 != events.1 {
        return format!(
            "{pass}: the derivative is not the solution's at rtol = {}: a run at a tenth of the \
             tolerances fires {} events where this one fired {} (an event that grazes its \
             surface?); tighten rtol and atol together until both agree, {check}",
            num(rtol),
            events.1,
            events.0
        );
    }
    let cause = if gain > AUDIT_GAIN {
        format!(
            "the tangents grow {}× past their final size (a jump of a relaxation oscillation, a \
             transient that cancels), so their final values are differences of large numbers \
             each held to the tolerance",
            num(gain)
        )
    } else if stiff {
        "KenCarp4's steps, or its third-order interpolant at the events and outputs (whose \
         slope sets an event time's derivative), do not resolve the tangents as they do the \
         state (an oscillation the state does not excite, an event that moves with the \
         parameters)"
            .to_string()
    } else {
        "the steps do not resolve the tangents as they do the state (a mode the state does not \
         excite)"
            .to_string()
    };
    let method = if stiff {
        "take Method::Dopri5 if the model is not stiff, "
    } else {
        ""
    };
    // Steps that resolve the tangents themselves: the forward passes can
    // hold them to the tolerances.
    let tangents = if matches!(pass, "solve_jvp" | "sensitivities") {
        TANGENTS_IN_CONTROL
    } else {
        TANGENTS_FORWARD
    };
    format!(
        "{pass}: the derivative is not the solution's to the run's tolerance (rtol = {}): on a \
         run at a tenth of the tolerances it moves by {} of its size, where {} is \
         allowed; {cause}; {tangents}{method}tighten rtol and atol together (atol alone can \
         hold the steps), or accept a derivative to about {} with \
         Options::audit = Audit::Within({}), {check}",
        num(rtol),
        num(moved),
        num(allowed),
        num(2.0 * moved),
        num(2.0 * moved)
    )
}

fn unchecked(lost_at: Option<f64>) -> String {
    let fix = "or set Options::probe = false to take the discrete map's derivative as it is";
    match lost_at {
        None => format!(
            "cannot check this run's steps for derivatives: the model has no state_jvp (declare \
             it with rhs!, or implement Rhs::state_jvp), {fix}"
        ),
        Some(t) => format!(
            "the probe tangent stopped being finite at t = {} (the model's Jacobian is not finite \
             there), so the steps from there on are unchecked and the derivative may not exist; \
             smooth the model there, {fix}",
            num(t)
        ),
    }
}

fn parameter(name: &str) -> String {
    if name.is_empty() {
        "the parameter".into()
    } else {
        format!("parameter `{name}`")
    }
}

/// Which way an output time is wrong; by how much when it is off the span,
/// since `3.0 * 0.1` is `0.30000000000000004` and six digits would not show it.
fn output_time(t: f64, t0: f64, t1: f64) -> String {
    if t.is_nan() {
        "an output time is NaN".into()
    } else if t > t1 {
        format!(
            "output time {} is after the span's end {} (by {:.2e})",
            num(t),
            num(t1),
            t - t1
        )
    } else if t < t0 {
        format!(
            "output time {} is before the span's start {} (by {:.2e})",
            num(t),
            num(t0),
            t0 - t
        )
    } else {
        format!(
            "output time {} comes before the one ahead of it (the output times must not decrease)",
            num(t)
        )
    }
}

/// A number for a message: up to 6 significant digits, plain where that
/// reads well and in exponent notation when tiny or huge.
///
/// ```
/// use adrift::num;
/// assert_eq!(num(-1.0), "-1");
/// assert_eq!(num(0.1 + 0.2), "0.3");
/// assert_eq!(num(1.0 / 3.0), "0.333333");
/// assert_eq!(num(5e-324), "4.94066e-324");
/// assert_eq!(num(1e300), "1e300");
/// assert_eq!(num(f64::NAN), "NaN");
/// ```
pub fn num(x: f64) -> String {
    let a = x.abs();
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let trim = |s: String| {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    if (1e-4..1e7).contains(&a) {
        // 6 significant digits: as many decimals as the magnitude leaves.
        let decimals = (5 - a.log10().floor() as i32).clamp(0, 9) as usize;
        let s = trim(format!("{x:.decimals$}"));
        if s != "-0" { s } else { "0".into() }
    } else {
        let s = format!("{x:.5e}");
        let (mantissa, exp) = s.split_once('e').unwrap_or((&s, "0"));
        format!("{}e{exp}", trim(mantissa.to_string()))
    }
}

/// The gap from `t` to the next float (what a step below it cannot move).
fn spacing(t: f64) -> f64 {
    if t.is_finite() {
        t.abs().next_up() - t.abs()
    } else {
        f64::NAN
    }
}
