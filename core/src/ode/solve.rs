//! The explicit Runge–Kutta engine: fixed steps for Euler, Heun and RK4,
//! and Dopri5 with error control and dense output.
//!
//! Error control (Hairer, Nørsett & Wanner, *Solving ODEs I*, §II.4): the
//! embedded estimate `err = √(mean((hΣ eᵢ kᵢ / sc)²))` with
//! `sc = atol + rtol·max(|xₙ|, |xₙ₊₁|)`; a step is accepted when
//! `err ≤ 1`, and the next step is `h·clamp(safety·err^(−1/5), min_factor,
//! max_factor)` (no growth right after a rejection). The initial step is
//! Hairer's `hinit` unless given. The last step is shortened to end exactly
//! at `t1` (and a step that would leave less than 1 % of itself is
//! stretched to `t1`), so `t1` is a node of the step sequence.

use super::tableau::{DOPRI5_DENSE, Tableau};
use super::{Rhs, combine, first_non_finite};
use crate::Tangent;
use crate::error::{Error, num};

/// An explicit Runge–Kutta method.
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
}

/// Solver options; `Options::default()` gives rtol 1e-6, atol 1e-9.
///
/// ```
/// # use adrift::{differentiable, rhs};
/// use adrift::ode::{simulate, Method, Options};
/// # #[differentiable]
/// # fn decay(t: f64, x: [f64; 1], k: &f64) -> [f64; 1] {
/// #     [-k * x[0]]
/// # }
/// # rhs!(Decay = decay; 1, f64);
/// let run = |method, opts: &Options| simulate(&Decay, (0.0, 1.0), [1.0], &1.0, method, opts, &[]);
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
    /// The step of the fixed-step methods.
    pub step: f64,
    /// The first step of Dopri5 (`None`: Hairer's initial step selection).
    pub h0: Option<f64>,
    pub max_step: f64,
    pub min_step: f64,
    pub max_steps: usize,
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
    /// recomputes the rest (see adjoint.rs). `None`: store every state.
    pub max_checkpoints: Option<usize>,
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
            safety: 0.9,
            min_factor: 0.2,
            max_factor: 10.0,
            tangent_error_control: false,
            max_checkpoints: None,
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
        if self.max_checkpoints.is_some_and(|b| b < 2) {
            return bad("max_checkpoints must be at least 2".into());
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
}

/// A solved trajectory: the accepted step sequence and the outputs.
#[derive(Clone, Debug)]
pub struct Solution<const N: usize> {
    pub method: Method,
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
    /// The parameters of the run, flattened: a derivative pass given
    /// others would differentiate a run that never happened.
    pub(crate) params: Vec<f64>,
}

impl<const N: usize> Solution<N> {
    /// The number of accepted steps.
    ///
    /// ```
    /// # use adrift::{differentiable, rhs};
    /// use adrift::ode::{simulate, Method, Options};
    /// # #[differentiable]
    /// # fn decay(t: f64, x: [f64; 1], k: &f64) -> [f64; 1] {
    /// #     [-k * x[0]]
    /// # }
    /// # rhs!(Decay = decay; 1, f64);
    /// let opts = Options { step: 0.25, ..Options::default() };
    /// let sol = simulate(&Decay, (0.0, 1.0), [1.0], &1.0, Method::Euler, &opts, &[]).unwrap();
    /// assert_eq!(sol.steps(), 4);
    /// assert_eq!(sol.t, [0.0, 0.25, 0.5, 0.75, 1.0]);
    /// assert_eq!(sol.x.len(), sol.steps() + 1);
    /// // Euler on ẋ = −x: each step multiplies by 1 − h = 0.75 (exactly, here).
    /// assert_eq!(sol.final_state[0], 0.75_f64.powi(4));
    /// ```
    pub fn steps(&self) -> usize {
        self.stats.accepted
    }
}

/// Everything the step loop carries from one accepted step to the next:
/// from a copy, the run continues bit-for-bit as it did the first time.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Cursor<const N: usize> {
    /// Steps accepted so far, and trial steps (accepted or rejected).
    pub n: usize,
    tried: usize,
    pub t: f64,
    pub x: [f64; N],
    /// The first stage at `(t, x)` (FSAL; adaptive methods only).
    k1: Option<[f64; N]>,
    /// The next trial step (adaptive methods).
    h: f64,
    rejected_last: bool,
}

