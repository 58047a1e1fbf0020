//! `handling`: the yaw-plane handling study and its manoeuvres.
//!
//! With no arguments it runs the whole study on the built-in sedan, prints
//! the report and writes the plots and the step-steer CSV into
//! `handling-report/`. Subcommands run one manoeuvre or exercise, each
//! with `--json`. Bad input exits with code 2 and a one-line message.

/// `println!` whose failure is an error: a closed pipe (`handling | head`)
/// ends the process quietly, any other failure (a full disk) is reported
/// and exits 2, so output is never silently lost.
macro_rules! say {
    ($($t:tt)*) => {
        emit(format_args!("{}\n", format_args!($($t)*)))?
    };
}

/// `print!` with the same checks as [`say!`].
macro_rules! say_raw {
    ($($t:tt)*) => {
        emit(format_args!($($t)*))?
    };
}

/// Writes to standard output, checked (see [`say!`]).
fn emit(args: std::fmt::Arguments) -> Result<(), Error> {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    out.write_fmt(args).map_err(stdout_error)
}

/// A failed write to standard output as an error; a closed pipe ends the
/// process quietly instead (the reader has all it asked for).
fn stdout_error(e: std::io::Error) -> Error {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        std::process::exit(0);
    }
    Error::Io {
        path: "standard output".into(),
        reason: e.to_string(),
    }
}

use adrift::ode::{Audit, MAX_STEPS_LIMIT};
use adrift_vehicle::design::{critical_speed, linear_limit, sensitivity_map, target_gain};
use adrift_vehicle::error::num;
use adrift_vehicle::manoeuvre::{
    Settings, Solver, metrics, rear_scale_sweep, speed_sweep, steer_sweep, step_steer,
};
use adrift_vehicle::single_track::Vehicle;
use adrift_vehicle::study::Study;
use adrift_vehicle::{Error, json, plots};
use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;
use std::process::ExitCode;

/// The yaw-plane handling study of a single-track vehicle with Pacejka
/// tyres, differentiated by adrift.
#[derive(Parser, Debug)]
#[command(name = "handling", version, args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    study: StudyArgs,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// The whole study (the default): report, plots and CSV.
    Study(StudyArgs),
    /// A step steer held from t = 0: final state, gradients, steady state.
    StepSteer(StepSteerArgs),
    /// The yaw-rate gain over speed, steer or rear scale.
    Sweep(SweepArgs),
    /// The sensitivity map of the yaw-rate gain, ranked by elasticity.
    Sensitivity(GainArgs),
    /// Optimise a design: minimise or maximise a metric over chosen
    /// parameters with bounds and constraints on other metrics (augmented
    /// Lagrangian around L-BFGS, exact gradients); or, with --target-gain,
    /// the rear scale that gives a target yaw-rate gain.
    Optimise(OptimiseArgs),
    /// The critical speed of an oversteering car and the divergence above it.
    CriticalSpeed(CriticalArgs),
    /// The steer at which the steady gain departs from the linear theory.
    Limit(LimitArgs),
    /// Print the built-in sedan as a vehicle file (a template for your own).
    Vehicle,
    /// One operating point of an MF 6.1 tyre (.tir file): forces, moment and derivatives.
    Tyre(TyreArgs),
    /// ISO 4138 steady-state circle (constant speed or --radius): steer, understeer and sideslip gradients, characteristic speed, with gradients.
    SteadyStateCircular(CircularArgs),
    /// ISO 7401 frequency response: gain and phase per frequency, resonance, peak ratio and 1 Hz phase lags, with gradients.
    FrequencyResponse(FrequencyArgs),
    /// FMVSS 126 sine with dwell: the series, its margins and the worst margin's gradient.
    SineWithDwell(DwellArgs),
    /// Fit the car's parameters to a measured manoeuvre (CSV), with standard errors and correlations.
    Fit(FitArgs),
}

#[derive(Args, Debug)]
struct FitArgs {
    #[command(flatten)]
    common: Common,
    /// The measurement: a CSV with `time` (s), `steer` (road wheel, rad) and
    /// channels among yaw_rate (rad/s), lateral_accel (m/s²),
    /// lateral_velocity (m/s), sideslip (rad); at most 20 000 rows (each is
    /// a solver step in every fitted parameter's direction per evaluation:
    /// keep every k-th row of a denser log). A fit stops after 4e7 model
    /// calls (about 7 s), and one that would typically take more is
    /// refused before it starts.
    #[arg(long, value_name = "CSV")]
    data: PathBuf,
    /// The parameters to fit, by name (comma-separated: rear_tyre.b,yaw_inertia).
    #[arg(long, value_name = "NAMES", value_delimiter = ',', required = true)]
    params: Vec<String>,
    /// Bounds, `name=lo:hi` (comma-separated); unbounded otherwise.
    #[arg(long, value_name = "BOUNDS", value_delimiter = ',')]
    bounds: Vec<String>,
    /// Channel weights, `channel=w` (comma-separated; w = 1/σ of its noise);
    /// default 1/RMS of the channel's data.
    #[arg(long, value_name = "WEIGHTS", value_delimiter = ',')]
    weights: Vec<String>,
    /// Write the fitted car as a vehicle file.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Also draw measured against fitted, per channel, into DIR.
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
}

#[derive(Args, Debug)]
struct CircularArgs {
    #[command(flatten)]
    common: Common,
    /// The lateral accelerations, m/s² (comma-separated; 1 to 200 values).
    #[arg(
        long,
        value_name = "AY",
        value_delimiter = ',',
        default_value = "1,2,3,4,5,6",
        allow_hyphen_values = true
    )]
    ay: Vec<f64>,
    /// ISO 4138's constant-radius method on a circle of this radius, m (the
    /// speed √(a_y R) at each a_y); the constant-speed method if omitted.
    #[arg(long, value_name = "M", allow_hyphen_values = true)]
    radius: Option<f64>,
    /// Also draw the steer and sideslip against a_y into DIR.
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
}

#[derive(Args, Debug)]
struct FrequencyArgs {
    #[command(flatten)]
    common: Common,
    /// The frequencies, Hz (comma-separated; 0 is the steady gain of the
    /// linearisation; sine runs need a frequency above 0).
    #[arg(
        long,
        value_name = "HZ",
        value_delimiter = ',',
        default_value = "0.2,0.5,1,1.5,2",
        allow_hyphen_values = true
    )]
    freqs: Vec<f64>,
    /// Measure each frequency with a sine run of the nonlinear model
    /// instead of the linearisation at straight running.
    #[arg(long)]
    time_domain: bool,
    /// The sine runs' road-wheel amplitude, degrees [default: 0.5] (with
    /// --time-domain only).
    #[arg(long = "amplitude-deg", value_name = "D", allow_hyphen_values = true)]
    amplitude: Option<f64>,
    /// Also draw the gain and phase curves into DIR.
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
}

impl FrequencyArgs {
    /// The sine runs' amplitude, degrees.
    fn amplitude_deg(&self) -> f64 {
        self.amplitude.unwrap_or(0.5)
    }
}

#[derive(Args, Debug)]
struct DwellArgs {
    #[command(flatten)]
    common: Common,
    /// Steering-wheel angle over road-wheel angle [default: the vehicle
    /// file's `steer_ratio` (version 2), else 16].
    #[arg(long, allow_hyphen_values = true)]
    steer_ratio: Option<f64>,
    /// Also draw the yaw-rate ratios against the amplitude into DIR.
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
}

#[derive(Args, Debug)]
struct TyreArgs {
    /// A Magic Formula 6.1 tyre property file (.tir, FITTYP = 61).
    #[arg(long, value_name = "FILE")]
    tir: PathBuf,
    /// The vertical load, N (inside the file's FZMIN–FZMAX).
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    fz: f64,
    /// Longitudinal slip κ (inside KPUMIN–KPUMAX).
    #[arg(long, value_name = "K", allow_hyphen_values = true)]
    kappa: f64,
    /// Slip angle, rad (inside ALPMIN–ALPMAX).
    #[arg(long, value_name = "RAD", allow_hyphen_values = true)]
    alpha: f64,
    /// Inclination (camber) angle, rad (inside CAMMIN–CAMMAX).
    #[arg(long, value_name = "RAD", allow_hyphen_values = true)]
    gamma: f64,
    /// Forward speed of the contact centre, m/s: at least the file's VXLOW,
    /// or MF 6.1's default of 1 m/s if it gives none (below it MF-Tyre's
    /// low-speed model applies, not reproduced here); a negative speed is
    /// refused.
    #[arg(
        long,
        value_name = "M_S",
        default_value_t = 16.7,
        allow_hyphen_values = true
    )]
    vx: f64,
    /// Inflation pressure, Pa; the file's INFLPRES if omitted, else NOMPRES.
    #[arg(long, value_name = "PA", allow_hyphen_values = true)]
    pressure: Option<f64>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// Also draw the file's Fy–α, Fx–κ and friction-ellipse curves into DIR.
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
}

#[derive(Args, Debug, Clone)]
struct Common {
    /// A vehicle file (TOML, a regular file of at most 64 KiB, every value
    /// in its physical range; `handling vehicle` prints one); the built-in
    /// sedan if omitted.
    #[arg(long, value_name = "FILE")]
    vehicle: Option<PathBuf>,
    /// Relative tolerance of the integrator, in [1e-14, 1e-4].
    #[arg(long, default_value = "1e-10", allow_hyphen_values = true)]
    rtol: f64,
    /// Absolute tolerance of the integrator, in [0, 0.01] (rad/s, m/s; 0:
    /// relative only); tightened to rtol times the response's size.
    #[arg(long, default_value = "1e-12", allow_hyphen_values = true)]
    atol: f64,
    /// The most integrator steps one simulation may take (1 to 100000000).
    #[arg(long, value_name = "N", default_value_t = 1_000_000, allow_hyphen_values = true,
          value_parser = clap::value_parser!(u64).range(1..=MAX_STEPS_LIMIT as u64))]
    max_steps: u64,
    /// The integrator: auto (the core's choice: Dopri5, or the stiff
    /// KenCarp4 where the car is stiff enough over the run that its longer
    /// steps pay, e.g. at a crawl), explicit (Dopri5) or stiff.
    #[arg(long, value_enum, default_value = "auto")]
    solver: SolverArg,
    /// Whether a gradient is checked against the same pass at a tenth of the
    /// tolerances: auto (where the run shows a risk: its tangents grow past
    /// 100× or the stiff solver stepped), always, off (the frozen steps'
    /// gradient as it is), or a number (always, accepting a gradient that
    /// moves by up to that much of its size).
    #[arg(long, value_name = "auto|always|off|TOL", default_value = "auto", value_parser = audit_arg,
          allow_hyphen_values = true)]
    audit: Audit,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// The audit's advice `Options::audit = Audit::Within(x)` as `--audit x`,
