//! Parameter identification from a measured manoeuvre: the single-track car
//! driven by the measured steer (a piecewise-linear input whose knots are
//! the integrator's breakpoints), fitted to the measured channels by
//! [`adrift::fit`] with exact Jacobians.
//!
//! The measurement is a CSV: a `time` column (s, increasing), a `steer`
//! column (road-wheel angle, rad) and one or more channels among
//! `yaw_rate` (rad/s), `lateral_accel` (m/s²), `lateral_velocity` (m/s) and
//! `sideslip` (rad). The car starts going straight at the first sample, at
//! its file's speed.

use crate::error::Error;
use crate::single_track::{self, Vehicle};
use adrift::differentiable;
use adrift::fit::{Channel, Fitted, Free, Jacobian, Problem, fit};
use adrift::ode::{self, Method, Options, Rhs, RhsJvp, RhsVjp};

/// A measured steer trace, linear between its samples.
#[derive(Clone, Debug, PartialEq)]
pub struct Trace {
    pub times: Vec<f64>,
    pub steer: Vec<f64>,
}

impl Trace {
    /// The steer at `t` and its slope (a knot belongs to the segment it
    /// starts, as the integrator's breakpoints do).
    pub fn at(&self, t: f64) -> (f64, f64) {
        let n = self.times.len();
        let k = self.times.partition_point(|&s| s <= t).clamp(1, n - 1) - 1;
        let (t0, t1) = (self.times[k], self.times[k + 1]);
        let slope = (self.steer[k + 1] - self.steer[k]) / (t1 - t0);
        (self.steer[k] + slope * (t - t0), slope)
    }
}

/// The single-track car under a measured steer (its own right-hand side:
/// the trace is data, not a parameter), counting its calls (each
/// evaluation, and each direction of a JVP or pullback) against an
/// optional budget: once it is spent every call returns NaN, so every run
/// fails at its first step and a fit that has spent it ends at once.
#[derive(Clone, Debug)]
pub struct MeasuredSteer {
    pub trace: Trace,
    calls: std::sync::Arc<std::sync::atomic::AtomicU64>,
    budget: u64,
}

impl MeasuredSteer {
    /// The car under `trace`, unbounded.
    pub fn new(trace: Trace) -> Self {
        Self::with_budget(trace, u64::MAX)
    }

    /// The car under `trace`, its calls bounded by `budget` (shared by the
    /// clones, which count together).
    pub fn with_budget(trace: Trace, budget: u64) -> Self {
        MeasuredSteer {
            trace,
            calls: Default::default(),
            budget,
        }
    }

    /// The calls made so far (of this model and its clones).
    pub fn calls(&self) -> u64 {
        self.calls.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// Whether the budget is spent.
    pub fn spent(&self) -> bool {
        self.calls() >= self.budget
    }

    /// Counts a call: `false` once the budget is spent.
    fn call(&self) -> bool {
        self.calls
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed)
            .saturating_add(1)
            <= self.budget
    }
}

impl Rhs<2> for MeasuredSteer {
    type P = Vehicle;
    fn eval(&self, t: f64, x: &[f64; 2], p: &Vehicle) -> [f64; 2] {
        if !self.call() {
            return [f64::NAN; 2];
        }
        single_track::rhs(*x, self.trace.at(t).0, p)
    }
    fn breakpoints(&self, _p: &Vehicle) -> Vec<f64> {
        let n = self.trace.times.len();
        self.trace.times[1..n - 1].to_vec()
    }
    fn state_jvp(&self, t: f64, x: &[f64; 2], p: &Vehicle, dx: &[f64; 2]) -> Option<[f64; 2]> {
        if !self.call() {
            return Some([f64::NAN; 2]);
        }
        let d = self.trace.at(t).0;
        Some(single_track::rhs_jvp(*x, d, p, *dx, 0.0, &Vehicle::zero()).1)
    }
}

