//! FMVSS 126 / UN R140 sine with dwell on the single-track car ([`series`])
//! and the double-track car with roll ([`series_four`]), with the gradient
//! of every criterion's margin with respect to every vehicle parameter.
//!
//! - The amplitude `A`: the steering-wheel angle that holds 0.3 g on the
//!   steady circle at 80 km/h (the slowly increasing steer's quasi-steady
//!   reading, here the exact steady state, [`crate::circular`]).
//! - The series: 1.5 A, 2 A, … (steps of 0.5 A) up to max(6.5 A, 270°),
//!   each capped at 300°; a 0.7 Hz sine with a 500 ms dwell at its second
//!   peak, steering-wheel angle = road-wheel angle × `steer_ratio`.
//! - Per run: the yaw-rate ratios at 1.0 s and 1.75 s after completion of
//!   steer (COS) against the peak yaw rate after the reversal (limits 35 %
//!   and 20 %), and the lateral displacement 1.07 s after the start of
//!   steer (at least 1.83 m for a GVWR up to 3 500 kg, 1.52 m above, in
//!   the runs from 5 A up; the model's mass stands in for the GVWR, which
//!   is at least the mass: a car up to 3 500 kg whose GVWR is above is held
//!   to the stricter 1.83 m). Margins are limit − ratio and displacement −
//!   limit (positive: passes).
//! - The peak and the times after COS are events of the run (the peak: the
//!   yaw acceleration crossing zero), the displacement a dense output; each
//!   margin's gradient is one `Run::adjoint` with the events' cotangents.
//!
//! The displacement integrates `ẏ = U sin ψ + v cos ψ`, `ψ̇ = r` beside the
//! car's states (`[v, r]`, or `[v, r, φ, φ̇]`); one routine measures either
//! car's run.

use crate::GRAVITY;
use crate::circular::at_lateral_accel;
use crate::double_track::{self, DoubleTrack};
use crate::error::{Error, num};
use crate::manoeuvre::Settings;
use crate::single_track::{self, Vehicle};
use adrift::ode::input::SineWithDwell;
use adrift::ode::{Direction, Event, Method, Problem, Seed};
use adrift::{Tangent, differentiable, event, rhs};

/// The car under a (road-wheel) sine with dwell.
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct Dwell {
    pub car: Vehicle,
    pub steer: SineWithDwell,
}

/// `[v̇, ṙ, ψ̇, ẏ]`.
#[differentiable]
pub fn dwell(t: f64, x: [f64; 4], p: &Dwell) -> [f64; 4] {
    let f = single_track::rhs([x[0], x[1]], p.steer.at(t), &p.car);
    [
        f[0],
        f[1],
        x[1],
        p.car.speed * x[2].sin() + x[0] * x[2].cos(),
    ]
}

#[differentiable]
pub fn dwell_breaks(p: &Dwell) -> [f64; 4] {
    p.steer.breakpoints()
}
rhs!(pub DwellModel = dwell; 4, Dwell; breakpoints = dwell_breaks);

/// The yaw acceleration: its rising zeros are the yaw rate's minima.
#[differentiable]
pub fn yaw_acceleration(t: f64, x: [f64; 4], p: &Dwell) -> f64 {
    let f = dwell(t, x, p);
    f[1]
}
event!(pub YawMinimum = yaw_acceleration; 4, Dwell);

/// One second after completion of steer.
#[differentiable]
pub fn after_cos_1(t: f64, _x: [f64; 4], p: &Dwell) -> f64 {
    let b = p.steer.breakpoints();
    t - b[3] - 1.0
}
event!(pub AfterCos1 = after_cos_1; 4, Dwell);

/// 1.75 s after completion of steer.
#[differentiable]
pub fn after_cos_175(t: f64, _x: [f64; 4], p: &Dwell) -> f64 {
    let b = p.steer.breakpoints();
    t - b[3] - 1.75
}
event!(pub AfterCos175 = after_cos_175; 4, Dwell);

/// The test's limits.
pub const RATIO_1S: f64 = 0.35;
pub const RATIO_175S: f64 = 0.20;
pub const DISPLACEMENT: f64 = 1.83;
/// The displacement limit above a GVWR of 3 500 kg.
pub const DISPLACEMENT_HEAVY: f64 = 1.52;

