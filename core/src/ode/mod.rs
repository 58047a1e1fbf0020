//! Differentiable integration of `ẋ = f(t, x, p)`.
//!
//! - [`Rhs`], [`RhsJvp`], [`RhsVjp`]: what a model provides, one capability
//!   each; [`rhs!`](crate::rhs) implements all three for a
//!   `#[differentiable] fn f(t: f64, x: [f64; N], p: &P) -> [f64; N]`.
//! - [`Problem`]: a run's inputs in one value — the model, span, initial
//!   state and parameters, the method (explicit Runge–Kutta: Euler, Heun,
//!   RK4 at a fixed step, Dopri5 with error control and dense output; the
//!   stiff ESDIRK KenCarp4, L-stable with a Hermite interpolant; `Auto`,
//!   which chooses), the options, the output times and the zero-crossing
//!   events (recorded or terminal).
//! - [`Problem::solve`] gives a [`Run`]: the [`Solution`] and its problem.
//!   [`Run::adjoint`] is the discrete adjoint of a loss of the final state,
//!   the dense outputs and the events' times and states (a [`Seed`]);
//!   [`Run::adjoint_integral`] of an integral cost `∫ g(t, x, p) dt`
//!   ([`cost!`](crate::cost)); [`Run::replay`] the frozen-step map.
//! - [`Problem::solve_jvp`], [`Problem::sensitivities`]: discrete forward
//!   sensitivities (chosen directions, or the full matrices);
//!   [`Problem::solve_adjoint`]: the run and its adjoint in one pass.
//! - [`steady_state`], [`steady_gradient`]: equilibria by Newton's method,
//!   their eigenvalues, and their gradients by the implicit function theorem.
//!
//! Both derivative passes differentiate *the computation the solver
//! performed*: the same stages of the same accepted steps. The step sizes
//! are frozen — the error controller is not differentiated, as in diffrax
//! and CasADi — so the derivatives are exact derivatives of the discrete
//! solution, and forward and reverse agree to round-off. Two things do
//! move with the parameters: a node at a breakpoint ([`Rhs::breakpoints`])
//! with the breakpoint, and with it the sizes of the steps on either side
//! (the jump term); and an event's time, by the implicit function theorem
//! on its crossing (a terminal one ends the run there).
//!
//! Where each part lives, from the front end down: `problem.rs` (the
//! problem and its run), `options.rs` (methods and options),
//! `validate.rs` (the inputs' checks), `engine.rs` (a run: the method
//! chosen, the accepted steps walked), `cursor.rs` (one accepted step, in
//! its phases), `solution.rs` (the solved trajectory), `replay.rs` (the
//! steps taken again), `auto.rs` (`Method::Auto`'s choice), `probe.rs`
//! (the probe tangent), `controller.rs` (the error norm and the step-size
//! rule), `explicit.rs` and `implicit.rs` (the explicit and ESDIRK stages,
//! with the latter's Newton iteration), `tableau.rs` (the Butcher tables),
//! `dense.rs` (the interpolants), `breaks.rs` (breakpoints), `events.rs`
//! (zero crossings); the derivative passes `sens.rs` (forward
//! sensitivities), `adjoint.rs` (the discrete adjoint), `checkpoints.rs`
//! (the reverse visit, Revolve), `tape.rs` (the recorded adjoint run);
//! `steady.rs` and `trim.rs` (equilibria and trims), `input.rs` (input
//! signals).
//!
//! ```
//! use adrift::{differentiable, rhs};
//! use adrift::ode::{Method, Options, Problem, Seed};
//!
//! /// ẋ = −k x: decay.
//! #[differentiable]
//! fn decay(t: f64, x: [f64; 1], k: &f64) -> [f64; 1] {
//!     [-k * x[0]]
//! }
//! rhs!(Decay = decay; 1, f64);
//!
//! let opts = Options { rtol: 1e-10, atol: 1e-12, ..Options::default() };
//! let problem = Problem::new(&Decay, (0.0, 2.0), [1.0], 0.5).method(Method::Dopri5).options(opts);
//! let run = problem.solve().unwrap();
//! assert!((run.final_state[0] - (-1.0_f64).exp()).abs() < 1e-9);
//! // d x(2) / d k = −2 e^{−1}, forward and reverse:
//! let (_, tangents) = problem.solve_jvp(&[([0.0], 1.0)]).unwrap();
//! let bar_k = run.adjoint(Seed::final_state([1.0])).unwrap().p;
//! let dk = tangents.final_state[0][0];
//! assert!((dk + 2.0 * (-1.0_f64).exp()).abs() < 1e-8);
//! assert!((dk - bar_k).abs() < 1e-14);
//! ```