impl RhsJvp<2> for MeasuredSteer {
    fn jvp_t(
        &self,
        t: f64,
        x: &[f64; 2],
        p: &Vehicle,
        dt: f64,
        dx: &[f64; 2],
        dp: &Vehicle,
    ) -> ([f64; 2], [f64; 2]) {
        if !self.call() {
            return ([f64::NAN; 2], [f64::NAN; 2]);
        }
        let (d, slope) = self.trace.at(t);
        single_track::rhs_jvp(*x, d, p, *dx, slope * dt, dp)
    }
}

impl RhsVjp<2> for MeasuredSteer {
    fn pullback(
        &self,
        t: f64,
        x: &[f64; 2],
        p: &Vehicle,
    ) -> (
        [f64; 2],
        impl FnOnce([f64; 2]) -> (f64, [f64; 2], Vehicle) + use<>,
    ) {
        let (d, slope) = self.trace.at(t);
        let (x, p) = (*x, *p);
        let f = if self.call() {
            single_track::rhs(x, d, &p)
        } else {
            [f64::NAN; 2]
        };
        (f, move |bar: [f64; 2]| {
            let (_, (bx, bd, bp)) = single_track::rhs_vjp(x, d, &p, bar);
            (bd * slope, bx, bp)
        })
    }
}

/// The lateral acceleration `v̇ + U r` at a state and steer.
#[differentiable]
pub fn lateral_accel(x: [f64; 2], steer: f64, p: &Vehicle) -> f64 {
    let f = single_track::rhs(x, steer, p);
    f[0] + p.speed * x[1]
}

/// The sideslip angle `atan(v/U)`.
#[differentiable]
pub fn sideslip(x: [f64; 2], p: &Vehicle) -> f64 {
    (x[0] / p.speed).atan()
}

/// The model's output named `name` (one of [`CHANNELS`]) at `(t, x, p)`
/// with its gradient `(∂y/∂x, ∂y/∂p)`, the steer read from `trace`.
fn channel(name: &str, trace: Trace) -> BoxedOutput {
    match name {
        "yaw_rate" => Box::new(|_t, x, _p| (x[1], [0.0, 1.0], Vehicle::zero())),
        "lateral_velocity" => Box::new(|_t, x, _p| (x[0], [1.0, 0.0], Vehicle::zero())),
        "sideslip" => Box::new(|_t, x, p| {
            let (y, (gx, gp)) = sideslip_vjp(*x, p, 1.0);
            (y, gx, gp)
        }),
        _ => Box::new(move |t, x, p| {
            let (y, (gx, _, gp)) = lateral_accel_vjp(*x, trace.at(t).0, p, 1.0);
            (y, gx, gp)
        }),
    }
}

/// The integrator a fit and its prediction use: the manoeuvres' own choice
/// (the settings' method, `Method::Auto` by default) and tolerances, sized
/// to the measurement's largest steer.
fn integrator(
    car: &Vehicle,
    m: &Measurement,
    settings: &crate::manoeuvre::Settings,
) -> Result<(Method, Options), Error> {
    let times = &m.trace.times;
    let steer = m.trace.steer.iter().fold(0.0f64, |a, s| a.max(s.abs()));
    settings.integrator_for(
        &crate::manoeuvre::StepSteer {
            car: *car,
            steer: if steer > 0.0 { steer } else { 1e-3 },
        },
        times[times.len() - 1] - times[0],
    )
}

/// The channels a measurement may hold.
pub const CHANNELS: [&str; 4] = ["yaw_rate", "lateral_accel", "lateral_velocity", "sideslip"];

/// A measured manoeuvre read from CSV.
#[derive(Clone, Debug, PartialEq)]
pub struct Measurement {
    pub trace: Trace,
    /// `(name, values)` per channel, in the file's order.
    pub channels: Vec<(String, Vec<f64>)>,
}