/// The displacement limit for a car of this mass (standing in for the GVWR).
///
/// ```
/// use adrift_vehicle::sine_dwell::displacement_limit;
/// assert_eq!((displacement_limit(1500.0), displacement_limit(4000.0)), (1.83, 1.52));
/// ```
pub fn displacement_limit(mass: f64) -> f64 {
    if mass > 3500.0 {
        DISPLACEMENT_HEAVY
    } else {
        DISPLACEMENT
    }
}

/// The test speed, m/s (80 km/h).
pub const SPEED: f64 = 80.0 / 3.6;

/// One run of the series (gradients in `C`: the single-track [`Vehicle`]
/// or the four-wheel `DoubleTrack`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Run<C = Vehicle> {
    /// Steering-wheel amplitude, rad.
    pub amplitude: f64,
    pub peak_yaw_rate: f64,
    pub ratio_1s: f64,
    pub ratio_175s: f64,
    /// Lateral displacement 1.07 s after the start of steer, m.
    pub displacement: f64,
    /// `0.35 − ratio_1s`, `0.20 − ratio_175s`, `displacement − displacement_limit(mass)` and
    /// their gradients with respect to the vehicle's parameters.
    pub margins: [f64; 3],
    pub d_margins: [C; 3],
    /// The margins' derivatives in the run's own steer amplitude (rad, at
    /// the road wheel for the single-track car, at the steering wheel for
    /// the double-track one), at fixed car parameters: what the series
    /// chains through `A(p)` ([`series`]).
    pub d_amplitude: [f64; 3],
    /// Which criteria apply: the displacement only from 5 A up (set by
    /// [`series`]; a lone [`run`] applies all three).
    pub applies: [bool; 3],
}

impl<C> Run<C> {
    /// Every applicable margin is at least 0.
    pub fn passes(&self) -> bool {
        (self.margins.iter().zip(&self.applies)).all(|(&m, &a)| !a || m >= 0.0)
    }
}

/// The series' runs, and `A`.
#[derive(Clone, Debug, PartialEq)]
pub struct Series<C = Vehicle> {
    /// The steering-wheel angle giving 0.3 g on the steady circle, rad.
    pub amplitude_03g: f64,
    pub runs: Vec<Run<C>>,
}

impl<C: Copy> Series<C> {
    /// The smallest margin of the series: `(run, criterion, margin,
    /// gradient)` — what most improves the worst margin is its gradient's
    /// largest entry.
    pub fn worst(&self) -> Option<(usize, usize, f64, C)> {
        let mut worst: Option<(usize, usize, f64, C)> = None;
        for (i, r) in self.runs.iter().enumerate() {
            for c in (0..3).filter(|&c| r.applies[c]) {
                if worst.is_none_or(|w| r.margins[c] < w.2) {
                    worst = Some((i, c, r.margins[c], r.d_margins[c]));
                }
            }
        }
        worst
    }
}

/// One run at steering-wheel amplitude `amplitude` (rad), the car at 80 km/h.
pub fn run(
    car: &Vehicle,
    amplitude: f64,
    steer_ratio: f64,
    settings: &Settings,
) -> Result<Run, Error> {
    run_within(car, amplitude, steer_ratio, settings, &mut Budget::new(1))
}

/// [`run`] as a run of a series spending `budget`.
fn run_within(
    car: &Vehicle,
    amplitude: f64,
    steer_ratio: f64,
    settings: &Settings,
    budget: &mut Budget,
) -> Result<Run, Error> {
    let car = Vehicle {
        speed: SPEED,
        ..*car
    };
    car.validate()?;
    settings.validate()?;
    if !(amplitude.is_finite() && amplitude > 0.0 && steer_ratio.is_finite() && steer_ratio > 0.0) {
        return Err(Error::Argument(format!(
            "a sine-with-dwell run needs a positive amplitude and steering ratio (got {} rad, {}): \
             the test steers left first",
            num(amplitude),
            num(steer_ratio)
        )));
    }
    let steer = SineWithDwell::fmvss126(amplitude / steer_ratio)
        .map_err(|e| Error::Argument(e.to_string()))?;
    let p = Dwell { car, steer };
    let cos = steer.breakpoints()[3];
    // The manoeuvres' own integrator choice and limits (the settings'
    // method, `Method::Auto` by default, and tolerances).
    let (method, opts) = settings.integrator_for(
        &crate::manoeuvre::StepSteer {
            car,
            steer: steer.amplitude,
        },
        cos + 3.0,
    )?;
    let events = [
        Event::new(&YawMinimum, Direction::Rising),
        Event::new(&AfterCos1, Direction::Rising),
        Event::terminal(&AfterCos175, Direction::Rising),
    ];
    measure(
        &DwellModel,
        &p,
        &events,
        Limits {
            method,
            opts,
            cost: StepCost::SINGLE_TRACK,
            fix: "its yaw mode is too fast or too lightly damped to follow: raise the yaw \
                  inertia, lower the axles' cornering stiffness (the tyres' B·C·D), or loosen \
                  --rtol",
        },
        budget,
        &steer,
        [1, 3],
        car.mass,
        amplitude,
        |g: &Dwell| (g.car, g.steer.amplitude),
    )
}