// Index loops over stages and components read as the formulas they
// implement; `!(x > 0.0)` is deliberate where NaN must be rejected too.
#![allow(
    clippy::needless_range_loop,
    clippy::neg_cmp_op_on_partial_ord,
    clippy::type_complexity
)]

mod adjoint;
mod audit;
mod auto;
mod breaks;
mod checkpoints;
mod controller;
mod cursor;
mod dense;
mod engine;
mod events;
mod explicit;
mod implicit;
pub mod input;
mod lu;
mod options;
mod probe;
mod problem;
mod replay;
mod sens;
mod solution;
mod steady;
pub mod tableau;
mod tape;
mod trim;
mod validate;

pub use adjoint::Gradient;
pub use audit::{AUDIT_GAIN, AUDIT_RTOLS, FLOOR_TIMES};
pub use auto::{AUTO_STEPS, AUTO_STREAK};
pub use checkpoints::{MAX_REPLAYED, MAX_REPLAYS};
pub use events::{Direction, Event, EventFn, EventHit, SAMPLES};
pub use options::{ATOL_LIMIT, Audit, MAX_STEPS_LIMIT, Method, Options, RTOL_LIMIT, Stats};
pub use problem::{Problem, Run, Seed};
pub use sens::Tangents;
pub use solution::{Solution, Switch};
pub use steady::MAX_NEWTON_ITERATIONS;
pub use steady::{Linearisation, NewtonOptions, Steady, linearise, steady_gradient, steady_state};
pub use trim::{Trim, TrimGradient, TrimOptions, TrimSpec, trim, trim_gradient};

use crate::Tangent;

/// A right-hand side `f(t, x, p)` with an `N`-dimensional state.
///
/// [`Problem::solve`] and [`Run::replay`] need only this; a hand-written
/// model works:
///
/// ```
/// use adrift::ode::{Method, Options, Problem, Rhs};
///
/// /// ẋ = −k x, without derivatives.
/// struct Decay;
/// impl Rhs<1> for Decay {
///     type P = f64;
///     fn eval(&self, _t: f64, x: &[f64; 1], k: &f64) -> [f64; 1] {
///         [-k * x[0]]
///     }
/// }
///
/// let opts = Options { rtol: 1e-10, atol: 1e-12, ..Options::default() };
/// let run = Problem::new(&Decay, (0.0, 1.0), [1.0], 1.0).method(Method::Dopri5).options(opts).solve().unwrap();
/// assert!((run.final_state[0] - (-1.0_f64).exp()).abs() < 1e-9);
/// ```
pub trait Rhs<const N: usize> {
    /// The parameters (any [`Tangent`] type).
    type P: Tangent;
    fn eval(&self, t: f64, x: &[f64; N], p: &Self::P) -> [f64; N];

    /// The times where `f` has a kink or a jump in `t` (an input's
    /// breakpoints, [`input`]), in any order: the integrator steps onto
    /// each one inside the span and restarts there. A segment starts at its
    /// breakpoint (`t ≥ τ`, as the [`input`] signals' `segment`): a step
    /// ending at `τ` evaluates its stages strictly before `τ`. None by
    /// default.
    fn breakpoints(&self, _p: &Self::P) -> Vec<f64> {
        Vec::new()
    }

    /// `∂f/∂x·dx`, for the Jacobian of an implicit method
    /// ([`Method::KenCarp4`]); `None` (the default) for a model without
    /// forward mode. [`rhs!`](crate::rhs) models have it.
    fn state_jvp(&self, _t: f64, _x: &[f64; N], _p: &Self::P, _dx: &[f64; N]) -> Option<[f64; N]> {
        None
    }

    /// `(f, ∂f/∂x·dx)` in one evaluation, for the step controller's probe
    /// ([`Options::probe`]); it must equal `(eval, state_jvp)` bit for bit,
    /// as the default is. [`rhs!`](crate::rhs) models compute both in one
    /// pass of their JVP.
    fn eval_state_jvp(
        &self,
        t: f64,
        x: &[f64; N],
        p: &Self::P,
        dx: &[f64; N],
    ) -> ([f64; N], Option<[f64; N]>) {
        (self.eval(t, x, p), self.state_jvp(t, x, p, dx))
    }
}

