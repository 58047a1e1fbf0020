//! Explicit Runge–Kutta stages: Euler, Heun and RK4 at a fixed step, and
//! Dopri5 (tableaus in tableau.rs); the primal [`Stepper`], and
//! [`dispatch!`], which binds a method's tableau (each has its own stage
//! count, a const generic).

use super::breaks::StepAt;
use super::cursor::{Accepted, Stepper};
use super::implicit;
use super::options::{Options, Stats};
use super::probe;
use super::tableau::Tableau;
use super::{Rhs, combine};
use crate::error::Error;

/// The stages of one step from `x` at `t` with step `h`; `k1` reuses a
/// first stage already known (FSAL).
#[allow(clippy::too_many_arguments)]
pub(crate) fn stages<M: Rhs<N>, const N: usize, const S: usize>(
    m: &M,
    tab: &Tableau<S>,
    t: f64,
    h: f64,
    lim: f64,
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
        k[i] = m.eval(stage_time(t, tab.c[i], h, lim), &xi, p);
        *evals += 1;
    }
    k
}

/// The time `t + c·h` of a stage, kept at or below `lim` (just below a
/// breakpoint the step ends on, so the stage sees the segment before it).
#[inline]
pub(crate) fn stage_time(t: f64, c: f64, h: f64, lim: f64) -> f64 {
    (t + c * h).min(lim)
}

/// The primal stepper.
pub(crate) struct Primal<'a, M: Rhs<N>, const N: usize, const S: usize> {
    pub m: &'a M,
    pub tab: &'a Tableau<S>,
    pub p: &'a M::P,
    /// The tolerances (an implicit method's Newton scale).
    pub opts: &'a Options,
    /// The probe's state for the next trial (`Stepper::will_probe`), and
    /// its stages, computed with the step's own in one evaluation each.
    probe_in: Option<([f64; N], probe::Forcing<N>, Option<[f64; N]>)>,
    probe_out: Option<Option<[[f64; N]; S]>>,
    /// An implicit method's factorised iteration matrix of the trial step,
    /// which the probe's stages are solved with.
    lu: Option<implicit::Lu<N>>,
}

impl<'a, M: Rhs<N>, const N: usize, const S: usize> Primal<'a, M, N, S> {
    pub(crate) fn new(m: &'a M, tab: &'a Tableau<S>, p: &'a M::P, opts: &'a Options) -> Self {
        Primal {
            m,
            tab,
            p,
            opts,
            probe_in: None,
            probe_out: None,
            lu: None,
        }
    }
}

impl<M: Rhs<N>, const N: usize, const S: usize> Stepper<N, S> for Primal<'_, M, N, S> {
    fn stages(
        &mut self,
        t: f64,
        h: f64,
        x: &[f64; N],
        k1: Option<[f64; N]>,
        at: StepAt,
        stats: &mut Stats,
    ) -> Result<Option<[[f64; N]; S]>, Error> {
        if self.tab.gamma != 0.0 {
            let tols = (self.opts.rtol, self.opts.atol);
            let solved =
                implicit::stages(self.m, self.tab, t, h, at.lim, x, self.p, k1, tols, stats)?;
            return Ok(solved.map(|(k, lu)| {
                self.lu = Some(lu);
                k
            }));
        }
        if let Some((s, g, ds1)) = self.probe_in.take() {
            let (k, ds) = probe::with_stages(
                self.m,
                self.tab,
                self.p,
                (t, h, x),
                k1,
                (&s, &g),
                ds1,
                at,
                stats,
            );
            self.probe_out = Some(ds);
            return Ok(Some(k));
        }
        Ok(Some(stages(
            self.m,
            self.tab,
            t,
            h,
            at.lim,
            x,
            self.p,
            k1,
            &mut stats.rhs_evals,
        )))
    }
    fn probe(
        &mut self,
        step: (f64, f64, &[f64; N]),
        k: &[[f64; N]; S],
        sg: (&[f64; N], &probe::Forcing<N>),
        ds1: Option<[f64; N]>,
        at: StepAt,
        stats: &mut Stats,
    ) -> Result<Option<[[f64; N]; S]>, Error> {
        if let Some(ds) = self.probe_out.take() {
            return Ok(ds);
        }
        let pre = (self.lu.as_ref()).map(|lu| (lu, (self.opts.rtol, self.opts.atol)));
        probe::stages(self.m, self.tab, self.p, step, k, sg, ds1, at, pre, stats)
    }
    fn will_probe(&mut self, probe: Option<([f64; N], probe::Forcing<N>, Option<[f64; N]>)>) {
        self.probe_in = probe;
        self.probe_out = None;
    }
    fn accept(&mut self, _: &Accepted<N, S>) {}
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
            $crate::ode::Method::KenCarp4 => {
                let $tab = &$crate::ode::tableau::kencarp4();
                $body
            }
            // Resolved to one of the two before any run (engine::resolve),
            // so a solution's method is never `Auto`: this arm is the
            // explicit start, for completeness.
            $crate::ode::Method::Auto => {
                let $tab = &$crate::ode::tableau::dopri5();
                $body
            }
        }
    };
}
pub(crate) use dispatch;
