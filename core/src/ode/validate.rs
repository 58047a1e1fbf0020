//! What a run's inputs must be before the model is evaluated on them: a
//! span, a finite initial state and finite parameters, sorted output times
//! inside the span, a dense output where outputs are asked for, and
//! options that can be meant ([`Options::validate`]).

use super::first_non_finite;
use super::options::{Method, Options};
use crate::Tangent;
use crate::error::Error;

pub(crate) fn check_inputs<const N: usize>(
    span: (f64, f64),
    x0: &[f64; N],
    opts: &Options,
    outputs: &[f64],
    method: Method,
) -> Result<(), Error> {
    opts.validate()?;
    let (t0, t1) = span;
    if !(t0.is_finite() && t1.is_finite() && t1 > t0) {
        return Err(Error::InvalidSpan { t0, t1 });
    }
    if let Some(c) = first_non_finite(x0) {
        return Err(Error::NotFinite {
            what: "initial state",
            t: t0,
            component: c,
        });
    }
    let mut last = t0;
    for &t in outputs {
        if !(t >= last && t <= t1) {
            return Err(Error::InvalidOutputTime { t, t0, t1 });
        }
        last = t;
    }
    if !outputs.is_empty() && !method.has_dense() {
        return Err(Error::InvalidOption(
            "output times need a dense output: Method::Auto, Method::Dopri5 or Method::KenCarp4"
                .into(),
        ));
    }
    Ok(())
}

/// Parameters must be finite: a NaN would otherwise surface far from its
/// cause, or not at all.
pub(crate) fn check_params<P: Tangent>(p: &P) -> Result<(), Error> {
    let flat = crate::flatten(p);
    match flat.iter().position(|v| !v.is_finite()) {
        Some(c) => Err(Error::NotFiniteParameter {
            // A hand-written `Tangent` may name fewer scalars than it has.
            name: (crate::names::<P>("").get(c).cloned())
                .unwrap_or_else(|| format!("component {c}")),
            value: flat[c],
        }),
        None => Ok(()),
    }
}

/// `p` must be the parameters `used` (flattened) bit for bit: derivative
/// passes differentiate the computation that was done, with its values.
pub(crate) fn check_same_params<P: Tangent>(
    p: &P,
    used: &[f64],
    of: &'static str,
) -> Result<(), Error> {
    let given = crate::flatten(p);
    match given
        .iter()
        .zip(used)
        .position(|(a, b)| a.to_bits() != b.to_bits())
    {
        Some(c) => Err(Error::Mismatch {
            what: "parameter",
            of,
            component: c,
            given: given[c],
            used: used[c],
        }),
        None => Ok(()),
    }
}