/// Forward mode of a right-hand side.
///
/// ```
/// # use adrift::{differentiable, rhs, Tangent};
/// # #[derive(Clone, Copy, Tangent)]
/// # struct Spring { k: f64, c: f64 }
/// # #[differentiable]
/// # fn spring(t: f64, x: [f64; 2], p: &Spring) -> [f64; 2] {
/// #     [x[1], -p.k * x[0] - p.c * x[1]]
/// # }
/// # rhs!(SpringModel = spring; 2, Spring);
/// use adrift::ode::RhsJvp;
///
/// let (p, x) = (Spring { k: 4.0, c: 0.3 }, [0.5, 2.0]);
/// let zero = Spring { k: 0.0, c: 0.0 };
/// // ∂f/∂x·[1, 0] is the Jacobian's first column, [0, −k]:
/// let (f, df) = SpringModel.jvp(0.0, &x, &p, &[1.0, 0.0], &zero);
/// assert_eq!(f, [2.0, -4.0 * 0.5 - 0.3 * 2.0]);
/// assert_eq!(df, [0.0, -4.0]);
/// // ∂f/∂p·(dk = 1) is [0, −x₀]:
/// let dk = Spring { k: 1.0, c: 0.0 };
/// assert_eq!(SpringModel.jvp(0.0, &x, &p, &[0.0; 2], &dk).1, [0.0, -0.5]);
/// ```
pub trait RhsJvp<const N: usize>: Rhs<N> {
    /// `(f, ∂f/∂t·dt + ∂f/∂x·dx + ∂f/∂p·dp)`.
    fn jvp_t(
        &self,
        t: f64,
        x: &[f64; N],
        p: &Self::P,
        dt: f64,
        dx: &[f64; N],
        dp: &Self::P,
    ) -> ([f64; N], [f64; N]);

    /// `(f, ∂f/∂x·dx + ∂f/∂p·dp)`.
    fn jvp(
        &self,
        t: f64,
        x: &[f64; N],
        p: &Self::P,
        dx: &[f64; N],
        dp: &Self::P,
    ) -> ([f64; N], [f64; N]) {
        self.jvp_t(t, x, p, 0.0, dx, dp)
    }

    /// `f` at one point and the tangents `out[d] = ∂f/∂x·dxs[d] + ∂f/∂p·dps[d]`
    /// of many directions, counting the evaluations in `stats`. The default
    /// runs one JVP per direction; [`rhs!`](crate::rhs) models, which also
    /// have a pullback, build the local Jacobian from `N` pullbacks instead
    /// when there are more directions than states ([`jacobian_tangents`]),
    /// so `K` directions cost `N` pullbacks (a primal and a reverse sweep
    /// each) and `K` small mat-vecs rather than `K` JVPs. (A forward pass
    /// with a single direction calls [`RhsJvp::jvp`] directly.)
    #[allow(clippy::too_many_arguments)]
    fn jvp_many(
        &self,
        t: f64,
        x: &[f64; N],
        p: &Self::P,
        dxs: &[[f64; N]],
        dps: &[Self::P],
        out: &mut [[f64; N]],
        stats: &mut Stats,
    ) -> [f64; N] {
        jvp_each(self, t, x, p, dxs, dps, out, stats)
    }

    /// The tangents of [`Rhs::breakpoints`] along `dp` (same order). The
    /// default says they do not depend on `p`: override it when they do
    /// (`rhs!(..; breakpoints = f)` does), or their moving is not seen.
    fn breakpoints_jvp(&self, p: &Self::P, _dp: &Self::P) -> Vec<f64> {
        vec![0.0; self.breakpoints(p).len()]
    }
}

