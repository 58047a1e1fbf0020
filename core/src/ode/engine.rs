//! The stepping engine: the accepted-step loop shared by every method and
//! every pass. A [`Cursor`] is everything carried from one accepted step to
//! the next (so a copy replays the run bit for bit), a [`Stepper`] is what a
//! pass does with a trial step's stages (the primal evaluates `f`, the
//! sensitivity pass its JVP), and [`run`] walks the steps, taking the dense
//! outputs and recording the states the reverse pass needs.
//!
//! The last step is shortened to end exactly at `t1` (and a step that would
//! leave less than 1 % of itself is stretched to `t1`), so `t1` is a node of
//! the step sequence.

use super::auto;
use super::breaks::{Breaks, StepAt};
use super::checkpoints::replayable;
use super::controller::{estimate, grow_factor, initial_step, shrink_factor, wrms};
use super::dense::dense;
use super::events::{self, Event, EventHit, StepCurve};
use super::explicit::{Primal, dispatch, stages};
use super::implicit;
use super::options::{Method, Options, Stats};
use super::probe::{self, Probed};
use super::tableau::Tableau;
use super::{Rhs, combine, first_non_finite};
use crate::Tangent;
use crate::error::{Error, num};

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
    /// A watched Dopri5 run (`Method::Auto`, auto.rs) stopped here as
    /// stiff: its caller starts again with KenCarp4.
    pub(crate) restart: bool,
    /// An implicit method's stage slopes, `S` per accepted step (none with
    /// a checkpoint budget): the reverse pass reads them instead of solving
    /// each step's stages again, which cost it a Jacobian and the Newton
    /// iterations of the forward run (`S·N·8` bytes a step).
    pub(crate) stages: Vec<[f64; N]>,
}

impl<const N: usize> Solution<N> {
    /// `sol`, with the steps of this discarded attempt counted
    /// (`Stats::discarded_steps`).
    pub(crate) fn discarded(&self, sol: Solution<N>) -> Solution<N> {
        sol.with_discarded(self.stats.accepted + self.stats.rejected + self.stats.discarded_steps)
    }