/// and without its advice on the library's forward passes (the commands
/// take their gradients as they need them).
fn audit_in_cli_terms(msg: &str) -> String {
    const WITHIN: &str = "Options::audit = Audit::Within(";
    let mut msg = msg.to_string();
    if let Some(at) = msg.find("Options::tangent_error_control") {
        let start = msg[..at].rfind("; ").map_or(0, |i| i + 2);
        let end = msg[at..].find(", ").map_or(msg.len(), |i| at + i + 2);
        msg.replace_range(start..end, "");
    }
    let msg = msg.as_str();
    match msg.find(WITHIN) {
        Some(i) => {
            let rest = &msg[i + WITHIN.len()..];
            let end = rest.find(')').unwrap_or(rest.len());
            let tail = rest.get(end + 1..).unwrap_or("");
            format!("{}`--audit {}`{}", &msg[..i], &rest[..end], tail)
        }
        None => msg.to_string(),
    }
}

/// `--audit`: a mode's name, or the move a gradient may make.
fn audit_arg(v: &str) -> Result<Audit, String> {
    match v {
        "auto" => Ok(Audit::Auto),
        "always" => Ok(Audit::Always),
        "off" => Ok(Audit::Off),
        _ => match v.parse::<f64>() {
            Ok(tol) if tol.is_finite() && tol >= 0.0 => Ok(Audit::Within(tol)),
            _ => Err(format!(
                "expected auto, always, off or a finite move of at least 0 (e.g. 1e-4), got \
                 `{v}` (`off` takes no audit)"
            )),
        },
    }
}

#[derive(ValueEnum, Debug, Clone, Copy)]
enum SolverArg {
    Auto,
    Explicit,
    Stiff,
}

#[derive(Args, Debug, Clone)]
struct StudyArgs {
    #[command(flatten)]
    common: Common,
    /// Where to write the plots and the CSV.
    #[arg(long, value_name = "DIR", default_value = "handling-report")]
    out: PathBuf,
}

#[derive(Args, Debug)]
struct StepSteerArgs {
    #[command(flatten)]
    common: Common,
    /// The steer angle, degrees.
    #[arg(long, value_name = "D", allow_hyphen_values = true)]
    steer_deg: f64,
    /// The end time, s.
    #[arg(long, value_name = "T", allow_hyphen_values = true)]
    t_end: f64,
}

#[derive(ValueEnum, Debug, Clone, Copy)]
enum Over {
    Speed,
    Steer,
    RearScale,
}

#[derive(Args, Debug)]
struct SweepArgs {
    /// What to sweep: speed (m/s, steady state), steer (degrees, steady
    /// state) or rear-scale (simulated gain at t-end).
    over: Over,
    #[command(flatten)]
    common: Common,
    /// The first value (default: 5 m/s, 0.5°, or rear scale 0.9).
    #[arg(long, allow_hyphen_values = true)]
    from: Option<f64>,
    /// The last value (default: 60 m/s, 10°, or rear scale 1.6).
    #[arg(long, allow_hyphen_values = true)]
    to: Option<f64>,
    /// Evenly spaced points from --from to --to (2 to 10000).
    #[arg(long, default_value_t = 12, allow_hyphen_values = true,
          value_parser = clap::value_parser!(u64).range(2..=MAX_POINTS as u64))]
    points: u64,
    /// The steer angle for speed and rear-scale sweeps, degrees.
    #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
    steer_deg: f64,
    /// The end time of the simulation, s.
    #[arg(long, default_value_t = 4.0, allow_hyphen_values = true)]
    t_end: f64,
}

#[derive(Args, Debug)]
struct GainArgs {
    #[command(flatten)]
    common: Common,
    /// The steer angle, degrees.
    #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
    steer_deg: f64,
    /// The end time of the simulation, s.
    #[arg(long, default_value_t = 4.0, allow_hyphen_values = true)]
    t_end: f64,
}

#[derive(Args, Debug)]
#[command(group(clap::ArgGroup::new("goal").required(true).args(["target_gain", "minimise", "maximise"])))]
struct OptimiseArgs {
    #[command(flatten)]
    gain: GainArgs,
    /// The target yaw-rate gain r(t_end)/δ, 1/s: a one-parameter search
    /// on rear_scale.
    #[arg(long, allow_hyphen_values = true, conflicts_with_all = ["params", "constraint"])]
    target_gain: Option<f64>,
    /// The metric to minimise (k_us, linear_gain, gain, response_time,
    /// peak_time, overshoot, circle_k_us, sideslip_gradient, resonance,
    /// peak_ratio, phase_lag_1hz, dwell_margin).
    #[arg(long, value_name = "METRIC")]
    minimise: Option<String>,
    /// The metric to maximise.
    #[arg(long, value_name = "METRIC")]
    maximise: Option<String>,
    /// The design parameters, by name (comma-separated: rear_scale,front_tyre.b).
    #[arg(long, value_name = "NAMES", value_delimiter = ',')]
    params: Vec<String>,
    /// Bounds, `name=lo:hi` (comma-separated); half to twice the start otherwise.
    #[arg(
        long,
        value_name = "BOUNDS",
        value_delimiter = ',',
        requires = "params"
    )]
    bounds: Vec<String>,
    /// A constraint, `metric>=value` or `metric<=value` (repeat the flag
    /// or separate by commas): `--constraint "k_us>=0.002,overshoot<=0.1"`.
    #[arg(
        long,
        value_name = "CONSTRAINT",
        value_delimiter = ',',
        requires = "params"
    )]
    constraint: Vec<String>,
    /// The lateral acceleration of the circle metrics, m/s².
    #[arg(long, default_value_t = 4.0, allow_hyphen_values = true)]
    ay: f64,
    /// The steering ratio of the dwell metric: the double-track file's, or
    /// 16.
    #[arg(long, allow_hyphen_values = true)]
    steer_ratio: Option<f64>,
    /// The first-order conditions' tolerance (scaled), in [1e-10, 1e-2].
    #[arg(long, default_value = "1e-6", allow_hyphen_values = true)]
    tolerance: f64,
    /// Write the optimised car as a vehicle file.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
}

#[derive(Args, Debug)]
struct CriticalArgs {
    #[command(flatten)]
    common: Common,
    /// A small steer keeps the response linear, degrees.
    #[arg(long, default_value_t = 0.02, allow_hyphen_values = true)]
    steer_deg: f64,
    /// Runs at (1 ∓ margin)·U_crit.
    #[arg(long, default_value_t = 0.1, allow_hyphen_values = true)]
    margin: f64,
    /// The end time of each run, s.
    #[arg(long, default_value_t = 10.0, allow_hyphen_values = true)]
    t_end: f64,
}

#[derive(Args, Debug)]
struct LimitArgs {
    #[command(flatten)]
    common: Common,
    /// The relative departure from the linear gain.
    #[arg(long, default_value_t = 0.05, allow_hyphen_values = true)]
    departure: f64,
}

impl Common {
    /// The single-track car: from a single-track file, or the yaw plane of
    /// a double-track (version 2) file such as `vehicle/presets/*.toml`.
    fn vehicle(&self) -> Result<(Vehicle, String), Error> {
        self.vehicle_and_ratio().map(|(car, name, _)| (car, name))
    }

    /// [`Common::vehicle`], with the steering ratio a double-track file gives.
    fn vehicle_and_ratio(&self) -> Result<(Vehicle, String, Option<f64>), Error> {
        let Some(path) = &self.vehicle else {
            return Ok((Vehicle::sedan(), "the built-in sedan".into(), None));
        };
        let name = path.display().to_string();
        let text = adrift_vehicle::file::read_bounded(
            path,
            adrift_vehicle::file::MAX_FILE_BYTES,
            "a vehicle file",
        )?;
        check_version(&text, &name)?;
        if !is_version_2(&text) {
            return Ok((Vehicle::from_toml(&text, &name)?, name, None));
        }
        let dir = path.parent().unwrap_or(std::path::Path::new("."));
        let car = double_track_file(&text, &name, dir)?;
        match car.yaw_plane() {
            Some(plane) => Ok((
                plane,
                format!("{name} (its yaw plane)"),
                Some(car.steer_ratio),
            )),
            None => Err(Error::Argument(format!(
                "{name}: a double-track car with an MF 6.1 tyre has no single-track yaw plane for \
                 this command"
            ))),
        }
    }

    /// The double-track car a version-2 file describes (`None` for the
    /// built-in sedan or a single-track file).
    fn double_track(
        &self,
    ) -> Result<Option<(adrift_vehicle::double_track::DoubleTrack, String)>, Error> {
        let Some(path) = &self.vehicle else {
            return Ok(None);
        };
        let name = path.display().to_string();
        let text = adrift_vehicle::file::read_bounded(
            path,
            adrift_vehicle::file::MAX_FILE_BYTES,
            "a vehicle file",
        )?;
        if !is_version_2(&text) {
            return Ok(None);
        }
        let dir = path.parent().unwrap_or(std::path::Path::new("."));
        let car = double_track_file(&text, &name, dir)?;
        Ok(Some((car, name)))
    }

    fn settings(&self) -> Settings {
        Settings {
            rtol: self.rtol,
            atol: self.atol,
            // Bounded by the parser to 10⁸, which fits every usize in use.
            max_steps: usize::try_from(self.max_steps).unwrap_or(MAX_STEPS_LIMIT),
            solver: match self.solver {
                SolverArg::Auto => Solver::Auto,
                SolverArg::Explicit => Solver::Explicit,
                SolverArg::Stiff => Solver::Stiff,
            },
            audit: self.audit,
            ..Settings::default()
        }
    }
}

