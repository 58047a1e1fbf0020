//! Bounds as a change of variable, shared by [`crate::fit`] and
//! [`crate::optimise`]: a parameter in `[lo, hi]` is
//! `θ = lo + (hi − lo)(1 + sin z)/2` of an unbounded `z`.
//!
//! The sine reaches a bound at a finite `z` (±π/2) where `dθ/dz = 0`, so an
//! optimum on a bound is a stationary point in `z` that a quasi-Newton or
//! Gauss–Newton method converges to like any other (a logistic would put it
//! at infinity and have the method crawl there). A start exactly on a bound
//! would be stationary too, so starts are moved [`INSIDE`] of the range in.

/// How far inside its bounds a start is moved, as a fraction of the range.
pub(crate) const INSIDE: f64 = 1e-6;

/// `θ(z)` and `dθ/dz` for a bounded or free parameter.
pub(crate) fn transform(z: f64, bounds: Option<(f64, f64)>) -> (f64, f64) {
    match bounds {
        None => (z, 1.0),
        Some((lo, hi)) => (
            (lo + (hi - lo) * (1.0 + z.sin()) / 2.0).clamp(lo, hi),
            (hi - lo) * z.cos() / 2.0,
        ),
    }
}

/// The `z` of a value, moved [`INSIDE`] its bounds first.
pub(crate) fn inverse(theta: f64, bounds: Option<(f64, f64)>) -> f64 {
    match bounds {
        None => theta,
        Some((lo, hi)) => {
            let inside = theta.clamp(lo + INSIDE * (hi - lo), hi - INSIDE * (hi - lo));
            (2.0 * (inside - lo) / (hi - lo) - 1.0)
                .clamp(-1.0, 1.0)
                .asin()
        }
    }
}

/// Whether `theta` is within `tol` of the range from one of its bounds.
#[cfg(feature = "fit")]
pub(crate) fn on_bound(theta: f64, bounds: Option<(f64, f64)>, tol: f64) -> bool {
    bounds.is_some_and(|(lo, hi)| theta - lo <= tol * (hi - lo) || hi - theta <= tol * (hi - lo))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_slope() {
        let b = Some((2.0, 5.0));
        for theta in [2.5, 3.0, 4.9] {
            let (back, _) = transform(inverse(theta, b), b);
            assert!((back - theta).abs() < 1e-12);
        }
        // The slope is the derivative of the value.
        let (z, h) = (0.3, 1e-6);
        let (_, d) = transform(z, b);
        let fd = (transform(z + h, b).0 - transform(z - h, b).0) / (2.0 * h);
        assert!((d - fd).abs() < 1e-8);
        // A start on a bound is moved inside, where the slope is not 0.
        let (at, slope) = transform(inverse(2.0, b), b);
        assert!(at > 2.0 && slope.abs() > 1e-4);
        #[cfg(feature = "fit")]
        assert!(on_bound(at, b, 1e-4) && !on_bound(3.0, b, 1e-4));
    }
}