/// A run's integrator, what its steps cost, and what to change when the
/// run would cost more than its share of the series' budget.
struct Limits {
    method: Method,
    opts: adrift::ode::Options,
    cost: StepCost,
    fix: &'static str,
}

/// A run's simulation and its margins with their gradients, for any
/// model whose state holds the yaw rate and the lateral displacement at
/// `at = [r, y]`, with events `[yaw minimum, COS + 1 s, COS + 1.75 s
/// (terminal)]`; `car_of` takes the car's part of a parameter gradient.
///
/// The run's steps are held to its share of `budget` (counted at the
/// limits' cost a step, an Auto run's KenCarp4 steps at their own), and
/// what it and its audit spent is taken from it; a run stopped there is
/// refused by count ([`Error::TooManySteps`]).
#[allow(clippy::too_many_arguments)]
fn measure<M: adrift::ode::RhsVjp<N>, const N: usize, C: Tangent>(
    model: &M,
    p: &M::P,
    events: &[Event<'_, N, M::P>; 3],
    limits: Limits,
    budget: &mut Budget,
    steer: &SineWithDwell,
    [ir, iy]: [usize; 2],
    mass: f64,
    amplitude: f64,
    car_of: impl Fn(&M::P) -> (C, f64),
) -> Result<Run<C>, Error> {
    let Limits {
        method,
        mut opts,
        cost,
        fix,
    } = limits;
    let per_step = match method {
        Method::KenCarp4 => cost.kencarp4,
        _ => cost.dopri5,
    };
    let share = budget.share();
    let runs = budget.runs;
    let cap = ((share / per_step) as usize).max(1);
    let capped = cap < opts.max_steps;
    opts.max_steps = opts.max_steps.min(cap);
    if method == Method::Auto {
        opts.stiff_step_weight = (cost.kencarp4 / cost.dopri5).max(1.0);
    }
    let cos = steer.breakpoints()[3];
    let t_end = cos + 3.0;
    let over = |e: Error| match e {
        Error::Solver {
            source:
                source @ (adrift::Error::MaxSteps { max_steps, t }
                | adrift::Error::AuditMaxSteps { max_steps, t }),
            ..
        } if capped && t > 0.0 => Error::TooManySteps {
            // The audit's run has twice the run's steps: its count is its own.
            what: if matches!(source, adrift::Error::AuditMaxSteps { .. }) {
                "the derivative audit's run (at a tenth of the tolerances) of a sine-with-dwell \
                 run of this car"
            } else {
                "a sine-with-dwell run of this car"
            },
            needed: max_steps as f64 * t_end / t,
            max_steps,
            why: format!(
                "{} reached t = {} of {} s within its share of the series' budget, {} s of the \
                 {} s left for its last {runs} runs (at {} µs a Dopri5 step with its adjoints, \
                 {} µs a KenCarp4 one); the series is held to {} s",
                match method {
                    Method::KenCarp4 => "KenCarp4",
                    Method::Auto => "the core's choice of solver",
                    _ => "Dopri5",
                },
                num(t),
                num(t_end),
                num(share),
                num(budget.left),
                num(cost.dopri5 * 1e6),
                num(cost.kencarp4 * 1e6),
                num(DWELL_BUDGET)
            ),
            fix: match method {
                // The car may be fine: the method asked for is the cost.
                Method::KenCarp4 => format!(
                    "KenCarp4's steps cost {}× Dopri5's here: --solver auto (the default) takes \
                     Dopri5's where their derivatives hold; otherwise {fix}",
                    num((cost.kencarp4 / cost.dopri5 * 10.0).round() / 10.0)
                ),
                _ => fix.to_string(),
            },
        },
        e => e,
    };
    let t_disp = steer.t0 + 1.07;
    let sol = Problem::new(model, (0.0, t_end), [0.0; N], *p)
        .method(method)
        .options(&opts)
        .outputs(&[t_disp])
        .events(events)
        .solve()
        .map_err(Error::solver("sine with dwell"))
        .map_err(over)?;
    // The peak after the reversal: the first yaw-rate minimum below zero
    // (the steer goes left first).
    let peak = (sol.events.iter())
        .position(|h| h.event == 0 && h.x[ir] < 0.0 && h.t < cos + 1.0)
        .ok_or_else(|| Error::Argument("no yaw-rate peak after the steer reversal".into()))?;
    let i1 = sol
        .events
        .iter()
        .position(|h| h.event == 1)
        .ok_or_else(|| Error::Argument("the run ended early".into()))?;
    let i2 = sol.events.len() - 1;
    let rp = sol.events[peak].x[ir];
    let (r1, r2) = (sol.events[i1].x[ir], sol.events[i2].x[ir]);
    let (q1, q2) = (r1 / rp, r2 / rp);
    let y = sol.outputs[0][iy];
    let n = sol.events.len();
    // The entries `car_of` keeps, which the audit holds: the steer's
    // timing is dropped, and its derivative (0: the metrics move with the
    // steer) is a cancellation the audit would refuse at 80× its floor.
    let dim = <M::P as Tangent>::DIM;
    let wanted: Vec<usize> = (0..dim)
        .filter(|&j| {
            let mut e = vec![0.0; dim];
            e[j] = 1.0;
            let (c, a) = car_of(&M::P::read_flat(&e));
            a != 0.0 || adrift::flatten(&c).iter().any(|&v| v != 0.0)
        })
        .collect();
    let gradient = |bar_events: Vec<(f64, [f64; N])>, bar_end: [f64; N], bar_out: [f64; N]| {
        sol.adjoint(
            Seed::final_state(bar_end)
                .outputs(&[bar_out])
                .events(&bar_events)
                .wanted(&wanted),
        )
        .map(|g| car_of(&g.p))
        .map_err(Error::solver("sine-with-dwell adjoint"))
        .map_err(over)
    };
    let ratio_margin = |i: usize, q: f64, terminal: bool| {
        // margin = limit − r_i / r_p.
        let mut bar = vec![(0.0, [0.0; N]); n];
        bar[peak].1[ir] = q / rp;
        let mut end = [0.0; N];
        if terminal {
            end[ir] = -1.0 / rp;
        } else {
            bar[i].1[ir] = -1.0 / rp;
        }
        gradient(bar, end, [0.0; N])
    };
    let (d1, a1) = ratio_margin(i1, q1, false)?;
    let (d2, a2) = ratio_margin(i2, q2, true)?;
    let mut out = [0.0; N];
    out[iy] = 1.0;
    let (d3, a3) = gradient(vec![(0.0, [0.0; N]); n], [0.0; N], out)?;
    let margins = [RATIO_1S - q1, RATIO_175S - q2, y - displacement_limit(mass)];
    let all: Vec<f64> = margins
        .into_iter()
        .chain([&d1, &d2, &d3].into_iter().flat_map(adrift::flatten))
        .chain([a1, a2, a3])
        .collect();
    crate::manoeuvre::check_finite("a sine-with-dwell margin or its gradient", &all)?;
    let audit = sol.audit_stats().map_or(0.0, |s| cost.of_stats(&s));
    budget.spend(cost.of_stats(&sol.stats) + audit);
    Ok(Run {
        amplitude,
        peak_yaw_rate: rp,
        ratio_1s: q1,
        ratio_175s: q2,
        displacement: y,
        margins,
        d_margins: [d1, d2, d3],
        d_amplitude: [a1, a2, a3],
        applies: [true; 3],
    })
}

/// The whole series for `car` (its speed is set to 80 km/h).
///
/// Its margins' gradients are those of the procedure: `A` moves with the
/// car (its 0.3 g steer on the circle, with the circle's exact gradient),
/// and so does every run at a multiple of it; the final run at 270° or
/// 300° does not. The `speed` entries are 0 (the test sets the speed).
///
/// ```no_run
/// use adrift_vehicle::{manoeuvre::Settings, single_track::Vehicle, sine_dwell::series};
/// let s = series(&Vehicle::sedan(), 16.0, &Settings::default()).unwrap();
/// let (run, criterion, margin, gradient) = s.worst().unwrap();
/// println!("worst margin {margin} (run {run}, criterion {criterion}); d/d yaw_inertia {}", gradient.yaw_inertia);
/// ```
pub fn series(car: &Vehicle, steer_ratio: f64, settings: &Settings) -> Result<Series, Error> {
    check_ratio(steer_ratio)?;
    let fast = Vehicle {
        speed: SPEED,
        ..*car
    };
    let circle = at_lateral_accel(&fast, 0.3 * GRAVITY)?;
    let a = circle.steer * steer_ratio;
    // A run at k·A steers the road wheel by k·δ*(p).
    let mut per_k = circle.d_steer;
    per_k.speed = 0.0;
    series_of(
        a,
        steer_ratio,
        |amplitude, budget| run_within(car, amplitude, steer_ratio, settings, budget),
        &per_k,
        |g: &mut Vehicle| g.speed = 0.0,
    )
}

fn check_ratio(steer_ratio: f64) -> Result<(), Error> {
    if !(steer_ratio.is_finite() && (1.0..=50.0).contains(&steer_ratio)) {
        return Err(Error::Argument(format!(
            "the steering ratio must be in [1, 50] (got {})",
            num(steer_ratio)
        )));
    }
    Ok(())
}

/// The series from `A = a` (steering wheel, rad): 1.5 A, 2 A, … below the
/// final run, then the final run at max(6.5 A, 270°) — or 300° if 6.5 A
/// passes it (FMVSS 126 S7.9.4) — each run by `run`. A run at `k·A` has
/// its amplitude derivative chained through `A(p)`: `per_k` is the
/// gradient of its own amplitude per unit `k`.
/// The series' last amplitude and its number of runs for `A = a`.
fn series_plan(a: f64) -> (f64, f64) {
    let cap = 300f64.to_radians();
    let last = if 6.5 * a > cap {
        cap
    } else {
        (6.5 * a).max(270f64.to_radians())
    };
    (last, ((last / a - 1.5) / 0.5).ceil() + 1.0)
}

fn series_of<C: Tangent>(
    a: f64,
    steer_ratio: f64,
    mut run: impl FnMut(f64, &mut Budget) -> Result<Run<C>, Error>,
    per_k: &C,
    no_speed: impl Fn(&mut C),
) -> Result<Series<C>, Error> {
    // An oversteerer past its critical speed at 80 km/h holds 0.3 g with
    // the wheel turned the other way (or not at all): the test's runs,
    // multiples of A to the left, are not defined for it.
    if !(a.is_finite() && a > 0.0) {
        return Err(Error::Argument(format!(
            "the car holds 0.3 g to the left at 80 km/h with a steering-wheel angle of {} deg: \
             past its critical speed (an oversteering balance), it has no positive A for the \
             sine-with-dwell series",
            num(a.to_degrees())
        )));
    }
    let (last, needed) = series_plan(a);
    if !(1.0..=100.0).contains(&needed) {
        return Err(Error::Argument(format!(
            "the series would need {} runs (A = {} deg at ratio {}): at most 100 — a car that \
             needs so little steer for 0.3 g, or so large a steering ratio, is outside the test",
            num(needed),
            num(a.to_degrees()),
            num(steer_ratio)
        )));
    }
    let mut plan: Vec<(f64, Option<f64>)> = Vec::new();
    let mut k = 1.5;
    while k * a < last * (1.0 - 1e-12) {
        plan.push((k * a, Some(k)));
        k += 0.5;
    }
    let proportional = (last == 6.5 * a).then_some(6.5);
    plan.push((last, proportional));
    let mut runs = Vec::new();
    let mut budget = Budget::new(plan.len());
    for (amplitude, k) in plan {
        let mut r = run(amplitude, &mut budget)?;
        if let Some(k) = k {
            for c in 0..3 {
                add_scaled(&mut r.d_margins[c], r.d_amplitude[c] * k, per_k);
            }
        }
        for g in &mut r.d_margins {
            no_speed(g);
        }
        // The displacement criterion applies from 5 A up.
        r.applies[2] = amplitude >= 5.0 * a * (1.0 - 1e-12);
        runs.push(r);
    }
    Ok(Series {
        amplitude_03g: a,
        runs,
    })
}

/// `g += s·t`.
fn add_scaled<C: Tangent>(g: &mut C, s: f64, t: &C) {
    let mut t = *t;
    t.scale(s);
    g.accumulate(&t);
}
/// The double-track car under a steering-wheel sine with dwell.
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct DwellFour {
    pub car: DoubleTrack,
    /// The steering-wheel angle, rad.
    pub steer: SineWithDwell,
}

/// `[v̇, ṙ, φ̇, φ̈, ψ̇, ẏ]`.
#[differentiable]
pub fn dwell_four(t: f64, x: [f64; 6], p: &DwellFour) -> [f64; 6] {
    let f = double_track::rhs([x[0], x[1], x[2], x[3]], p.steer.at(t), &p.car);
    [
        f[0],
        f[1],
        f[2],
        f[3],
        x[1],
        p.car.speed * x[4].sin() + x[0] * x[4].cos(),
    ]
}

#[differentiable]
pub fn dwell_four_breaks(p: &DwellFour) -> [f64; 4] {
    p.steer.breakpoints()
}
rhs!(pub DwellFourModel = dwell_four; 6, DwellFour; breakpoints = dwell_four_breaks);

#[differentiable]
pub fn yaw_acceleration_four(t: f64, x: [f64; 6], p: &DwellFour) -> f64 {
    let f = dwell_four(t, x, p);
    f[1]
}
event!(pub YawMinimumFour = yaw_acceleration_four; 6, DwellFour);

#[differentiable]
pub fn after_cos_1_four(t: f64, _x: [f64; 6], p: &DwellFour) -> f64 {
    let b = p.steer.breakpoints();
    t - b[3] - 1.0
}
event!(pub AfterCos1Four = after_cos_1_four; 6, DwellFour);

#[differentiable]
pub fn after_cos_175_four(t: f64, _x: [f64; 6], p: &DwellFour) -> f64 {
    let b = p.steer.breakpoints();
    t - b[3] - 1.75
}
event!(pub AfterCos175Four = after_cos_175_four; 6, DwellFour);

/// One run of the double-track `car` at steering-wheel amplitude
/// `amplitude` (rad), at 80 km/h: roll and load transfer in the response,
/// gradients in every four-wheel parameter.
pub fn run_four(
    car: &DoubleTrack,
    amplitude: f64,
    settings: &Settings,
) -> Result<Run<DoubleTrack>, Error> {
    run_four_within(car, amplitude, settings, &mut Budget::new(1))
}

/// [`run_four`] as a run of a series spending `budget`.
fn run_four_within(
    car: &DoubleTrack,
    amplitude: f64,
    settings: &Settings,
    budget: &mut Budget,
) -> Result<Run<DoubleTrack>, Error> {
    let car = DoubleTrack {
        speed: SPEED,
        ..*car
    };
    car.validate()?;
    settings.validate()?;
    if !(amplitude.is_finite() && amplitude > 0.0) {
        return Err(Error::Argument(format!(
            "a sine-with-dwell run needs a positive amplitude (got {} rad): the test steers left first",
            num(amplitude)
        )));
    }
    let steer = SineWithDwell::fmvss126(amplitude).map_err(|e| Error::Argument(e.to_string()))?;
    let p = DwellFour { car, steer };
    let cos = steer.breakpoints()[3];
    let (method, opts) = crate::four_wheel::integrator(&car, settings, cos + 3.0)?;
    let events = [
        Event::new(&YawMinimumFour, Direction::Rising),
        Event::new(&AfterCos1Four, Direction::Rising),
        Event::terminal(&AfterCos175Four, Direction::Rising),
    ];
    measure(
        &DwellFourModel,
        &p,
        &events,
        Limits {
            method,
            opts,
            cost: StepCost::of(&car),
            fix: "its fast modes are too fast or too lightly damped to follow: raise the yaw \
                  or roll inertia or the roll damping, lower the roll stiffness, or loosen \
                  --rtol",
        },
        budget,
        &steer,
        [1, 5],
        car.mass,
        amplitude,
        |g: &DwellFour| (g.car, g.steer.amplitude),
    )
}
/// What a sine-with-dwell series may cost, s: its runs' solver steps are
/// held to this over the whole series, at [`StepCost`] a step.
pub const DWELL_BUDGET: f64 = 8.0;

/// What one solver step of a sine-with-dwell run costs, s, its three
/// adjoints included (measured over whole series on a 2-core machine).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepCost {
    pub dopri5: f64,
    pub kencarp4: f64,
}