/// A command's one set of outputs (`--plot DIR`, if given): staged by
/// `stage` and committed, whole or not at all ([`plots::Outputs`]).
fn staged(
    dir: &Option<PathBuf>,
    stage: impl FnOnce(&std::path::Path, &mut plots::Outputs) -> Result<Vec<PathBuf>, Error>,
) -> Result<Vec<PathBuf>, Error> {
    let Some(dir) = dir else {
        return Ok(Vec::new());
    };
    let mut outputs = plots::Outputs::default();
    stage(dir, &mut outputs)?;
    outputs.commit()
}

/// Stages `car` as a vehicle file at `path` (validated, as `Vehicle::save`).
fn stage_vehicle(
    car: &Vehicle,
    path: &std::path::Path,
    outputs: &mut plots::Outputs,
) -> Result<(), Error> {
    car.validate()?;
    outputs.file(path, car.to_toml().as_bytes())
}

/// A warning on one line of standard error (`handling: warning: …`); the
/// run goes on. If standard error cannot be written, the warning is lost,
/// not the run.
fn warn(msg: &str) {
    use std::io::Write as _;
    let _ = writeln!(std::io::stderr(), "handling: warning: {}", one_line(msg));
}

/// A version-2 vehicle file, its tyre files' warnings printed.
fn double_track_file(
    text: &str,
    name: &str,
    dir: &std::path::Path,
) -> Result<adrift_vehicle::double_track::DoubleTrack, Error> {
    let (car, warnings) =
        adrift_vehicle::double_track::DoubleTrack::from_toml_with_warnings(text, name, dir)?;
    for w in &warnings {
        warn(&w.to_string());
    }
    Ok(car)
}

fn print_json(v: &impl serde::Serialize) -> Result<(), Error> {
    let s = serde_json::to_string_pretty(v).map_err(|e| Error::Argument(e.to_string()))?;
    say!("{s}");
    Ok(())
}

/// A JSON array printed element by element as [`print_json`] prints it
/// whole: one element's tree in memory at a time (the steady circle's
/// 10 000 points, each some 50 KB of gradients on an MF 6.1 car, built a
/// 2.5 GB tree).
fn print_json_seq(items: impl Iterator<Item = serde_json::Value>) -> Result<(), Error> {
    use serde::Serializer as _;
    use std::io::Write as _;
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    let mut ser = serde_json::Serializer::pretty(&mut out);
    ser.collect_seq(items)
        .map_err(|e| stdout_error(std::io::Error::from(e)))?;
    writeln!(out).map_err(stdout_error)?;
    out.flush().map_err(stdout_error)
}

/// The most points of a sweep: each is a Newton solve or a simulation.
const MAX_POINTS: usize = 10_000;

/// The most `--ay` values of `steady-state-circular`: each is a steady
/// state with its second derivatives and a characteristic speed (a Newton
/// search of such states), up to 13 ms on an MF 6.1 four-wheel car (on a
/// tight circle, where each state is found by continuation from straight
/// running), so these take at most about 2.5 s; 10 000 took 21 s and 2.5 GB.
const MAX_CIRCLE_POINTS: usize = 200;

/// What the worst `--ay` value costs, s (measured, 2-core machine).
const CIRCLE_POINT_COST: f64 = 0.013;

fn check_circle_count(n: usize) -> Result<(), Error> {
    if n == 0 {
        return Err(Error::Argument(format!(
            "--ay takes 1 to {MAX_CIRCLE_POINTS} values"
        )));
    }
    if n > MAX_CIRCLE_POINTS {
        return Err(Error::TooLarge {
            what: "--ay".into(),
            count: n as u64,
            limit: MAX_CIRCLE_POINTS as u64,
            unit: "values",
            why: format!(
                "each is a steady state with second derivatives and a characteristic speed, up \
                 to {} ms on an MF 6.1 four-wheel car (these: up to {} s); split them over runs",
                num(CIRCLE_POINT_COST * 1e3),
                num(CIRCLE_POINT_COST * n as f64)
            ),
        });
    }
    Ok(())
}

fn linspace(from: f64, to: f64, n: u64) -> Result<Vec<f64>, Error> {
    let n = usize::try_from(n).unwrap_or(usize::MAX);
    if !(2..=MAX_POINTS).contains(&n) || !from.is_finite() || !to.is_finite() {
        return Err(Error::Argument(format!(
            "a sweep needs finite --from and --to and 2 to {MAX_POINTS} --points"
        )));
    }
    Ok((0..n)
        .map(|k| from + (to - from) * (k as f64 / (n - 1) as f64))
        .collect())
}

fn run(cli: Cli) -> Result<(), Error> {
    match cli.command {
        None => study(&cli.study),
        Some(Command::Study(a)) => study(&a),
        Some(Command::StepSteer(a)) => {
            if let Some((car, name)) = a.common.double_track()? {
                return step_steer_double_track(&a, &car, &name);
            }
            let (car, _) = a.common.vehicle()?;
            let s = a.common.settings();
            let r = step_steer(&car, a.steer_deg.to_radians(), a.t_end, &s)?;
            let (m, why) = match metrics(&r, &s) {
                Ok(m) => (Some(m), None),
                Err(e) => (None, Some(e)),
            };
            let out = json::StepSteerJson::new(&r, m.as_ref());
            if a.common.json {
                return print_json(&out);
            }
            say!(
                "step steer {}° over {} s: yaw rate {} deg/s, lateral velocity {} m/s, sideslip {} deg, lateral accel {} g",
                num(a.steer_deg),
                num(a.t_end),
                num(r.yaw_rate.to_degrees()),
                num(r.lateral_velocity),
                num(out.sideslip_deg),
                num(out.lateral_accel_g)
            );
            say!("  integrated by {}", method_name(r.method, &r.switches));
            if let Some(m) = &m {
                say_raw!("  response time to 90 % {} s", three(m.response_time));
                match &m.peak {
                    Some(p) => say!(
                        ", overshoot {} % at {} s",
                        three(100.0 * p.overshoot),
                        three(p.time)
                    ),
                    None => say!(", no overshoot"),
                }
            }
            if let Some(m) = m.as_ref().filter(|m| !m.unresolved.is_empty()) {
                say!(
                    "  below round-off at this steer, reported as 0: {}",
                    m.unresolved.join(", ")
                );
            }
            if let Some(e) = why {
                say!("  no response metrics: {e}");
            }
            match &out.steady {
                Some(st) => say!(
                    "  steady state: yaw rate {} deg/s, {}",
                    num(st.yaw_rate.to_degrees()),
                    if st.stable { "stable" } else { "UNSTABLE" }
                ),
                None => say!("  no steady state near the final state"),
            }
            say!("  d yaw_rate / d parameter (adjoint):");
            for (k, v) in &out.d_yaw_rate {
                say!("    {k:<14} {v:+.6e}");
            }
            Ok(())
        }
        Some(Command::Sweep(a)) => {
            let (car, _) = a.common.vehicle()?;
            let s = a.common.settings();
            let steer = a.steer_deg.to_radians();
            let (pts, unit) = match a.over {
                Over::Speed => {
                    let xs = linspace(a.from.unwrap_or(5.0), a.to.unwrap_or(60.0), a.points)?;
                    (speed_sweep(&car, steer, &xs)?, "speed (m/s)")
                }
                Over::Steer => {
                    let xs = linspace(a.from.unwrap_or(0.5), a.to.unwrap_or(10.0), a.points)?;
                    let rad: Vec<f64> = xs.iter().map(|d| d.to_radians()).collect();
                    (steer_sweep(&car, &rad)?, "steer (deg)")
                }
                Over::RearScale => {
                    let xs = linspace(a.from.unwrap_or(0.9), a.to.unwrap_or(1.6), a.points)?;
                    (
                        rear_scale_sweep(&car, steer, a.t_end, &xs, &s)?,
                        "rear scale",
                    )
                }
            };
            if a.common.json {
                return print_json(&pts);
            }
            say!("{unit:>14}   gain (1/s)   d gain/dx   linear gain   stable");
            // Steer in the degrees it was given in (JSON keeps radians).
            let per = if matches!(a.over, Over::Steer) {
                1f64.to_degrees()
            } else {
                1.0
            };
            for p in &pts {
                say!(
                    "{:>14.4}   {:>10.5}   {:>+9.4}   {:>11.5}   {}",
                    p.x * per,
                    p.gain,
                    p.d_gain / per,
                    p.linear_gain,
                    p.stable
                );
            }
            let asked = usize::try_from(a.points).unwrap_or(MAX_POINTS);
            if pts.len() < asked {
                say!(
                    "({} of {} points have no steady state: above the critical speed, at zero steer, or beyond the limit)",
                    asked - pts.len(),
                    asked
                );
            }
            Ok(())
        }
        Some(Command::Sensitivity(a)) => {
            let (car, _) = a.common.vehicle()?;
            let r = step_steer(
                &car,
                a.steer_deg.to_radians(),
                a.t_end,
                &a.common.settings(),
            )?;
            let map = sensitivity_map(&r)?;
            if a.common.json {
                return print_json(&map);
            }
            say!("parameter          value    d gain/d p   elasticity");
            for e in &map {
                say!(
                    "{:<14} {:>9.4} {:>+13.4e} {:>+12.4}{}",
                    e.name,
                    e.value,
                    e.derivative,
                    e.elasticity,
                    if e.resolved {
                        ""
                    } else {
                        "   (below round-off at this steer: 0 to an elasticity of 2e-8)"
                    }
                );
            }
            Ok(())
        }
        Some(Command::Optimise(a)) => {
            let Some(target) = a.target_gain else {
                return optimise_cmd(&a);
            };
            let g = &a.gain;
            let (car, _) = g.common.vehicle()?;
            let d = target_gain(
                &car,
                g.steer_deg.to_radians(),
                g.t_end,
                target,
                &g.common.settings(),
            )?;
            if g.common.json {
                return print_json(&d);
            }
            for (i, s) in d.steps.iter().enumerate() {
                say!(
                    "step {i}: rear_scale {:.10}, gain {:.10} 1/s, d gain/d rear_scale {:+.6}",
                    s.rear_scale,
                    s.gain,
                    s.d_gain
                );
            }
            say!(
                "rear_scale {:.10} gives the target gain {}",
                d.rear_scale,
                d.target_gain
            );
            if !d.settles {
                say!(
                    "  note: the car has no stable steady state there: r(t_end) is a transient, not a steady gain"
                );
            }
            Ok(())
        }
        Some(Command::CriticalSpeed(a)) => {
            let (car, _, ratio) = a.common.vehicle_and_ratio()?;
            // A version-2 file's yaw plane has no rear_scale to lower: name
            // the keys such a file has.
            if ratio.is_some() {
                let lin = adrift_vehicle::linear::Linear::of(&car)?;
                if lin.critical_speed.is_none() {
                    return Err(Error::Argument(format!(
                        "the car understeers (K_us = {:.5} rad s²/m): only an oversteering \
                         balance has a critical speed; in this version-2 file, soften the rear \
                         ([rear_tyre] b, c or mu, or its .tir file's PKY1 or LKY) or stiffen the \
                         front ([front_tyre]), or move the centre of mass back (raise lf, lower lr)",
                        lin.understeer_gradient
                    )));
                }
            }
            let d = critical_speed(
                &car,
                a.steer_deg.to_radians(),
                a.margin,
                a.t_end,
                &a.common.settings(),
            )?;
            if a.common.json {
                return print_json(&d);
            }
            say!(
                "K_us = {:+.5} rad s²/m: critical speed {:.3} m/s",
                d.understeer_gradient,
                d.critical_speed
            );
            for (label, r) in [("below", &d.below), ("above", &d.above)] {
                say!(
                    "  {label} at {:.3} m/s: yaw rate at {} s {:.5} rad/s, {}",
                    r.speed,
                    a.t_end,
                    r.final_yaw_rate,
                    if r.settles { "settles" } else { "diverges" }
                );
            }
            Ok(())
        }
        Some(Command::Limit(a)) => {
            let (car, _) = a.common.vehicle()?;
            let l = linear_limit(&car, a.departure)?;
            if a.common.json {
                return print_json(&l);
            }
            say!(
                "the steady gain departs from the linear theory by {:.1} % at {:.3}° of steer: {:.4} vs {:.4} 1/s, {:.3} g",
                100.0 * a.departure,
                l.steer.to_degrees(),
                l.gain,
                l.linear_gain,
                l.lateral_accel / adrift_vehicle::GRAVITY
            );
            Ok(())
        }
        Some(Command::Vehicle) => {
            say_raw!("{}", Vehicle::sedan().to_toml());
            Ok(())
        }
        Some(Command::Tyre(a)) => tyre(&a),
        Some(Command::SteadyStateCircular(a)) => circular_cmd(&a),
        Some(Command::FrequencyResponse(a)) => frequency_cmd(&a),
        Some(Command::SineWithDwell(a)) => dwell_cmd(&a),
        Some(Command::Fit(a)) => fit_cmd(&a),
    }
}

