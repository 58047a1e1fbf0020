//! What can go wrong in a handling study: a vehicle file that cannot be
//! read or is not physical, or a simulation or steady state that fails.
//! Every message is one short line and names what to fix: text that came
//! from the user (a path, a key, a TOML error quoting the file) is cut to
//! [`MAX_ECHO`] characters with control characters escaped, and numbers
//! have a few significant digits ([`num`]).

use std::path::PathBuf;

pub use adrift::num;

/// The errors of `adrift-vehicle`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file could not be read or written.
    #[error("{}: {}", clip(&path.display().to_string()), clip(reason))]
    Io { path: PathBuf, reason: String },
    /// The vehicle file is not valid TOML in the vehicle schema (unknown
    /// or missing key, wrong type).
    #[error("{}: {}", clip(origin), clip(reason))]
    Parse { origin: String, reason: String },
    /// A vehicle value is outside its physical range (the value as
    /// written, every digit: `150.000001` must not read as `150`).
    #[error("`{key}` must be {range} (got {})", exact(*value))]
    Invalid {
        key: String,
        /// What is physical, e.g. "in [1, 1e5] kg".
        range: &'static str,
        value: f64,
    },
    /// The vehicle's fastest mode is beyond what the integrators follow
    /// ([`crate::file::MAX_RATE`]).
    #[error(
        "the car's fastest mode has a rate of {} 1/s, beyond the {} 1/s the integrators follow: \
         raise speed, mass or yaw_inertia, or lower the tyres' cornering stiffness (B·C·μ) or rear_scale",
        num(*rate),
        num(crate::file::MAX_RATE)
    )]
    TooStiff { rate: f64 },
    /// An argument of a manoeuvre or study is out of range, or a result
    /// cannot be computed for it (the message says why, and what to do).
    #[error("{0}")]
    Argument(String),
    /// Measured data too large to weigh: the channel's sum of squares
    /// overflows `f64` (its RMS, the default weight's scale, is infinite).
    #[error(
        "the `{channel}` data are too large to fit: {} at sample {sample} makes their sum of \
         squares overflow (f64 ends near 1.8e308); check the column's units",
        exact(*value)
    )]
    DataOverflow {
        channel: String,
        /// The largest value (in magnitude) and its sample, from 1.
        value: f64,
        sample: usize,
    },
    /// Bounds whose range `hi − lo` overflows `f64`: no change of variable
    /// maps them.
    #[error(
        "the bounds of `{name}`, [{}, {}], span a range that overflows f64 (hi − lo is infinite): \
         give a narrower range",
        exact(*lo),
        exact(*hi)
    )]
    BoundsOverflow { name: String, lo: f64, hi: f64 },
    /// The data carry no information on the parameters: the model's
    /// outputs on this run do not depend on them at all.
    #[error("the data carry no information on {params}: {why}")]
    NoInformation { params: String, why: String },
    /// An operating point outside what a tyre file (or the model) takes,
    /// the value with every digit that shows why.
    #[error("{what} {} is outside {range}", with_unit(*value, unit))]
    OutOfRange {
        what: &'static str,
        unit: &'static str,
        value: f64,
        /// The range as written, e.g. "the file's range [0, 18000] N".
        range: String,
    },
    /// A steady state the car cannot hold: beyond its grip.
    #[error("{0}")]
    CannotHold(String),
    /// A run whose solver would take more steps than allowed, estimated up
    /// front from the car's fastest mode.
    #[error(
        "{what} would take about {} solver steps ({why}), more than the {max_steps} it may take: {fix}",
        num(needed.ceil())
    )]
    TooManySteps {
        what: &'static str,
        needed: f64,
        max_steps: usize,
        why: String,
        fix: String,
    },
    /// A double-track car whose fastest mode at straight running is beyond
    /// what the integrators follow ([`crate::file::MAX_RATE`]), refused up
    /// front: its cost would be the solver's steps (an explicit step per
    /// `2/|λ|` s; an implicit solver meets the same mode in every Newton
    /// solve), and a PKY4 of 1e300 ground a step steer for a minute.
    #[error(
        "the car's fastest mode going straight has a rate of {} 1/s, beyond the {} 1/s the \
         integrators follow (an explicit solver would take about {} steps per second of motion): \
         {cause}",
        num(*rate),
        num(crate::file::MAX_RATE),
        num(*rate / crate::manoeuvre::STABLE_STEP)
    )]
    StiffCar { rate: f64, cause: String },
    /// An input larger than the crate computes within its budget (about
    /// 10 s and 1 GB on a 2-core machine): refused before the work, with
    /// its size, the limit and what it would cost.
    #[error(
        "{} has {count} {unit}, more than the {limit} allowed: {why}",
        clip(what)
    )]
    TooLarge {
        /// The input, e.g. "x.tir" or "--ay".
        what: String,
        count: u64,
        limit: u64,
        /// What is counted, e.g. "bytes", "keys", "values".
        unit: &'static str,
        /// Why the limit, and the cost or the way round it.
        why: String,
    },
    /// A computation whose model calls pass its budget (each evaluation of
    /// the right-hand side, and each direction of a JVP or pullback):
    /// refused up front when its typical cost already would (`spent`
    /// false), or stopped once it has spent the budget (`spent` true).
    #[error(
        "{what} {} {} model calls, more than its budget of {} (about {} s): {why}",
        if *spent { "stopped after" } else { "would take about" },
        num(*calls as f64),
        num(*budget as f64),
        num(*budget as f64 * crate::identify::SECONDS_PER_CALL)
    )]
    OverBudget {
        what: &'static str,
        calls: u64,
        budget: u64,
        spent: bool,
        /// Why, and what to do.
        why: String,
    },
    /// The integrator or Newton's method failed.
    #[error("{context}: {source}")]
    Solver {
        context: &'static str,
        #[source]
        source: adrift::Error,
    },
}

