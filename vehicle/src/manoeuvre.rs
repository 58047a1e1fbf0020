//! Handling manoeuvres on the single-track model, each with its
//! derivatives: the step steer (final values, steady state, ISO 7401-style
//! response metrics), and sweeps of the steady yaw-rate gain over speed,
//! steer and rear scale.
//!
//! Gradients of final values come from the discrete adjoint, those of
//! steady states from the implicit function theorem, and those of the
//! response metrics from events on the dense output (`r(t₉₀) = 0.9 r_ss`,
//! `ṙ(t_peak) = 0`), differentiated by the implicit function theorem at
//! the root.

use crate::error::{Error, num};
use crate::linear::Linear;
use crate::single_track::{self, Vehicle};
use adrift::ode::{
    Audit, Direction, Event, EventFn, MAX_STEPS_LIMIT, Method, NewtonOptions, Options, Problem,
    Rhs, RhsJvp, RhsVjp, Seed, Stats, Switch, steady_gradient, steady_state,
};
use adrift::{Tangent, differentiable, rhs};

/// The step-steer model's parameters: the vehicle and the steer angle
/// (rad) held from `t = 0`. Its tangent names every design parameter.
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct StepSteer {
    pub car: Vehicle,
    pub steer: f64,
}

impl StepSteer {
    /// The parameter names, in the order of [`adrift::flatten`]: the
    /// vehicle's (`mass`, …, `front_tyre.b`, …, `rear_scale`), then `steer`.
    ///
    /// ```
    /// let names = adrift_vehicle::manoeuvre::StepSteer::names();
    /// assert_eq!((names[0].as_str(), names[14].as_str()), ("mass", "steer"));
    /// ```
    pub fn names() -> Vec<String> {
        let mut v = adrift::names::<Vehicle>("");
        v.push("steer".into());
        v
    }

    /// `(name, value)` pairs.
    ///
    /// ```
    /// use adrift_vehicle::{manoeuvre::StepSteer, single_track::Vehicle};
    /// let p = StepSteer { car: Vehicle::sedan(), steer: 0.01 };
    /// let e = p.entries();
    /// assert_eq!((e[13].0.as_str(), e[13].1), ("rear_scale", 1.0));
    /// ```
    pub fn entries(&self) -> Vec<(String, f64)> {
        StepSteer::names()
            .into_iter()
            .zip(adrift::flatten(self))
            .collect()
    }
}

/// The single-track right-hand side under a held steer; [`StepSteerModel`]
/// is its declaration to the integrator.
///
/// ```
/// use adrift::ode::{Method, Problem};
/// use adrift_vehicle::manoeuvre::{held_steer, StepSteer, StepSteerModel};
/// use adrift_vehicle::single_track::Vehicle;
///
/// let p = StepSteer { car: Vehicle::sedan(), steer: 1f64.to_radians() };
/// assert!(held_steer(0.0, [0.0; 2], &p)[1] > 0.0); // the yaw rate starts to build
/// let run = Problem::new(&StepSteerModel, (0.0, 4.0), [0.0; 2], p).method(Method::Dopri5).solve().unwrap();
/// assert!((run.final_state[1] - 0.0908).abs() < 1e-4);
/// ```
#[differentiable]
pub fn held_steer(_t: f64, x: [f64; 2], p: &StepSteer) -> [f64; 2] {
    single_track::rhs(x, p.steer, &p.car)
}
rhs!(pub StepSteerModel = held_steer; 2, StepSteer);

/// Solver settings of the manoeuvres.
///
/// ```
/// use adrift_vehicle::manoeuvre::Settings;
/// let quick = Settings { rtol: 1e-8, atol: 1e-10, ..Settings::default() };
/// assert_eq!(quick.samples, 401);
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    pub rtol: f64,
    /// The absolute tolerance, rad/s and m/s. A manoeuvre tightens it to
    /// `rtol` times the size of the response it computes (from the linear
    /// theory), so a tiny steer is resolved as well as a large one.
    pub atol: f64,
    /// Points of the recorded time series (dense output), 2 to [`MAX_SAMPLES`].
    pub samples: usize,
    /// The most integrator steps one simulation may take, 1 to
    /// [`adrift::ode::MAX_STEPS_LIMIT`].
    pub max_steps: usize,
    /// Which integrator the manoeuvres use ([`Settings::integrator_for`]).
    pub solver: Solver,
    /// Whether the derivative passes audit themselves
    /// ([`adrift::ode::Options::audit`]): by default where a run shows a
    /// risk, refusing a gradient that is not the solution's to `rtol`.
    pub audit: Audit,
}

/// The integrator a manoeuvre uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Solver {
    /// The core's [`Method::Auto`]: Dopri5, or KenCarp4 where the car is
    /// stiff enough over the run that its longer steps pay for their cost
    /// (measured from the car's modes at the start and Dopri5's own
    /// stability estimate during the run).
    #[default]
    Auto,
    /// Dopri5 (explicit; its steps held by the core's probe where the
    /// derivatives are the solution's, `adrift::ode::Options::probe`).
    Explicit,
    /// KenCarp4 (L-stable ESDIRK: steps limited by accuracy alone).
    Stiff,
}

/// The most samples a recorded time series may have.
pub const MAX_SAMPLES: usize = 1_000_000;