impl StepCost {
    /// The single-track car: Dopri5 7 µs, KenCarp4 24 µs.
    pub const SINGLE_TRACK: StepCost = StepCost {
        dopri5: 7e-6,
        kencarp4: 24e-6,
    };

    /// The double-track car: Dopri5 47 µs and KenCarp4 104 µs with simple
    /// tyres, 118 µs and 472 µs with MF 6.1 ones.
    ///
    /// ```
    /// use adrift_vehicle::{double_track_file::civic_si, sine_dwell::StepCost};
    /// assert_eq!(StepCost::of(&civic_si()).dopri5, 47e-6);
    /// ```
    pub fn of(car: &DoubleTrack) -> StepCost {
        if car.front.mf || car.rear.mf {
            StepCost {
                dopri5: 118e-6,
                kencarp4: 472e-6,
            }
        } else {
            StepCost {
                dopri5: 47e-6,
                kencarp4: 104e-6,
            }
        }
    }

    /// What the counts `s` of a run cost, s: its Dopri5 steps (a
    /// discarded Auto attempt's among them) and its KenCarp4 ones.
    fn of_stats(&self, s: &adrift::ode::Stats) -> f64 {
        let steps = s.accepted + s.rejected;
        let explicit = steps.saturating_sub(s.implicit_steps) + s.discarded_steps;
        self.dopri5 * explicit as f64 + self.kencarp4 * s.implicit_steps as f64
    }
}

