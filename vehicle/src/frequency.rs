//! ISO 7401's continuous sinusoidal input on the single-track car: the
//! yaw-rate and lateral-acceleration gain and phase against the steer, at
//! each frequency, with their gradients with respect to every vehicle
//! parameter.
//!
//! Each frequency is one run: a sine steer of `amplitude` (road wheel) held
//! for `settle` periods — long enough for the transient to decay (25 time
//! constants of the linear theory's slowest mode, at least 3 s) — and then
//! `window` more, over which the response's first Fourier
//! coefficients are the integral costs
//! `a = (2/T) ∫ y cos ωτ dτ`, `b = (2/T) ∫ y sin ωτ dτ` (τ from the steer's
//! start; the window's start and the sine's end are breakpoints, so the
//! quadrature never straddles them). With `y = Y sin(ωτ + φ)`, the gain is
//! `√(a² + b²)/A` and the phase `φ = atan2(a, b)` (negative: a lag). Their
//! gradients come from one adjoint of each integral (`Run::adjoint_integral`).

use crate::error::Error;
use crate::manoeuvre::{Settings, StepSteer};
use crate::single_track::{self, Vehicle};
use adrift::ode::input::Sine;
use adrift::ode::{Problem, Seed};
use adrift::{Tangent, cost, differentiable, rhs};
use std::f64::consts::TAU;

/// The car under a sine steer, and where the Fourier window starts.
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct SineSteer {
    pub car: Vehicle,
    pub steer: Sine,
    /// The start of the Fourier window, s.
    pub window: f64,
}

#[differentiable]
pub fn sine_steer(t: f64, x: [f64; 2], p: &SineSteer) -> [f64; 2] {
    single_track::rhs(x, p.steer.at(t), &p.car)
}

#[differentiable]
pub fn sine_breaks(p: &SineSteer) -> [f64; 3] {
    let b = p.steer.breakpoints();
    [b[0], p.window, b[1]]
}
rhs!(pub SineSteerModel = sine_steer; 2, SineSteer; breakpoints = sine_breaks);

/// The Fourier window's weight: 1 inside, 0 before.
#[differentiable]
pub fn inside(t: f64, p: &SineSteer) -> f64 {
    if t >= p.window { 1.0 } else { 0.0 }
}

/// The lateral acceleration `v̇ + U r`.
#[differentiable]
pub fn lateral_accel(t: f64, x: [f64; 2], p: &SineSteer) -> f64 {
    let f = sine_steer(t, x, p);
    f[0] + p.car.speed * x[1]
}

/// The integrands of the Fourier coefficients (yaw rate and lateral
/// acceleration, against cos and sin of the steer's phase).
#[differentiable]
pub fn yaw_cos(t: f64, x: [f64; 2], p: &SineSteer) -> f64 {
    inside(t, p) * x[1] * (TAU * p.steer.frequency * (t - p.steer.t0)).cos()
}
#[differentiable]
pub fn yaw_sin(t: f64, x: [f64; 2], p: &SineSteer) -> f64 {
    inside(t, p) * x[1] * (TAU * p.steer.frequency * (t - p.steer.t0)).sin()
}
#[differentiable]
pub fn ay_cos(t: f64, x: [f64; 2], p: &SineSteer) -> f64 {
    inside(t, p) * lateral_accel(t, x, p) * (TAU * p.steer.frequency * (t - p.steer.t0)).cos()
}
#[differentiable]
pub fn ay_sin(t: f64, x: [f64; 2], p: &SineSteer) -> f64 {
    inside(t, p) * lateral_accel(t, x, p) * (TAU * p.steer.frequency * (t - p.steer.t0)).sin()
}
cost!(YawCos = yaw_cos; 2, SineSteer);
cost!(YawSin = yaw_sin; 2, SineSteer);
cost!(AyCos = ay_cos; 2, SineSteer);
cost!(AySin = ay_sin; 2, SineSteer);