    /// This run, with `steps` of a discarded attempt counted.
    pub(crate) fn with_discarded(mut self, steps: usize) -> Solution<N> {
        self.stats.discarded_steps += steps;
        self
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

    /// Refuses a derivative pass that cannot see a terminal event.
    pub(crate) fn not_stopped(&self, pass: &str) -> Result<(), Error> {
        match self.stopped() {
            Some(hit) => Err(Error::InvalidOption(format!(
                "the run ended at a terminal event (t = {}), not at the span's end: {pass} needs \
                 a run that reaches it",
                num(hit.t)
            ))),
            None => Ok(()),
        }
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
    /// An explicit method's step bound from the modes at `t0`, where the
    /// probe checks the steps ([`probe::stable_cap`]; ∞ otherwise).
    stable_cap: f64,
    /// The next breakpoint to step onto (an index into `Breaks::times`).
    next_break: usize,
    /// The probe tangent (probe.rs) at `(t, x)`.
    probe: Probe<N>,
    /// Fixed steps in a row whose probe grew in a mode past the stability
    /// limit, and the last step's probe and its first stage.
    strikes: usize,
    watch: [Option<([f64; N], [f64; N])>; 2],
}

/// The probe's state at a cursor.
#[derive(Clone, Copy, Debug)]
enum Probe<const N: usize> {
    /// Carried: the tangent `s`, its forcing `g`, and its first stage if
    /// known (FSAL, or a rejected trial's).
    On {
        s: [f64; N],
        g: probe::Forcing<N>,
        ds1: Option<[f64; N]>,
    },
    /// Not carried: a fixed-step method, or `Options::probe` off.
    Off,
    NoJacobian,
    Lost {
        t: f64,
    },
    /// A fixed step past the stability limit of a mode (probe.rs).
    Unstable {
        t: f64,
        h: f64,
        h_lambda: f64,
        stable: f64,
    },
}

/// One accepted step: from `x` at `t` with size `h` to `xn` at `tn`.
pub(crate) struct Accepted<const N: usize, const S: usize> {
    pub t: f64,
    pub h: f64,
    pub tn: f64,
    pub x: [f64; N],
    pub xn: [f64; N],
    pub k: [[f64; N]; S],
    /// dopri5.f's estimate of `h·ρ(J)` on the step (0: none), which
    /// `Method::Auto` watches.
    pub h_rho: f64,
}

impl<const N: usize> Cursor<N> {
    /// The state before the first step (for adaptive methods: the first
    /// stage and the initial step size).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn start<M: Rhs<N>, const S: usize>(
        m: &M,
        tab: &Tableau<S>,
        (t0, t1): (f64, f64),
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
            stable_cap: f64::INFINITY,
            next_break: 0,
            probe: Probe::Off,
            strikes: 0,
            watch: [None, None],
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
        if opts.probe {
            let floor = probe::floor(opts.rtol, opts.atol);
            let g = probe::Forcing::new(&x0, floor, (t0, t1));
            let s = [0.0; N];
            stats.probe_evals += 1;
            cur.probe = match probe::first_stage(m, t0, &x0, p, &s, &g.at(t0, 0.0)) {
                None => Probe::NoJacobian,
                Some(ds) if first_non_finite(&ds).is_some() => Probe::Lost { t: t0 },
                Some(ds) => Probe::On {
                    s,
                    g,
                    ds1: Some(ds),
                },
            };
            if tab.gamma == 0.0 && tab.e.is_some() && matches!(cur.probe, Probe::On { .. }) {
                cur.stable_cap = probe::stable_cap(m, t0, &x0, p, stats);
                cur.h = cur.h.min(cur.stable_cap);
            }
        }
        Ok(cur)
    }

    /// The probe's tangent and forcing at the cursor, if it is carried.
    pub(crate) fn probe_state(&self) -> Option<([f64; N], probe::Forcing<N>)> {
        match self.probe {
            Probe::On { s, g, .. } => Some((s, g)),
            _ => None,
        }
    }

    /// What the probe says of the steps so far.
    pub(crate) fn probed(&self) -> Probed {
        match self.probe {
            Probe::On { .. } => Probed::Yes,
            Probe::Off => Probed::Off,
            Probe::NoJacobian => Probed::NoJacobian,
            Probe::Lost { t } => Probed::Lost { t },
            Probe::Unstable {
                t,
                h,
                h_lambda,
                stable,
            } => Probed::Unstable {
                t,
                h,
                h_lambda,
                stable,
            },
        }
    }

    /// Takes the next accepted step (after any rejected trials) towards `t1`,
    /// onto the next breakpoint first.
    pub(crate) fn step<St: Stepper<N, S>, const S: usize>(
        &mut self,
        tab: &Tableau<S>,
        t1: f64,
        breaks: &Breaks,
        opts: &Options,
        stepper: &mut St,
        stats: &mut Stats,
    ) -> Result<Accepted<N, S>, Error> {
        let (t, x) = (self.t, self.x);
        // Breakpoints lie in (t0, t1): the next one, if any, ends the stretch.
        let next_break = breaks.times.get(self.next_break).copied();
        let t_end = next_break.unwrap_or(t1);
        let start = breaks.at(t);
        // Where a trial of size `h` sits: ending on the breakpoint, its
        // stages stay before it.
        let place = |h: f64| {
            let reaches = h == t_end - t;
            let end = (next_break.is_some() && reaches).then_some(self.next_break);
            // A breakpoint exactly at t1 does not move the end, but the
            // last step's stages still belong to the segment before it.
            let at_t1 = next_break.is_none() && reaches && breaks.end == Some(t1);
            StepAt {
                lim: if end.is_some() || at_t1 {
                    t_end.next_down()
                } else {
                    f64::INFINITY
                },
                start,
                end,
            }
        };
        let Some(e) = tab.e else {
            if self.tried >= opts.max_steps {
                return Err(Error::MaxSteps {
                    max_steps: opts.max_steps,
                    t,
                });
            }
            let mut h = opts.step.min(opts.max_step);
            if t + 1.01 * h >= t_end {
                h = t_end - t;
            } else {
                // The increment t can take: far from 0 it is coarser than
                // the step asked for, and the stages must use the one taken.
                h = (t + h) - t;
            }
            if !(h > 0.0) {
                return Err(Error::StepSizeTooSmall {
                    t,
                    h: opts.step.min(opts.max_step),
                });
            }
            let at = place(h);
            stepper.will_probe(match self.probe {
                Probe::On { s, g, ds1 } => Some((s, g, ds1)),
                _ => None,
            });
            let Some(k) = stepper.stages(t, h, &x, None, at, stats)? else {
                return Err(Error::StepSizeTooSmall { t, h });
            };
            let xn = combine(&x, h, &tab.b, &k);
            // No error control to hold the probe: it only watches for a
            // step past a mode's stability limit (probe.rs).
            if let Probe::On { s, g, ds1 } = self.probe {
                let ds = stepper.probe((t, h, &x), &k, (&s, &g), ds1, at, stats)?;
                let floor = probe::floor(opts.rtol, opts.atol);
                self.probe = match ds {
                    Some(ds) if ds.iter().all(|d| first_non_finite(d).is_none()) => {
                        let sn = combine(&s, h, &tab.b, &ds);
                        // The increments evolve by the steps' homogeneous
                        // map whatever the forcing: a mode they show that
                        // the solution damps and the step grows is the
                        // steps' instability (probe::growing_mode).
                        let js = combine(&ds[0], -1.0, &[1.0], &[g.at(t, 0.0)]);
                        let growing = match self.watch {
                            [Some(a), Some(b)] => {
                                probe::growing_mode(tab, h, [a, b, (s, js)], &x, floor)
                            }
                            _ => None,
                        };
                        self.strikes = if growing.is_some() {
                            self.strikes + 1
                        } else {
                            0
                        };
                        let c = probe::rescale(&sn, &xn, floor);
                        let scale =
                            |(v, w): ([f64; N], [f64; N])| (v.map(|e| e * c), w.map(|e| e * c));
                        self.watch = [self.watch[1].map(scale), Some(scale((s, js)))];
                        match growing {
                            Some((h_lambda, stable)) if self.strikes >= probe::STRIKES => {
                                Probe::Unstable {
                                    t,
                                    h,
                                    h_lambda,
                                    stable,
                                }
                            }
                            _ => Probe::On {
                                s: sn.map(|v| v * c),
                                g: g.scaled(c),
                                ds1: None,
                            },
                        }
                    }
                    _ => Probe::Lost { t },
                };
            }
            let tn = if t + h >= t_end || h == t_end - t {
                t_end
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
            if at.end.is_some() {
                self.next_break += 1;
            }
            return Ok(Accepted {
                t,
                h,
                tn,
                x,
                xn,
                k,
                h_rho: 0.0,
            });
        };
        let mut h = self.h;
        loop {
            if self.tried >= opts.max_steps {
                return Err(Error::MaxSteps {
                    max_steps: opts.max_steps,
                    t,
                });
            }
            // The size the controller wants, before the end shortens it.
            let wanted = h;
            if t + 1.01 * h >= t_end {
                h = t_end - t;
            } else {
                h = (t + h) - t;
            }
            if h < opts.min_step && h < t_end - t {
                return Err(Error::BelowMinStep {
                    t,
                    h,
                    min_step: opts.min_step,
                });
            }
            if !(h > 0.0) {
                return Err(Error::StepSizeTooSmall { t, h: wanted });
            }
            self.tried += 1;
            let at = place(h);
            stepper.will_probe(match self.probe {
                Probe::On { s, g, ds1 } => Some((s, g, ds1)),
                _ => None,
            });
            let Some(k) = stepper.stages(t, h, &x, self.k1, at, stats)? else {
                // The stage equations did not converge: a much smaller step.
                stats.rejected += 1;
                self.rejected_last = true;
                h *= 0.25;
                continue;
            };
            let xn = combine(&x, h, &tab.b, &k);
            let mut err = wrms(&estimate(h, &e, &k), &x, &xn, opts);
            if opts.tangent_error_control {
                err = err.max(stepper.extra_error(h, &e, opts));
            }
            // The probe's own error joins the state's (probe.rs).
            let mut probe_next = self.probe;
            let mut h_rho = 0.0_f64;
            if let Probe::On { s, g, ds1 } = self.probe {
                let ds = stepper.probe((t, h, &x), &k, (&s, &g), ds1, at, stats)?;
                probe_next = match ds {
                    Some(ds) if ds.iter().all(|d| first_non_finite(d).is_none()) => {
                        let sn = combine(&s, h, &tab.b, &ds);
                        let est = estimate(h, &e, &ds);
                        let implicit = tab.gamma != 0.0;
                        let perr = probe::error(&est, (&s, &sn), (&x, &xn), opts, implicit);
                        if perr.is_finite() {
                            h_rho = probe::stiffness(tab, h, &s, &ds, &sn);
                            err = err.max(perr);
                            // Until accepted, the first stage is kept
                            // for the next trial from the same point.
                            self.probe = Probe::On {
                                s,
                                g,
                                ds1: Some(ds[0]),
                            };
                            let last = tab.fsal.then_some(ds[S - 1]);
                            Probe::On {
                                s: sn,
                                g,
                                ds1: last,
                            }
                        } else {
                            Probe::Lost { t }
                        }
                    }
                    _ => Probe::Lost { t },
                };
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
                // dopri5.f's test on the probe, and on the state itself as
                // dopri5.f takes it (the probe alone missed a steer
                // actuator's mode at tight tolerances, and is off with
                // `probe: false`).
                h_rho = h_rho.max(probe::stiffness(tab, h, &x, &k, &xn));
                // Near the edge by dopri5.f's estimate, or by the modes at
                // `t0` (the estimate reads low on a mode the state and
                // the probe hardly excite).
                let at_edge = h_rho > super::auto::NEAR_EDGE || h >= 0.9 * self.stable_cap;
                stats.stiff_steps += usize::from(at_edge);
                let fac = grow_factor(err, tab.order, self.rejected_last, opts);
                self.rejected_last = false;
                self.h = (h * fac).min(opts.max_step).min(self.stable_cap);
                // Past the stability limit by dopri5.f's estimate (a mode
                // faster than those at `t0`, or one the probe's error,
                // small in that mode, let past): the next step is held
                // inside it, where the derivatives are the solution's.
                if tab.gamma == 0.0 && matches!(self.probe, Probe::On { .. }) && h_rho > probe::EDGE
                {
                    self.h = self.h.min(h * probe::EDGE_HOLD / h_rho);
                }
                self.n += 1;
                self.t = if h == t_end - t { t_end } else { t + h };
                self.x = xn;
                self.k1 = if tab.fsal { Some(k[S - 1]) } else { None };
                self.probe = match probe_next {
                    Probe::On { s, g, ds1 } => {
                        let floor = probe::floor(opts.rtol, opts.atol);
                        // A power of two (exact, the first stage with it),
                        // only where a growing probe nears overflow.
                        let c = probe::rescale(&s, &xn, floor);
                        Probe::On {
                            s: s.map(|v| v * c),
                            g: g.scaled(c),
                            ds1: ds1.map(|d| d.map(|v| v * c)),
                        }
                    }
                    other => other,
                };
                if at.end.is_some() {
                    // A restart: the last stage was the other segment's
                    // formula, and the shortened step says nothing of the
                    // size the solution allows beyond the breakpoint.
                    self.next_break += 1;
                    self.k1 = None;
                    if let Probe::On { ds1, .. } = &mut self.probe {
                        *ds1 = None;
                    }
                    self.h = self.h.max(wanted).min(opts.max_step).min(self.stable_cap);
                }
                return Ok(Accepted {
                    t,
                    h,
                    tn: self.t,
                    x,
                    xn,
                    k,
                    h_rho,
                });
            }
            stats.rejected += 1;
            self.rejected_last = true;
            h *= shrink_factor(err, tab.order, opts);
        }
    }
}

/// How the engine evaluates the stages of a trial step and learns which
/// steps were accepted: the primal run evaluates `f`; the sensitivity run
/// evaluates `f`'s JVP, carrying tangents through the same stages.
pub(crate) trait Stepper<const N: usize, const S: usize> {
    /// The stages of a trial step (`k1`: the first stage, if known; `at`:
    /// the latest stage time and the breakpoints at its ends).
    fn stages(
        &mut self,
        t: f64,
        h: f64,
        x: &[f64; N],
        k1: Option<[f64; N]>,
        at: StepAt,
        stats: &mut Stats,
    ) -> Result<Option<[[f64; N]; S]>, Error>;
    /// An error norm of the trial step beyond the primal's (tangent-aware
    /// error control); `e` are the tableau's error weights.
    fn extra_error(&self, _h: f64, _e: &[f64; S], _opts: &Options) -> f64 {
        0.0
    }
    /// A dense output at `t + θh` inside the step about to be accepted
    /// (`None`: at `t0`, before any step).
    fn output(&mut self, _at: Option<(&Accepted<N, S>, f64)>) {}
    /// An event fired inside the step about to be accepted (called in time
    /// order, after the step's outputs; a terminal one is the last, and the
    /// step is then not accepted).
    fn event(&mut self, _st: &Accepted<N, S>, _hit: &EventHit<N>) -> Result<(), Error> {
        Ok(())
    }
    /// The probe's stages for the trial step (probe.rs): every pass must
    /// compute them by [`probe::stages`], the same operations, so that
    /// every pass takes the same steps.
    #[allow(clippy::too_many_arguments)]
    fn probe(
        &mut self,
        step: (f64, f64, &[f64; N]),
        k: &[[f64; N]; S],
        sg: (&[f64; N], &probe::Forcing<N>),
        ds1: Option<[f64; N]>,
        at: StepAt,
        stats: &mut Stats,
    ) -> Result<Option<[[f64; N]; S]>, Error>;
    /// The probe's state before the next trial's `stages` (`None`: none),
    /// for a stepper that computes the probe's stages with its own.
    fn will_probe(&mut self, _probe: Option<([f64; N], probe::Forcing<N>, Option<[f64; N]>)>) {}
    /// The trial step was accepted.
    fn accept(&mut self, st: &Accepted<N, S>);
    /// `extra_error` may change the steps (the primal cannot replay them).
    fn controls_steps(&self) -> bool {
        false
    }
}

/// Integrates `ẋ = f(t, x, p)` over `span` from `x0` ([`Problem::solve`](super::Problem::solve)):
/// the accepted steps, the states at `outputs` (sorted times in the span,
/// from the method's dense output), the events that fired (a terminal one
/// ends the run) and the final state. `Method::Auto` starts with Dopri5
/// watched for stiffness and hands a stiff run to KenCarp4 (auto.rs).
#[allow(clippy::too_many_arguments)]
pub(crate) fn simulate<M: Rhs<N>, const N: usize>(
    m: &M,
    span: (f64, f64),
    x0: [f64; N],
    p: &M::P,
    method: Method,
    opts: &Options,
    outputs: &[f64],
    events: &[Event<'_, N, M::P>],
) -> Result<Solution<N>, Error> {
    let go = |method: Method, watch: auto::Watch| {
        dispatch!(method, |tab| run(
            m,
            tab,
            span,
            x0,
            p,
            method,
            opts,
            outputs,
            events,
            &mut Primal::new(m, tab, p, opts),
            watch,
        ))
    };
    let off = auto::Watch::OFF;
    match resolve(m, span, &x0, p, method, opts)? {
        (method, watch) if !watch.on => go(method, watch),
        (_, watch) => match go(Method::Dopri5, watch) {
            Ok(sol) if !sol.restart => Ok(sol),
            Ok(first) => go(Method::KenCarp4, off).map(|sol| first.discarded(sol)),
            // Dopri5 ran out of steps before its watch decided: KenCarp4
            // may not.
            Err(Error::MaxSteps { max_steps, .. }) => {
                let lost = max_steps + watch.trial_steps;
                go(Method::KenCarp4, off).map(|sol| sol.with_discarded(lost))
            }
            Err(e) => Err(e),
        },
    }
}

/// The method a run starts with and whether Dopri5 is watched for
/// stiffness (`Method::Auto`, auto.rs); other methods are themselves.
pub(crate) fn resolve<M: Rhs<N>, const N: usize>(
    m: &M,
    span: (f64, f64),
    x0: &[f64; N],
    p: &M::P,
    method: Method,
    opts: &Options,
) -> Result<(Method, auto::Watch), Error> {
    if method != Method::Auto {
        return Ok((method, auto::Watch::OFF));
    }
    // The inputs are checked before the model is evaluated on them.
    check_inputs(span, x0, opts, &[], Method::Dopri5)?;
    check_params(p)?;
    Ok(match auto::start(m, span, x0, p, opts) {
        auto::Start::Stiff(trial_steps) => (
            Method::KenCarp4,
            auto::Watch {
                trial_steps,
                ..auto::Watch::OFF
            },
        ),
        auto::Start::Explicit { watch } => (Method::Dopri5, watch),
    })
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
    if !outputs.is_empty() && !method.has_dense() {
        return Err(Error::InvalidOption(
            "output times need a dense output: Method::Dopri5 or Method::KenCarp4".into(),
        ));
    }
    Ok(())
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
    events: &[Event<'_, N, M::P>],
    stepper: &mut St,
    watch: auto::Watch,
) -> Result<Solution<N>, Error> {
    check_inputs(span, &x0, opts, outputs, method)?;
    if !events.is_empty() && !method.has_dense() {
        return Err(Error::InvalidOption(
            "events are located on a dense output: Method::Dopri5 or Method::KenCarp4".into(),
        ));
    }
    check_params(p)?;
    let (t0, t1) = span;
    let mut stats = Stats::default();
    let breaks = Breaks::of(m, p, span)?;
    let mut cur = Cursor::start(m, tab, (t0, t1), x0, p, opts, &mut stats)?;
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
        breaks,
        events: Vec::new(),
        stop_end: None,
        probed: Probed::Yes,
        restart: false,
        stages: Vec::new(),
    };
    record(&mut sol, &cur, None);
    let keep_stages = tab.gamma != 0.0 && opts.max_checkpoints.is_none();
    let mut next_out = 0;
    while next_out < outputs.len() && outputs[next_out] <= t0 {
        sol.outputs.push(x0);
        sol.output_steps.push(None);
        stepper.output(None);
        next_out += 1;
    }
    // `Method::Auto`'s watch, as dopri5.f counts: steps at the stability
    // limit since the streak began (six calm steps in a row end it), when
    // and at which step it began, the step count before which no trial is
    // taken again, and the steps held by stability in all.
    let (mut streak, mut calm, mut since, mut next_trial) = (0, 0, (t0, 0), 0);
    let mut held = 0;
    stats.discarded_steps += watch.trial_steps;
    while cur.t < t1 {
        let n = cur.n;
        let t_before = cur.t;
        let st = cur.step(tab, t1, &sol.breaks, opts, stepper, &mut stats)?;
        if watch.near_edge(st.h, st.h_rho) {
            held += 1;
            if streak == 0 {
                since = (t_before, n);
            }
            (streak, calm) = (streak + 1, 0);
        } else {
            calm += 1;
            if calm == 6 {
                streak = 0;
            }
        }
        if watch.on && n + 1 >= next_trial && auto::candidate(streak, n + 1, cur.t, span) {
            let h = (cur.t - since.0) / (n + 1 - since.1) as f64;
            let probe = cur.probe_state();
            let tried = &mut stats.discarded_steps;
            let gain = auto::pays(m, p, (cur.t, cur.x), probe, h, t1, opts, tried);
            if auto::restart_pays::<N>((held, n + 1 - held), gain, h, t1 - cur.t) {
                sol.restart = true;
                sol.stats = stats;
                return Ok(sol);
            }
            next_trial = 2 * (n + 1);
        }
        let hits = if events.is_empty() {
            Vec::new()
        } else {
            let curve = StepCurve {
                kind: tab.dense,
                t: st.t,
                h: st.h,
                tn: st.tn,
                x: &st.x,
                xn: &st.xn,
                k: &st.k,
            };
            events::find(events, &curve, p, n)?
        };
        let stop = hits.last().filter(|h| events[h.event].terminal).copied();
        let until = stop.map_or(cur.t, |h| h.t);
        // Dense output inside the accepted step (up to a terminal event).
        while next_out < outputs.len() && outputs[next_out] <= until {
            let theta = (outputs[next_out] - st.t) / st.h;
            sol.outputs
                .push(dense(tab.dense, &st.x, &st.xn, &st.k, st.h, theta));
            sol.output_steps.push(Some((n, theta)));
            stepper.output(Some((&st, theta)));
            next_out += 1;
        }
        for hit in &hits {
            stepper.event(&st, hit)?;
        }
        sol.events.extend(hits);
        stats.accepted += 1;
        record(&mut sol, &cur, Some(st.h));
        if keep_stages {
            sol.stages.extend_from_slice(&st.k);
        }
        if let Some(hit) = stop {
            sol.stop_end = Some((cur.t, cur.x));
            sol.output_times.truncate(next_out);
            sol.final_state = hit.x;
            sol.stats = stats;
            sol.probed = cur.probed();
            return Ok(sol);
        }
        stepper.accept(&st);
    }
    sol.final_state = cur.x;
    sol.stats = stats;
    sol.probed = cur.probed();
    Ok(sol)
}

/// Parameters must be finite: a NaN would otherwise surface far from its
/// cause, or not at all.
pub(crate) fn check_params<P: Tangent>(p: &P) -> Result<(), Error> {
    let flat = crate::flatten(p);
    match flat.iter().position(|v| !v.is_finite()) {
        Some(c) => Err(Error::NotFiniteParameter {
            // A hand-written `Tangent` may name fewer scalars than it has.
            name: (crate::names::<P>("").get(c).cloned())
                .unwrap_or_else(|| format!("component {c}")),
            value: flat[c],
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

/// Re-runs the step sequence of `sol` (its exact step sizes, no error
/// control) from `x0` with parameters `p`: the discrete map whose exact
/// derivatives the forward and reverse passes compute, for checking them by
/// finite differences with frozen steps ([`Run::replay`](super::Run::replay)).
/// The nodes at the model's breakpoints move with `p` (the steps on either
/// side change size), all others stay; each event of `sol.events` is
/// located again on its step's replayed interpolant, as `(t*, x*)`, and
/// with a terminal event the final state is its `x*`. Needs the full step
/// record (a run without `max_checkpoints`).
#[allow(clippy::type_complexity)]
pub(crate) fn replay<M: Rhs<N>, const N: usize>(
    m: &M,
    events: &[Event<'_, N, M::P>],
    sol: &Solution<N>,
    x0: [f64; N],
    p: &M::P,
) -> Result<([f64; N], Vec<[f64; N]>, Vec<(f64, [f64; N])>), Error> {
    replay_all(m, sol, x0, p, events)
}

#[allow(clippy::type_complexity)]
fn replay_all<M: Rhs<N>, const N: usize>(
    m: &M,
    sol: &Solution<N>,
    x0: [f64; N],
    p: &M::P,
    events: &[Event<'_, N, M::P>],
) -> Result<([f64; N], Vec<[f64; N]>, Vec<(f64, [f64; N])>), Error> {
    fn go<M: Rhs<N>, const N: usize, const S: usize>(
        m: &M,
        tab: &Tableau<S>,
        sol: &Solution<N>,
        x0: [f64; N],
        p: &M::P,
        events: &[Event<'_, N, M::P>],
    ) -> Result<([f64; N], Vec<[f64; N]>, Vec<(f64, [f64; N])>), Error> {
        let list = m.breakpoints(p);
        if list.len() != sol.breaks.len || list.iter().any(|v| !v.is_finite()) {
            return Err(Error::InvalidInput(format!(
                "the model gave {} breakpoints, the run had {} (or one is not finite)",
                list.len(),
                sol.breaks.len
            )));
        }
        let node = |t: f64| match sol.breaks.at(t) {
            Some(j) => (list[sol.breaks.index[j]], true),
            None => (t, false),
        };
        let mut x = x0;
        let mut evals = 0;
        // Outputs at t0 come first: the initial state.
        let mut outs: Vec<[f64; N]> = (sol.output_steps.iter())
            .take_while(|at| at.is_none())
            .map(|_| x0)
            .collect();
        let mut hits = Vec::with_capacity(sol.events.len());
        for (n, &h0) in sol.h.iter().enumerate() {
            let ((t, moved_t), (tn, moved_tn)) = (node(sol.t[n]), node(sol.t[n + 1]));
            let moved = moved_t || moved_tn;
            let h = if moved { tn - t } else { h0 };
            if !(h > 0.0) {
                return Err(Error::InvalidInput(format!(
                    "at these parameters a breakpoint moves past the step at t = {}: \
                     replay the run with a smaller change",
                    num(sol.t[n])
                )));
            }
            let lim = if moved_tn || sol.breaks.end == Some(tn) {
                tn.next_down()
            } else {
                f64::INFINITY
            };
            let k = if tab.gamma != 0.0 {
                let tols = (sol.opts.rtol, sol.opts.atol);
                let mut stats = Stats::default();
                implicit::stages(m, tab, t, h, lim, &x, p, None, tols, &mut stats)?
                    .map(|(k, _)| k)
                    .ok_or_else(|| {
                        Error::InvalidInput(format!(
                            "at these parameters the stage equations of the step at t = {} \
                             do not converge: replay the run with a smaller change",
                            num(sol.t[n])
                        ))
                    })?
            } else {
                stages(m, tab, t, h, lim, &x, p, None, &mut evals)
            };
            let xn = combine(&x, h, &tab.b, &k);
            while let Some(&Some((on, theta))) = sol.output_steps.get(outs.len()) {
                if on != n {
                    break;
                }
                let theta = if moved {
                    (sol.output_times[outs.len()] - t) / h
                } else {
                    theta
                };
                outs.push(dense(tab.dense, &x, &xn, &k, h, theta));
            }
            // A problem without events has no hits to locate.
            let here = sol.events.iter().filter(|e| e.step == n);
            if !events.is_empty() && here.clone().next().is_some() {
                let curve = StepCurve {
                    kind: tab.dense,
                    t,
                    h,
                    tn,
                    x: &x,
                    xn: &xn,
                    k: &k,
                };
                let found = events::find(events, &curve, p, n)?;
                for old in here {
                    let Some(new) =
                        (found.iter().filter(|f| f.event == old.event)).min_by(|a, b| {
                            (a.theta - old.theta)
                                .abs()
                                .total_cmp(&(b.theta - old.theta).abs())
                        })
                    else {
                        return Err(Error::InvalidInput(format!(
                            "at these parameters event {} no longer fires in the step at t = {}: \
                             replay the run with a smaller change",
                            old.event,
                            num(sol.t[n])
                        )));
                    };
                    hits.push((new.t, new.x));
                }
            }
            x = xn;
            if let Some(c) = first_non_finite(&x) {
                return Err(Error::NotFinite {
                    what: "state",
                    t: sol.t[n + 1],
                    component: c,
                });
            }
        }
        if sol.stopped().is_some()
            && let Some(&(_, xs)) = hits.last()
        {
            x = xs;
        }
        Ok((x, outs, hits))
    }
    if sol.h.len() != sol.steps() {
        return Err(Error::InvalidOption(
            "replay needs every step size: simulate without max_checkpoints".into(),
        ));
    }
    check_params(p)?;
    if let Some(c) = first_non_finite(&x0) {
        return Err(Error::NotFinite {
            what: "initial state",
            t: sol.span.0,
            component: c,
        });
    }
    dispatch!(sol.method, |tab| go(m, tab, sol, x0, p, events))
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
    let mut primal = Primal::new(m, tab, p, &sol.opts);
    loop {
        let st = cur.step(
            tab,
            sol.span.1,
            &sol.breaks,
            &sol.opts,
            &mut primal,
            &mut stats,
        )?;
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