/// The `h|λ|` on the car's fastest linear mode
/// ([`crate::linear::fastest_rate`]) by which a manoeuvre counts the steps
/// Dopri5 would need (to choose the method and refuse a run past
/// `max_steps` up front): there the method damps the mode by a factor of
/// about 7 per step. The steps themselves the core's probe holds.
pub const STABLE_STEP: f64 = 2.0;

/// The longest manoeuvre, s.
pub const MAX_T_END: f64 = 1000.0;

/// The smallest response (rtol times its size, rad/s or m/s) a manoeuvre
/// resolves; below it the integrator's error norm would work in numbers
/// too close to the bottom of `f64`'s range to mean anything.
pub const MIN_RESOLVED: f64 = 1e-200;

impl Default for Settings {
    /// rtol 1e-10, atol 1e-12 (the reference cases' accuracy; a step steer
    /// costs well under a millisecond), 401 samples, 10⁶ steps.
    fn default() -> Self {
        Settings {
            rtol: 1e-10,
            atol: 1e-12,
            samples: 401,
            max_steps: 1_000_000,
            solver: Solver::Auto,
            audit: Audit::Auto,
        }
    }
}

impl Settings {
    /// Tolerances that can resolve a handling response: `1e-14 ≤ rtol ≤ 1e-4`,
    /// `0 ≤ atol ≤ 1e-2` (rad/s and m/s; 0 is pure relative control),
    /// 2 to [`MAX_SAMPLES`] samples and 1 to 10⁸ steps.
    ///
    /// ```
    /// use adrift_vehicle::manoeuvre::Settings;
    /// assert!(Settings::default().validate().is_ok());
    /// assert!(Settings { rtol: 1e-2, ..Settings::default() }.validate().is_err());
    /// assert!(Settings { samples: usize::MAX, ..Settings::default() }.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<(), Error> {
        // Looser than 1e-4, a strongly nonlinear tyre can come out with the
        // wrong sign; tighter than 1e-14 is below f64's resolution.
        if !(self.rtol >= 1e-14 && self.rtol <= 1e-4) {
            return Err(Error::Argument(format!(
                "rtol must be in [1e-14, 1e-4] (got {})",
                num(self.rtol)
            )));
        }
        if !(self.atol >= 0.0 && self.atol <= 1e-2) {
            return Err(Error::Argument(format!(
                "atol must be in [0, 0.01] (got {})",
                num(self.atol)
            )));
        }
        if !(2..=MAX_SAMPLES).contains(&self.samples) {
            return Err(Error::Argument(format!(
                "samples must be in [2, {MAX_SAMPLES}] (got {})",
                self.samples
            )));
        }
        if !(1..=MAX_STEPS_LIMIT).contains(&self.max_steps) {
            return Err(Error::Argument(format!(
                "max_steps must be in [1, {MAX_STEPS_LIMIT}] (got {})",
                self.max_steps
            )));
        }
        if let Audit::Within(tol) = self.audit
            && (tol.is_nan() || tol < 0.0)
        {
            return Err(Error::Argument(format!(
                "audit within must be a move of at least 0 (got {})",
                num(tol)
            )));
        }
        Ok(())
    }

    /// The method and options for the step steer `p` over `t_end` s:
    /// [`Settings::options_for`]'s tolerances, with the method the
    /// settings' [`Solver`] names ([`Method::Auto`] by default: the core
    /// chooses between Dopri5 and KenCarp4 by the steps each would take);
    /// the step cap `options_for` counts with is dropped (the core's probe
    /// holds the steps where the derivatives are the solution's). An
    /// explicit run that would need more than `max_steps` steps of that cap
    /// is refused up front.
    ///
    /// ```
    /// use adrift::ode::Method;
    /// use adrift_vehicle::{manoeuvre::{step_steer, Settings, StepSteer}, single_track::Vehicle};
    /// let s = Settings::default();
    /// let car = |speed: f64| Vehicle { speed, ..Vehicle::sedan() };
    /// let (method, _) = s.integrator_for(&StepSteer { car: car(20.0), steer: 0.02 }, 4.0).unwrap();
    /// assert_eq!(method, Method::Auto);
    /// // Which methods a run took are in its result.
    /// let ran = |speed: f64| step_steer(&car(speed), 0.02, 4.0, &s).unwrap();
    /// assert_eq!(ran(20.0).method, Method::Dopri5);
    /// assert!(ran(20.0).switches.is_empty());
    /// // |λ| ≈ 1300 1/s at a crawl: 1600 explicit steps, KenCarp4 after the steer.
    /// assert_eq!(ran(0.1).switches.last().map(|s| s.to), Some(Method::KenCarp4));
    /// ```
    pub fn integrator_for(&self, p: &StepSteer, t_end: f64) -> Result<(Method, Options), Error> {
        let mut opts = self.options_for(p)?;
        let method = match self.solver {
            Solver::Auto => Method::Auto,
            Solver::Explicit => Method::Dopri5,
            Solver::Stiff => Method::KenCarp4,
        };
        if method == Method::Dopri5 {
            check_step_budget(t_end, &opts)?;
        }
        // The steps themselves are the core's to choose: its probe
        // (`Options::probe`) holds Dopri5 where the frozen-step
        // derivatives are the solution's, and `Method::Auto` hands a run
        // past `max_steps` to KenCarp4; the fastest mode's bound only
        // sized the explicit budget.
        opts.max_step = f64::INFINITY;
        Ok((method, opts))
    }

    /// The integrator options for the step steer `p`: the absolute
    /// tolerance no looser than `rtol` times the response's size
    /// ([`response_scale`]), or an error if that size is too small to
    /// resolve; and steps of at most [`STABLE_STEP`]` / |λ|` of the car's
    /// fastest linear mode.
    ///
    /// ```
    /// use adrift_vehicle::{manoeuvre::{Settings, StepSteer}, single_track::Vehicle};
    /// let s = Settings::default();
    /// let at = |steer: f64| s.options_for(&StepSteer { car: Vehicle::sedan(), steer });
    /// assert_eq!(at(0.02).unwrap().atol, 1e-12); // an ordinary steer: as given
    /// assert!(at(1e-16).unwrap().atol < 1e-24); // a tiny one: scaled with it
    /// assert!(at(1e-300).is_err()); // below what f64 resolves
    /// assert!((at(0.02).unwrap().max_step - 2.0 / 7.26).abs() < 1e-3); // |λ| = 7.26 1/s
    /// ```
    pub fn options_for(&self, p: &StepSteer) -> Result<Options, Error> {
        self.validate()?;
        p.car.validate()?;
        let mut atol = self.atol;
        if p.steer != 0.0 {
            let scale = response_scale(p)?;
            if (self.rtol * scale).is_nan() || self.rtol * scale < MIN_RESOLVED {
                return Err(Error::Argument(format!(
                    "the steer {} rad is too small to resolve: its response (about {}) is below \
                     {} at rtol {}; the response is linear there, so scale a larger steer's",
                    num(p.steer),
                    num(scale),
                    num(MIN_RESOLVED / self.rtol),
                    num(self.rtol)
                )));
            }
            atol = atol.min(self.rtol * scale);
        }
        // Steps of at most 2/|λ|, well inside Dopri5's stability region:
        // at its edge (h|λ| ≈ 3.3) the controller keeps the step, the fast
        // mode is no longer damped, and the frozen-step derivatives pile up
        // its error step after step.
        let max_step = STABLE_STEP / crate::linear::fastest_rate(&p.car);
        Ok(Options {
            rtol: self.rtol,
            atol,
            max_steps: self.max_steps,
            max_step,
            audit: self.audit,
            ..Options::default()
        })
    }
}