/// `step-steer` on a double-track file: the four-wheel car, steered at the
/// road wheel by `--steer-deg` (the steering wheel by that times the ratio).
fn step_steer_double_track(
    a: &StepSteerArgs,
    car: &adrift_vehicle::double_track::DoubleTrack,
    name: &str,
) -> Result<(), Error> {
    let s = a.common.settings();
    let steer_sw = a.steer_deg.to_radians() * car.steer_ratio;
    let mut r = adrift_vehicle::four_wheel::step_steer(car, steer_sw, a.t_end, &s)?;
    // --steer-deg holds the road wheel: the steering wheel moves with the
    // ratio, so d/d ratio gains ∂/∂δ_sw · δ_road.
    let road = a.steer_deg.to_radians();
    for g in [&mut r.d_yaw_rate, &mut r.d_lateral_velocity, &mut r.d_roll] {
        g.car.steer_ratio += g.steer_sw * road;
    }
    let [v, yaw, phi, _] = r.final_state;
    let loads = *r.wheel_loads.last().unwrap_or(&[f64::NAN; 4]);
    let by = |g: &adrift_vehicle::four_wheel::HeldSteer| used_entries(g, car);
    if a.common.json {
        return print_json(&serde_json::json!({
            "model": "double_track",
            "vehicle": name,
            "steer_deg": a.steer_deg,
            "steering_wheel_deg": steer_sw.to_degrees(),
            "t_end": a.t_end,
            "yaw_rate": yaw,
            "lateral_velocity": v,
            "sideslip_deg": (v / car.speed).atan().to_degrees(),
            "roll_deg": phi.to_degrees(),
            "wheel_loads": loads,
            "d_yaw_rate": by(&r.d_yaw_rate),
            "d_lateral_velocity": by(&r.d_lateral_velocity),
            "d_roll": by(&r.d_roll),
            "steps": r.steps,
            "method": format!("{:?}", r.method),
            "switches": r.switches.iter().map(|s| (s.t, format!("{:?}", s.to))).collect::<Vec<_>>(),
        }));
    }
    say!(
        "double-track step steer {}° at the road wheel ({}° at the steering wheel) over {} s, {name}:",
        num(a.steer_deg),
        num(steer_sw.to_degrees()),
        num(a.t_end)
    );
    say!(
        "  yaw rate {} deg/s, sideslip {} deg, roll {} deg; wheel loads fl {} fr {} rl {} rr {} N",
        num(yaw.to_degrees()),
        num((v / car.speed).atan().to_degrees()),
        num(phi.to_degrees()),
        num(loads[0]),
        num(loads[1]),
        num(loads[2]),
        num(loads[3])
    );
    let params = adrift_vehicle::four_wheel::HeldSteer {
        car: *car,
        steer_sw,
    };
    say!(
        "  largest p·∂r/∂p: {}; p·∂φ/∂p: {}",
        largest(&r.d_yaw_rate, &params),
        largest(&r.d_roll, &params)
    );
    say!("  integrated by {}", method_name(r.method, &r.switches));
    Ok(())
}

/// Whether a double-track gradient entry belongs to the tyre model its axle
/// uses (an axle on the simple Pacejka has no use for its ~120 MF 6.1
/// coefficients' zeros, nor an MF axle for the simple ones).
fn used_name(name: &str, car: &adrift_vehicle::double_track::DoubleTrack) -> bool {
    let name = name.strip_prefix("car.").unwrap_or(name);
    for (axle, t) in [("front.", &car.front), ("rear.", &car.rear)] {
        if let Some(rest) = name.strip_prefix(axle) {
            return if t.mf {
                !rest.starts_with("simple.")
            } else {
                !(rest.starts_with("mf61.") || rest == "pressure")
            };
        }
    }
    true
}

/// A double-track gradient as `{name: value}`, the unused tyre model's entries left out.
fn used_entries<T: adrift::Tangent>(
    g: &T,
    car: &adrift_vehicle::double_track::DoubleTrack,
) -> serde_json::Value {
    let mut m = json::parameters_by_name(g);
    m.retain(|name, _| used_name(name, car));
    serde_json::json!(m)
}

/// Whether a vehicle file says `version = 2`.
fn is_version_2(text: &str) -> bool {
    version_value(text).is_some_and(|v| v.as_integer() == Some(2))
}

/// The file's top-level `version` value, read as TOML (so `"version" = 2`,
/// a quoted key, is the same key); `None` if it has none or is not TOML
/// (the vehicle reader then says why).
fn version_value(text: &str) -> Option<toml::Value> {
    let table: toml::Table = toml::from_str(text).ok()?;
    table.get("version").cloned()
}

/// A `version` other than 2 (single-track files have none) is refused by
/// name, not read as a single-track file with an unknown field.
fn check_version(text: &str, name: &str) -> Result<(), Error> {
    match version_value(text) {
        None => Ok(()),
        Some(v) if v.as_integer() == Some(2) => Ok(()),
        Some(v) => Err(Error::Argument(format!(
            "{name}: version = {} is not a vehicle file version: single-track files have no \
             version key, double-track files say version = 2",
            adrift_vehicle::error::clip_to(&v.to_string(), 40)
        ))),
    }
}

/// A gradient as `{name: value}`.
fn gradient_json(g: &Vehicle) -> serde_json::Value {
    serde_json::json!(adrift_vehicle::json::vehicle_by_name(g))
}

/// The three largest scaled sensitivities `p·∂m/∂p` of a gradient, as text.
/// The integrator a run took, as the report names it.
fn method_name(m: adrift::ode::Method, switches: &[adrift::ode::Switch]) -> String {
    if switches.is_empty() && m == adrift::ode::Method::KenCarp4 {
        return "KenCarp4, the stiff solver".into();
    }
    adrift_vehicle::manoeuvre::integrated_by(m, switches)
}

fn largest<T: adrift::Tangent>(g: &T, car: &T) -> String {
    (adrift_vehicle::study::largest_scaled(g, car).iter())
        .map(|(n, e)| format!("{n} {}", num(*e)))
        .collect::<Vec<_>>()
        .join(", ")
}