/// One accepted step: from `x` at `t` with size `h`.
pub(crate) struct Accepted<const N: usize, const S: usize> {
    pub t: f64,
    pub h: f64,
    pub x: [f64; N],
    pub xn: [f64; N],
    pub k: [[f64; N]; S],
}

impl<const N: usize> Cursor<N> {
    /// The state before the first step (for adaptive methods: the first
    /// stage and the initial step size).
    fn start<M: Rhs<N>, const S: usize>(
        m: &M,
        tab: &Tableau<S>,
        t0: f64,
        x0: [f64; N],
        p: &M::P,
        opts: &Options,
        stats: &mut Stats,
    ) -> Result<Self, Error> {
        let mut cur = Cursor {
            n: 0,
            tried: 0,
            t: t0,
            x: x0,
            k1: None,
            h: opts.step.min(opts.max_step),
            rejected_last: false,
        };
        if tab.e.is_some() {
            let k1 = m.eval(t0, &x0, p);
            stats.rhs_evals += 1;
            if let Some(c) = first_non_finite(&k1) {
                return Err(Error::NotFinite {
                    what: "derivative",
                    t: t0,
                    component: c,
                });
            }
            cur.h = match opts.h0 {
                Some(h) => h.min(opts.max_step),
                None => initial_step(
                    m,
                    t0,
                    &x0,
                    &k1,
                    p,
                    opts,
                    tab.order - 1,
                    &mut stats.rhs_evals,
                ),
            };
            cur.k1 = Some(k1);
        }
        Ok(cur)
    }

    /// Takes the next accepted step (after any rejected trials) towards `t1`.
    fn step<St: Stepper<N, S>, const S: usize>(
        &mut self,
        tab: &Tableau<S>,
        t1: f64,
        opts: &Options,
        stepper: &mut St,
        stats: &mut Stats,
    ) -> Result<Accepted<N, S>, Error> {
        let (t, x) = (self.t, self.x);
        let Some(e) = tab.e else {
            if self.tried >= opts.max_steps {
                return Err(Error::MaxSteps {
                    max_steps: opts.max_steps,
                    t,
                });
            }
            let mut h = opts.step.min(opts.max_step);
            if t + 1.01 * h >= t1 {
                h = t1 - t;
            }
            let k = stepper.stages(t, h, &x, None, stats);
            let xn = combine(&x, h, &tab.b, &k);
            let tn = if t + h >= t1 || h == t1 - t {
                t1
            } else {
                t + h
            };
            if let Some(c) = first_non_finite(&xn) {
                return Err(Error::NotFinite {
                    what: "state",
                    t: tn,
                    component: c,
                });
            }
            self.tried += 1;
            self.n += 1;
            self.t = tn;
            self.x = xn;
            return Ok(Accepted { t, h, x, xn, k });
        };
        let inv = 1.0 / f64::from(tab.order);
        let mut h = self.h;
        loop {
            if self.tried >= opts.max_steps {
                return Err(Error::MaxSteps {
                    max_steps: opts.max_steps,
                    t,
                });
            }
            if t + 1.01 * h >= t1 {
                h = t1 - t;
            }
            if h < opts.min_step || t + h == t {
                return Err(Error::StepSizeTooSmall { t, h });
            }
            self.tried += 1;
            let k = stepper.stages(t, h, &x, self.k1, stats);
            let xn = combine(&x, h, &tab.b, &k);
            let mut est = [0.0; N];
            for d in 0..N {
                for (i, ki) in k.iter().enumerate() {
                    est[d] += h * e[i] * ki[d];
                }
            }
            let mut err = wrms(&est, &x, &xn, opts);
            if opts.tangent_error_control {
                err = err.max(stepper.extra_error(h, &e, opts));
            }
            if !err.is_finite() {
                // Non-finite stages are the model's failure; finite stages
                // with an infinite error (a change in a component that has
                // no scale under atol = 0) only reject the step.
                if let Some(c) = k.iter().find_map(first_non_finite) {
                    return Err(Error::NotFinite {
                        what: "derivative",
                        t,
                        component: c,
                    });
                }
                if let Some(c) = first_non_finite(&xn) {
                    return Err(Error::NotFinite {
                        what: "state",
                        t,
                        component: c,
                    });
                }
            }
            if err <= 1.0 {
                let mut fac = if err == 0.0 {
                    opts.max_factor
                } else {
                    opts.safety * err.powf(-inv)
                };
                fac = fac.clamp(opts.min_factor, opts.max_factor);
                if self.rejected_last {
                    fac = fac.min(1.0);
                }
                self.rejected_last = false;
                self.h = (h * fac).min(opts.max_step);
                self.n += 1;
                self.t = if h == t1 - t { t1 } else { t + h };
                self.x = xn;
                self.k1 = Some(k[S - 1]);
                return Ok(Accepted { t, h, x, xn, k });
            }
            stats.rejected += 1;
            self.rejected_last = true;
            h *= (opts.safety * err.powf(-inv)).max(opts.min_factor);
        }
    }
}