/// Gain and phase of one response at one frequency, with their gradients
/// with respect to the vehicle's parameters (those of the test itself —
/// amplitude, frequency, window — are not reported).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Response {
    /// `Y/A`: 1/s for the yaw rate, (m/s²)/rad for the lateral acceleration.
    pub gain: f64,
    /// rad; negative: the response lags the steer.
    pub phase: f64,
    pub d_gain: Vehicle,
    pub d_phase: Vehicle,
}

/// One frequency's yaw-rate and lateral-acceleration responses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrequencyPoint {
    /// Hz.
    pub frequency: f64,
    pub yaw_rate: Response,
    pub lateral_accel: Response,
    pub steps: usize,
}

/// The periods the window spans.
pub const WINDOW_PERIODS: f64 = 2.0;

/// How far the state may move over the window's whole periods, against
/// its size, for the response to count as the steady sine it is read as
/// (a settled linear car moves by e^−25 of it, 1e-11).
pub const PERIODIC: f64 = 1e-3;

/// Refuses a run whose state at the window's end is not its state at the
/// window's start, whole periods earlier: the car did not settle into a
/// steady sine (it spins, or its tyres saturate into a response of another
/// period), and Fourier coefficients of it are not a gain and a phase. A
/// sedan with half its rear grip under a 0.5 rad sine gave a "yaw-rate gain"
/// of 388 1/s with no word.
fn check_periodic(
    sol: &adrift::ode::Solution<2>,
    window: f64,
    amplitude: f64,
    frequency: f64,
) -> Result<(), Error> {
    // The window's start is a breakpoint: a step ends on it.
    let at = (sol.t.iter().zip(&sol.x))
        .min_by(|a, b| (a.0 - window).abs().total_cmp(&(b.0 - window).abs()));
    let Some((_, start)) = at else {
        return Ok(());
    };
    let end = sol.final_state;
    let size = (start.iter().chain(&end)).fold(0.0_f64, |m, v| m.max(v.abs()));
    let moved = (start.iter().zip(&end)).fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
    if moved <= PERIODIC * size {
        return Ok(());
    }
    Err(Error::Argument(format!(
        "the response to a {} rad sine at {} Hz is not periodic: over the window's {} periods the \
         state moved by {} of its size (the car spins, or its tyres saturate into a response of \
         another period), so it has no gain and phase there; lower the amplitude",
        crate::error::num(amplitude),
        crate::error::num(frequency),
        WINDOW_PERIODS,
        crate::error::num(moved / size)
    )))
}