fn circular_cmd(a: &CircularArgs) -> Result<(), Error> {
    use adrift_vehicle::circular::{at_lateral_accel, at_radius, characteristic_speed};
    check_circle_count(a.ay.len())?;
    if let Some((car, name)) = a.common.double_track()? {
        return circular_double_track(a, &car, &name);
    }
    let (car, _) = a.common.vehicle()?;
    let at = |ay: f64| match a.radius {
        Some(r) => at_radius(&car, r, ay),
        None => at_lateral_accel(&car, ay),
    };
    let points = (a.ay.iter())
        .map(|&ay| at(ay))
        .collect::<Result<Vec<_>, _>>()?;
    // A point whose characteristic speed cannot be found keeps its own
    // figures (the speed's search leaves the branch, the circle does not).
    let speeds: Vec<_> = (a.ay.iter())
        .map(|&ay| characteristic_speed(&car, ay))
        .collect();
    let files = staged(&a.plot, |dir, o| {
        plots::stage_circular(&at, &points, a.radius, car.lf + car.lr, dir, o)
    })?;
    let method = match a.radius {
        Some(_) => "constant radius",
        None => "constant speed",
    };
    if a.common.json {
        let v = points.iter().zip(&speeds).map(|(p, c)| {
            serde_json::json!({
                "method": method,
                "radius": a.radius,
                "lateral_accel": p.lateral_accel,
                "speed": p.speed,
                "steer_deg": p.steer.to_degrees(),
                "sideslip_deg": p.sideslip().to_degrees(),
                "understeer_gradient": p.understeer_gradient,
                "sideslip_gradient": p.sideslip_gradient,
                "stable": p.stable,
                "d_steer": gradient_json(&p.d_steer),
                "d_understeer_gradient": gradient_json(&p.d_understeer_gradient),
                "d_sideslip_gradient": gradient_json(&p.d_sideslip_gradient),
                "characteristic_speed": c.as_ref().ok().filter(|c| !c.critical).map(|c| c.speed),
                "critical_speed": c.as_ref().ok().filter(|c| c.critical).map(|c| c.speed),
                "d_speed": c.as_ref().ok().map(|c| gradient_json(&c.d_speed)),
                "speed_error": c.as_ref().err().map(|e| e.to_string()),
                "plots": files,
            })
        });
        return print_json_seq(v);
    }
    match a.radius {
        Some(r) => say!(
            "ISO 4138 steady-state circle, constant radius {} m (road-wheel steer):",
            num(r)
        ),
        None => say!(
            "ISO 4138 steady-state circle, constant speed {} m/s (road-wheel steer):",
            num(car.speed)
        ),
    }
    for (p, c) in points.iter().zip(&speeds) {
        let speed = match c {
            Ok(c) if c.critical => format!("critical speed {} m/s", num(c.speed)),
            Ok(c) => format!("characteristic speed {} m/s", num(c.speed)),
            Err(e) => format!("no characteristic speed ({e})"),
        };
        say!(
            "  a_y {} m/s² at {} m/s: steer {} deg, sideslip {} deg{}; K {} rad/(m/s²) (largest p·∂K/∂p: {}); \
             sideslip gradient {} rad/(m/s²); {speed}",
            num(p.lateral_accel),
            num(p.speed),
            num(p.steer.to_degrees()),
            num(p.sideslip().to_degrees()),
            if p.stable {
                ""
            } else {
                " (unstable: held by the driver)"
            },
            num(p.understeer_gradient),
            largest(&p.d_understeer_gradient, &car),
            num(p.sideslip_gradient),
        );
    }
    for f in &files {
        say!("  wrote {}", f.display());
    }
    Ok(())
}

/// ISO 4138 on a double-track car: the roll gradient too, and every
/// gradient over the four-wheel car's parameters.
fn circular_double_track(
    a: &CircularArgs,
    car: &adrift_vehicle::double_track::DoubleTrack,
    name: &str,
) -> Result<(), Error> {
    use adrift_vehicle::circular::{FourWheel, characteristic, circle};
    check_circle_count(a.ay.len())?;
    let at = |ay: f64| circle::<FourWheel, 4>(car, ay, a.radius);
    let points = (a.ay.iter())
        .map(|&ay| at(ay))
        .collect::<Result<Vec<_>, _>>()?;
    // The characteristic speed of an understeering car; none otherwise.
    let speeds: Vec<_> = (a.ay.iter())
        .map(|&ay| characteristic::<FourWheel, 4>(car, ay).ok())
        .collect();
    let files = staged(&a.plot, |dir, o| {
        plots::stage_circular(&at, &points, a.radius, car.lf + car.lr, dir, o)
    })?;
    let method = match a.radius {
        Some(_) => "constant radius",
        None => "constant speed",
    };
    let by = |g: &adrift_vehicle::double_track::DoubleTrack| used_entries(g, car);
    if a.common.json {
        let v = points.iter().zip(&speeds).map(|(p, c)| {
            serde_json::json!({
                "model": "double_track",
                "method": method,
                "radius": a.radius,
                "lateral_accel": p.lateral_accel,
                "speed": p.speed,
                "steer_deg": p.steer.to_degrees(),
                "steering_wheel_deg": (p.steer * car.steer_ratio).to_degrees(),
                "sideslip_deg": p.sideslip().to_degrees(),
                "understeer_gradient": p.understeer_gradient,
                "sideslip_gradient": p.sideslip_gradient,
                "stable": p.stable,
                "roll_deg": p.roll.map(|r| r.0.to_degrees()),
                "roll_gradient": p.roll.map(|r| r.1),
                "d_steer": by(&p.d_steer),
                "d_understeer_gradient": by(&p.d_understeer_gradient),
                "d_sideslip_gradient": by(&p.d_sideslip_gradient),
                "d_roll_gradient": p.roll.map(|r| by(&r.2)),
                "characteristic_speed": c.map(|c| c.speed),
                "d_characteristic_speed": c.map(|c| by(&c.d_speed)),
                "plots": files,
            })
        });
        return print_json_seq(v);
    }
    say!(
        "ISO 4138 steady-state circle, {method}, double-track car {name} (road-wheel steer; steering ratio {}):",
        num(car.steer_ratio)
    );
    for (p, c) in points.iter().zip(&speeds) {
        let roll = match p.roll {
            Some((phi, g, _)) => format!(
                "roll {} deg, roll gradient {} deg/g",
                num(phi.to_degrees()),
                num((g * adrift_vehicle::GRAVITY).to_degrees())
            ),
            None => "no roll".into(),
        };
        say!(
            "  a_y {} m/s² at {} m/s: steer {} deg{}, sideslip {} deg, {roll}; K {} rad/(m/s²) \
             (largest p·∂K/∂p: {}), sideslip gradient {} rad/(m/s²){}",
            num(p.lateral_accel),
            num(p.speed),
            num(p.steer.to_degrees()),
            if p.stable {
                ""
            } else {
                " (unstable: held by the driver)"
            },
            num(p.sideslip().to_degrees()),
            num(p.understeer_gradient),
            largest(&p.d_understeer_gradient, car),
            num(p.sideslip_gradient),
            c.map_or(String::new(), |c| format!(
                "; characteristic speed {} m/s",
                num(c.speed)
            ))
        );
    }
    for f in &files {
        say!("  wrote {}", f.display());
    }
    Ok(())
}

fn frequency_cmd(a: &FrequencyArgs) -> Result<(), Error> {
    if a.amplitude.is_some() && !a.time_domain {
        return Err(Error::Argument(
            "--amplitude-deg sets the sine runs' amplitude: it goes with --time-domain (the \
             linearisation has none)"
                .into(),
        ));
    }
    use adrift_vehicle::circular::FourWheel;
    use adrift_vehicle::transfer::{Linearised, LinearisedModel, Point, Response};
    if a.freqs.is_empty() || a.freqs.len() > 1000 {
        return Err(Error::Argument("--freqs takes 1 to 1000 values".into()));
    }
    if let Some((car, name)) = a.common.double_track()? {
        if a.time_domain {
            return Err(Error::Argument(format!(
                "{name}: --time-domain runs the single-track model's sine runs; a double-track \
                 file has its linearised response only"
            )));
        }
        let lin = LinearisedModel::<FourWheel, 4>::of(&car)?;
        let points = (a.freqs.iter())
            .map(|&f| lin.at(f))
            .collect::<Result<Vec<_>, _>>()?;
        let summary = lin.summary()?;
        let files = staged(&a.plot, |dir, o| {
            plots::stage_frequency(&lin, &points, false, dir, o)
        })?;
        return frequency_report(
            a,
            &car,
            car.speed,
            &summary,
            &points,
            &files,
            "double-track linearisation",
            &|n| used_name(n, &car),
        );
    }
    let (car, _) = a.common.vehicle()?;
    let lin = Linearised::of(&car)?;
    let points: Vec<Point> = if a.time_domain {
        let s = a.common.settings();
        (a.freqs.iter())
            .map(|&f| {
                let p = adrift_vehicle::frequency::frequency_point(
                    &car,
                    a.amplitude_deg().to_radians(),
                    f,
                    &s,
                )?;
                let r = |x: &adrift_vehicle::frequency::Response| Response {
                    gain: x.gain,
                    phase: x.phase,
                    d_gain: x.d_gain,
                    d_phase: x.d_phase,
                };
                Ok(Point {
                    frequency: f,
                    yaw_rate: r(&p.yaw_rate),
                    lateral_accel: r(&p.lateral_accel),
                })
            })
            .collect::<Result<_, Error>>()?
    } else {
        (a.freqs.iter())
            .map(|&f| lin.at(f))
            .collect::<Result<_, _>>()?
    };
    let summary = lin.summary()?;
    let files = staged(&a.plot, |dir, o| {
        plots::stage_frequency(&lin, &points, a.time_domain, dir, o)
    })?;
    let method = if a.time_domain {
        "sine runs of the nonlinear model"
    } else {
        "linearisation at straight running"
    };
    frequency_report(
        a,
        &car,
        car.speed,
        &summary,
        &points,
        &files,
        method,
        &|_| true,
    )
}