/// The most rows a measurement may have. Every sample is a breakpoint of
/// the steer, so each evaluation of a fit takes at least a step per row, in
/// each of the fitted parameters' directions: a fit of every parameter to
/// 20 000 rows takes about 4 s (of [`MAX_FIT_CALLS`]); at 100 000 rows a
/// fit took 56 s.
pub const MAX_ROWS: usize = 20_000;

/// The model calls a fit may make (each evaluation of the car's right-hand
/// side, and each direction of its JVP): about 7 s on a 2-core machine
/// ([`SECONDS_PER_CALL`]). A fit whose typical cost passes it is refused
/// before it starts ([`Error::OverBudget`]); one that spends it (its trials
/// reached cars that take a great many steps: 13 unbounded parameters ran
/// 347 s on 10 000 rows) is stopped, and says so.
pub const MAX_FIT_CALLS: u64 = 40_000_000;

/// What a model call costs, measured (s, 2-core machine, release build):
/// 170–200 ns, the fit's own work included.
pub const SECONDS_PER_CALL: f64 = 1.8e-7;

/// The model calls of a typical fit of `params` parameters to `rows`
/// samples: a dozen evaluations, each a forward-sensitivity run of at
/// least a step per sample, of 5.5 calls per step in each of the primal,
/// the probe and the parameters' directions (measured: 15.4 M calls for
/// 1 parameter and 36.4 M for 3 on 100 000 rows, 10 and 12 evaluations).
pub fn typical_fit_calls(rows: usize, params: usize) -> u64 {
    (12.0 * 5.5 * (params as f64 + 2.0) * rows.saturating_sub(1) as f64) as u64
}

impl Measurement {
    /// Reads the CSV `text` (`origin` names it in messages): a header, then
    /// one row of numbers per sample.
    ///
    /// ```
    /// use adrift_vehicle::identify::Measurement;
    /// let m = Measurement::parse("time,steer,yaw_rate\n0,0,0\n0.1,0.01,0.02\n0.2,0.02,0.05\n", "m.csv").unwrap();
    /// assert_eq!(m.channels[0].0, "yaw_rate");
    /// assert!(Measurement::parse("time,steer\n0,0\n1,0\n", "m.csv").is_err()); // no channel
    /// ```
    pub fn parse(text: &str, origin: &str) -> Result<Self, Error> {
        let bad = |line: usize, reason: String| Error::Parse {
            origin: format!("{origin}:{line}"),
            reason,
        };
        // A byte-order mark (as spreadsheets write UTF-8 CSV) is not part
        // of the first column's name; the TOML reader skips it too.
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let Some((_, header)) = lines.next() else {
            return Err(bad(
                1,
                "empty file: expected a header `time,steer,<channels>`".into(),
            ));
        };
        let names: Vec<String> = header.split(',').map(|s| s.trim().to_string()).collect();
        for (i, n) in names.iter().enumerate() {
            if names[..i].contains(n) {
                return Err(bad(1, format!("column `{n}` is given twice")));
            }
            if n != "time" && n != "steer" && !CHANNELS.contains(&n.as_str()) {
                return Err(bad(
                    1,
                    format!(
                        "unknown column `{n}`: the columns are time, steer and channels among {}",
                        CHANNELS.join(", ")
                    ),
                ));
            }
        }
        let col = |name: &str| names.iter().position(|n| n == name);
        let (Some(it), Some(is)) = (col("time"), col("steer")) else {
            return Err(bad(
                1,
                "the header needs a `time` and a `steer` column".into(),
            ));
        };
        let channel_cols: Vec<usize> = (0..names.len()).filter(|&i| i != it && i != is).collect();
        if channel_cols.is_empty() {
            return Err(bad(
                1,
                format!("no measured channel: add one of {}", CHANNELS.join(", ")),
            ));
        }
        let mut rows: Vec<Vec<f64>> = Vec::new();
        for (k, line) in lines {
            if rows.len() == MAX_ROWS {
                return Err(bad(
                    k + 1,
                    format!(
                        "more than {MAX_ROWS} rows: a fit takes a solver step per row in each \
                         fitted parameter's direction at every evaluation (100 000 rows took \
                         56 s); keep every k-th row"
                    ),
                ));
            }
            let cells: Vec<&str> = line.split(',').collect();
            if cells.len() != names.len() {
                return Err(bad(
                    k + 1,
                    format!("{} values for {} columns", cells.len(), names.len()),
                ));
            }
            let mut row = Vec::with_capacity(cells.len());
            for (c, cell) in cells.iter().enumerate() {
                let v: f64 = cell.trim().parse().map_err(|_| {
                    bad(
                        k + 1,
                        format!("`{}` in column `{}` is not a number", cell.trim(), names[c]),
                    )
                })?;
                if !v.is_finite() {
                    return Err(bad(
                        k + 1,
                        format!("column `{}` is not finite ({v})", names[c]),
                    ));
                }
                row.push(v);
            }
            if let Some(last) = rows.last()
                && row[it] <= last[it]
            {
                return Err(bad(
                    k + 1,
                    format!(
                        "time {} does not follow {}: times must increase",
                        row[it], last[it]
                    ),
                ));
            }
            rows.push(row);
        }
        if rows.len() < 3 {
            return Err(bad(
                1,
                format!("{} rows: a fit needs at least 3 samples", rows.len()),
            ));
        }
        let column = |i: usize| rows.iter().map(|r| r[i]).collect::<Vec<f64>>();
        Ok(Measurement {
            trace: Trace {
                times: column(it),
                steer: column(is),
            },
            channels: channel_cols
                .iter()
                .map(|&c| (names[c].clone(), column(c)))
                .collect(),
        })
    }
}

