//! Error control (Hairer, Nørsett & Wanner, *Solving ODEs I*, §II.4): the
//! embedded estimate `err = √(mean((hΣ eᵢ kᵢ / sc)²))` with
//! `sc = atol + rtol·max(|xₙ|, |xₙ₊₁|)`; a step is accepted when
//! `err ≤ 1`, and the next step is `h·clamp(safety·err^(−1/p), min_factor,
//! max_factor)` (no growth right after a rejection). The initial step is
//! Hairer's `hinit` unless given.

use super::options::Options;
use super::{Rhs, combine};

/// The weighted RMS norm of `v` with scale `atol + rtol·max(|a|, |b|)`.
pub(crate) fn wrms<const N: usize>(
    v: &[f64; N],
    a: &[f64; N],
    b: &[f64; N],
    opts: &Options,
) -> f64 {
    if N == 0 {
        return 0.0;
    }
    let mut s = 0.0;
    for d in 0..N {
        let sc = opts.atol + opts.rtol * a[d].abs().max(b[d].abs());
        // With atol = 0 a component that is 0 has no scale: an error of 0
        // there is no error, any other is infinitely large.
        if v[d] != 0.0 {
            s += (v[d] / sc) * (v[d] / sc);
        }
    }
    (s / N as f64).sqrt()
}

/// The embedded error estimate `h Σᵢ eᵢ kᵢ` of a step's stages `k`.
pub(crate) fn estimate<const N: usize, const S: usize>(
    h: f64,
    e: &[f64; S],
    k: &[[f64; N]; S],
) -> [f64; N] {
    let mut est = [0.0; N];
    for d in 0..N {
        for (i, ki) in k.iter().enumerate() {
            est[d] += h * e[i] * ki[d];
        }
    }
    est
}

/// Hairer's initial step (`hinit` of dopri5.f).
#[allow(clippy::too_many_arguments)]
pub(crate) fn initial_step<M: Rhs<N>, const N: usize>(
    m: &M,
    t0: f64,
    x0: &[f64; N],
    f0: &[f64; N],
    p: &M::P,
    opts: &Options,
    order: u32,
    evals: &mut usize,
) -> f64 {
    let d0 = wrms(x0, x0, x0, opts);
    let d1 = wrms(f0, x0, x0, opts);
    let h0 = if d0 < 1e-5 || d1 < 1e-5 {
        1e-6
    } else {
        0.01 * d0 / d1
    };
    let h0 = h0.min(opts.max_step);
    let x1 = combine(x0, h0, &[1.0], &[*f0]);
    let f1 = m.eval(t0 + h0, &x1, p);
    *evals += 1;
    let mut diff = [0.0; N];
    for d in 0..N {
        diff[d] = f1[d] - f0[d];
    }
    let d2 = wrms(&diff, x0, x0, opts) / h0;
    let dm = d1.max(d2);
    // A state of zeros under pure relative control (atol = 0) has no scale
    // to size a step by: start small and let the controller grow it.
    if !(d0.is_finite() && dm.is_finite()) {
        return h0.min(opts.max_step);
    }
    let h1 = if dm <= 1e-15 {
        (h0 * 1e-3).max(1e-6)
    } else {
        (0.01 / dm).powf(1.0 / f64::from(order + 1))
    };
    (100.0 * h0).min(h1).min(opts.max_step)
}

/// The factor on an accepted step of a method of order `order` with error
/// norm `err ≤ 1`: `safety·err^(−1/order)` within `[min_factor,
/// max_factor]`, and no growth right after a rejection.
pub(crate) fn grow_factor(err: f64, order: u32, rejected_last: bool, opts: &Options) -> f64 {
    let fac = if err == 0.0 {
        opts.max_factor
    } else {
        opts.safety * err.powf(-1.0 / f64::from(order))
    };
    let fac = fac.clamp(opts.min_factor, opts.max_factor);
    if rejected_last { fac.min(1.0) } else { fac }
}

/// The factor on a rejected trial step (`err > 1`): at most `safety·err^(−1/order)`,
/// at least `min_factor`.
pub(crate) fn shrink_factor(err: f64, order: u32, opts: &Options) -> f64 {
    (opts.safety * err.powf(-1.0 / f64::from(order))).max(opts.min_factor)
}
