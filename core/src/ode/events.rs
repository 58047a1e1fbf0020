//! Events: times where a scalar `g(t, x, p)` crosses zero (a yaw rate
//! reaching 90 % of its steady value, a sideslip bound, a wheel's vertical
//! load reaching zero), located on the accepted steps' dense output, and
//! their exact sensitivities (the guide's "Events").
//!
//! - **Location.** After each accepted step, `G(θ) = g(t + θh, x̂(θ), p)` is
//!   sampled at the step's ends and [`SAMPLES`]` − 1` interior points (end
//!   values alone miss a `g` that crosses twice in one step), and every
//!   sign change in the event's [`Direction`] is bracketed by the Illinois
//!   method down to round-off in `t`; the time returned is the bracket's
//!   side past the crossing. Rejected steps are never searched; a `g` that
//!   is zero at `t0` is not an event there. Two crossings closer together
//!   than the samples (a near-graze) can both be missed: lower
//!   `Options::max_step` to sample finer where that matters.
//! - **Terminal events** end the run at `t*`: the final state is `x̂(t*)`
//!   and outputs after `t*` are dropped. Recorded events are listed.
//! - **Sensitivities** come from the implicit function theorem at the
//!   root, never from the iterations: with `x̂'` the state's slope at the
//!   root (Dopri5's interpolant's; inside a step of a Hermite interpolant,
//!   `f(t*, x̂*)`, [`model_slopes`]),
//!   `dt* = −(g_x δx̂ + g_p δp) / (g_t + g_x x̂')` and `dx* = δx̂ + x̂' dt*`,
//!   where `δx̂` is the interpolant's tangent at the fixed time `t*`. The
//!   adjoint seeds `σ = −(t̄ + x̄*·x̂') / (g_t + g_x x̂')` into `p̄ += σ g_p`
//!   and an output cotangent `x̄* + σ g_x` at `t*`. Where the denominator
//!   vanishes (`g` grazes zero) the time has no derivative: an error.

use super::dense::{dense, dense_partials};
use super::tableau::Dense;
use crate::Tangent;
use crate::error::{Error, num};

/// Which zero crossings of `g` are events.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// `g` goes from negative to zero or positive.
    Rising,
    /// `g` goes from positive to zero or negative.
    Falling,
    /// Either.
    Either,
}

impl Direction {
    fn crosses(self, a: f64, b: f64) -> bool {
        let rising = a < 0.0 && b >= 0.0;
        let falling = a > 0.0 && b <= 0.0;
        match self {
            Direction::Rising => rising,
            Direction::Falling => falling,
            Direction::Either => rising || falling,
        }
    }
}

/// An event function `g(t, x, p)` with its forward and reverse modes;
/// [`event!`](crate::event) implements it for a
/// `#[differentiable] fn g(t: f64, x: [f64; N], p: &P) -> f64`.
pub trait EventFn<const N: usize> {
    type P: Tangent;
    fn eval(&self, t: f64, x: &[f64; N], p: &Self::P) -> f64;
    /// `(g, ∂g/∂t·dt + ∂g/∂x·dx + ∂g/∂p·dp)`.
    fn jvp_t(
        &self,
        t: f64,
        x: &[f64; N],
        p: &Self::P,
        dt: f64,
        dx: &[f64; N],
        dp: &Self::P,
    ) -> (f64, f64);
    /// `(g, bar·∂g/∂t, bar·∂g/∂x, bar·∂g/∂p)`.
    fn vjp(&self, t: f64, x: &[f64; N], p: &Self::P, bar: f64) -> (f64, f64, [f64; N], Self::P);
}