/// A channel's output with its gradient, owned.
type BoxedOutput = Box<dyn Fn(f64, &[f64; 2], &Vehicle) -> (f64, [f64; 2], Vehicle)>;

/// A parameter to fit and its optional bounds, by [`adrift::names`]' name
/// (`rear_tyre.b`, `yaw_inertia`).
pub type Parameter = Free;

/// Fits `free` parameters of `car` to `m`, each channel weighted by
/// `weights` (by name; default `1/RMS` of its data, so channels of
/// different units count alike).
///
/// ```
/// use adrift_vehicle::identify::{identify, Measurement, Parameter};
/// use adrift_vehicle::manoeuvre::Settings;
/// use adrift_vehicle::single_track::Vehicle;
/// // A measurement of the sedan itself: fitting recovers its own rear stiffness.
/// let car = Vehicle::sedan();
/// let m = adrift_vehicle::identify::synthetic(&car, 0.03, 3.0, 60).unwrap();
/// let mut start = car;
/// start.rear_tyre.b = 10.0;
/// let free = [Parameter { name: "rear_tyre.b".into(), bounds: Some((2.0, 30.0)) }];
/// let f = identify(&start, &m, &free, &[], &Settings::default()).unwrap();
/// assert!((f.values[0] - 12.0).abs() < 1e-6);
/// ```
///
/// Its model calls are bounded by [`MAX_FIT_CALLS`] ([`identify_within`]).
pub fn identify(
    car: &Vehicle,
    m: &Measurement,
    free: &[Parameter],
    weights: &[(String, f64)],
    settings: &crate::manoeuvre::Settings,
) -> Result<Fitted<Vehicle>, Error> {
    identify_within(car, m, free, weights, settings, MAX_FIT_CALLS)
}