/// [`RhsJvp::jvp_many`] by one JVP per direction.
///
/// ```
/// # use adrift::{differentiable, rhs, Tangent};
/// # #[derive(Clone, Copy, Tangent)]
/// # struct Spring { k: f64, c: f64 }
/// # #[differentiable]
/// # fn spring(t: f64, x: [f64; 2], p: &Spring) -> [f64; 2] {
/// #     [x[1], -p.k * x[0] - p.c * x[1]]
/// # }
/// # rhs!(SpringModel = spring; 2, Spring);
/// use adrift::ode::{jvp_each, Rhs, Stats};
///
/// let (p, x) = (Spring { k: 4.0, c: 0.3 }, [0.5, 2.0]);
/// let zero = Spring { k: 0.0, c: 0.0 };
/// let mut out = [[0.0; 2]; 2];
/// let mut stats = Stats::default();
/// let f = jvp_each(&SpringModel, 0.0, &x, &p, &[[1.0, 0.0], [0.0, 1.0]], &[zero; 2], &mut out, &mut stats);
/// assert_eq!(f, SpringModel.eval(0.0, &x, &p));
/// assert_eq!(out, [[0.0, -4.0], [1.0, -0.3]]); // the Jacobian's columns
/// assert_eq!(stats.jvp_evals, 2);
/// ```
#[allow(clippy::too_many_arguments)]
pub fn jvp_each<M: RhsJvp<N> + ?Sized, const N: usize>(
    m: &M,
    t: f64,
    x: &[f64; N],
    p: &M::P,
    dxs: &[[f64; N]],
    dps: &[M::P],
    out: &mut [[f64; N]],
    stats: &mut Stats,
) -> [f64; N] {
    let mut y = None;
    for (d, (dx, dp)) in dxs.iter().zip(dps).enumerate() {
        let (yd, dy) = m.jvp(t, x, p, dx, dp);
        out[d] = dy;
        y.get_or_insert(yd);
        stats.jvp_evals += 1;
    }
    match y {
        Some(y) => y,
        None => {
            stats.rhs_evals += 1;
            m.eval(t, x, p)
        }
    }
}

/// [`RhsJvp::jvp_many`] through the local Jacobian: row `i` of
/// `[∂f/∂x | ∂f/∂p]` is the pullback of the unit cotangent `eᵢ`, and each
/// direction's tangent is then `Σⱼ (∂fᵢ/∂xⱼ) dxⱼ + ⟨∂fᵢ/∂p, dp⟩`. Used by
/// `rhs!` models when `dxs.len() > N`; the tangents equal the per-direction
/// JVPs to round-off (the sums are associated differently).
///
/// ```
/// # use adrift::{differentiable, rhs, Tangent};
/// # #[derive(Clone, Copy, Tangent)]
/// # struct Spring { k: f64, c: f64 }
/// # #[differentiable]
/// # fn spring(t: f64, x: [f64; 2], p: &Spring) -> [f64; 2] {
/// #     [x[1], -p.k * x[0] - p.c * x[1]]
/// # }
/// # rhs!(SpringModel = spring; 2, Spring);
/// use adrift::ode::{jacobian_tangents, jvp_each, Stats};
///
/// let (p, x) = (Spring { k: 4.0, c: 0.3 }, [0.5, 2.0]);
/// let zero = Spring { k: 0.0, c: 0.0 };
/// // Three directions for two states: along x₀, x₁ and k.
/// let dxs = [[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]];
/// let dps = [zero, zero, Spring { k: 1.0, c: 0.0 }];
/// let (mut by_jvp, mut by_jac) = ([[0.0; 2]; 3], [[0.0; 2]; 3]);
/// let mut stats = Stats::default();
/// jvp_each(&SpringModel, 0.0, &x, &p, &dxs, &dps, &mut by_jvp, &mut stats);
/// jacobian_tangents(&SpringModel, 0.0, &x, &p, &dxs, &dps, &mut by_jac, &mut stats);
/// assert_eq!((stats.jvp_evals, stats.vjp_evals), (3, 2)); // 3 JVPs, or 2 pullbacks
/// for (a, b) in by_jvp.iter().zip(&by_jac) {
///     assert!((a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12);
/// }
/// ```
#[allow(clippy::too_many_arguments)]
pub fn jacobian_tangents<M: RhsJvp<N> + RhsVjp<N> + ?Sized, const N: usize>(
    m: &M,
    t: f64,
    x: &[f64; N],
    p: &M::P,
    dxs: &[[f64; N]],
    dps: &[M::P],
    out: &mut [[f64; N]],
    stats: &mut Stats,
) -> [f64; N] {
    debug_assert_eq!(dxs.len(), dps.len());
    let mut y = [0.0; N];
    let mut jx = [[0.0; N]; N];
    let mut jp = [M::P::zero(); N];
    for i in 0..N {
        let (yi, pb) = m.pullback(t, x, p);
        let mut e = [0.0; N];
        e[i] = 1.0;
        let (_, bx, bp) = pb(e);
        y = yi;
        jx[i] = bx;
        jp[i] = bp;
        stats.vjp_evals += 1;
    }
    for (d, (dx, dp)) in dxs.iter().zip(dps).enumerate() {
        for i in 0..N {
            let mut s = jp[i].dot(dp);
            for j in 0..N {
                s += jx[i][j] * dx[j];
            }
            out[d][i] = s;
        }
    }
    y
}