/// The stages of one step from `x` at `t` with step `h`; `k1` reuses a
/// first stage already known (FSAL).
#[allow(clippy::too_many_arguments)]
pub(crate) fn stages<M: Rhs<N>, const N: usize, const S: usize>(
    m: &M,
    tab: &Tableau<S>,
    t: f64,
    h: f64,
    x: &[f64; N],
    p: &M::P,
    k1: Option<[f64; N]>,
    evals: &mut usize,
) -> [[f64; N]; S] {
    let mut k = [[0.0; N]; S];
    k[0] = match k1 {
        Some(k1) => k1,
        None => {
            *evals += 1;
            m.eval(t, x, p)
        }
    };
    for i in 1..S {
        let xi = combine(x, h, &tab.a[i][..i], &k[..i]);
        k[i] = m.eval(t + tab.c[i] * h, &xi, p);
        *evals += 1;
    }
    k
}

/// How the engine evaluates the stages of a trial step and learns which
/// steps were accepted: the primal run evaluates `f`; the sensitivity run
/// evaluates `f`'s JVP, carrying tangents through the same stages.
pub(crate) trait Stepper<const N: usize, const S: usize> {
    /// The stages of a trial step (`k1`: the first stage, if known).
    fn stages(
        &mut self,
        t: f64,
        h: f64,
        x: &[f64; N],
        k1: Option<[f64; N]>,
        stats: &mut Stats,
    ) -> [[f64; N]; S];
    /// An error norm of the trial step beyond the primal's (tangent-aware
    /// error control); `e` are the tableau's error weights.
    fn extra_error(&self, _h: f64, _e: &[f64; S], _opts: &Options) -> f64 {
        0.0
    }
    /// A dense output at `t + θh` inside the trial step about to be accepted.
    fn output(&mut self, _h: f64, _theta: f64) {}
    /// The trial step was accepted.
    fn accept(&mut self, h: f64);
    /// `extra_error` may change the steps (the primal cannot replay them).
    fn controls_steps(&self) -> bool {
        false
    }
}

/// The primal stepper.
pub(crate) struct Primal<'a, M: Rhs<N>, const N: usize, const S: usize> {
    pub m: &'a M,
    pub tab: &'a Tableau<S>,
    pub p: &'a M::P,
}

impl<M: Rhs<N>, const N: usize, const S: usize> Stepper<N, S> for Primal<'_, M, N, S> {
    fn stages(
        &mut self,
        t: f64,
        h: f64,
        x: &[f64; N],
        k1: Option<[f64; N]>,
        stats: &mut Stats,
    ) -> [[f64; N]; S] {
        stages(self.m, self.tab, t, h, x, self.p, k1, &mut stats.rhs_evals)
    }
    fn accept(&mut self, _: f64) {}
}

/// Runs `$body` with `$tab` bound to the method's tableau (each tableau
/// has its own stage count, a const generic, hence a macro).
macro_rules! dispatch {
    ($method:expr, |$tab:ident| $body:expr) => {
        match $method {
            $crate::ode::Method::Euler => {
                let $tab = &$crate::ode::tableau::euler();
                $body
            }
            $crate::ode::Method::Heun => {
                let $tab = &$crate::ode::tableau::heun();
                $body
            }
            $crate::ode::Method::Rk4 => {
                let $tab = &$crate::ode::tableau::rk4();
                $body
            }
            $crate::ode::Method::Dopri5 => {
                let $tab = &$crate::ode::tableau::dopri5();
                $body
            }
        }
    };
}
pub(crate) use dispatch;