/// A number exactly as it reads back (shortest round trip), in exponent
/// notation when tiny or huge, so never 300 digits.
///
/// ```
/// use adrift_vehicle::error::exact;
/// assert_eq!(exact(150.000001), "150.000001");
/// assert_eq!(exact(5e-324), "5e-324");
/// assert_eq!(exact(-1.0), "-1");
/// ```
pub fn exact(x: f64) -> String {
    let a = x.abs();
    if x == 0.0 || !x.is_finite() || (1e-4..1e7).contains(&a) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// [`exact`] with its unit, if any (`18000.001 N`, `0.6`).
fn with_unit(x: f64, unit: &str) -> String {
    if unit.is_empty() {
        exact(x)
    } else {
        format!("{} {unit}", exact(x))
    }
}

/// How many characters of user-supplied text a message echoes.
pub const MAX_ECHO: usize = 160;

/// User text fit for a one-line message: control characters (a newline in
/// a path) escaped, and cut to [`MAX_ECHO`] characters with `…`.
///
/// ```
/// use adrift_vehicle::error::clip;
/// assert_eq!(clip("car.toml"), "car.toml");
/// assert_eq!(clip("a\nb"), "a\\nb");
/// assert_eq!(clip(&"x".repeat(1000)).chars().count(), 161);
/// ```
pub fn clip(text: &str) -> String {
    clip_to(text, MAX_ECHO)
}

/// [`clip`] to `max` characters.
///
/// ```
/// assert_eq!(adrift_vehicle::error::clip_to("a\tbcd", 3), "a\\tb…");
/// ```
pub fn clip_to(text: &str, max: usize) -> String {
    let mut out = String::new();
    for (n, c) in text.chars().enumerate() {
        if n == max {
            out.push('…');
            break;
        }
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

impl Error {
    pub(crate) fn solver(context: &'static str) -> impl FnOnce(adrift::Error) -> Error {
        move |source| Error::Solver { context, source }
    }
}