/// Reverse mode of a right-hand side, split as a pullback: `(f, pb)` where
/// `pb(bar)` returns `(bar_t, bar_x, bar_p)`.
///
/// ```
/// # use adrift::{differentiable, rhs, Tangent};
/// # #[derive(Clone, Copy, Tangent)]
/// # struct Spring { k: f64, c: f64 }
/// # #[differentiable]
/// # fn spring(t: f64, x: [f64; 2], p: &Spring) -> [f64; 2] {
/// #     [x[1], -p.k * x[0] - p.c * x[1]]
/// # }
/// # rhs!(SpringModel = spring; 2, Spring);
/// use adrift::ode::RhsVjp;
///
/// let (p, x) = (Spring { k: 4.0, c: 0.3 }, [0.5, 2.0]);
/// // The cotangent [0, 1] pulls back the Jacobian's second row, [−k, −c],
/// // and ∂f₁/∂p = (−x₀, −x₁):
/// let (f, bar_t, bar_x, bar_p) = SpringModel.vjp(0.0, &x, &p, &[0.0, 1.0]);
/// assert_eq!((bar_t, bar_x), (0.0, [-4.0, -0.3]));
/// assert_eq!((bar_p.k, bar_p.c), (-0.5, -2.0));
/// // The pullback splits the primal from the reverse sweep:
/// let (y, pb) = SpringModel.pullback(0.0, &x, &p);
/// assert_eq!(y, f);
/// assert_eq!(pb([1.0, 0.0]).1, [0.0, 1.0]);
/// ```
pub trait RhsVjp<const N: usize>: Rhs<N> {
    fn pullback(
        &self,
        t: f64,
        x: &[f64; N],
        p: &Self::P,
    ) -> (
        [f64; N],
        impl FnOnce([f64; N]) -> (f64, [f64; N], Self::P) + use<Self, N>,
    );

    /// `(f, bar_t, bar_x, bar_p)` for the output cotangent `bar`.
    fn vjp(
        &self,
        t: f64,
        x: &[f64; N],
        p: &Self::P,
        bar: &[f64; N],
    ) -> ([f64; N], f64, [f64; N], Self::P) {
        let (y, pb) = self.pullback(t, x, p);
        let (bt, bx, bp) = pb(*bar);
        (y, bt, bx, bp)
    }

    /// `Σᵢ bar[i]·∂τᵢ/∂p` for the [`Rhs::breakpoints`] `τ` (the adjoint of
    /// [`RhsJvp::breakpoints_jvp`]; zero by default, as it).
    fn breakpoints_vjp(&self, _p: &Self::P, _bar: &[f64]) -> Self::P {
        Self::P::zero()
    }
}

/// A scalar running cost `g(t, x, p)` in reverse mode, for losses with an
/// integral term `∫ g dt` ([`Run::adjoint_integral`]); [`cost!`](crate::cost)
/// implements it for a `#[differentiable] fn g(t: f64, x: [f64; N], p: &P) -> f64`.
pub trait CostVjp<const N: usize> {
    type P: Tangent;
    /// `(g, pb)` where `pb(bar)` returns `(bar_t, bar_x, bar_p)`.
    fn pullback(
        &self,
        t: f64,
        x: &[f64; N],
        p: &Self::P,
    ) -> (
        f64,
        impl FnOnce(f64) -> (f64, [f64; N], Self::P) + use<Self, N>,
    );
}