/// The size of the response to the step steer `p` (the larger of `|v|` and
/// `|r|`): the linear theory's steady state where it is stable, else what
/// the steer forces in one second (`max |b| |δ|`), whichever is smaller.
///
/// ```
/// use adrift_vehicle::{manoeuvre::{response_scale, StepSteer}, single_track::Vehicle};
/// let p = StepSteer { car: Vehicle::sedan(), steer: 1f64.to_radians() };
/// // The linear sedan settles at v = −0.238 m/s, r = 0.092 rad/s.
/// assert!((response_scale(&p).unwrap() - 0.2378).abs() < 1e-4);
/// ```
pub fn response_scale(p: &StepSteer) -> Result<f64, Error> {
    check_steer(p.steer)?;
    let lin = Linear::of(&p.car)?;
    let forcing = lin.b[0].abs().max(lin.b[1].abs()) * p.steer.abs();
    let stable = lin.eigenvalues.iter().all(|e| e.0 < 0.0);
    let steady = lin
        .steady_state(p.steer)
        .filter(|_| stable)
        .map(|x| x[0].abs().max(x[1].abs()));
    Ok(steady.map_or(forcing, |s| s.min(forcing)))
}

pub(crate) fn check_time(t_end: f64) -> Result<(), Error> {
    if t_end > 0.0 && t_end <= MAX_T_END {
        Ok(())
    } else {
        Err(Error::Argument(format!(
            "the end time must be in (0, {}] s (got {})",
            num(MAX_T_END),
            crate::error::exact(t_end)
        )))
    }
}

pub(crate) fn check_steer(steer: f64) -> Result<(), Error> {
    if steer.is_finite() && steer.abs() < std::f64::consts::FRAC_PI_2 {
        Ok(())
    } else {
        Err(Error::Argument(format!(
            "the steer angle must be finite and below 90° in magnitude (got {} rad)",
            num(steer)
        )))
    }
}

/// A run whose capped step alone needs more steps than allowed fails at
/// once, not after minutes of work.
pub(crate) fn check_step_budget(t_end: f64, opts: &Options) -> Result<(), Error> {
    let needed = t_end / opts.max_step;
    if needed > opts.max_steps as f64 {
        return Err(Error::Argument(format!(
            "this run needs at least {} steps (t_end {} s over steps of at most {} s, set by the \
             car's fastest mode) but max_steps is {}: shorten t_end or raise max_steps",
            num(needed.ceil()),
            num(t_end),
            num(opts.max_step),
            opts.max_steps
        )));
    }
    Ok(())
}

/// A gain `r/δ` needs a steer to divide by.
pub(crate) fn check_gain_steer(steer: f64) -> Result<(), Error> {
    check_steer(steer)?;
    if steer == 0.0 {
        return Err(Error::Argument(
            "a yaw-rate gain r/δ needs a non-zero steer".into(),
        ));
    }
    Ok(())
}

/// Every number of a result must be finite: a NaN or infinity from an
/// extreme vehicle is an error naming what it spoiled, never output.
pub(crate) fn check_finite(what: &str, values: &[f64]) -> Result<(), Error> {
    match values.iter().find(|v| !v.is_finite()) {
        None => Ok(()),
        Some(v) => Err(Error::Argument(format!(
            "{what} is not finite ({v}) for this vehicle"
        ))),
    }
}