/// Declares an event function from a
/// `#[differentiable] fn g(t: f64, x: [f64; N], p: &P) -> f64`: a unit
/// struct implementing [`EventFn`].
///
/// ```
/// use adrift::{differentiable, event};
/// use adrift::ode::EventFn;
///
/// /// The first state reaching 0.5.
/// #[differentiable]
/// fn half(t: f64, x: [f64; 1], k: &f64) -> f64 {
///     x[0] - 0.5
/// }
/// event!(Half = half; 1, f64);
///
/// assert_eq!(Half.eval(0.0, &[1.0], &2.0), 0.5);
/// assert_eq!(Half.vjp(0.0, &[1.0], &2.0, 1.0).2, [1.0]);
/// ```
#[macro_export]
macro_rules! event {
    ($vis:vis $name:ident = $($f:ident)::+ ; $n:expr, $p:ty) => {
        #[derive(Clone, Copy, Debug, Default)]
        $vis struct $name;
        impl $crate::ode::EventFn<{ $n }> for $name {
            type P = $p;
            #[inline]
            fn eval(&self, t: f64, x: &[f64; $n], p: &$p) -> f64 {
                $($f)::+(t, *x, p)
            }
            #[inline]
            fn jvp_t(
                &self,
                t: f64,
                x: &[f64; $n],
                p: &$p,
                dt: f64,
                dx: &[f64; $n],
                dp: &$p,
            ) -> (f64, f64) {
                $($f)::+::jvp_full(t, *x, p, dt, *dx, dp)
            }
            #[inline]
            fn vjp(&self, t: f64, x: &[f64; $n], p: &$p, bar: f64) -> (f64, f64, [f64; $n], $p) {
                let (g, pb) = $($f)::+::pullback_full(t, *x, p);
                let (bt, bx, bp) = pb(bar);
                (g, bt, bx, bp)
            }
        }
    };
}

/// An event to watch for: the function, the crossings that count, and
/// whether it ends the run.
///
/// ```
/// use adrift::{differentiable, event, rhs};
/// use adrift::ode::{Direction, Event, Method, Options, Problem};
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
/// let events = [Event::new(&Half, Direction::Falling)];
/// let opts = Options { rtol: 1e-10, atol: 1e-12, ..Options::default() };
/// let sol = Problem::new(&Decay, (0.0, 2.0), [1.0], 1.0).method(Method::Dopri5).options(&opts).events(&events).solve().unwrap();
/// assert!((sol.events[0].t - 2f64.ln()).abs() < 1e-10);
/// ```
#[derive(Clone, Copy)]
pub struct Event<'a, const N: usize, P> {
    pub g: &'a dyn EventFn<N, P = P>,
    pub direction: Direction,
    /// Ends the run at the first such crossing.
    pub terminal: bool,
}

impl<'a, const N: usize, P> Event<'a, N, P> {
    /// A recorded (not terminal) event.
    pub fn new(g: &'a dyn EventFn<N, P = P>, direction: Direction) -> Self {
        Event {
            g,
            direction,
            terminal: false,
        }
    }

    /// A terminal event: the run ends at its first crossing.
    pub fn terminal(g: &'a dyn EventFn<N, P = P>, direction: Direction) -> Self {
        Event {
            g,
            direction,
            terminal: true,
        }
    }
}

impl<const N: usize, P> std::fmt::Debug for Event<'_, N, P> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Event")
            .field("direction", &self.direction)
            .field("terminal", &self.terminal)
            .finish_non_exhaustive()
    }
}

/// An event that fired: which one, when, and the state there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EventHit<const N: usize> {
    /// The index of the event in the list given to the run.
    pub event: usize,
    pub t: f64,
    pub x: [f64; N],
    /// The step it fell in and θ there.
    pub(crate) step: usize,
    pub(crate) theta: f64,
    /// `dx̂/dt` of the interpolant at `t`.
    pub slope: [f64; N],
    /// The size of `g`'s rate over the step, `max |G(θ)| / h` over the
    /// samples: what "`dg/dt` vanishes" is measured against.
    pub(crate) rate_scale: f64,
}

/// Sample points per step, ends included.
pub const SAMPLES: usize = 5;