/// Declares a running cost for [`Run::adjoint_integral`] from a
/// `#[differentiable] fn g(t: f64, x: [f64; N], p: &P) -> f64`: a unit
/// struct implementing [`CostVjp`].
///
/// ```
/// use adrift::{cost, differentiable};
///
/// /// The squared yaw rate, for ∫ r² dt.
/// #[differentiable]
/// pub fn yaw_energy(t: f64, x: [f64; 2], p: &f64) -> f64 {
///     x[1] * x[1]
/// }
/// cost!(pub YawEnergy = yaw_energy; 2, f64);
///
/// use adrift::ode::CostVjp;
/// let (g, pb) = YawEnergy.pullback(0.0, &[0.5, 2.0], &1.0);
/// assert_eq!(g, 4.0);
/// assert_eq!(pb(1.0).1, [0.0, 4.0]);
/// ```
#[macro_export]
macro_rules! cost {
    ($vis:vis $name:ident = $($f:ident)::+ ; $n:literal, $p:ty) => {
        #[derive(Clone, Copy, Debug, Default)]
        $vis struct $name;
        impl $crate::ode::CostVjp<$n> for $name {
            type P = $p;
            #[inline]
            fn pullback(
                &self,
                t: f64,
                x: &[f64; $n],
                p: &$p,
            ) -> (f64, impl FnOnce(f64) -> (f64, [f64; $n], $p) + use<>) {
                $($f)::+::pullback_full(t, *x, p)
            }
        }
    };
}