/// How far a derivative may cancel: `|a| + |b| ≤ MAX_CANCELLATION·|a + b|`
/// keeps 8 of its 16 digits.
pub const MAX_CANCELLATION: f64 = 1e8;

/// `a + b` for a steer derivative of a quantity `q` that does not scale
/// with the steer (a gain, a time, an overshoot), and whether it is
/// resolved. In the linear range the two terms grow as `q/δ` and cancel to
/// `O(δ)`: where fewer than 8 digits survive round-off, the sum is noise,
/// and the derivative is reported as 0 and unresolved — true to within
/// `2·10⁻⁸·|q/δ|`, an elasticity below `2·10⁻⁸`.
pub(crate) fn steer_derivative(a: f64, b: f64) -> (f64, bool) {
    let (sum, size) = (a + b, a.abs() + b.abs());
    if size <= MAX_CANCELLATION * sum.abs() {
        (sum, true)
    } else {
        (0.0, false)
    }
}

/// A steady cornering state and its yaw-rate gradient.
#[derive(Clone, Debug, PartialEq)]
pub struct Cornering {
    pub lateral_velocity: f64,
    pub yaw_rate: f64,
    pub stable: bool,
    /// The eigenvalues of the state Jacobian, `(re, im)`.
    pub eigenvalues: Vec<(f64, f64)>,
    /// `d r*/d p` by the implicit function theorem.
    pub d_yaw_rate: StepSteer,
}

/// The equilibrium of the held-steer model by Newton's method from `start`,
/// with its stability and yaw-rate gradient.
///
/// ```
/// use adrift_vehicle::manoeuvre::{cornering, StepSteer};
/// use adrift_vehicle::single_track::Vehicle;
///
/// let p = StepSteer { car: Vehicle::sedan(), steer: 1f64.to_radians() };
/// let s = cornering(&p, [0.0, 0.0]).unwrap();
/// assert!(s.stable && (s.yaw_rate - 0.0908022).abs() < 1e-6);
/// // A settled yaw rate does not depend on the inertia.
/// assert!(s.d_yaw_rate.car.yaw_inertia.abs() < 1e-15);
/// ```
pub fn cornering(p: &StepSteer, start: [f64; 2]) -> Result<Cornering, Error> {
    p.car.validate()?;
    check_steer(p.steer)?;
    // The residual tolerance is relative to what the steer forces: a tiny
    // steer's equilibrium is not the straight-running state, and a car
    // with a tiny yaw inertia (huge yaw accelerations) still converges.
    let forcing = held_steer(0.0, [0.0; 2], p)
        .iter()
        .fold(0.0_f64, |a, f| a.max(f.abs()));
    let newton = NewtonOptions {
        tol: NewtonOptions::default().tol * forcing,
        ..NewtonOptions::default()
    };
    let s = steady_state(&StepSteerModel, 0.0, start, p, &newton)
        .map_err(Error::solver("steady state"))?;
    let d_yaw_rate = steady_gradient(&StepSteerModel, 0.0, &s, p, [0.0, 1.0])
        .map_err(Error::solver("steady-state gradient"))?;
    Ok(Cornering {
        lateral_velocity: s.x[0],
        yaw_rate: s.x[1],
        stable: s.stable,
        eigenvalues: s.eigenvalues.iter().map(|e| (e.re, e.im)).collect(),
        d_yaw_rate,
    })
}

/// The response to a steer step held from `t = 0`, starting straight.
#[derive(Clone, Debug)]
pub struct StepResponse {
    pub params: StepSteer,
    pub t_end: f64,
    /// The recorded time series: `states[k] = [v, r]` at `times[k]`.
    pub times: Vec<f64>,
    pub states: Vec<[f64; 2]>,
    /// `v` and `r` at `t_end`.
    pub lateral_velocity: f64,
    pub yaw_rate: f64,
    /// Their gradients with respect to every parameter (discrete adjoint).
    pub d_yaw_rate: StepSteer,
    pub d_lateral_velocity: StepSteer,
    /// `d[v, r](t_end) / d t_end`.
    pub d_t_end: [f64; 2],
    /// The equilibrium Newton finds from the final state, if any.
    pub steady: Option<Cornering>,
    pub stats: Stats,
    /// The integrator that computed it (Dopri5 or KenCarp4; under
    /// [`Solver::Auto`], the one the core chose), and where a
    /// `Solver::Auto` run went on with the other one.
    pub method: Method,
    pub switches: Vec<Switch>,
}

impl StepResponse {
    /// The sideslip `β = atan(v/U)` at `t_end`, rad.
    ///
    /// ```
    /// use adrift_vehicle::{manoeuvre::{step_steer, Settings}, single_track::Vehicle, GRAVITY};
    /// let r = step_steer(&Vehicle::sedan(), 3f64.to_radians(), 4.0, &Settings::default()).unwrap();
    /// // The handling study's figures: −2.17°, 0.62 g, 13.90 deg/s.
    /// assert!((r.sideslip().to_degrees() + 2.17).abs() < 0.005);
    /// assert!((r.lateral_accel() / GRAVITY - 0.62).abs() < 0.005);
    /// assert!((r.gain() * r.params.steer - r.yaw_rate).abs() < 1e-15);
    /// ```
    pub fn sideslip(&self) -> f64 {
        self.lateral_velocity.atan2(self.params.car.speed)
    }