/// The yaw-rate and lateral-acceleration frequency response of `car` to a
/// road-wheel sine of `amplitude` rad at `frequency` Hz (ISO 7401, §14).
///
/// ```
/// use adrift_vehicle::frequency::frequency_point;
/// use adrift_vehicle::manoeuvre::Settings;
/// use adrift_vehicle::single_track::Vehicle;
/// let s = Settings { rtol: 1e-8, atol: 1e-10, ..Settings::default() };
/// let p = frequency_point(&Vehicle::sedan(), 0.1f64.to_radians(), 1.0, &s).unwrap();
/// assert!(p.yaw_rate.phase < 0.0); // the yaw rate lags the steer at 1 Hz
/// assert!(p.yaw_rate.d_phase.yaw_inertia < 0.0); // a larger inertia lags more
/// ```
pub fn frequency_point(
    car: &Vehicle,
    amplitude: f64,
    frequency: f64,
    settings: &Settings,
) -> Result<FrequencyPoint, Error> {
    car.validate()?;
    if !(frequency > 0.0 && frequency <= 20.0) {
        return Err(Error::Argument(format!(
            "the frequency must be in (0, 20] Hz (got {})",
            crate::error::num(frequency)
        )));
    }
    if !(amplitude.is_finite() && amplitude > 0.0 && amplitude < 0.5) {
        return Err(Error::Argument(format!(
            "the sine's amplitude must be positive and below 0.5 rad (got {})",
            crate::error::num(amplitude)
        )));
    }
    // Settle until the transient has decayed (e^−25 of its size at the
    // linear theory's slowest decay rate, at least 3 s and 2 periods), then
    // the window: a lightly damped car would otherwise leave its transient
    // in the Fourier coefficients.
    let lin = crate::linear::Linear::of(car)?;
    let decay = lin
        .eigenvalues
        .iter()
        .map(|e| -e.0)
        .fold(f64::INFINITY, f64::min);
    if decay.is_nan() || decay <= 0.0 {
        return Err(Error::Argument(
            "the car is not stable going straight (a linear mode grows): it has no frequency response".into(),
        ));
    }
    let settle_time = (25.0 / decay).max(3.0);
    if settle_time > 600.0 {
        return Err(Error::Argument(format!(
            "the car's slowest mode decays at {} 1/s: its transient would take {} s to settle",
            crate::error::num(decay),
            crate::error::num(settle_time)
        )));
    }
    let settle = (settle_time * frequency).ceil().max(2.0);
    let cycles = settle + WINDOW_PERIODS;
    let steer =
        Sine::new(0.0, amplitude, frequency, cycles).map_err(|e| Error::Argument(e.to_string()))?;
    let t_end = cycles / frequency;
    let p = SineSteer {
        car: *car,
        steer,
        window: settle / frequency,
    };
    let (method, opts) = settings.integrator_for(
        &StepSteer {
            car: *car,
            steer: amplitude,
        },
        t_end,
    )?;
    let opts = adrift::ode::Options {
        max_step: opts.max_step.min(0.05 / frequency),
        ..opts
    };
    let sol = Problem::new(&SineSteerModel, (0.0, t_end), [0.0; 2], p)
        .method(method)
        .options(&opts)
        .solve()
        .map_err(Error::solver("sine steer"))?;
    check_periodic(&sol, p.window, amplitude, frequency)?;
    let scale = 2.0 * frequency / WINDOW_PERIODS;
    // The car's entries, which the response keeps: the sine's and the
    // window's are dropped and need no audit (on a car whose grip runs
    // out, one of them moved 0.8 of its size, a cancellation to near 0,
    // between the run at rtol 1e-10 and the audit's).
    let car_entries: Vec<usize> = (0..Vehicle::DIM).collect();
    let seed = Seed::final_state([0.0; 2]).wanted(&car_entries);
    let coefficient = |c: &dyn Fn() -> Result<(f64, SineSteer), adrift::Error>| {
        c().map(|(q, g)| (q * scale, g.car))
            .map_err(Error::solver("frequency-response adjoint"))
    };
    let response = |(a, da): (f64, Vehicle), (b, db): (f64, Vehicle)| {
        let r2 = a * a + b * b;
        let r = r2.sqrt();
        let mut d_gain = da;
        d_gain.scale(a * scale / (r * amplitude));
        let mut t = db;
        t.scale(b * scale / (r * amplitude));
        d_gain.accumulate(&t);
        let mut d_phase = da;
        d_phase.scale(b * scale / r2);
        let mut t = db;
        t.scale(-a * scale / r2);
        d_phase.accumulate(&t);
        Response {
            gain: r / amplitude,
            phase: a.atan2(b),
            d_gain,
            d_phase,
        }
    };
    let yaw = response(
        coefficient(&|| sol.adjoint_integral(&YawCos, seed).map(|(q, g)| (q, g.p)))?,
        coefficient(&|| sol.adjoint_integral(&YawSin, seed).map(|(q, g)| (q, g.p)))?,
    );
    let ay = response(
        coefficient(&|| sol.adjoint_integral(&AyCos, seed).map(|(q, g)| (q, g.p)))?,
        coefficient(&|| sol.adjoint_integral(&AySin, seed).map(|(q, g)| (q, g.p)))?,
    );
    let all: Vec<f64> = [yaw.gain, yaw.phase, ay.gain, ay.phase]
        .into_iter()
        .chain(
            [yaw.d_gain, yaw.d_phase, ay.d_gain, ay.d_phase]
                .iter()
                .flat_map(adrift::flatten),
        )
        .collect();
    crate::manoeuvre::check_finite("a frequency response", &all)?;
    Ok(FrequencyPoint {
        frequency,
        yaw_rate: yaw,
        lateral_accel: ay,
        steps: sol.steps(),
    })
}