/// A series' budget as it is spent: what is left of [`DWELL_BUDGET`], s,
/// and the runs still to come.
#[derive(Clone, Copy, Debug)]
struct Budget {
    left: f64,
    runs: usize,
}

/// A run's worst work over its share: under `Method::Auto` a Dopri5
/// attempt that runs out hands the run to KenCarp4 for as much again, and
/// the derivative audit's run may take twice both. A run is given at most
/// `1/WORST` of what is left, so that no run, however it ends, spends more
/// than the series has.
const WORST: usize = 6;

impl Budget {
    fn new(runs: usize) -> Budget {
        Budget {
            left: DWELL_BUDGET,
            runs: runs.max(1),
        }
    }

    /// The next run's share, s.
    fn share(&self) -> f64 {
        self.left / self.runs.max(WORST) as f64
    }

    /// Spends what a run cost, its audit's run included.
    fn spend(&mut self, cost: f64) {
        self.left = (self.left - cost).max(0.0);
        self.runs = self.runs.saturating_sub(1).max(1);
    }
}

/// The whole series for the double-track `car` at its own steering ratio
/// (its speed set to 80 km/h; `A` from its steady circle at 0.3 g).
pub fn series_four(car: &DoubleTrack, settings: &Settings) -> Result<Series<DoubleTrack>, Error> {
    check_ratio(car.steer_ratio)?;
    let fast = DoubleTrack {
        speed: SPEED,
        ..*car
    };
    let at = crate::circular::circle::<crate::circular::FourWheel, 4>(&fast, 0.3 * GRAVITY, None)?;
    let a = at.steer * car.steer_ratio;
    // A run at k·A steers the wheel by k·δ*(p)·ratio.
    let mut per_k = at.d_steer;
    per_k.scale(car.steer_ratio);
    per_k.steer_ratio += at.steer;
    per_k.speed = 0.0;
    series_of(
        a,
        car.steer_ratio,
        |amplitude, budget| run_four_within(car, amplitude, settings, budget),
        &per_k,
        |g: &mut DoubleTrack| g.speed = 0.0,
    )
}