    /// The lateral acceleration `v̇ + U·r` at `t_end`, m/s² (once settled,
    /// `U·r`, the handling study's steady-state value).
    pub fn lateral_accel(&self) -> f64 {
        lateral_accel(&self.params, [self.lateral_velocity, self.yaw_rate])
    }

    /// The yaw-rate gain `r(t_end)/δ`, 1/s.
    pub fn gain(&self) -> f64 {
        self.yaw_rate / self.params.steer
    }
}

/// The lateral acceleration `v̇ + U·r` of the state `x = [v, r]` under the
/// held steer `p`, m/s²: what an accelerometer at the centre of gravity
/// reads (the tyres' lateral forces over the mass).
///
/// ```
/// use adrift_vehicle::manoeuvre::{lateral_accel, StepSteer};
/// use adrift_vehicle::single_track::Vehicle;
/// let p = StepSteer { car: Vehicle::sedan(), steer: 0.1f64.to_radians() };
/// // At the step itself only the front tyre pulls: C_f·δ/m (linear at 0.1°).
/// let ay = lateral_accel(&p, [0.0, 0.0]);
/// assert!((ay / (56.68 * p.steer) - 1.0).abs() < 1e-3);
/// ```
pub fn lateral_accel(p: &StepSteer, x: [f64; 2]) -> f64 {
    held_steer(0.0, x, p)[0] + p.car.speed * x[1]
}

/// Simulates a step steer of `steer` rad over `[0, t_end]` and
/// differentiates its final state.
///
/// ```
/// use adrift_vehicle::manoeuvre::{step_steer, Settings};
/// use adrift_vehicle::single_track::Vehicle;
///
/// let r = step_steer(&Vehicle::sedan(), 1.0_f64.to_radians(), 4.0, &Settings::default()).unwrap();
/// assert!((r.yaw_rate - 0.0908022).abs() < 1e-6);
/// assert!((r.d_yaw_rate.car.rear_scale + 8.2360e-2).abs() < 1e-6);
/// assert!(r.steady.unwrap().stable);
/// ```
pub fn step_steer(
    car: &Vehicle,
    steer: f64,
    t_end: f64,
    settings: &Settings,
) -> Result<StepResponse, Error> {
    car.validate()?;
    check_steer(steer)?;
    if steer == 0.0 {
        // The car runs straight at rest: the controller takes a few giant
        // steps, and the derivatives of so coarse a run are meaningless.
        return Err(Error::Argument(
            "a step steer needs a non-zero steer (the response to 0 is 0)".into(),
        ));
    }
    check_time(t_end)?;
    settings.validate()?;
    let p = StepSteer { car: *car, steer };
    let (method, opts) = settings.integrator_for(&p, t_end)?;
    let n = settings.samples;
    // The fraction first: `k/(n−1)` is exactly 1 at the end, so the last
    // sample is `t_end` itself and none lies past it (`t_end·k/(n−1)` can
    // round above `t_end`, which the integrator rightly refuses).
    let times: Vec<f64> = (0..n)
        .map(|k| (k as f64 / (n - 1) as f64) * t_end)
        .collect();
    let sol = Problem::new(&StepSteerModel, (0.0, t_end), [0.0; 2], p)
        .method(method)
        .options(&opts)
        .outputs(&times)
        .solve()
        .map_err(Error::solver("step steer"))?;
    let d_yaw_rate = sol
        .adjoint(Seed::final_state([0.0, 1.0]))
        .map_err(Error::solver("step-steer adjoint"))?
        .p;
    let d_lateral_velocity = sol
        .adjoint(Seed::final_state([1.0, 0.0]))
        .map_err(Error::solver("step-steer adjoint"))?
        .p;
    let d_t_end = sol.d_final_d_t_end().map_err(Error::solver("d/d t_end"))?;
    let [v, r] = sol.final_state;
    Ok(StepResponse {
        params: p,
        t_end,
        times,
        states: sol.outputs.clone(),
        lateral_velocity: v,
        yaw_rate: r,
        d_yaw_rate,
        d_lateral_velocity,
        d_t_end,
        steady: cornering(&p, sol.final_state).ok(),
        stats: sol.stats,
        method: sol.method,
        switches: sol.switches.clone(),
    })
}

/// The methods a run took, for a report: `Dopri5`, or `Dopri5, then
/// KenCarp4 from t = 0.954 s` where a `Solver::Auto` run switched.
///
/// ```
/// use adrift::ode::{Method, Switch};
/// use adrift_vehicle::manoeuvre::integrated_by;
/// assert_eq!(integrated_by(Method::Dopri5, &[]), "Dopri5");
/// let at = Switch { t: 0.954, step: 176, to: Method::KenCarp4 };
/// assert_eq!(integrated_by(Method::Dopri5, &[at]), "Dopri5, then KenCarp4 from t = 0.954 s");
/// ```
pub fn integrated_by(method: Method, switches: &[Switch]) -> String {
    let mut text = format!("{method:?}");
    for s in switches {
        text += &format!(", then {:?} from t = {} s", s.to, adrift::num(s.t));
    }
    text
}

