//! One accepted step at a time. A [`Cursor`] is everything carried from
//! one accepted step to the next (so a copy replays the run bit for bit); a
//! [`Stepper`] is what a pass does with a trial step's stages (the primal
//! evaluates `f`, the sensitivity pass its JVP, the recorded adjoint keeps
//! the pullbacks); [`Cursor::step`] takes the trials up to the next
//! accepted step, onto the next breakpoint first.
//!
//! The last step is shortened to end exactly at `t1` (and a step that would
//! leave less than 1 % of itself is stretched to `t1`), so `t1` is a node of
//! the step sequence.

use super::breaks::{Breaks, StepAt};
use super::controller::{estimate, grow_factor, initial_step, shrink_factor, wrms};
use super::events::EventHit;
use super::options::{Options, Stats};
use super::probe::{self, Probed};
use super::tableau::Tableau;
use super::{Rhs, combine, first_non_finite};
use crate::error::Error;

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
    /// The base-2 logarithm of the probe's rescalings so far, which
    /// [`probe::Growth`] undoes.
    probe_shift: f64,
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
    /// stage and the initial step size), with the probe's tangent and
    /// forcing `carried` from an earlier piece of the run (none: the
    /// probe starts at `t0`).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn start<M: Rhs<N>, const S: usize>(
        m: &M,
        tab: &Tableau<S>,
        (t0, t1): (f64, f64),
        x0: [f64; N],
        p: &M::P,
        opts: &Options,
        carried: Option<([f64; N], probe::Forcing<N>)>,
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
            probe_shift: 0.0,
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
            let (s, g) = carried.unwrap_or(([0.0; N], probe::Forcing::new(&x0, floor, (t0, t1))));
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

    /// The probe's tangent at the cursor, if it is carried, and the base-2
    /// logarithm of its rescalings so far (for [`probe::Growth`]).
    pub(crate) fn probe_scaled(&self) -> Option<(&[f64; N], f64)> {
        match &self.probe {
            Probe::On { s, .. } => Some((s, self.probe_shift)),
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
        let stretch = Stretch::ahead(self, breaks, t1);
        let mut pass = Pass {
            tab,
            opts,
            stepper,
            stats,
        };
        match &tab.e {
            None => self.fixed_step(&mut pass, &stretch),
            Some(e) => self.adaptive_step(&mut pass, e, &stretch),
        }
    }

    /// A fixed step: its size, its stages, the probe's watch for a step
    /// past a mode's stability limit, and the move.
    fn fixed_step<St: Stepper<N, S>, const S: usize>(
        &mut self,
        pass: &mut Pass<'_, St, S>,
        stretch: &Stretch,
    ) -> Result<Accepted<N, S>, Error> {
        let (tab, opts) = (pass.tab, pass.opts);
        let (t, x) = (self.t, self.x);
        self.within_budget(opts)?;
        let asked = opts.step.min(opts.max_step);
        let h = fit_to_stretch(t, asked, stretch.t_end);
        if !(h > 0.0) {
            return Err(Error::StepSizeTooSmall { t, h: asked });
        }
        let at = stretch.place(t, h);
        self.announce_probe(pass.stepper);
        let Some(k) = pass.stepper.stages(t, h, &x, None, at, pass.stats)? else {
            return Err(Error::StepSizeTooSmall { t, h });
        };
        let xn = combine(&x, h, &tab.b, &k);
        self.watch_stability(pass, (t, h, &x, &xn), &k, at)?;
        let tn = if t + h >= stretch.t_end || h == stretch.t_end - t {
            stretch.t_end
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
        Ok(Accepted {
            t,
            h,
            tn,
            x,
            xn,
            k,
            h_rho: 0.0,
        })
    }

    /// An adaptive step: trials until one meets the tolerances — its size,
    /// its stages, the error of the state and of the probe, then the
    /// step accepted or rejected (Hairer & Wanner, §II.4).
    fn adaptive_step<St: Stepper<N, S>, const S: usize>(
        &mut self,
        pass: &mut Pass<'_, St, S>,
        e: &[f64; S],
        stretch: &Stretch,
    ) -> Result<Accepted<N, S>, Error> {
        let (tab, opts) = (pass.tab, pass.opts);
        let (t, x) = (self.t, self.x);
        let mut h = self.h;
        loop {
            self.within_budget(opts)?;
            // The size the controller wants, before the end shortens it.
            let wanted = h;
            h = fit_to_stretch(t, h, stretch.t_end);
            if h < opts.min_step && h < stretch.t_end - t {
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
            let at = stretch.place(t, h);
            self.announce_probe(pass.stepper);
            let Some(k) = pass.stepper.stages(t, h, &x, self.k1, at, pass.stats)? else {
                // The stage equations did not converge: a much smaller step.
                pass.stats.rejected += 1;
                self.rejected_last = true;
                h *= 0.25;
                continue;
            };
            let xn = combine(&x, h, &tab.b, &k);
            let mut err = wrms(&estimate(h, e, &k), &x, &xn, opts);
            if opts.tangent_error_control {
                err = err.max(pass.stepper.extra_error(h, e, opts));
            }
            let (probe_next, probe_err, mut h_rho) =
                self.probe_trial(pass, e, (t, h, &x, &xn), &k, at)?;
            if let Some(probe_err) = probe_err {
                err = err.max(probe_err);
            }
            if !err.is_finite() {
                trial_finite(t, &k, &xn)?;
            }
            if err <= 1.0 {
                // dopri5.f's test on the probe, and on the state itself as
                // dopri5.f takes it (the probe alone missed a steer
                // actuator's mode at tight tolerances, and is off with
                // `probe: false`).
                h_rho = h_rho.max(probe::stiffness(tab, h, &x, &k, &xn));
                let step = Accepted {
                    t,
                    h,
                    tn: if h == stretch.t_end - t {
                        stretch.t_end
                    } else {
                        t + h
                    },
                    x,
                    xn,
                    k,
                    h_rho,
                };
                self.accept_trial(pass, &step, (err, wanted), probe_next, at);
                return Ok(step);
            }
            pass.stats.rejected += 1;
            self.rejected_last = true;
            h *= shrink_factor(err, tab.order, opts);
        }
    }

    /// Out of trial steps: `Options::max_steps` counts every trial.
    fn within_budget(&self, opts: &Options) -> Result<(), Error> {
        if self.tried >= opts.max_steps {
            return Err(Error::MaxSteps {
                max_steps: opts.max_steps,
                t: self.t,
            });
        }
        Ok(())
    }

    /// The probe's state, told to a stepper that computes the probe's
    /// stages with its own.
    fn announce_probe<St: Stepper<N, S>, const S: usize>(&self, stepper: &mut St) {
        stepper.will_probe(match self.probe {
            Probe::On { s, g, ds1 } => Some((s, g, ds1)),
            _ => None,
        });
    }

    /// A fixed step's probe: no error control to hold it, it only watches
    /// for a step past a mode's stability limit (probe.rs), a mode the
    /// solution damps and [`probe::STRIKES`] steps in a row amplify.
    fn watch_stability<St: Stepper<N, S>, const S: usize>(
        &mut self,
        pass: &mut Pass<'_, St, S>,
        (t, h, x, xn): (f64, f64, &[f64; N], &[f64; N]),
        k: &[[f64; N]; S],
        at: StepAt,
    ) -> Result<(), Error> {
        let (tab, opts) = (pass.tab, pass.opts);
        let Probe::On { s, g, ds1 } = self.probe else {
            return Ok(());
        };
        let ds = pass
            .stepper
            .probe((t, h, x), k, (&s, &g), ds1, at, pass.stats)?;
        let floor = probe::floor(opts.rtol, opts.atol);
        self.probe = match ds {
            Some(ds) if ds.iter().all(|d| first_non_finite(d).is_none()) => {
                let sn = combine(&s, h, &tab.b, &ds);
                // The increments evolve by the steps' homogeneous map
                // whatever the forcing: a mode they show that the solution
                // damps and the step grows is the steps' instability
                // (probe::growing_mode).
                let js = combine(&ds[0], -1.0, &[1.0], &[g.at(t, 0.0)]);
                let growing = match self.watch {
                    [Some(a), Some(b)] => probe::growing_mode(tab, h, [a, b, (s, js)], x, floor),
                    _ => None,
                };
                self.strikes = if growing.is_some() {
                    self.strikes + 1
                } else {
                    0
                };
                let c = probe::rescale(&sn, xn, floor);
                let scale = |(v, w): ([f64; N], [f64; N])| (v.map(|e| e * c), w.map(|e| e * c));
                self.watch = [self.watch[1].map(scale), Some(scale((s, js)))];
                match growing {
                    Some((h_lambda, stable)) if self.strikes >= probe::STRIKES => Probe::Unstable {
                        t,
                        h,
                        h_lambda,
                        stable,
                    },
                    _ => Probe::On {
                        s: sn.map(|v| v * c),
                        g: g.scaled(c),
                        ds1: None,
                    },
                }
            }
            _ => Probe::Lost { t },
        };
        Ok(())
    }

    /// An adaptive trial's probe: its stages, its error (which joins the
    /// state's, probe.rs; `None` where it has none) and dopri5.f's `hρ` on it; the probe after the
    /// trial, should it be accepted. Until then the trial's first stage is
    /// kept for the next trial from the same point.
    fn probe_trial<St: Stepper<N, S>, const S: usize>(
        &mut self,
        pass: &mut Pass<'_, St, S>,
        e: &[f64; S],
        (t, h, x, xn): (f64, f64, &[f64; N], &[f64; N]),
        k: &[[f64; N]; S],
        at: StepAt,
    ) -> Result<(Probe<N>, Option<f64>, f64), Error> {
        let (tab, opts) = (pass.tab, pass.opts);
        let Probe::On { s, g, ds1 } = self.probe else {
            return Ok((self.probe, None, 0.0));
        };
        let lost = Probe::Lost { t };
        let ds = pass
            .stepper
            .probe((t, h, x), k, (&s, &g), ds1, at, pass.stats)?;
        let Some(ds) = ds.filter(|ds| ds.iter().all(|d| first_non_finite(d).is_none())) else {
            return Ok((lost, None, 0.0));
        };
        let sn = combine(&s, h, &tab.b, &ds);
        let est = estimate(h, e, &ds);
        let implicit = tab.gamma != 0.0;
        let err = probe::error(&est, (&s, &sn), (x, xn), opts, implicit);
        if !err.is_finite() {
            return Ok((lost, None, 0.0));
        }
        let h_rho = probe::stiffness(tab, h, &s, &ds, &sn);
        self.probe = Probe::On {
            s,
            g,
            ds1: Some(ds[0]),
        };
        let last = tab.fsal.then_some(ds[S - 1]);
        Ok((
            Probe::On {
                s: sn,
                g,
                ds1: last,
            },
            Some(err),
            h_rho,
        ))
    }

    /// Moves the cursor over an accepted trial: the next step's size (the
    /// controller's, inside the stability hold where the probe checks an
    /// explicit method's steps), the FSAL stage, the probe rescaled where
    /// it nears overflow, and a restart past a breakpoint.
    fn accept_trial<St, const S: usize>(
        &mut self,
        pass: &mut Pass<'_, St, S>,
        step: &Accepted<N, S>,
        (err, wanted): (f64, f64),
        probe_next: Probe<N>,
        at: StepAt,
    ) {
        let (tab, opts) = (pass.tab, pass.opts);
        let (h, h_rho) = (step.h, step.h_rho);
        // Near the edge by dopri5.f's estimate, or by the modes at `t0`
        // (the estimate reads low on a mode the state and the probe hardly
        // excite).
        let at_edge = h_rho > super::auto::NEAR_EDGE || h >= 0.9 * self.stable_cap;
        pass.stats.stiff_steps += usize::from(at_edge);
        let fac = grow_factor(err, tab.order, self.rejected_last, opts);
        self.rejected_last = false;
        self.h = (h * fac).min(opts.max_step).min(self.stable_cap);
        // Past the stability limit by dopri5.f's estimate (a mode faster
        // than those at `t0`, or one the probe's error, small in that mode,
        // let past): the next step is held inside it, where the derivatives
        // are the solution's.
        if tab.gamma == 0.0 && matches!(self.probe, Probe::On { .. }) && h_rho > probe::EDGE {
            self.h = self.h.min(h * probe::EDGE_HOLD / h_rho);
        }
        self.n += 1;
        self.t = step.tn;
        self.x = step.xn;
        self.k1 = if tab.fsal { Some(step.k[S - 1]) } else { None };
        self.probe = match probe_next {
            Probe::On { s, g, ds1 } => {
                let floor = probe::floor(opts.rtol, opts.atol);
                // A power of two (exact, the first stage with it), only
                // where a growing probe nears overflow.
                let c = probe::rescale(&s, &step.xn, floor);
                self.probe_shift += c.log2();
                Probe::On {
                    s: s.map(|v| v * c),
                    g: g.scaled(c),
                    ds1: ds1.map(|d| d.map(|v| v * c)),
                }
            }
            other => other,
        };
        if at.end.is_some() {
            // A restart: the last stage was the other segment's formula,
            // and the shortened step says nothing of the size the solution
            // allows beyond the breakpoint.
            self.next_break += 1;
            self.k1 = None;
            if let Probe::On { ds1, .. } = &mut self.probe {
                *ds1 = None;
            }
            self.h = self.h.max(wanted).min(opts.max_step).min(self.stable_cap);
        }
    }
}

/// What a step's phases share: the method, the options, the pass's
/// stepper and its counts.
struct Pass<'a, St, const S: usize> {
    tab: &'a Tableau<S>,
    opts: &'a Options,
    stepper: &'a mut St,
    stats: &'a mut Stats,
}

/// The stretch of the span a step lies in: up to the next breakpoint (they
/// lie in `(t0, t1)`), or to `t1`.
struct Stretch {
    t_end: f64,
    /// The next breakpoint's index into `Breaks::times`, if one ends it.
    next_break: Option<usize>,
    /// The segment a step from the cursor starts in.
    start: Option<usize>,
    /// A breakpoint exactly at `t1` (it does not move the end, but the last
    /// step's stages still belong to the segment before it).
    break_at_t1: bool,
}

impl Stretch {
    fn ahead<const N: usize>(cur: &Cursor<N>, breaks: &Breaks, t1: f64) -> Self {
        let next = breaks.times.get(cur.next_break).copied();
        Stretch {
            t_end: next.unwrap_or(t1),
            next_break: next.map(|_| cur.next_break),
            start: breaks.at(cur.t),
            break_at_t1: next.is_none() && breaks.end == Some(t1),
        }
    }

    /// Where a trial of size `h` from `t` sits: ending on the breakpoint,
    /// its stages stay before it.
    fn place(&self, t: f64, h: f64) -> StepAt {
        let reaches = h == self.t_end - t;
        let end = self.next_break.filter(|_| reaches);
        StepAt {
            lim: if end.is_some() || (reaches && self.break_at_t1) {
                self.t_end.next_down()
            } else {
                f64::INFINITY
            },
            start: self.start,
            end,
        }
    }
}

/// A step of `h` from `t`, shortened to end exactly on `t_end` (stretched
/// to it when less than 1 % of itself would be left), otherwise the
/// increment `t` can take: far from 0 it is coarser than the step asked
/// for, and the stages must use the one taken.
fn fit_to_stretch(t: f64, h: f64, t_end: f64) -> f64 {
    if t + 1.01 * h >= t_end {
        t_end - t
    } else {
        (t + h) - t
    }
}

/// A trial whose error is not finite: non-finite stages are the model's
/// failure; finite stages with an infinite error (a change in a component
/// that has no scale under atol = 0) only reject the step.
fn trial_finite<const N: usize, const S: usize>(
    t: f64,
    k: &[[f64; N]; S],
    xn: &[f64; N],
) -> Result<(), Error> {
    if let Some(c) = k.iter().find_map(first_non_finite) {
        return Err(Error::NotFinite {
            what: "derivative",
            t,
            component: c,
        });
    }
    if let Some(c) = first_non_finite(xn) {
        return Err(Error::NotFinite {
            what: "state",
            t,
            component: c,
        });
    }
    Ok(())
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