/// The interpolant of one accepted step, as the event search sees it.
pub(crate) struct StepCurve<'s, const N: usize, const S: usize> {
    pub kind: Dense,
    pub t: f64,
    pub h: f64,
    pub tn: f64,
    pub x: &'s [f64; N],
    pub xn: &'s [f64; N],
    pub k: &'s [[f64; N]; S],
}

impl<const N: usize, const S: usize> StepCurve<'_, N, S> {
    fn time(&self, theta: f64) -> f64 {
        if theta == 1.0 {
            self.tn
        } else {
            self.t + theta * self.h
        }
    }

    fn state(&self, theta: f64) -> [f64; N] {
        dense(self.kind, self.x, self.xn, self.k, self.h, theta)
    }

    fn g<P: Tangent>(&self, e: &dyn EventFn<N, P = P>, p: &P, theta: f64) -> f64 {
        e.eval(self.time(theta), &self.state(theta), p)
    }

    /// The hit of event number `event` at `theta`.
    fn hit(&self, event: usize, step: usize, theta: f64, g_size: f64) -> EventHit<N> {
        let (_, by_theta) = dense_partials(self.kind, self.x, self.xn, self.k, self.h, theta);
        let (t, x) = (self.time(theta), self.state(theta));
        EventHit {
            event,
            t,
            x,
            step,
            theta,
            slope: by_theta.map(|v| v / self.h),
            rate_scale: g_size / self.h.abs(),
        }
    }
}