/// ISO 7401-style metrics of a step-steer yaw-rate response (for an ideal
/// step at `t = 0`, so times are from the step), with their gradients.
#[derive(Clone, Debug)]
pub struct Metrics {
    /// The steady yaw rate the response settles to (Newton), rad/s.
    pub steady_yaw_rate: f64,
    /// The first time the yaw rate reaches 90 % of its steady value, s.
    pub response_time: f64,
    pub d_response_time: StepSteer,
    /// The first yaw-rate maximum beyond the steady value (`None`: the
    /// response does not overshoot within `t_end`).
    pub peak: Option<Peak>,
    /// The derivatives reported as 0 because they cancel below round-off
    /// (e.g. `d_response_time.steer` at a tiny steer, where the response
    /// is linear and its times do not depend on the steer; see
    /// [`MAX_CANCELLATION`]).
    pub unresolved: Vec<&'static str>,
}

/// The yaw-rate peak of an overshooting step response.
#[derive(Clone, Debug)]
pub struct Peak {
    pub time: f64,
    pub yaw_rate: f64,
    /// `(r_peak − r_ss) / r_ss`.
    pub overshoot: f64,
    pub d_time: StepSteer,
    pub d_yaw_rate: StepSteer,
    pub d_overshoot: StepSteer,
}

/// The yaw rate reaching `level`, as a rising event (`sign`: that of the
/// steady yaw rate, so a response to the right rises too).
struct YawRateLevel {
    level: f64,
    sign: f64,
}

impl EventFn<2> for YawRateLevel {
    type P = StepSteer;
    fn eval(&self, _t: f64, x: &[f64; 2], _p: &StepSteer) -> f64 {
        self.sign * (x[1] - self.level)
    }
    fn jvp_t(
        &self,
        t: f64,
        x: &[f64; 2],
        p: &StepSteer,
        _dt: f64,
        dx: &[f64; 2],
        _dp: &StepSteer,
    ) -> (f64, f64) {
        (self.eval(t, x, p), self.sign * dx[1])
    }
    fn vjp(
        &self,
        t: f64,
        x: &[f64; 2],
        p: &StepSteer,
        bar: f64,
    ) -> (f64, f64, [f64; 2], StepSteer) {
        (
            self.eval(t, x, p),
            0.0,
            [0.0, self.sign * bar],
            StepSteer::zero(),
        )
    }
}

/// The yaw acceleration `ṙ = f_r(x, p)` times `sign`: its falling zeros
/// are the maxima of `sign · r`.
struct YawAcceleration {
    sign: f64,
}

impl EventFn<2> for YawAcceleration {
    type P = StepSteer;
    fn eval(&self, t: f64, x: &[f64; 2], p: &StepSteer) -> f64 {
        self.sign * StepSteerModel.eval(t, x, p)[1]
    }
    fn jvp_t(
        &self,
        t: f64,
        x: &[f64; 2],
        p: &StepSteer,
        dt: f64,
        dx: &[f64; 2],
        dp: &StepSteer,
    ) -> (f64, f64) {
        let (f, df) = StepSteerModel.jvp_t(t, x, p, dt, dx, dp);
        (self.sign * f[1], self.sign * df[1])
    }
    fn vjp(
        &self,
        t: f64,
        x: &[f64; 2],
        p: &StepSteer,
        bar: f64,
    ) -> (f64, f64, [f64; 2], StepSteer) {
        let (f, bt, bx, bp) = StepSteerModel.vjp(t, x, p, &[0.0, self.sign * bar]);
        (self.sign * f[1], bt, bx, bp)
    }
}