/// [`identify`] within a budget of `budget` model calls: a fit whose
/// typical cost ([`typical_fit_calls`]) passes it is refused before any
/// run, and one that spends it is stopped; both with
/// [`Error::OverBudget`].
pub fn identify_within(
    car: &Vehicle,
    m: &Measurement,
    free: &[Parameter],
    weights: &[(String, f64)],
    settings: &crate::manoeuvre::Settings,
    budget: u64,
) -> Result<Fitted<Vehicle>, Error> {
    car.validate()?;
    settings.validate()?;
    for (name, _) in weights {
        if !m.channels.iter().any(|(c, _)| c == name) {
            return Err(Error::Argument(format!(
                "a weight for `{name}`, which the measurement does not have"
            )));
        }
    }
    for p in free {
        if let Some((lo, hi)) = p.bounds
            && lo.is_finite()
            && hi.is_finite()
            && !(hi - lo).is_finite()
        {
            return Err(Error::BoundsOverflow {
                name: p.name.clone(),
                lo,
                hi,
            });
        }
        // Both ends must be cars, as `optimise` holds them: bounds of
        // 1e-300..1e300 on a tyre's B let the search step to a car whose
        // run fails, reported as "cannot be run at the start".
        if let Some((lo, hi)) = p.bounds {
            for end in [lo, hi] {
                let mut c = *car;
                if adrift::set(&mut c, &p.name, end).is_ok()
                    && let Err(e) = c.validate()
                {
                    return Err(Error::Argument(format!(
                        "the bounds [{}, {}] of `{}` leave the physical range: {e}",
                        crate::error::num(lo),
                        crate::error::num(hi),
                        p.name
                    )));
                }
            }
        }
    }
    // Going straight the whole run, the car's outputs are 0 whatever its
    // parameters: nothing to fit (the fit would return the start with
    // infinite errors, as if it had found something).
    if m.trace.steer.iter().all(|&s| s == 0.0) {
        return Err(Error::NoInformation {
            params: free
                .iter()
                .map(|p| format!("`{}`", p.name))
                .collect::<Vec<_>>()
                .join(", "),
            why: "the steer is 0 throughout, so the car goes straight and its outputs are 0 \
                  whatever the parameters (the model cannot produce other data)"
                .into(),
        });
    }
    for (name, data) in &m.channels {
        let sum: f64 = data.iter().map(|v| v * v).sum();
        if !sum.is_finite() {
            let (k, v) = (data.iter().enumerate())
                .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
                .map_or((0, f64::NAN), |(k, v)| (k, *v));
            return Err(Error::DataOverflow {
                channel: name.clone(),
                value: v,
                sample: k + 1,
            });
        }
    }
    let rows = m.trace.times.len();
    let typical = typical_fit_calls(rows, free.len());
    if typical > budget {
        // The rows that would fit, at this many parameters.
        let most = (budget as f64 / typical as f64 * rows as f64).floor();
        return Err(Error::OverBudget {
            what: "the fit",
            calls: typical,
            budget,
            spent: false,
            why: format!(
                "a dozen evaluations of {} parameters over {rows} samples, each a step per \
                 sample in {} directions; thin the data to at most {} rows or fit fewer \
                 parameters",
                free.len(),
                free.len() + 2,
                most
            ),
        });
    }
    let model = MeasuredSteer::with_budget(m.trace.clone(), budget);
    let outputs: Vec<BoxedOutput> = (m.channels.iter())
        .map(|(name, _)| channel(name, m.trace.clone()))
        .collect();
    let channels = (m.channels.iter().zip(&outputs))
        .map(|((name, data), output)| {
            let rms = (data.iter().map(|v| v * v).sum::<f64>() / data.len() as f64).sqrt();
            let weight = weights
                .iter()
                .find(|(n, _)| n == name)
                .map_or(if rms > 0.0 { 1.0 / rms } else { 1.0 }, |w| w.1);
            Channel {
                name: name.clone(),
                output: output.as_ref(),
                data: data.clone(),
                weight,
            }
        })
        .collect();
    let times = &m.trace.times;
    let span = (times[0], times[times.len() - 1]);
    let (method, options) = integrator(car, m, settings)?;
    let problem = Problem {
        model: &model,
        span,
        x0: [0.0; 2],
        events: vec![],
        marks: vec![],
        times: times.clone(),
        channels,
        free: free.to_vec(),
        method,
        options,
        jacobian: Jacobian::Forward,
    };
    let fitted = fit(&problem, car);
    if model.spent() {
        let why = match &fitted {
            Err(e) => format!(": {}", crate::error::clip_to(&e.to_string(), 120)),
            Ok(_) => String::new(),
        };
        return Err(Error::OverBudget {
            what: "the fit",
            calls: model.calls(),
            budget,
            spent: true,
            why: format!(
                "its trials reached cars that take a great many solver steps, or it needs more \
                 evaluations than a fit of these data should; bound the parameters (--bounds), \
                 fit fewer, or start nearer{why}"
            ),
        });
    }
    let fitted = fitted.map_err(|e| Error::Argument(format!("the fit: {e}")))?;
    fitted.params.validate().map_err(|e| {
        Error::Argument(format!(
            "the fitted car is outside the physical ranges: {e}"
        ))
    })?;
    Ok(fitted)
}

