//! What can go wrong in a handling study: a vehicle file that cannot be
//! read or is not physical, or a simulation or steady state that fails.
//! Every message is one line and names what to fix.

use std::path::PathBuf;

/// The errors of `adrift-vehicle`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The vehicle file could not be read or written.
    #[error("{path}: {reason}")]
    Io { path: PathBuf, reason: String },
    /// The vehicle file is not valid TOML in the vehicle schema (unknown
    /// or missing key, wrong type).
    #[error("{origin}: {reason}")]
    Parse { origin: String, reason: String },
    /// A value is out of its physical range.
    #[error("`{key}` {reason} (got {})", num(*value))]
    Invalid {
        key: String,
        reason: &'static str,
        value: f64,
    },
    /// An argument of a manoeuvre or study is out of range.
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

/// A number for a message: plain where that reads well, in exponent
/// notation when tiny or huge (never 300 digits).
///
/// ```
/// use adrift_vehicle::error::num;
/// assert_eq!(num(-1.0), "-1");
/// assert_eq!(num(1e-300), "1e-300");
/// assert_eq!(num(f64::NAN), "NaN");
/// ```
pub fn num(x: f64) -> String {
    let a = x.abs();
    if x == 0.0 || !x.is_finite() || (1e-4..1e7).contains(&a) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

impl Error {
    pub(crate) fn solver(context: &'static str) -> impl FnOnce(adrift::Error) -> Error {
        move |source| Error::Solver { context, source }
    }
}