/// Integrates `ẋ = f(t, x, p)` over `span` from `x0`, returning the
/// accepted steps, the states at `outputs` (sorted times in the span;
/// Dopri5's continuous extension) and the final state.
///
/// ```
/// use adrift::{differentiable, rhs, Tangent};
/// use adrift::ode::{simulate, Method, Options};
///
/// #[derive(Clone, Copy, Tangent)]
/// struct Spring { k: f64, c: f64 }
/// #[differentiable]
/// fn spring(t: f64, x: [f64; 2], p: &Spring) -> [f64; 2] {
///     [x[1], -p.k * x[0] - p.c * x[1]]
/// }
/// rhs!(SpringModel = spring; 2, Spring);
///
/// // Undamped with k = 4 from rest at 1: the position is cos 2t.
/// let p = Spring { k: 4.0, c: 0.0 };
/// let opts = Options { rtol: 1e-10, atol: 1e-12, ..Options::default() };
/// let sol = simulate(&SpringModel, (0.0, 3.0), [1.0, 0.0], &p, Method::Dopri5, &opts, &[1.0, 2.0]).unwrap();
/// for (t, y) in sol.output_times.iter().zip(&sol.outputs) {
///     assert!((y[0] - (2.0 * t).cos()).abs() < 1e-8);
/// }
/// assert!((sol.final_state[0] - 6.0_f64.cos()).abs() < 1e-8);
/// assert_eq!(sol.t.last(), Some(&3.0));
/// ```
pub fn simulate<M: Rhs<N>, const N: usize>(
    m: &M,
    span: (f64, f64),
    x0: [f64; N],
    p: &M::P,
    method: Method,
    opts: &Options,
    outputs: &[f64],
) -> Result<Solution<N>, Error> {
    dispatch!(method, |tab| run(
        m,
        tab,
        span,
        x0,
        p,
        method,
        opts,
        outputs,
        &mut Primal { m, tab, p }
    ))
}

pub(crate) fn check_inputs<const N: usize>(
    span: (f64, f64),
    x0: &[f64; N],
    opts: &Options,
    outputs: &[f64],
    method: Method,
) -> Result<(), Error> {
    opts.validate()?;
    let (t0, t1) = span;
    if !(t0.is_finite() && t1.is_finite() && t1 > t0) {
        return Err(Error::InvalidSpan { t0, t1 });
    }
    if let Some(c) = first_non_finite(x0) {
        return Err(Error::NotFinite {
            what: "initial state",
            t: t0,
            component: c,
        });
    }
    let mut last = t0;
    for &t in outputs {
        if !(t >= last && t <= t1) {
            return Err(Error::InvalidOutputTime { t, t0, t1 });
        }
        last = t;
    }
    if !outputs.is_empty() && method != Method::Dopri5 {
        return Err(Error::InvalidOption(
            "output times need the dense output of Method::Dopri5".into(),
        ));
    }
    Ok(())
}

/// The weighted RMS norm of `v` with scale `atol + rtol·max(|a|, |b|)`.
pub(crate) fn wrms<const N: usize>(
    v: &[f64; N],
    a: &[f64; N],
    b: &[f64; N],
    opts: &Options,
) -> f64 {
    if N == 0 {
        return 0.0;
    }
    let mut s = 0.0;
    for d in 0..N {
        let sc = opts.atol + opts.rtol * a[d].abs().max(b[d].abs());
        // With atol = 0 a component that is 0 has no scale: an error of 0
        // there is no error, any other is infinitely large.
        if v[d] != 0.0 {
            s += (v[d] / sc) * (v[d] / sc);
        }
    }
    (s / N as f64).sqrt()
}