/// Declares a model for the integrator from a `#[differentiable]` function
/// `fn f(t: f64, x: [f64; N], p: &P) -> [f64; N]`: a unit struct
/// implementing [`Rhs`], [`RhsJvp`] and [`RhsVjp`] through the function's
/// generated companions.
///
/// ```
/// use adrift::{differentiable, rhs};
///
/// #[differentiable]
/// pub fn oscillator(t: f64, x: [f64; 2], w: &f64) -> [f64; 2] {
///     [x[1], -w * w * x[0]]
/// }
/// rhs!(pub Oscillator = oscillator; 2, f64);
///
/// // The dimension is any constant expression:
/// const CARS: usize = 3;
/// #[differentiable]
/// pub fn drift(t: f64, x: [f64; 2 * CARS], v: &f64) -> [f64; 2 * CARS] {
///     let mut dx = x;
///     for i in 0..2 * CARS {
///         dx[i] = -v * x[i];
///     }
///     dx
/// }
/// rhs!(pub Drift = drift; 2 * CARS, f64);
///
/// use adrift::ode::Rhs;
/// assert_eq!(Oscillator.eval(0.0, &[1.0, 0.0], &2.0), [0.0, -4.0]);
/// ```
///
/// A model driven by an [`input`] signal declares the signal's kinks with
/// `breakpoints = g`, a `#[differentiable] fn g(p: &P) -> [f64; K]`: the
/// integrator steps onto each one, and the derivative passes move them
/// with the parameters they depend on (the dwell's start moves with the
/// frequency).
///
/// ```
/// use adrift::{differentiable, rhs, Tangent};
/// use adrift::ode::input::SineWithDwell;
/// use adrift::ode::{Method, Problem, Seed};
///
/// #[derive(Clone, Copy, Tangent)]
/// pub struct Lag { rate: f64, steer: SineWithDwell }
///
/// #[differentiable]
/// pub fn lag(t: f64, x: [f64; 1], p: &Lag) -> [f64; 1] {
///     [p.rate * (p.steer.at(t) - x[0])]
/// }
/// #[differentiable]
/// pub fn lag_breaks(p: &Lag) -> [f64; 4] {
///     p.steer.breakpoints()
/// }
/// rhs!(pub LagModel = lag; 1, Lag; breakpoints = lag_breaks);
///
/// let p = Lag { rate: 5.0, steer: SineWithDwell::fmvss126(0.1).unwrap() };
/// let sol = Problem::new(&LagModel, (0.0, 3.0), [0.0], p).method(Method::Dopri5).solve().unwrap();
/// assert!(p.steer.breakpoints().iter().all(|b| sol.t.contains(b)));
/// // d x(3) / d dwell, with the dwell's end and the completion of steer moving:
/// let g = sol.adjoint(Seed::final_state([1.0])).unwrap();
/// assert!(g.p.steer.dwell.is_finite());
/// ```
#[macro_export]
macro_rules! rhs {
    ($vis:vis $name:ident = $($f:ident)::+ ; $n:expr, $p:ty) => {
        $crate::rhs!(@model $vis $name = $($f)::+ ; $n, $p; {}; {}; {});
    };
    ($vis:vis $name:ident = $($f:ident)::+ ; $n:expr, $p:ty; breakpoints = $($b:ident)::+ $(,)?) => {
        $crate::rhs!(@model $vis $name = $($f)::+ ; $n, $p;
            {
                #[inline]
                fn breakpoints(&self, p: &$p) -> ::std::vec::Vec<f64> {
                    $($b)::+(p).to_vec()
                }
            };
            {
                #[inline]
                fn breakpoints_jvp(&self, p: &$p, dp: &$p) -> ::std::vec::Vec<f64> {
                    $($b)::+::jvp_full(p, dp).1.to_vec()
                }
            };
            {
                #[inline]
                fn breakpoints_vjp(&self, p: &$p, bar: &[f64]) -> $p {
                    let (tau, pb) = $($b)::+::pullback_full(p);
                    let mut b = tau;
                    for (bi, v) in b.iter_mut().zip(bar) {
                        *bi = *v;
                    }
                    pb(b).0
                }
            });
    };
    (@model $vis:vis $name:ident = $($f:ident)::+ ; $n:expr, $p:ty;
        { $($brk:tt)* }; { $($brk_jvp:tt)* }; { $($brk_vjp:tt)* }) => {
        #[derive(Clone, Copy, Debug, Default)]
        $vis struct $name;
        impl $crate::ode::Rhs<{ $n }> for $name {
            type P = $p;
            #[inline]
            fn eval(&self, t: f64, x: &[f64; $n], p: &$p) -> [f64; $n] {
                $($f)::+(t, *x, p)
            }
            #[inline]
            fn state_jvp(
                &self,
                t: f64,
                x: &[f64; $n],
                p: &$p,
                dx: &[f64; $n],
            ) -> ::std::option::Option<[f64; $n]> {
                let zero = <$p as $crate::Tangent>::zero();
                ::std::option::Option::Some($($f)::+::jvp_full(t, *x, p, 0.0, *dx, &zero).1)
            }
            #[inline]
            fn eval_state_jvp(
                &self,
                t: f64,
                x: &[f64; $n],
                p: &$p,
                dx: &[f64; $n],
            ) -> ([f64; $n], ::std::option::Option<[f64; $n]>) {
                let zero = <$p as $crate::Tangent>::zero();
                let (f, df) = $($f)::+::jvp_full(t, *x, p, 0.0, *dx, &zero);
                (f, ::std::option::Option::Some(df))
            }
            $($brk)*
        }
        impl $crate::ode::RhsJvp<{ $n }> for $name {
            #[inline]
            fn jvp_t(
                &self,
                t: f64,
                x: &[f64; $n],
                p: &$p,
                dt: f64,
                dx: &[f64; $n],
                dp: &$p,
            ) -> ([f64; $n], [f64; $n]) {
                $($f)::+::jvp_full(t, *x, p, dt, *dx, dp)
            }
            #[inline]
            fn jvp_many(
                &self,
                t: f64,
                x: &[f64; $n],
                p: &$p,
                dxs: &[[f64; $n]],
                dps: &[$p],
                out: &mut [[f64; $n]],
                stats: &mut $crate::ode::Stats,
            ) -> [f64; $n] {
                // More directions than states: N pullbacks and small
                // mat-vecs beat one JVP per direction.
                if dxs.len() > $n {
                    $crate::ode::jacobian_tangents(self, t, x, p, dxs, dps, out, stats)
                } else {
                    $crate::ode::jvp_each(self, t, x, p, dxs, dps, out, stats)
                }
            }
            $($brk_jvp)*
        }
        impl $crate::ode::RhsVjp<{ $n }> for $name {
            #[inline]
            fn pullback(
                &self,
                t: f64,
                x: &[f64; $n],
                p: &$p,
            ) -> ([f64; $n], impl FnOnce([f64; $n]) -> (f64, [f64; $n], $p) + use<>) {
                $($f)::+::pullback_full(t, *x, p)
            }
            $($brk_vjp)*
        }
    };
}

/// `x + h·Σ cᵢ kᵢ` over the stages with a non-zero coefficient.
#[inline]
pub(crate) fn combine<const N: usize>(
    x: &[f64; N],
    h: f64,
    coef: &[f64],
    k: &[[f64; N]],
) -> [f64; N] {
    let mut out = *x;
    for (c, ki) in coef.iter().zip(k) {
        if *c != 0.0 {
            let hc = h * c;
            for d in 0..N {
                out[d] += hc * ki[d];
            }
        }
    }
    out
}

pub(crate) fn first_non_finite<const N: usize>(x: &[f64; N]) -> Option<usize> {
    x.iter().position(|v| !v.is_finite())
}
