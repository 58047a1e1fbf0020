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