/// `frequency-response`'s output for either car.
#[allow(clippy::too_many_arguments)] // the report's parts, each of them used
fn frequency_report<P: adrift::Tangent + Copy>(
    a: &FrequencyArgs,
    car: &P,
    speed: f64,
    summary: &adrift_vehicle::transfer::Summary<P>,
    points: &[adrift_vehicle::transfer::Point<P>],
    files: &[PathBuf],
    method: &str,
    keep: &dyn Fn(&str) -> bool,
) -> Result<(), Error> {
    use adrift_vehicle::transfer::Response;
    let by = |g: &P| {
        let mut m = json::parameters_by_name(g);
        m.retain(|name, _| keep(name));
        serde_json::json!(m)
    };
    let res = summary.resonance;
    if a.common.json {
        let r = |x: &Response<P>| {
            serde_json::json!({
                "gain": x.gain, "phase_deg": x.phase.to_degrees(),
                "d_gain": by(&x.d_gain), "d_phase": by(&x.d_phase),
            })
        };
        let v: Vec<_> = points
            .iter()
            .map(|p| serde_json::json!({"frequency": p.frequency, "yaw_rate": r(&p.yaw_rate), "lateral_accel": r(&p.lateral_accel)}))
            .collect();
        return print_json(&serde_json::json!({
            "method": method,
            "summary_method": "linearisation at straight running",
            "amplitude_deg": a.time_domain.then_some(a.amplitude_deg()),
            "speed": speed,
            "points": v,
            "steady_yaw_rate_gain": summary.steady.yaw_rate.gain,
            "resonance_hz": res.map(|r| r.frequency),
            "d_resonance_hz": res.map(|r| by(&r.d_frequency)),
            "peak_ratio": summary.peak_ratio,
            "d_peak_ratio": by(&summary.d_peak_ratio),
            "yaw_phase_1hz_deg": summary.at_1hz.yaw_rate.phase.to_degrees(),
            "d_yaw_phase_1hz": by(&summary.at_1hz.yaw_rate.d_phase),
            "ay_phase_1hz_deg": summary.at_1hz.lateral_accel.phase.to_degrees(),
            "d_ay_phase_1hz": by(&summary.at_1hz.lateral_accel.d_phase),
            "plots": files,
        }));
    }
    if a.time_domain {
        say!(
            "ISO 7401 frequency response at {} m/s ({method}, {}° road wheel):",
            num(speed),
            num(a.amplitude_deg()),
        );
    } else {
        say!(
            "ISO 7401 frequency response at {} m/s ({method}; per road-wheel radian):",
            num(speed)
        );
    }
    for p in points {
        say!(
            "  {} Hz: yaw-rate gain {} 1/s, phase {} deg; a_y gain {} (m/s²)/rad, phase {} deg; largest p·∂phase/∂p: {}",
            num(p.frequency),
            num(p.yaw_rate.gain),
            num(p.yaw_rate.phase.to_degrees()),
            num(p.lateral_accel.gain),
            num(p.lateral_accel.phase.to_degrees()),
            largest(&p.yaw_rate.d_phase, car)
        );
    }
    match res {
        Some(r) => say!(
            "  resonance {} Hz (largest p·∂f/∂p: {}); peak-to-steady yaw gain ratio {} ({})",
            num(r.frequency),
            largest(&r.d_frequency, car),
            num(summary.peak_ratio),
            largest(&summary.d_peak_ratio, car)
        ),
        None => say!("  no resonance to 5 Hz: the yaw-rate gain only falls (peak ratio 1)"),
    }
    if a.time_domain {
        say!("  (the resonance, peak ratio and 1 Hz lags above and below are the linearisation's)");
    }
    say!(
        "  phase lag at 1 Hz: yaw rate {} deg ({}), lateral acceleration {} deg",
        num(-summary.at_1hz.yaw_rate.phase.to_degrees()),
        largest(&summary.at_1hz.yaw_rate.d_phase, car),
        num(-summary.at_1hz.lateral_accel.phase.to_degrees())
    );
    for f in files {
        say!("  wrote {}", f.display());
    }
    Ok(())
}

/// `name=value` pairs of a comma list, each value parsed by `value`.
fn pairs<T>(
    items: &[String],
    flag: &str,
    value: impl Fn(&str) -> Option<T>,
) -> Result<Vec<(String, T)>, Error> {
    let mut seen = std::collections::HashSet::<String>::new();
    items
        .iter()
        .map(|item| {
            let (name, v) = item.split_once('=').ok_or_else(|| {
                Error::Argument(format!("--{flag} takes name=value items (got `{item}`)"))
            })?;
            let v = value(v.trim())
                .ok_or_else(|| Error::Argument(format!("--{flag}: `{item}` has no valid value")))?;
            if !seen.insert(name.trim().to_string()) {
                return Err(Error::Argument(format!(
                    "--{flag} names `{}` twice",
                    name.trim()
                )));
            }
            Ok((name.trim().to_string(), v))
        })
        .collect()
}

/// `handling optimise --minimise/--maximise`: the constrained design.
fn optimise_cmd(a: &OptimiseArgs) -> Result<(), Error> {
    use adrift::optimise::{Limit, Sense, Settings as OptSettings};
    use adrift_vehicle::metric::{Conditions, Metric};
    use adrift_vehicle::optimise::{Parameter, optimise};
    let g = &a.gain;
    let (car, name, file_ratio) = g.common.vehicle_and_ratio()?;
    let (sense, metric) = match (&a.minimise, &a.maximise) {
        (Some(m), None) => (Sense::Minimise, m),
        (None, Some(m)) => (Sense::Maximise, m),
        _ => {
            return Err(Error::Argument(
                "give one of --minimise and --maximise".into(),
            ));
        }
    };
    let objective = Metric::parse(metric)?;
    if a.params.is_empty() {
        return Err(Error::Argument(
            "--params names the design parameters to optimise (e.g. --params rear_scale,front_tyre.b)"
                .into(),
        ));
    }
    let free: Vec<Parameter> = params_with_bounds(&a.params, &a.bounds, "optimise", None)?
        .into_iter()
        .map(|(name, bounds)| Parameter { name, bounds })
        .collect();
    let mut constraints = Vec::new();
    for c in &a.constraint {
        let c = c.trim();
        let (m, limit) = if let Some((m, v)) = c.split_once(">=") {
            (m, v.trim().parse().ok().map(Limit::AtLeast))
        } else if let Some((m, v)) = c.split_once("<=") {
            (m, v.trim().parse().ok().map(Limit::AtMost))
        } else {
            return Err(Error::Argument(format!(
                "--constraint takes metric>=value or metric<=value (got `{}`)",
                adrift_vehicle::error::clip_to(c, 60)
            )));
        };
        let limit = limit.filter(|l| l.value().is_finite()).ok_or_else(|| {
            Error::Argument(format!(
                "--constraint `{}`: the limit on the right is not a finite number (the form is \
                 metric>=value or metric<=value)",
                adrift_vehicle::error::clip_to(c, 60)
            ))
        })?;
        constraints.push((Metric::parse(m)?, limit));
    }
    let conditions = Conditions {
        steer: g.steer_deg.to_radians(),
        t_end: g.t_end,
        lateral_accel: a.ay,
        steer_ratio: a.steer_ratio.or(file_ratio).unwrap_or(16.0),
        settings: g.common.settings(),
    };
    let mut metrics = vec![objective];
    metrics.extend(constraints.iter().map(|c| c.0));
    let budget = adrift_vehicle::metric::evaluations_within(
        &metrics,
        adrift_vehicle::metric::OPTIMISE_BUDGET,
    );
    let settings = OptSettings {
        tolerance: a.tolerance,
        max_evaluations: budget.min(OptSettings::default().max_evaluations),
        ..OptSettings::default()
    };
    let d = optimise(
        &car,
        &free,
        objective,
        sense,
        &constraints,
        &conditions,
        &settings,
    )?;
    // The file is written before anything is printed: a run that prints
    // a result has written it, and one that fails has written nothing.
    let mut outputs = plots::Outputs::default();
    if let Some(out) = &a.out {
        stage_vehicle(&d.car, out, &mut outputs)?;
    }
    outputs.commit()?;
    let o = &d.optimum;
    let limit_text = |l: &Limit| match l {
        Limit::AtMost(b) => format!("<= {}", num(*b)),
        Limit::AtLeast(b) => format!(">= {}", num(*b)),
    };
    // Six decimals where they read well, six significant digits elsewhere
    // (a K_us of −3e-12 is not "-0.000000").
    let fix = |v: f64| {
        if v == 0.0 || (1e-3..1e6).contains(&v.abs()) {
            format!("{v:.6}")
        } else {
            format!("{v:.5e}")
        }
    };
    if g.common.json {
        let variables: Vec<_> = (free.iter().enumerate())
            .map(|(k, p)| {
                serde_json::json!({
                    "name": p.name,
                    "start": d.start[k],
                    "optimum": o.values[k],
                    "bounds": [d.bounds[k].0, d.bounds[k].1],
                    "at_bound": o.at_bound.iter().any(|b| b.0 == k),
                    "d_objective": o.d_objective[k],
                })
            })
            .collect();
        let cons: Vec<_> = (o.constraints.iter().enumerate())
            .map(|(i, c)| {
                let (kind, value) = match c.limit {
                    Limit::AtMost(b) => ("at_most", b),
                    Limit::AtLeast(b) => ("at_least", b),
                };
                serde_json::json!({
                    "metric": c.name,
                    "limit": { kind: value },
                    "start": d.start_constraints.get(i),
                    "optimum": c.value,
                    "active": c.active,
                    "d_objective_d_limit": c.d_objective_d_limit,
                })
            })
            .collect();
        return print_json(&serde_json::json!({
            "vehicle": name,
            "objective": objective.name(),
            "unit": objective.unit(),
            "sense": match sense { Sense::Minimise => "minimise", Sense::Maximise => "maximise" },
            "start": o.start_objective,
            "optimum": o.objective,
            "variables": variables,
            "constraints": cons,
            "outer_iterations": o.outer_iterations,
            "iterations": o.iterations,
            "evaluations": o.evaluations,
            "gradient_norm": o.gradient_norm,
            "max_violation": o.max_violation,
        }));
    }
    let verb = match sense {
        Sense::Minimise => "minimised",
        Sense::Maximise => "maximised",
    };
    let unit = |m: Metric| {
        if m.unit().is_empty() {
            String::new()
        } else {
            format!(" {}", m.unit())
        }
    };
    say!(
        "{} {verb} on {name}: {} -> {}{}",
        objective.name(),
        fix(o.start_objective),
        fix(o.objective),
        unit(objective)
    );
    say!(
        "  {:<22} {:>12} {:>12}  bounds",
        "parameter",
        "start",
        "optimum"
    );
    for (k, p) in free.iter().enumerate() {
        let on = o
            .at_bound
            .iter()
            .find(|b| b.0 == k)
            .map_or(String::new(), |b| {
                format!(
                    " (on its {} bound)",
                    if b.1 == d.bounds[k].0 {
                        "lower"
                    } else {
                        "upper"
                    }
                )
            });
        say!(
            "  {:<22} {:>12} {:>12}  [{}, {}]{on}",
            p.name,
            fix(d.start[k]),
            fix(o.values[k]),
            num(d.bounds[k].0),
            num(d.bounds[k].1)
        );
    }
    if !o.constraints.is_empty() {
        say!("  {:<22} {:>12} {:>12}", "constraint", "start", "optimum");
    }
    for (i, c) in o.constraints.iter().enumerate() {
        let state = if c.active {
            match c.d_objective_d_limit {
                Some(m) => format!("active: d {}/d limit = {m:+.6}", objective.name()),
                None => "active, with a vanishing gradient: d/d limit is not defined".into(),
            }
        } else {
            "inactive".to_string()
        };
        say!(
            "  {:<22} {:>12} {:>12}  {state}",
            format!("{} {}", c.name, limit_text(&c.limit)),
            fix(d.start_constraints.get(i).copied().unwrap_or(f64::NAN)),
            fix(c.value)
        );
    }
    say!(
        "  converged in {} outer iterations, {} L-BFGS iterations, {} evaluations; projected gradient norm {:.2e}, largest violation {:.2e} (scaled)",
        o.outer_iterations,
        o.iterations,
        o.evaluations,
        o.gradient_norm,
        o.max_violation
    );
    if let Some(out) = &a.out {
        let kind = if file_ratio.is_some() {
            " (a single-track file: the design was optimised on the yaw plane)"
        } else {
            ""
        };
        say!("  wrote {}{kind}", out.display());
    }
    Ok(())
}

