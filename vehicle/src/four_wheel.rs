//! Manoeuvres of the double-track car: a step of the steering wheel held
//! from `t = 0`, with the final yaw rate's, sideslip's and roll's gradients
//! with respect to every four-wheel parameter (one simulation and three
//! adjoints), and the wheel loads along the run.

use crate::double_track::{self, DoubleTrack};
use crate::error::{Error, num};
use crate::manoeuvre::{STABLE_STEP, Settings, Solver};
use adrift::ode::{Method, Options, Problem, Seed, Switch};
use adrift::{Tangent, differentiable, rhs};

/// The car with its steering wheel held at `steer_sw` (rad).
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct HeldSteer {
    pub car: DoubleTrack,
    pub steer_sw: f64,
}

#[differentiable]
pub fn held(_t: f64, x: [f64; 4], p: &HeldSteer) -> [f64; 4] {
    double_track::rhs(x, p.steer_sw, &p.car)
}
rhs!(pub HeldModel = held; 4, HeldSteer);

/// A double-track step steer and its gradients.
#[derive(Clone, Debug)]
pub struct StepResponse {
    pub params: HeldSteer,
    /// The sample times and the states `[v, r, φ, φ̇]` there.
    pub times: Vec<f64>,
    pub states: Vec<[f64; 4]>,
    /// The wheel loads `[fl, fr, rl, rr]` (N) at each sample.
    pub wheel_loads: Vec<[f64; 4]>,
    pub final_state: [f64; 4],
    /// The gradients of the final yaw rate, lateral velocity and roll
    /// angle with respect to the car's parameters and the steer.
    pub d_yaw_rate: HeldSteer,
    pub d_lateral_velocity: HeldSteer,
    pub d_roll: HeldSteer,
    pub steps: usize,
    /// The integrator that ran (Dopri5 or KenCarp4; under
    /// [`Solver::Auto`], the one the core chose), and where a
    /// `Solver::Auto` run went on with the other one.
    pub method: Method,
    pub switches: Vec<Switch>,
}

/// The size of the response to a held steering-wheel angle `steer_sw`: the
/// largest entry of the linearisation's steady state `−A⁻¹ b δ` (or, for a
/// car without one, of the forcing `b δ` over one second).
fn response_scale(car: &DoubleTrack, steer_sw: f64) -> f64 {
    use crate::car::{FourWheel, Model};
    let j = crate::circular::jacobian::<FourWheel, 4>([0.0; 4], 0.0, car);
    let d = steer_sw / car.steer_ratio;
    let b = FourWheel::jvp([0.0; 4], 0.0, car, [0.0; 4], d, &DoubleTrack::zero());
    let forcing = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    crate::circular::solve(&j, b.map(|v| -v), false)
        .map(|x| x.iter().fold(0.0f64, |m, v| m.max(v.abs())))
        .filter(|s| *s > 0.0)
        .map_or(forcing, |s| s.min(forcing))
}

/// The largest `|λ|` of the linearisation at straight running (1/s): what
/// limits an explicit integrator's step.
fn fastest_rate(car: &DoubleTrack) -> f64 {
    let j = crate::circular::jacobian::<crate::circular::FourWheel, 4>([0.0; 4], 0.0, car);
    crate::circular::eigenvalues(&j)
        .map_or(f64::NAN, |e| e.iter().map(|e| e.norm()).fold(0.0, f64::max))
}

/// The integrator for a run of `t_end` s of the double-track `car`: the
/// settings' tolerances and the method their [`Solver`] names
/// ([`Method::Auto`] by default), as the single-track manoeuvres choose
/// ([`Settings::integrator_for`]). An explicit run that would need more
/// than `max_steps` steps of [`STABLE_STEP`]` / |λ|` of the fastest mode
/// at straight running is refused up front.
pub fn integrator(
    car: &DoubleTrack,
    settings: &Settings,
    t_end: f64,
) -> Result<(Method, Options), Error> {
    integrator_scaled(car, settings, t_end, None)
}