/// The response time, peak and overshoot of the step response `resp` and
/// their gradients; an error if the response has no stable steady state.
///
/// ```
/// use adrift_vehicle::manoeuvre::{metrics, step_steer, Settings};
/// use adrift_vehicle::single_track::Vehicle;
///
/// let s = Settings::default();
/// let resp = step_steer(&Vehicle::sedan(), 1.0_f64.to_radians(), 4.0, &s).unwrap();
/// let m = metrics(&resp, &s).unwrap();
/// assert!(m.response_time > 0.05 && m.response_time < 0.5);
/// // A larger yaw inertia slows the response.
/// assert!(m.d_response_time.car.yaw_inertia > 0.0);
/// ```
pub fn metrics(resp: &StepResponse, settings: &Settings) -> Result<Metrics, Error> {
    if resp.times.len() < 2 || resp.times.len() != resp.states.len() {
        return Err(Error::Argument(format!(
            "a step response needs at least 2 samples with one state each (got {} times, {} states)",
            resp.times.len(),
            resp.states.len()
        )));
    }
    let Some(steady) = resp.steady.as_ref().filter(|s| s.stable) else {
        return Err(Error::Argument(
            "the response has no stable steady state: response metrics are undefined".into(),
        ));
    };
    let (p, t_end) = (&resp.params, resp.t_end);
    let (method, opts) = settings.integrator_for(p, t_end)?;
    let r_ss = steady.yaw_rate;
    if r_ss == 0.0 {
        return Err(Error::Argument(
            "the response settles at zero yaw rate (no steer): response metrics are undefined"
                .into(),
        ));
    }
    // ISO 7401's times as events on the run's dense output: the yaw rate
    // reaching 90 % of its steady value, and its maxima (ṙ = 0). Each time
    // and its gradient are those of the discrete solution (the implicit
    // function theorem at the root), whatever samples the response kept.
    let sign = r_ss.signum();
    let level = YawRateLevel {
        level: 0.9 * r_ss,
        sign,
    };
    let maxima = YawAcceleration { sign };
    let events = [
        Event::new(&level, Direction::Rising),
        Event::new(&maxima, Direction::Falling),
    ];
    let sol = Problem::new(&StepSteerModel, (0.0, t_end), [0.0; 2], *p)
        .method(method)
        .options(&opts)
        .events(&events)
        .solve()
        .map_err(Error::solver("step steer"))?;
    // The gradient of one event's time (or yaw rate) as the run computed it.
    let event_gradient = |j: usize, seed: (f64, [f64; 2])| {
        let mut bar = vec![(0.0, [0.0; 2]); sol.events.len()];
        bar[j] = seed;
        sol.adjoint(Seed::final_state([0.0; 2]).outputs(&[]).events(&bar))
            .map(|g| g.p)
            .map_err(Error::solver("step-steer event adjoint"))
    };
    let i90 = sol
        .events
        .iter()
        .position(|h| h.event == 0)
        .ok_or_else(|| {
            Error::Argument(format!(
                "the yaw rate does not reach 90 % of its steady value within {} s",
                num(t_end)
            ))
        })?;
    let h90 = sol.events[i90];
    let t90 = h90.t;
    // t₉₀ with the level fixed, then the level's own motion: r(t₉₀) =
    // 0.9 r_ss(p) moves t₉₀ by 0.9 dr_ss / ṙ(t₉₀) (ṙ of the interpolant).
    let at_level = event_gradient(i90, (1.0, [0.0; 2]))?;
    let rdot = h90.slope[1];
    let mut by_level = steady.d_yaw_rate;
    by_level.scale(0.9 / rdot);
    let mut unresolved = Vec::new();
    let mut resolved = |name: &'static str, (v, ok): (f64, bool)| {
        if !ok {
            unresolved.push(name);
        }
        v
    };
    let mut d_response_time = at_level;
    d_response_time.accumulate(&by_level);
    d_response_time.steer = resolved(
        "d_response_time.steer",
        steer_derivative(at_level.steer, by_level.steer),
    );
    // The first maximum beyond r_ss. An overshoot must stand clear of the
    // integrator's error, or it is the round-off of an overdamped car
    // settling, not a peak.
    let clear = (1e-6_f64).max(100.0 * settings.rtol) * r_ss.abs();
    let ip = (sol.events.iter()).position(|h| h.event == 1 && sign * (h.x[1] - r_ss) > clear);
    let peak = match ip {
        None => None,
        Some(ip) => {
            let hp = sol.events[ip];
            let (tp, rp) = (hp.t, hp.x[1]);
            let mut d_time = event_gradient(ip, (1.0, [0.0; 2]))?;
            // Its steer part is the sum of the state's response and the
            // steer's direct effect on ṙ, −∂f_r/∂δ / (dṙ/dt), which cancel
            // for a linear response.
            let (_, gt, gx, gp) = maxima.vjp(tp, &hp.x, p, 1.0);
            let rate = gt + gx[0] * hp.slope[0] + gx[1] * hp.slope[1];
            let direct = -gp.steer / rate;
            d_time.steer = resolved(
                "d_peak_time.steer",
                steer_derivative(d_time.steer - direct, direct),
            );
            let d_yaw_rate = event_gradient(ip, (0.0, [0.0, 1.0]))?;
            // overshoot = r_p / r_ss − 1.
            let mut d_overshoot = d_yaw_rate;
            d_overshoot.scale(1.0 / r_ss);
            let mut t2 = steady.d_yaw_rate;
            // Divided twice: r_ss² underflows for a tiny steer.
            t2.scale(-rp / r_ss / r_ss);
            let steer_part = resolved(
                "d_overshoot.steer",
                steer_derivative(d_overshoot.steer, t2.steer),
            );
            d_overshoot.accumulate(&t2);
            d_overshoot.steer = steer_part;
            Some(Peak {
                time: tp,
                yaw_rate: rp,
                overshoot: rp / r_ss - 1.0,
                d_time,
                d_yaw_rate,
                d_overshoot,
            })
        }
    };
    let mut all = vec![r_ss, t90];
    all.extend(adrift::flatten(&d_response_time));
    if let Some(pk) = &peak {
        all.extend([pk.time, pk.yaw_rate, pk.overshoot]);
        for g in [&pk.d_time, &pk.d_yaw_rate, &pk.d_overshoot] {
            all.extend(adrift::flatten(g));
        }
    }
    check_finite("a response metric or its gradient", &all)?;
    Ok(Metrics {
        steady_yaw_rate: r_ss,
        response_time: t90,
        d_response_time,
        peak,
        unresolved,
    })
}

/// One point of a sweep of the yaw-rate gain.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct GainPoint {
    /// The swept value (speed m/s, steer rad, or rear scale).
    pub x: f64,
    /// The nonlinear yaw-rate gain `r/δ`, 1/s, and its derivative with
    /// respect to the swept value.
    pub gain: f64,
    pub d_gain: f64,
    /// The linear theory's gain at the same point.
    pub linear_gain: f64,
    pub stable: bool,
}

// A steer sweep's `d_gain` is unresolved where the steer is tiny (see
// `steer_derivative`): it is then 0, true to an elasticity of 2e-8.