type NamedBounds = Vec<(String, Option<(f64, f64)>)>;

/// `--params` (trimmed, each once) with their `--bounds name=lo:hi`, for
/// `fit` and `optimise`; `names`, if given, are the only valid parameters.
fn params_with_bounds(
    params: &[String],
    bounds: &[String],
    verb: &str,
    names: Option<&[String]>,
) -> Result<NamedBounds, Error> {
    let bounds = pairs(bounds, "bounds", |v| {
        let (lo, hi) = v.split_once(':')?;
        let (lo, hi): (f64, f64) = (lo.trim().parse().ok()?, hi.trim().parse().ok()?);
        (lo.is_finite() && hi.is_finite() && lo < hi).then_some((lo, hi))
    })
    .map_err(|e| Error::Argument(format!("{e} (the form is name=lo:hi, finite, lo < hi)")))?;
    let params: Vec<String> = params.iter().map(|p| p.trim().to_string()).collect();
    if let Some((n, _)) = bounds.iter().find(|(n, _)| !params.contains(n)) {
        return Err(Error::Argument(format!(
            "--bounds names `{n}`, which --params does not {verb}"
        )));
    }
    let mut out: NamedBounds = Vec::new();
    for p in params {
        if let Some(names) = names
            && !names.contains(&p)
        {
            return Err(Error::Argument(format!(
                "no parameter `{p}`; the names are {}",
                names.join(", ")
            )));
        }
        if out.iter().any(|f| f.0 == p) {
            return Err(Error::Argument(format!("`{p}` is given twice in --params")));
        }
        let b = bounds.iter().find(|(n, _)| *n == p).map(|b| b.1);
        out.push((p, b));
    }
    Ok(out)
}