/// Hairer's initial step (`hinit` of dopri5.f).
#[allow(clippy::too_many_arguments)]
fn initial_step<M: Rhs<N>, const N: usize>(
    m: &M,
    t0: f64,
    x0: &[f64; N],
    f0: &[f64; N],
    p: &M::P,
    opts: &Options,
    order: u32,
    evals: &mut usize,
) -> f64 {
    let d0 = wrms(x0, x0, x0, opts);
    let d1 = wrms(f0, x0, x0, opts);
    let h0 = if d0 < 1e-5 || d1 < 1e-5 {
        1e-6
    } else {
        0.01 * d0 / d1
    };
    let h0 = h0.min(opts.max_step);
    let x1 = combine(x0, h0, &[1.0], &[*f0]);
    let f1 = m.eval(t0 + h0, &x1, p);
    *evals += 1;
    let mut diff = [0.0; N];
    for d in 0..N {
        diff[d] = f1[d] - f0[d];
    }
    let d2 = wrms(&diff, x0, x0, opts) / h0;
    let dm = d1.max(d2);
    // A state of zeros under pure relative control (atol = 0) has no scale
    // to size a step by: start small and let the controller grow it.
    if !(d0.is_finite() && dm.is_finite()) {
        return h0.min(opts.max_step);
    }
    let h1 = if dm <= 1e-15 {
        (h0 * 1e-3).max(1e-6)
    } else {
        (0.01 / dm).powf(1.0 / f64::from(order + 1))
    };
    (100.0 * h0).min(h1).min(opts.max_step)
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn run<M: Rhs<N>, St: Stepper<N, S>, const N: usize, const S: usize>(
    m: &M,
    tab: &Tableau<S>,
    span: (f64, f64),
    x0: [f64; N],
    p: &M::P,
    method: Method,
    opts: &Options,
    outputs: &[f64],
    stepper: &mut St,
) -> Result<Solution<N>, Error> {
    check_inputs(span, &x0, opts, outputs, method)?;
    check_params(p, span.0)?;
    let (t0, t1) = span;
    let mut stats = Stats::default();
    let mut cur = Cursor::start(m, tab, t0, x0, p, opts, &mut stats)?;
    let mut sol = Solution {
        method,
        span,
        t: Vec::new(),
        x: Vec::new(),
        x_steps: Vec::new(),
        h: Vec::new(),
        output_times: outputs.to_vec(),
        outputs: Vec::with_capacity(outputs.len()),
        output_steps: Vec::with_capacity(outputs.len()),
        final_state: x0,
        stats,
        cursors: Vec::new(),
        opts: opts.clone(),
        replayable: !(opts.tangent_error_control && stepper.controls_steps()),
        params: crate::flatten(p),
    };
    record(&mut sol, &cur, None);
    let mut next_out = 0;
    while next_out < outputs.len() && outputs[next_out] <= t0 {
        sol.outputs.push(x0);
        sol.output_steps.push(None);
        stepper.output(0.0, 0.0);
        next_out += 1;
    }
    while cur.t < t1 {
        let n = cur.n;
        let st = cur.step(tab, t1, opts, stepper, &mut stats)?;
        // Dense output inside the accepted step.
        while next_out < outputs.len() && outputs[next_out] <= cur.t {
            let theta = (outputs[next_out] - st.t) / st.h;
            sol.outputs.push(dense(&st.x, &st.xn, &st.k, st.h, theta));
            sol.output_steps.push(Some((n, theta)));
            stepper.output(st.h, theta);
            next_out += 1;
        }
        stepper.accept(st.h);
        stats.accepted += 1;
        record(&mut sol, &cur, Some(st.h));
    }
    sol.final_state = cur.x;
    sol.stats = stats;
    Ok(sol)
}

/// Parameters must be finite: a NaN would otherwise surface far from its
/// cause, or not at all.
pub(crate) fn check_params<P: Tangent>(p: &P, t: f64) -> Result<(), Error> {
    match crate::flatten(p).iter().position(|v| !v.is_finite()) {
        Some(c) => Err(Error::NotFinite {
            what: "parameter",
            t,
            component: c,
        }),
        None => Ok(()),
    }
}

/// `p` must be the parameters `used` (flattened) bit for bit: derivative
/// passes differentiate the computation that was done, with its values.
pub(crate) fn check_same_params<P: Tangent>(
    p: &P,
    used: &[f64],
    of: &'static str,
) -> Result<(), Error> {
    let given = crate::flatten(p);
    match given
        .iter()
        .zip(used)
        .position(|(a, b)| a.to_bits() != b.to_bits())
    {
        Some(c) => Err(Error::Mismatch {
            what: "parameter",
            of,
            component: c,
            given: given[c],
            used: used[c],
        }),
        None => Ok(()),
    }
}

/// Dopri5's continuous extension at `t + θh` (see tableau.rs); linear in
/// `x`, `xn` and `k`, so it also maps tangents.
pub(crate) fn dense<const N: usize, const S: usize>(
    x: &[f64; N],
    xn: &[f64; N],
    k: &[[f64; N]; S],
    h: f64,
    theta: f64,
) -> [f64; N] {
    let mut out = [0.0; N];
    let th1 = 1.0 - theta;
    for d in 0..N {
        let r = xn[d] - x[d];
        let u = h * k[0][d] - r;
        let w = r - h * k[S - 1][d] - u;
        let mut z = 0.0;
        for (i, ki) in k.iter().enumerate() {
            z += DOPRI5_DENSE[i] * ki[d];
        }
        let z = h * z;
        out[d] = x[d] + theta * (r + th1 * (u + theta * (w + th1 * z)));
    }
    out
}

/// Re-runs the step sequence of `sol` (its exact step sizes, no error
/// control) from `x0` with parameters `p`: the discrete map whose exact
/// derivatives [`simulate_jvp`](super::simulate_jvp) and the adjoint
/// compute, for checking them by finite differences with frozen steps.
/// Needs the full step record (a run without `max_checkpoints`).
///
/// ```
/// # use adrift::{differentiable, rhs};
/// use adrift::ode::{replay, simulate, simulate_jvp, Method, Options};
/// # #[differentiable]
/// # fn decay(t: f64, x: [f64; 1], k: &f64) -> [f64; 1] {
/// #     [-k * x[0]]
/// # }
/// # rhs!(Decay = decay; 1, f64);
/// let opts = Options::default();
/// let sol = simulate(&Decay, (0.0, 2.0), [1.0], &0.5, Method::Dopri5, &opts, &[]).unwrap();
/// // The same inputs reproduce the final state bit for bit:
/// assert_eq!(replay(&Decay, &sol, [1.0], &0.5).unwrap(), sol.final_state);
/// // A frozen-step central difference in k matches the forward sensitivity:
/// let x_at = |k: f64| replay(&Decay, &sol, [1.0], &k).unwrap()[0];
/// let fd = (x_at(0.5 + 1e-6) - x_at(0.5 - 1e-6)) / 2e-6;
/// let (_, tan) =
///     simulate_jvp(&Decay, (0.0, 2.0), [1.0], &0.5, &[([0.0], 1.0)], Method::Dopri5, &opts, &[]).unwrap();
/// assert!((fd - tan.final_state[0][0]).abs() < 1e-8);
/// ```
pub fn replay<M: Rhs<N>, const N: usize>(
    m: &M,
    sol: &Solution<N>,
    x0: [f64; N],
    p: &M::P,
) -> Result<[f64; N], Error> {
    fn go<M: Rhs<N>, const N: usize, const S: usize>(
        m: &M,
        tab: &Tableau<S>,
        sol: &Solution<N>,
        x0: [f64; N],
        p: &M::P,
    ) -> Result<[f64; N], Error> {
        let mut x = x0;
        let mut evals = 0;
        for (n, &h) in sol.h.iter().enumerate() {
            let k = stages(m, tab, sol.t[n], h, &x, p, None, &mut evals);
            x = combine(&x, h, &tab.b, &k);
            if let Some(c) = first_non_finite(&x) {
                return Err(Error::NotFinite {
                    what: "state",
                    t: sol.t[n + 1],
                    component: c,
                });
            }
        }
        Ok(x)
    }
    if sol.h.len() != sol.steps() {
        return Err(Error::InvalidOption(
            "replay needs every step size: simulate without max_checkpoints".into(),
        ));
    }
    check_params(p, sol.span.0)?;
    if let Some(c) = first_non_finite(&x0) {
        return Err(Error::NotFinite {
            what: "initial state",
            t: sol.span.0,
            component: c,
        });
    }
    dispatch!(sol.method, |tab| go(m, tab, sol, x0, p))
}

/// Records the state after the newest accepted step (`h`: its size; `None`
/// for the initial state): everything without a budget; with one, only the
/// controller's state at multiples of a stride that doubles (dropping every
/// other checkpoint) whenever the budget would be exceeded.
fn record<const N: usize>(sol: &mut Solution<N>, cur: &Cursor<N>, h: Option<f64>) {
    let n = cur.n;
    let Some(budget) = sol.opts.max_checkpoints else {
        sol.t.push(cur.t);
        sol.h.extend(h);
        sol.x.push(cur.x);
        sol.x_steps.push(n);
        return;
    };
    let stride = if sol.x_steps.len() >= 2 {
        sol.x_steps[1] - sol.x_steps[0]
    } else {
        1
    };
    if !n.is_multiple_of(stride) {
        return;
    }
    sol.cursors.push(*cur);
    sol.x.push(cur.x);
    sol.x_steps.push(n);
    if sol.x.len() > budget {
        let stride = 2 * stride;
        sol.cursors.retain(|c| c.n.is_multiple_of(stride));
        sol.x = sol.cursors.iter().map(|c| c.x).collect();
        sol.x_steps = sol.cursors.iter().map(|c| c.n).collect();
    }
}

/// The last step `(t, h, x)` of the run (`None` if it took none),
/// recomputed from the last checkpoint when the steps were not all stored.
pub(crate) fn last_step<M: Rhs<N>, const N: usize, const S: usize>(
    m: &M,
    tab: &Tableau<S>,
    sol: &Solution<N>,
    p: &M::P,
) -> Result<Option<(f64, f64, [f64; N])>, Error> {
    let Some(n) = sol.steps().checked_sub(1) else {
        return Ok(None);
    };
    if sol.cursors.is_empty() {
        return Ok(Some((sol.t[n], sol.h[n], sol.x[n])));
    }
    replayable(sol)?;
    // The last checkpoint before the last step (the very last one may sit
    // at t1 itself, where no step is left to take); step 0's always exists.
    let Some(mut cur) = sol.cursors.iter().rev().find(|c| c.n <= n).copied() else {
        return Err(Error::ReplayMismatch { t: sol.span.0 });
    };
    let mut stats = Stats::default();
    let mut primal = Primal { m, tab, p };
    loop {
        let st = cur.step(tab, sol.span.1, &sol.opts, &mut primal, &mut stats)?;
        if cur.n > n {
            if (cur.t, cur.x) != (sol.span.1, sol.final_state) {
                return Err(Error::ReplayMismatch { t: cur.t });
            }
            return Ok(Some((st.t, st.h, st.x)));
        }
        if cur.t >= sol.span.1 {
            return Err(Error::ReplayMismatch { t: cur.t });
        }
    }
}

fn replayable<const N: usize>(sol: &Solution<N>) -> Result<(), Error> {
    if sol.replayable {
        Ok(())
    } else {
        Err(Error::InvalidOption(
            "a checkpointed run whose steps the tangents controlled cannot be replayed: \
             take the adjoint's forward run from `simulate`"
                .into(),
        ))
    }
}

/// Calls `f(n, tₙ, hₙ, xₙ)` for every step `n`, last to first. Without a
/// budget they are all stored. With a budget `b`, each segment between
/// checkpoints is replayed from the controller state stored there (the
/// same operations on the same values, so bit-for-bit the forward run's
/// steps, rejected trials included), with at most `b` further states held
/// at once, placed by binomial checkpointing (Griewank & Walther's
/// Revolve): with `s` free slots and at most `r` replays of each step,
/// `β(s, r) = C(s + r, s)` steps can be reversed. Memory: at most `b`
/// states besides the `b` checkpoints, whatever the step count;
/// recompute: each step at most `r` times, the least `r` with
/// `C(b + r, b) ≥ L` for a segment of `L` steps between checkpoints (the
/// online thinning keeps them evenly spaced, `L ≤ 2M/b` for `M` steps).
/// `stats` counts the recomputation.
pub(crate) fn for_each_step_rev<M: Rhs<N>, const N: usize, const S: usize>(
    m: &M,
    tab: &Tableau<S>,
    sol: &Solution<N>,
    p: &M::P,
    stats: &mut Stats,
    mut f: impl FnMut(usize, f64, f64, &[f64; N]),
) -> Result<(), Error> {
    let steps = sol.steps();
    if sol.cursors.is_empty() {
        for n in (0..steps).rev() {
            f(n, sol.t[n], sol.h[n], &sol.x[n]);
        }
        return Ok(());
    }
    replayable(sol)?;
    // A budget beyond the step count holds every state: cap it there, so
    // the slot arithmetic below stays far from overflow.
    let budget = sol
        .opts
        .max_checkpoints
        .unwrap_or(2)
        .clamp(2, steps.saturating_add(2));
    for i in (0..sol.cursors.len()).rev() {
        let (b, expect) = match sol.cursors.get(i + 1) {
            Some(c) => (c.n, (c.t, c.x)),
            None => (steps, (sol.span.1, sol.final_state)),
        };
        let end = segment(m, tab, sol, p, sol.cursors[i], b, budget, stats, &mut f)?;
        if end.n != b || (end.t, end.x) != expect {
            return Err(Error::ReplayMismatch { t: end.t });
        }
    }
    Ok(())
}

/// `β(s, r) = C(s + r, s)`, saturating: the most steps `s` slots reverse
/// with at most `r` replays of each.
fn beta(s: usize, r: usize) -> u128 {
    let mut c: u128 = 1;
    for i in 1..=s.min(r) as u128 {
        // C(n, i) = C(n, i−1)·(n − i + 1)/i, exact at every step.
        let n = (s + r) as u128;
        c = match c.checked_mul(n - i + 1) {
            Some(v) => v / i,
            None => return u128::MAX,
        };
    }
    c
}

/// Replays steps `cur.n .. b` with `slots` states to spare, visiting them
/// last to first; returns the cursor at `b`.
#[allow(clippy::too_many_arguments)]
fn segment<M: Rhs<N>, const N: usize, const S: usize>(
    m: &M,
    tab: &Tableau<S>,
    sol: &Solution<N>,
    p: &M::P,
    cur: Cursor<N>,
    b: usize,
    slots: usize,
    stats: &mut Stats,
    f: &mut impl FnMut(usize, f64, f64, &[f64; N]),
) -> Result<Cursor<N>, Error> {
    let (a, t1, opts) = (cur.n, sol.span.1, &sol.opts);
    let len = b.saturating_sub(a);
    let mut primal = Primal { m, tab, p };
    let mut c = cur;
    // Few enough steps to hold them all: `slots` states besides `cur`,
    // whose step is replayed from `cur` itself (β(s, 1) = s + 1). With no
    // slot left the split below never hands over more than one step; the
    // `slots == 0` test keeps an impossible longer segment from looping.
    if slots == 0 || len <= slots.saturating_add(1) {
        let mut steps = Vec::with_capacity(len);
        while c.n < b && c.t < t1 {
            let st = c.step(tab, t1, opts, &mut primal, stats)?;
            steps.push((st.t, st.h, st.x));
        }
        for (j, (t, h, x)) in steps.iter().enumerate().rev() {
            f(a + j, *t, *h, x);
        }
        return Ok(c);
    }
    // β(s, r) = β(s − 1, r) + β(s, r − 1): the last β(s − 1, r) steps are
    // reversed from a new checkpoint with one slot less, then the first
    // ones from `cur` with all slots again.
    let mut r = 1;
    while beta(slots, r) < len as u128 {
        r += 1;
    }
    let right = beta(slots - 1, r).min(len as u128 - 1) as usize;
    let mid = a + (len - right);
    while c.n < mid && c.t < t1 {
        c.step(tab, t1, opts, &mut primal, stats)?;
    }
    // A replay that ends early has departed from the forward run.
    if c.n < mid {
        return Err(Error::ReplayMismatch { t: c.t });
    }
    let end = segment(m, tab, sol, p, c, b, slots - 1, stats, f)?;
    segment(m, tab, sol, p, cur, mid, slots, stats, f)?;
    Ok(end)
}