/// A synthetic measurement of `car`: a steer ramped to `steer` rad over
/// 0.5 s and held to `t_end`, sampled at `n` times, its yaw rate and
/// lateral acceleration as the model computes them (for tests and
/// examples).
pub fn synthetic(car: &Vehicle, steer: f64, t_end: f64, n: usize) -> Result<Measurement, Error> {
    let times: Vec<f64> = (0..n).map(|i| t_end * i as f64 / (n - 1) as f64).collect();
    let steers: Vec<f64> = times.iter().map(|&t| steer * (t / 0.5).min(1.0)).collect();
    let mut trace = Trace {
        times: times.clone(),
        steer: steers,
    };
    // The ramp's corner as a knot of its own.
    if let Some(k) = times.iter().position(|&t| t >= 0.5)
        && times[k] != 0.5
    {
        trace.times.insert(k, 0.5);
        trace.steer.insert(k, steer);
    }
    let model = MeasuredSteer::new(trace.clone());
    let opts = Options {
        rtol: 1e-12,
        atol: 1e-14,
        ..Options::default()
    };
    let sol = ode::Problem::new(&model, (0.0, t_end), [0.0; 2], *car)
        .method(Method::Dopri5)
        .options(&opts)
        .outputs(&trace.times)
        .solve()
        .map_err(Error::solver("a synthetic measurement"))?;
    let yaw: Vec<f64> = sol.outputs.iter().map(|x| x[1]).collect();
    let ay: Vec<f64> = (sol.outputs.iter().zip(&trace.times))
        .map(|(x, &t)| lateral_accel(*x, trace.at(t).0, car))
        .collect();
    Ok(Measurement {
        trace,
        channels: vec![("yaw_rate".into(), yaw), ("lateral_accel".into(), ay)],
    })
}

/// The fitted car's outputs at the measurement's times (for plots and
/// residuals).
pub fn predicted(
    car: &Vehicle,
    m: &Measurement,
    settings: &crate::manoeuvre::Settings,
) -> Result<Vec<Vec<f64>>, Error> {
    let model = MeasuredSteer::new(m.trace.clone());
    let times = &m.trace.times;
    let (method, opts) = integrator(car, m, settings)?;
    let sol = ode::Problem::new(&model, (times[0], times[times.len() - 1]), [0.0; 2], *car)
        .method(method)
        .options(&opts)
        .outputs(times)
        .solve()
        .map_err(Error::solver("the fitted car"))?;
    // The same outputs the fit compares (one definition of each channel).
    Ok((m.channels.iter())
        .map(|(name, _)| {
            let y = channel(name, m.trace.clone());
            (sol.outputs.iter().zip(times))
                .map(|(x, &t)| y(t, x, car).0)
                .collect()
        })
        .collect())
}