fn fit_cmd(a: &FitArgs) -> Result<(), Error> {
    use adrift_vehicle::identify::{Measurement, Parameter, identify, predicted};
    let (car, name) = a.common.vehicle()?;
    let origin = a.data.display().to_string();
    let text = adrift_vehicle::file::read_bounded(&a.data, 16 << 20, "a measurement (CSV)")?;
    let m = Measurement::parse(&text, &origin)?;
    let weights = pairs(&a.weights, "weights", |v| {
        v.parse::<f64>().ok().filter(|w| w.is_finite() && *w > 0.0)
    })?;
    let names = adrift::names::<Vehicle>("");
    let free: Vec<Parameter> = params_with_bounds(&a.params, &a.bounds, "fit", Some(&names))?
        .into_iter()
        .map(|(name, bounds)| Parameter { name, bounds })
        .collect();
    let s = a.common.settings();
    let f = identify(&car, &m, &free, &weights, &s)?;
    let fitted_outputs = predicted(&f.params, &m, &s)?;
    // Every output staged, then all renamed into place at once: a plot
    // that cannot be written leaves no vehicle file behind either.
    let mut outputs = plots::Outputs::default();
    if let Some(out) = &a.out {
        stage_vehicle(&f.params, out, &mut outputs)?;
    }
    if let Some(dir) = &a.plot {
        plots::stage_fit(&m, &fitted_outputs, dir, &mut outputs)?;
    }
    let files = outputs.commit()?;
    let start = |n: &str| adrift::get(&car, n).unwrap_or(f64::NAN);
    // What the numbers cannot say for themselves: residuals far above the
    // noise the weights claim (the model does not describe the data), and
    // data that do not start where the model does (going straight).
    let mut warnings = Vec::new();
    for (c, (name, data)) in m.channels.iter().enumerate() {
        let rms = f.rms[c];
        if let Some((_, w)) = weights.iter().find(|(n, _)| n == name)
            && rms > 3.0 / w
        {
            warnings.push(format!(
                "the {name} residuals are {}× the σ = {} its weight gives: the model does not \
                 describe these data, or the noise is larger than that",
                num(rms * w),
                num(1.0 / w)
            ));
        }
        let first = (data[0] - fitted_outputs[c][0]).abs();
        if first > 5.0 * rms && first > 0.0 {
            warnings.push(format!(
                "the measurement's first {name} ({}) is not the model's at the first sample ({}): \
                 the fit assumes the car starts going straight there",
                num(data[0]),
                num(fitted_outputs[c][0])
            ));
        }
    }
    if !free.is_empty() && f.uninformed.len() == free.len() {
        warnings.push(
            "the data carry no information on any fitted parameter (every standard error is \
             infinite): the values are where the fit started, not a result; the model may not \
             produce these data at all"
                .into(),
        );
    }
    if a.common.json {
        let params: Vec<_> = (free.iter().enumerate())
            .map(|(k, p)| {
                serde_json::json!({
                    "name": p.name, "start": start(&p.name), "fitted": f.values[k],
                    "standard_error": f.standard_errors[k].is_finite().then_some(f.standard_errors[k]),
                    "identifiable": !f.uninformed.contains(&k),
                    "at_bound": f.at_bound.contains(&k), "bounds": p.bounds,
                })
            })
            .collect();
        let rms: Vec<_> = (m.channels.iter().zip(&f.rms))
            .map(|((c, _), r)| serde_json::json!({"channel": c, "rms": r}))
            .collect();
        return print_json(&serde_json::json!({
            "vehicle": name,
            "params": params,
            "correlation": f.correlation,
            "unidentifiable": f.unidentifiable.iter().map(|(i, j, rho)| serde_json::json!({
                "a": free[*i].name, "b": free[*j].name, "correlation": rho,
            })).collect::<Vec<_>>(),
            "rms": rms,
            "warnings": warnings,
            "cost": f.cost,
            "evaluations": f.evaluations,
            "rejected_trials": f.rejected,
            "termination": f.termination,
            "files": files,
        }));
    }
    say!(
        "fit of {name} to {origin} ({} samples, channels {}): {} evaluations, {}",
        m.trace.times.len(),
        m.channels
            .iter()
            .map(|c| c.0.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        f.evaluations,
        f.termination
    );
    for (k, p) in free.iter().enumerate() {
        let se = if f.uninformed.contains(&k) {
            // Those it trades off with, where the data fix only a
            // combination (a product: ρ = ±1); else none the data see.
            let partners: Vec<&str> = (f.unidentifiable.iter())
                .filter_map(|&(i, j, _)| match (i == k, j == k) {
                    (true, _) => Some(free[j].name.as_str()),
                    (_, true) => Some(free[i].name.as_str()),
                    _ => None,
                })
                .filter(|n| f.uninformed.iter().any(|&u| free[u].name == *n))
                .collect();
            if partners.is_empty() {
                "± ∞ (these data do not determine it: fix it, or fit to a test that excites it)"
                    .to_string()
            } else {
                format!(
                    "± ∞ (these data determine it only together with {}: fix all but one of \
                     them, or add a test that separates them)",
                    partners.join(", ")
                )
            }
        } else {
            format!("± {}", num(f.standard_errors[k]))
        };
        let bound = if f.at_bound.contains(&k) {
            " — at its bound (the error assumes it free)"
        } else {
            ""
        };
        say!(
            "  {}: {} -> {} {se}{bound}",
            p.name,
            num(start(&p.name)),
            num(f.values[k])
        );
    }
    for ((c, _), r) in m.channels.iter().zip(&f.rms) {
        say!("  residual RMS {c}: {}", num(*r));
    }
    if f.rejected > 0 {
        say!(
            "  {} trial step{} the model could not run, rejected",
            f.rejected,
            if f.rejected == 1 { "" } else { "s" }
        );
    }
    for w in &warnings {
        say!("  warning: {w}");
    }
    for (i, j, rho) in &f.unidentifiable {
        say!(
            "  not identifiable from this test: {} and {} (correlation {})",
            free[*i].name,
            free[*j].name,
            num(*rho)
        );
    }
    for file in &files {
        say!("  wrote {}", file.display());
    }
    Ok(())
}

fn dwell_cmd(a: &DwellArgs) -> Result<(), Error> {
    if let Some((mut car, name)) = a.common.double_track()? {
        if let Some(r) = a.steer_ratio {
            car.steer_ratio = r;
        }
        let s = adrift_vehicle::sine_dwell::series_four(&car, &a.common.settings())?;
        let params = adrift_vehicle::double_track::DoubleTrack {
            speed: adrift_vehicle::sine_dwell::SPEED,
            ..car
        };
        return dwell_report(
            a,
            &s,
            car.steer_ratio,
            car.mass,
            &params,
            &format!("double-track car {name}"),
            &|n| used_name(n, &car),
        );
    }
    let (car, _, file_ratio) = a.common.vehicle_and_ratio()?;
    let steer_ratio = a.steer_ratio.or(file_ratio).unwrap_or(16.0);
    let s = adrift_vehicle::sine_dwell::series(&car, steer_ratio, &a.common.settings())?;
    let params = Vehicle {
        speed: adrift_vehicle::sine_dwell::SPEED,
        ..car
    };
    dwell_report(
        a,
        &s,
        steer_ratio,
        car.mass,
        &params,
        "single-track car",
        &|_| true,
    )
}

/// `sine-with-dwell`'s output for either car.
fn dwell_report<C: adrift::Tangent + Copy>(
    a: &DwellArgs,
    s: &adrift_vehicle::sine_dwell::Series<C>,
    steer_ratio: f64,
    mass: f64,
    car: &C,
    model: &str,
    keep: &dyn Fn(&str) -> bool,
) -> Result<(), Error> {
    let gradient_json = |g: &C| {
        let mut m = json::parameters_by_name(g);
        m.retain(|name, _| keep(name));
        serde_json::json!(m)
    };
    let worst = s.worst();
    let files = staged(&a.plot, |dir, o| plots::stage_dwell(s, steer_ratio, dir, o))?;
    if a.common.json {
        let runs: Vec<_> = s
            .runs
            .iter()
            .map(|r| {
                serde_json::json!({
                    "amplitude_deg": r.amplitude.to_degrees(),
                    "ratio_1s": r.ratio_1s, "ratio_175s": r.ratio_175s, "displacement": r.displacement,
                    "margins": r.margins, "applies": r.applies, "passes": r.passes(),
                    "d_margins": r.d_margins.iter().map(gradient_json).collect::<Vec<_>>(),
                })
            })
            .collect();
        return print_json(&serde_json::json!({
            "model": model,
            "steer_ratio": steer_ratio,
            "amplitude_03g_deg": s.amplitude_03g.to_degrees(),
            "runs": runs,
            "passes": s.runs.iter().all(|r| r.passes()),
            "worst": worst.map(|(i, c, m, g)| serde_json::json!({"run": i, "criterion": c, "margin": m, "gradient": gradient_json(&g)})),
            "plots": files,
        }));
    }
    say!(
        "FMVSS 126 sine with dwell at 80 km/h, {model}, steer ratio {}: A = {} deg (0.3 g), {} runs",
        num(steer_ratio),
        num(s.amplitude_03g.to_degrees()),
        s.runs.len()
    );
    let limit = adrift_vehicle::sine_dwell::displacement_limit(mass);
    for r in &s.runs {
        say!(
            "  {} deg: ratio at 1 s {} (≤ 0.35), at 1.75 s {} (≤ 0.20), displacement {} m{}: {}",
            num(r.amplitude.to_degrees()),
            num(r.ratio_1s),
            num(r.ratio_175s),
            num(r.displacement),
            if r.applies[2] {
                format!(" (≥ {limit})")
            } else {
                String::new()
            },
            if r.passes() { "pass" } else { "FAIL" }
        );
    }
    if let Some((i, c, m, g)) = worst {
        let what = [
            "the ratio at 1 s",
            "the ratio at 1.75 s",
            "the displacement",
        ][c];
        say!(
            "  worst margin {} ({what}, run at {} deg); largest p·∂margin/∂p: {}",
            num(m),
            num(s.runs[i].amplitude.to_degrees()),
            largest(&g, car)
        );
    }
    for f in &files {
        say!("  wrote {}", f.display());
    }
    Ok(())
}

fn tyre(a: &TyreArgs) -> Result<(), Error> {
    let file = adrift_vehicle::tir::load(&a.tir)?;
    for w in &file.warnings {
        warn(&w.to_string());
    }
    let q = adrift_vehicle::mf61::Point {
        fz: a.fz,
        kappa: a.kappa,
        alpha: a.alpha,
        gamma: a.gamma,
        vx: a.vx,
        p: a.pressure.unwrap_or(file.pressure()),
    };
    file.check_point(&q)?;
    let out = json::TyreJson::new(&file.mf61, &q);
    let d = &out.derivatives;
    let numbers = [
        out.Fx,
        out.Fy,
        out.Mz,
        out.Fx0,
        out.Fy0,
        out.Mz0,
        d.dFy_dalpha,
        d.dFy_dFz,
        d.dFx_dkappa,
        d.dFy_dPKY1,
        d.dFy_dPDY1,
        d.dFy_dPCY1,
        d.dFy_dPEY1,
    ];
    if numbers.iter().any(|v| !v.is_finite()) {
        return Err(Error::Argument(
            "the tyre's forces or their derivatives are not finite at this point: check the \
             file's coefficients"
                .into(),
        ));
    }
    let files = staged(&a.plot, |dir, o| plots::stage_tyre(&file, &q, dir, o))?;
    if a.json {
        return print_json(&out);
    }
    say!(
        "MF 6.1 at Fz {} N, κ {}, α {} rad, γ {} rad, {} m/s, {} Pa: Fx {} N, Fy {} N, Mz {} N m \
         (pure slip: Fx0 {} N, Fy0 {} N, Mz0 {} N m); dFy/dα {} N/rad, dFy/dFz {}, dFx/dκ {} N",
        num(q.fz),
        num(q.kappa),
        num(q.alpha),
        num(q.gamma),
        num(q.vx),
        num(q.p),
        num(out.Fx),
        num(out.Fy),
        num(out.Mz),
        num(out.Fx0),
        num(out.Fy0),
        num(out.Mz0),
        num(out.derivatives.dFy_dalpha),
        num(out.derivatives.dFy_dFz),
        num(out.derivatives.dFx_dkappa)
    );
    for f in files {
        say!("wrote {}", f.display());
    }
    Ok(())
}

fn study(a: &StudyArgs) -> Result<(), Error> {
    let (car, name) = a.common.vehicle()?;
    let start = std::time::Instant::now();
    let s = Study::run(&car, &a.common.settings())?;
    let report = s.report(&name);
    let files = plots::write_all(&s, &report, &a.out)?;
    if a.common.json {
        return print_json(&json::study(&s));
    }
    say_raw!("{report}");
    say!("\nwrote {} files into {}:", files.len(), a.out.display());
    for f in &files {
        say!("  {}", f.display());
    }
    say!("in {:.0} ms", start.elapsed().as_secs_f64() * 1e3);
    Ok(())
}

/// Cuts each `'…'`-quoted piece of a message (clap quotes the user's
/// value) to 40 characters, so what names the flag survives [`one_line`].
fn shorten_quoted(msg: &str) -> String {
    let mut out = String::new();
    for (k, piece) in msg.split('\'').enumerate() {
        if k > 0 {
            out.push('\'');
        }
        if k % 2 == 1 && piece.chars().count() > 40 {
            out.extend(piece.chars().take(40));
            out.push('…');
        } else {
            out.push_str(piece);
        }
    }
    out
}

/// A message fit for one line of standard error: control characters
/// escaped, at most 600 characters (the user's own text is cut shorter
/// where it is quoted).
fn one_line(msg: &str) -> String {
    adrift_vehicle::error::clip_to(&in_cli_terms(msg), 600)
}

/// Three significant digits, as a measured time or percentage is read
/// (a time of 2e-5 s printed to 3 decimals read 0.000 s).
fn three(x: f64) -> String {
    let a = x.abs();
    if x == 0.0 || !x.is_finite() {
        format!("{x}")
    } else if !(1e-3..1e6).contains(&a) {
        format!("{x:.2e}")
    } else {
        let decimals = (2 - a.log10().floor() as i32).max(0) as usize;
        format!("{x:.decimals$}")
    }
}

/// The library's advice names its options' fields; the command's user has
/// flags (and no fixed-step solver).
fn in_cli_terms(msg: &str) -> String {
    let msg = audit_in_cli_terms(msg);
    msg.replace(
        ", loosen the tolerances, or (fixed steps) take a larger `step`",
        " or loosen `--rtol`",
    )
    .replace("raise `max_steps`", "raise `--max-steps`")
    .replace(
        ", max_evaluations)",
        " evaluations, what the command spends in about 10 s at these metrics' cost)",
    )
    .replace(
        "take Method::Dopri5 if the model is not stiff",
        "take `--solver explicit` if the car is not stiff",
    )
    .replace(
        "tighten rtol and atol together",
        "tighten `--rtol` and `--atol` together",
    )
    .replace(
        "set Options::audit = Audit::Off to take",
        "`--audit off` to take",
    )
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
                return match emit(format_args!("{e}")) {
                    Ok(()) => ExitCode::SUCCESS,
                    Err(e) => fail(&e.to_string()),
                };
            }
            // One line: clap's message up to its usage block.
            let text = e.to_string();
            let msg: Vec<&str> = text
                .lines()
                .take_while(|l| !l.trim().is_empty())
                .map(str::trim)
                .collect();
            let msg = msg.join(" ");
            let msg = msg.trim_start_matches("error: ");
            return fail(&format!("{} (see `handling --help`)", shorten_quoted(msg)));
        }
    };
    let flushed = |()| {
        use std::io::Write as _;
        std::io::stdout().flush().map_err(stdout_error)
    };
    match run(cli).and_then(flushed) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => fail(&e.to_string()),
    }
}

/// Reports `msg` on one line of standard error and exits 2; if even
/// standard error cannot be written, the exit code alone says it.
fn fail(msg: &str) -> ExitCode {
    use std::io::Write as _;
    let _ = writeln!(std::io::stderr(), "handling: {}", one_line(msg));
    ExitCode::from(2)
}

#[cfg(test)]
mod tests {
    use super::{in_cli_terms, three};

    /// The audit's advice names the flags, not the library's options.
    #[test]
    fn the_audit_s_advice_names_the_flags() {
        let e = adrift::Error::UnresolvedDerivative {
            pass: "adjoint",
            moved: 2e-3,
            allowed: 1e-8,
            rtol: 1e-10,
            gain: 1.5,
            events: (0, 0),
            stiff: true,
        };
        let msg = in_cli_terms(&e.to_string());
        for flag in [
            "`--solver explicit`",
            "`--rtol`",
            "`--audit 0.004`",
            "`--audit off`",
        ] {
            assert!(msg.contains(flag), "{flag} not in {msg}");
        }
        assert!(
            !msg.contains("Options::") && !msg.contains("Method::"),
            "{msg}"
        );
    }

    /// A time is printed with its significant digits, however small.
    #[test]
    fn three_significant_digits() {
        assert_eq!(three(2e-5), "2.00e-5");
        assert_eq!(three(0.168094), "0.168");
        assert_eq!(three(10.4247), "10.4");
        assert_eq!(three(0.0), "0");
    }
}