/// [`integrator`], with the absolute tolerance no looser than `rtol` times
/// the response's size `scale` (as the single-track manoeuvres do), so a
/// tiny steer is resolved as well as a large one; a response below what
/// `f64` resolves is refused.
fn integrator_scaled(
    car: &DoubleTrack,
    settings: &Settings,
    t_end: f64,
    scale: Option<f64>,
) -> Result<(Method, Options), Error> {
    let rate = fastest_rate(car);
    if !(rate.is_finite() && rate > 0.0) {
        return Err(Error::Argument(format!(
            "the car's forces are not finite going straight (its linearisation's fastest rate is {}): \
             check the tyre coefficients",
            num(rate)
        )));
    }
    let mut atol = settings.atol;
    if let Some(scale) = scale {
        if scale == 0.0 {
            return Err(Error::Argument(
                "the car does not respond to the steer at all (no cornering force going straight): \
                 check the tyre coefficients"
                    .into(),
            ));
        }
        if (settings.rtol * scale).is_nan()
            || settings.rtol * scale < crate::manoeuvre::MIN_RESOLVED
        {
            return Err(Error::Argument(format!(
                "the steer is too small to resolve: its response (about {}) is below {} at rtol {}; \
                 the response is linear there, so scale a larger steer's",
                num(scale),
                num(crate::manoeuvre::MIN_RESOLVED),
                num(settings.rtol)
            )));
        }
        atol = atol.min(settings.rtol * scale);
    }
    let mut opts = Options {
        rtol: settings.rtol,
        atol,
        max_steps: settings.max_steps,
        max_step: STABLE_STEP / rate,
        audit: settings.audit,
        ..Options::default()
    };
    let method = match settings.solver {
        Solver::Auto => Method::Auto,
        Solver::Explicit => Method::Dopri5,
        Solver::Stiff => Method::KenCarp4,
    };
    if method == Method::Dopri5 {
        crate::manoeuvre::check_step_budget(t_end, &opts)?;
    }
    // The steps are the core's to choose (its probe holds Dopri5 where the
    // derivatives are the solution's); the fastest mode only sized the
    // explicit budget.
    opts.max_step = f64::INFINITY;
    Ok((method, opts))
}

/// The double-track `car` after a step of `steer_sw` rad at the steering
/// wheel held for `t_end` s, from straight running.
///
/// ```
/// use adrift_vehicle::{double_track::DoubleTrack, four_wheel::step_steer};
/// use adrift_vehicle::{manoeuvre::Settings, single_track::Vehicle};
/// let car = DoubleTrack::with_roll(&Vehicle::sedan());
/// let s = step_steer(&car, 0.03, 3.0, &Settings::default()).unwrap();
/// let [_, r, phi, _] = s.final_state;
/// assert!(r > 0.0 && phi > 0.0); // turning left, leaning right
/// let [fl, fr, ..] = *s.wheel_loads.last().unwrap();
/// assert!(fr > fl); // the outside wheel carries more
/// assert!(s.d_roll.car.roll_stiffness_f < 0.0); // stiffer: less roll
/// ```
pub fn step_steer(
    car: &DoubleTrack,
    steer_sw: f64,
    t_end: f64,
    settings: &Settings,
) -> Result<StepResponse, Error> {
    car.validate()?;
    crate::manoeuvre::check_steer(steer_sw / car.steer_ratio)?;
    if steer_sw == 0.0 {
        return Err(Error::Argument(
            "a step steer needs a non-zero steer (the response to 0 is 0)".into(),
        ));
    }
    crate::manoeuvre::check_time(t_end)?;
    settings.validate()?;
    let (method, opts) =
        integrator_scaled(car, settings, t_end, Some(response_scale(car, steer_sw)))?;
    let p = HeldSteer {
        car: *car,
        steer_sw,
    };
    let n = settings.samples;
    let times: Vec<f64> = (0..n)
        .map(|k| (k as f64 / (n - 1) as f64) * t_end)
        .collect();
    let sol = Problem::new(&HeldModel, (0.0, t_end), [0.0; 4], p)
        .method(method)
        .options(&opts)
        .outputs(&times)
        .solve()
        .map_err(Error::solver("double-track step steer"))?;
    let adjoint = |w: [f64; 4]| {
        sol.adjoint(Seed::final_state(w))
            .map(|g| g.p)
            .map_err(Error::solver("double-track step-steer adjoint"))
    };
    let (d_lateral_velocity, d_yaw_rate, d_roll) = (
        adjoint([1.0, 0.0, 0.0, 0.0])?,
        adjoint([0.0, 1.0, 0.0, 0.0])?,
        adjoint([0.0, 0.0, 1.0, 0.0])?,
    );
    let wheel_loads: Vec<[f64; 4]> = (sol.outputs.iter())
        .map(|x| double_track::wheel_loads(x[1], x[2], x[3], car))
        .collect();
    let mut all: Vec<f64> = sol.final_state.to_vec();
    for g in [&d_lateral_velocity, &d_yaw_rate, &d_roll] {
        all.extend(adrift::flatten(g));
    }
    crate::manoeuvre::check_finite("a double-track step steer", &all)?;
    Ok(StepResponse {
        params: p,
        times,
        states: sol.outputs.clone(),
        wheel_loads,
        final_state: sol.final_state,
        d_yaw_rate,
        d_lateral_velocity,
        d_roll,
        steps: sol.steps(),
        method: sol.method,
        switches: sol.switches.clone(),
    })
}
