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
    #[error("`{key}` {reason} (got {value})")]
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

impl Error {
    pub(crate) fn solver(context: &'static str) -> impl FnOnce(adrift::Error) -> Error {
        move |source| Error::Solver { context, source }
    }
}