/// The steady yaw-rate gain over `speeds` at steer `steer`, by Newton from
/// the linear model's steady state, with `d gain / d speed` by the
/// implicit function theorem. Speeds without a steady state (above an
/// oversteering car's critical speed) are skipped.
///
/// ```
/// use adrift_vehicle::{manoeuvre::speed_sweep, single_track::Vehicle};
/// let pts = speed_sweep(&Vehicle::sedan(), 0.5_f64.to_radians(), &[10.0, 28.7, 50.0]).unwrap();
/// // An understeering car's gain peaks at its characteristic speed.
/// assert!(pts[1].gain > pts[0].gain && pts[1].gain > pts[2].gain);
/// ```
pub fn speed_sweep(car: &Vehicle, steer: f64, speeds: &[f64]) -> Result<Vec<GainPoint>, Error> {
    car.validate()?;
    check_gain_steer(steer)?;
    let mut out = Vec::with_capacity(speeds.len());
    for &u in speeds {
        let c = Vehicle { speed: u, ..*car };
        // A speed where the car is too stiff to simulate has no point,
        // like one without a steady state.
        let lin = match Linear::of(&c) {
            Ok(l) => l,
            Err(Error::TooStiff { .. }) => continue,
            Err(e) => return Err(e),
        };
        let p = StepSteer { car: c, steer };
        let Some(start) = lin.steady_state(steer) else {
            continue;
        };
        let Ok(s) = cornering(&p, start) else {
            continue;
        };
        out.push(GainPoint {
            x: u,
            gain: s.yaw_rate / steer,
            d_gain: s.d_yaw_rate.car.speed / steer,
            linear_gain: lin.yaw_rate_gain,
            stable: s.stable,
        });
    }
    Ok(out)
}

/// The steady yaw-rate gain over increasing `steers` (continuation: each
/// Newton solve starts from the previous equilibrium), with `d gain / d δ`.
/// Stops at the first steer without a steady state.
///
/// ```
/// use adrift_vehicle::{manoeuvre::steer_sweep, single_track::Vehicle};
/// let steers: Vec<f64> = [0.5, 2.0, 4.0].iter().map(|d: &f64| d.to_radians()).collect();
/// let pts = steer_sweep(&Vehicle::sedan(), &steers).unwrap();
/// // Into the limit the tyres saturate: the gain falls below the linear one.
/// assert!(pts[0].gain > pts[1].gain && pts[1].gain > pts[2].gain);
/// assert!(pts[2].gain < pts[2].linear_gain && pts[2].d_gain < 0.0);
/// ```
pub fn steer_sweep(car: &Vehicle, steers: &[f64]) -> Result<Vec<GainPoint>, Error> {
    let lin = Linear::of(car)?;
    let mut out = Vec::with_capacity(steers.len());
    let mut start = None;
    for &d in steers {
        check_steer(d)?;
        if d == 0.0 {
            continue;
        }
        let p = StepSteer {
            car: *car,
            steer: d,
        };
        // Continue from the previous equilibrium on the same side only: a
        // sweep through zero starts afresh from the linear theory.
        // Newton from a saturated state towards a smaller steer can miss;
        // the linear theory's state is the second guess.
        let same_side = |s: &[f64; 2]| s[1] * d > 0.0;
        let guesses = [start.filter(same_side), lin.steady_state(d)];
        let Some(s) = guesses
            .iter()
            .flatten()
            .find_map(|g| cornering(&p, *g).ok())
        else {
            break;
        };
        start = Some([s.lateral_velocity, s.yaw_rate]);
        // gain = r*/δ:  d gain/dδ = (dr*/dδ − gain)/δ.
        let gain = s.yaw_rate / d;
        out.push(GainPoint {
            x: d,
            gain,
            d_gain: steer_derivative(s.d_yaw_rate.steer / d, -gain / d).0,
            linear_gain: lin.yaw_rate_gain,
            stable: s.stable,
        });
    }
    Ok(out)
}

/// The simulated yaw-rate gain `r(t_end)/δ` over `scales` of the rear
/// lateral force (the handling study's sweep), with `d gain / d rear_scale` from
/// the adjoint at every point.
///
/// ```
/// use adrift_vehicle::manoeuvre::{rear_scale_sweep, Settings};
/// use adrift_vehicle::single_track::Vehicle;
/// let pts = rear_scale_sweep(&Vehicle::sedan(), 1f64.to_radians(), 4.0, &[1.0, 1.2], &Settings::default())
///     .unwrap();
/// // A stiffer rear understeers more: a lower gain, falling ever more slowly.
/// assert!(pts[1].gain < pts[0].gain && pts[0].d_gain < pts[1].d_gain && pts[1].d_gain < 0.0);
/// ```
pub fn rear_scale_sweep(
    car: &Vehicle,
    steer: f64,
    t_end: f64,
    scales: &[f64],
    settings: &Settings,
) -> Result<Vec<GainPoint>, Error> {
    check_gain_steer(steer)?;
    let coarse = Settings {
        samples: 2,
        ..settings.clone()
    };
    scales
        .iter()
        .map(|&k| {
            let c = Vehicle {
                rear_scale: k,
                ..*car
            };
            let r = step_steer(&c, steer, t_end, &coarse)?;
            Ok(GainPoint {
                x: k,
                gain: r.gain(),
                d_gain: r.d_yaw_rate.car.rear_scale / steer,
                linear_gain: Linear::of(&c)?.yaw_rate_gain,
                stable: r.steady.as_ref().is_some_and(|s| s.stable),
            })
        })
        .collect()
}
