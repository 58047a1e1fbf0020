//! The errors of the integrator and solvers: typed, with the time or
//! component they concern, and never a panic.

/// What went wrong, with where.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The solver took `max_steps` steps without reaching the end.
    #[error(
        "maximum number of steps ({max_steps}) reached at t = {t}; raise `max_steps` or loosen the tolerances"
    )]
    MaxSteps { max_steps: usize, t: f64 },
    /// The step size fell below `min_step` (or below round-off of `t`).
    #[error("step size {h:e} underflow at t = {t}; the problem may be stiff or singular there")]
    StepSizeTooSmall { t: f64, h: f64 },
    /// A state or derivative is NaN or infinite.
    #[error("non-finite {what} (component {component}) at t = {t}")]
    NotFinite {
        what: &'static str,
        t: f64,
        component: usize,
    },
    /// The options are inconsistent or out of range.
    #[error("invalid option: {0}")]
    InvalidOption(String),
    /// The time span is empty, reversed or not finite.
    #[error("invalid time span [{t0}, {t1}]: it must be finite with t1 > t0")]
    InvalidSpan { t0: f64, t1: f64 },
    /// Newton's method did not converge.
    #[error(
        "Newton's method did not converge in {iterations} iterations (residual {residual:e}); try another start"
    )]
    NewtonFailed { iterations: usize, residual: f64 },
    /// The Jacobian is singular (no isolated steady state, or no gradient).
    #[error("singular Jacobian (residual {residual:e}): the steady state is not isolated")]
    SingularJacobian { residual: f64 },
    /// An output time lies outside the time span or the times are not sorted.
    #[error("output time {t} is outside [{t0}, {t1}] or out of order")]
    InvalidOutputTime { t: f64, t0: f64, t1: f64 },
    /// Recomputing the steps from a checkpoint did not reproduce the
    /// forward run: the reverse pass was given other parameters or another
    /// model than the simulation.
    #[error(
        "recomputing from a checkpoint did not reproduce the forward run at t = {t}; \
         pass the adjoint the model and parameters that produced the solution"
    )]
    ReplayMismatch { t: f64 },
}