#[cfg(test)]
mod tests {
    //! The hand-written right-hand side under a measured steer (its time
    //! derivative is the trace's slope) and the channels' gradients:
    //! central differences and the dot-product identity between forward
    //! and reverse mode.
    use super::*;
    use adrift::Tangent;

    fn trace() -> Trace {
        Trace {
            times: vec![0.0, 0.3, 0.7, 1.5],
            steer: vec![0.0, 0.02, -0.01, 0.015],
        }
    }

    fn car() -> Vehicle {
        Vehicle::sedan()
    }

    #[test]
    fn measured_steer_derivatives_are_exact() {
        let m = MeasuredSteer::new(trace());
        let p = car();
        let x = [0.3, 0.1];
        let dp = Vehicle::read_flat(
            &(0..Vehicle::DIM)
                .map(|i| 0.1 + 0.05 * i as f64)
                .collect::<Vec<_>>(),
        );
        let (dt, dx) = (0.7, [0.4, -0.9]);
        let w = [1.3, -0.6];
        for t in [0.1, 0.5, 1.0, 1.4] {
            let (f, jv) = m.jvp_t(t, &x, &p, dt, &dx, &dp);
            assert_eq!(f, m.eval(t, &x, &p));
            // Central differences along (dt, dx, dp), inside one segment.
            let h = 1e-6;
            let at = |e: f64| {
                let mut q = p;
                let mut d = dp;
                d.scale(e);
                q.accumulate(&d);
                m.eval(t + e * dt, &[x[0] + e * dx[0], x[1] + e * dx[1]], &q)
            };
            let (a, b) = (at(h), at(-h));
            for i in 0..2 {
                let fd = (a[i] - b[i]) / (2.0 * h);
                assert!(
                    (fd - jv[i]).abs() <= 1e-6 * (1.0 + jv[i].abs()),
                    "{t}: {fd} vs {}",
                    jv[i]
                );
            }
            // ⟨J·v, w⟩ = ⟨v, Jᵀ·w⟩.
            let (fy, pb) = m.pullback(t, &x, &p);
            assert_eq!(fy, f);
            let (bt, bx, bp) = pb(w);
            let lhs = jv[0] * w[0] + jv[1] * w[1];
            let rhs = bt * dt + bx[0] * dx[0] + bx[1] * dx[1] + bp.dot(&dp);
            assert!(
                (lhs - rhs).abs() <= 1e-12 * lhs.abs().max(1.0),
                "{t}: {lhs} vs {rhs}"
            );
        }
    }

    #[test]
    fn channel_gradients_match_central_differences() {
        let p = Vehicle {
            speed: 20.0,
            ..car()
        };
        let x = [-0.4, 0.2];
        for name in CHANNELS {
            let y = channel(name, trace());
            let (v, gx, gp) = y(0.5, &x, &p);
            let h = 1e-6;
            for i in 0..2 {
                let mut a = x;
                let mut b = x;
                a[i] += h;
                b[i] -= h;
                let fd = (y(0.5, &a, &p).0 - y(0.5, &b, &p).0) / (2.0 * h);
                assert!(
                    (fd - gx[i]).abs() <= 1e-6 * (1.0 + gx[i].abs()),
                    "{name} x{i}: {fd} vs {}",
                    gx[i]
                );
            }
            let flat = adrift::flatten(&p);
            let g = adrift::flatten(&gp);
            for j in 0..flat.len() {
                let e = 1e-6 * flat[j].abs().max(1e-3);
                let at = |s: f64| {
                    let mut q = flat.clone();
                    q[j] += s;
                    y(0.5, &x, &Vehicle::read_flat(&q)).0
                };
                let fd = (at(e) - at(-e)) / (2.0 * e);
                assert!(
                    (fd - g[j]).abs() <= 1e-6 * (1.0 + g[j].abs()),
                    "{name} p{j}: {fd} vs {}",
                    g[j]
                );
            }
            assert!(v.is_finite());
        }
    }
}