/// Every crossing in this step of the events, in time order, up to and
/// including the first terminal one.
pub(crate) fn find<const N: usize, const S: usize, P: Tangent>(
    events: &[Event<'_, N, P>],
    curve: &StepCurve<'_, N, S>,
    p: &P,
    step: usize,
) -> Result<Vec<EventHit<N>>, Error> {
    let mut hits = Vec::new();
    for (i, e) in events.iter().enumerate() {
        let mut samples = [(0.0, 0.0); SAMPLES];
        for (j, s) in samples.iter_mut().enumerate() {
            let theta = j as f64 / (SAMPLES - 1) as f64;
            *s = (theta, curve.g(e.g, p, theta));
            if !s.1.is_finite() {
                return Err(Error::NotFinite {
                    what: "event function",
                    t: curve.time(theta),
                    component: i,
                });
            }
        }
        let size = samples.iter().fold(0.0_f64, |m, s| m.max(s.1.abs()));
        for w in samples.windows(2) {
            if e.direction.crosses(w[0].1, w[1].1) {
                let theta = root(e.g, p, curve, w[0], w[1]);
                hits.push(curve.hit(i, step, theta, size));
                if e.terminal {
                    break;
                }
            }
        }
    }
    hits.sort_by(|a, b| a.theta.total_cmp(&b.theta).then(a.event.cmp(&b.event)));
    if let Some(first) = hits.iter().position(|h| events[h.event].terminal) {
        hits.truncate(first + 1);
    }
    Ok(hits)
}

/// The crossing inside `[a, b]` (θ with `G(θ)`, signs differing), by the
/// Illinois variant of regula falsi, to round-off in `t`; the side past
/// the crossing is returned.
fn root<const N: usize, const S: usize, P: Tangent>(
    g: &dyn EventFn<N, P = P>,
    p: &P,
    curve: &StepCurve<'_, N, S>,
    (mut a, mut ga): (f64, f64),
    (mut b, mut gb): (f64, f64),
) -> f64 {
    if gb == 0.0 {
        return b;
    }
    let tol = 4.0 * f64::EPSILON * curve.t.abs().max(curve.tn.abs()) / curve.h.abs();
    let mut side = 0;
    for _ in 0..200 {
        if b - a <= tol.max(f64::EPSILON) {
            break;
        }
        let mut m = b - gb * (b - a) / (gb - ga);
        if !(m > a && m < b) {
            m = 0.5 * (a + b);
        }
        let gm = curve.g(g, p, m);
        if gm == 0.0 {
            return m;
        }
        if (gm < 0.0) == (gb < 0.0) {
            b = m;
            gb = gm;
            if side == 1 {
                ga *= 0.5;
            }
            side = 1;
        } else {
            a = m;
            ga = gm;
            if side == -1 {
                gb *= 0.5;
            }
            side = -1;
        }
    }
    b
}

/// Inside a step whose interpolant is the cubic Hermite one, a hit's
/// slope is the model's `f(t*, x̂*)`, not the interpolant's: the cubic's
/// slope is third order (its error `O(h³)` went into every event time's
/// derivative, a KenCarp4 gradient converging as `rtol^0.7`), `f` at the
/// interpolated state is as good as the state. At a step's end the
/// Hermite slope is already `f`; Dopri5's fourth-order extension is kept
/// as it is.
pub(crate) fn model_slopes<const N: usize>(
    hits: &mut [EventHit<N>],
    kind: Dense,
    mut f: impl FnMut(f64, &[f64; N]) -> [f64; N],
) {
    if kind != Dense::Hermite {
        return;
    }
    for hit in hits.iter_mut().filter(|h| h.theta > 0.0 && h.theta < 1.0) {
        hit.slope = f(hit.t, &hit.x);
    }
}

/// `(dt*, dx*)` of a hit for one direction: `dx_fixed` is the
/// interpolant's tangent at the fixed time `t*`.
pub(crate) fn hit_tangent<const N: usize, P: Tangent>(
    g: &dyn EventFn<N, P = P>,
    hit: &EventHit<N>,
    p: &P,
    dx_fixed: &[f64; N],
    dp: &P,
) -> Result<(f64, [f64; N]), Error> {
    let (_, dg) = g.jvp_t(hit.t, &hit.x, p, 0.0, dx_fixed, dp);
    let den = rate(g, hit, p)?;
    let dt = -dg / den;
    let mut dx = *dx_fixed;
    for d in 0..N {
        dx[d] += hit.slope[d] * dt;
    }
    Ok((dt, dx))
}

/// `dg/dt` along the interpolant at the hit, `g_t + g_x·x̂'`, refused when
/// it vanishes to round-off (a grazing crossing has no time derivative).
pub(crate) fn rate<const N: usize, P: Tangent>(
    g: &dyn EventFn<N, P = P>,
    hit: &EventHit<N>,
    p: &P,
) -> Result<f64, Error> {
    let (_, gt, gx, _) = g.vjp(hit.t, &hit.x, p, 1.0);
    let mut den = gt;
    let mut scale = gt.abs();
    for d in 0..N {
        den += gx[d] * hit.slope[d];
        scale += (gx[d] * hit.slope[d]).abs();
    }
    if !(den.abs() > 100.0 * f64::EPSILON * (scale + hit.rate_scale)) {
        return Err(Error::InvalidArgument(format!(
            "event {} at t = {} grazes zero (dg/dt = {}): its time has no derivative",
            hit.event,
            num(hit.t),
            num(den)
        )));
    }
    Ok(den)
}

/// The adjoint seed of a hit with cotangents `bar_t` (of `t*`) and `bar_x`
/// (of `x*`): `(p̄, ȳ)` with `ȳ` the cotangent of the interpolant at the
/// fixed time `t*`.
pub(crate) fn hit_adjoint<const N: usize, P: Tangent>(
    g: &dyn EventFn<N, P = P>,
    hit: &EventHit<N>,
    p: &P,
    bar_t: f64,
    bar_x: &[f64; N],
) -> Result<(P, [f64; N]), Error> {
    let den = rate(g, hit, p)?;
    let mut total = bar_t;
    for d in 0..N {
        total += bar_x[d] * hit.slope[d];
    }
    let sigma = -total / den;
    let (_, _, gx, gp) = g.vjp(hit.t, &hit.x, p, sigma);
    let mut ybar = *bar_x;
    for d in 0..N {
        ybar[d] += gx[d];
    }
    Ok((gp, ybar))
}
