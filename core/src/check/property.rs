//! Property checks over ranges of inputs: the runner behind
//! `#[differentiable(check(..))]`, which writes a `#[test]` drawing points
//! from the ranges it is given and running [`super::gradient`] (finite
//! differences, the dot-product identity, bit-equal primals) at each.
//!
//! The draws are deterministic: the seed comes from the function's name
//! (or `ADRIFT_CHECK_SEED`), so a failure comes back on every run until it
//! is fixed, and the message gives the point in full digits. The number of
//! points is the attribute's `cases` (256 by default) or `ADRIFT_CHECK_CASES`.

use super::{CheckError, Report};
use crate::Tangent;
use std::fmt::Write as _;

/// Points per property unless `cases = n` or `ADRIFT_CHECK_CASES` say otherwise.
pub const CASES: usize = 256;

/// Fewer finite-difference comparisons than this share of the points (the
/// rest straddled kinks or branch switches) fails the property: the check
/// would hardly have looked at the derivative.
const MIN_COMPARED: f64 = 0.5;

/// One property check: the points drawn so far and what was compared.
///
/// This is what `#[differentiable(check(..))]` writes a test around; it
/// can be driven by hand for a function the attribute cannot stand on:
///
/// ```
/// use adrift::check::Property;
/// use adrift::differentiable;
///
/// #[differentiable]
/// fn drag(v: f64, cd: f64) -> f64 {
///     0.5 * 1.2 * cd * v * v.abs()
/// }
///
/// let mut p = Property::new("drag", 64);
/// while p.next_case() {
///     let v: f64 = p.uniform("v", 1.0..60.0, true);
///     let cd: f64 = p.uniform("cd", 0.2..0.5, true);
///     p.gradient(
///         (v, cd),
///         |x: &(f64, f64)| drag(x.0, x.1),
///         |x: &(f64, f64), d: &(f64, f64)| drag_jvp(x.0, x.1, d.0, d.1),
///         |x: &(f64, f64), w: &f64| drag_vjp(x.0, x.1, *w),
///     );
/// }
/// assert_eq!(p.compared(), 64);
/// ```
pub struct Property {
    function: &'static str,
    seed: u64,
    total: usize,
    case: usize,
    state: u64,
    drawn: Vec<Drawn>,
    /// The current point's direction, flattened as the slots.
    direction: Vec<f64>,
    compared: usize,
    /// Points without a result to check (an `Option` function's `None`).
    skipped: usize,
    /// How many points failed, and the worst failure (how far past its
    /// tolerance, and its message).
    failed: usize,
    worst: Option<(f64, String)>,
    /// The verdict was given (all points done).
    finished: bool,
}

/// One argument's value at the current point.
struct Drawn {
    names: Vec<String>,
    values: Vec<f64>,
    /// Each scalar's scale: the magnitude of the range it was drawn from
    /// (`max(|lo|, |hi|)`), or 1 for one given.
    scales: Vec<f64>,
    /// Differentiated (a slot in the companions), not held constant.
    slot: bool,
}

impl Property {
    /// A property of `function` over `cases` points (`ADRIFT_CHECK_CASES`
    /// overrides the count, `ADRIFT_CHECK_SEED` the seed).
    pub fn new(function: &'static str, cases: usize) -> Self {
        let env = |k: &str| {
            std::env::var(k)
                .ok()
                .and_then(|v| v.trim().parse::<u64>().ok())
        };
        let total = env("ADRIFT_CHECK_CASES").map_or(cases, |n| n as usize);
        // FNV-1a of the name: a fixed seed per function, different between
        // functions.
        let named = function.bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        });
        let seed = env("ADRIFT_CHECK_SEED").unwrap_or(named);
        Property {
            function,
            seed,
            total,
            case: 0,
            state: seed,
            drawn: Vec::new(),
            direction: Vec::new(),
            compared: 0,
            skipped: 0,
            failed: 0,
            worst: None,
            finished: false,
        }
    }

    /// Starts the next point; `false` when all are done. Panics then if
    /// too few points compared against finite differences.
    #[track_caller]
    pub fn next_case(&mut self) -> bool {
        if self.case == self.total {
            self.finish();
            return false;
        }
        self.case += 1;
        self.drawn.clear();
        self.direction.clear();
        self.state = self.seed ^ (self.case as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        true
    }

    /// How many points compared the JVP against finite differences so far
    /// (the others straddled a kink or a branch switch, or were skipped).
    pub fn compared(&self) -> usize {
        self.compared
    }

    /// Skips the current point: the function has no result there (an
    /// `Option` function's `None`). Skipped points count against the share
    /// that must be compared.
    pub fn skip(&mut self) {
        self.skipped += 1;
    }

    /// An argument with every scalar uniform in `range` (passive fields at
    /// their zero). `slot`: differentiated, not held constant.
    #[track_caller]
    pub fn uniform<T: Tangent>(&mut self, arg: &str, range: std::ops::Range<f64>, slot: bool) -> T {
        let (lo, hi) = (range.start, range.end);
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            panic!(
                "check of `{}`: `{arg} = {lo:?}..{hi:?}` is not a range of finite numbers with \
                 start < end",
                self.function
            );
        }
        let values: Vec<f64> = (0..T::DIM).map(|_| self.draw(lo, hi)).collect();
        let mut x = T::zero();
        x.assign_flat(&values);
        self.record(arg, &x, slot, vec![lo.abs().max(hi.abs()); T::DIM]);
        x
    }

    /// An argument at `base`, with each scalar that declares a range
    /// (`#[tangent(range = lo..hi)]`) drawn from it.
    #[track_caller]
    pub fn around<T: Tangent>(&mut self, arg: &str, base: T, slot: bool) -> T {
        let (x, scales) = self.ranged(arg, base, false);
        self.record(arg, &x, slot, scales);
        x
    }

    /// An argument given no value: every scalar drawn from the range its
    /// type declares, the passive fields at their zero. Panics, naming the
    /// scalar, if one has none.
    #[track_caller]
    pub fn declared<T: Tangent>(&mut self, arg: &str, slot: bool) -> T {
        let (x, scales) = self.ranged(arg, T::zero(), true);
        self.record(arg, &x, slot, scales);
        x
    }

    #[track_caller]
    fn ranged<T: Tangent>(&mut self, arg: &str, base: T, every: bool) -> (T, Vec<f64>) {
        let mut ranges = Vec::with_capacity(T::DIM);
        T::ranges(&mut ranges);
        let names = crate::names::<T>(arg);
        let mut values = crate::flatten(&base);
        let mut scales = vec![1.0; values.len()];
        for (((v, r), name), scale) in values.iter_mut().zip(&ranges).zip(&names).zip(&mut scales) {
            match *r {
                Some((lo, hi)) if lo.is_finite() && hi.is_finite() && lo < hi => {
                    *v = self.draw(lo, hi);
                    *scale = lo.abs().max(hi.abs());
                }
                Some((lo, hi)) => panic!(
                    "check of `{}`: `{name}` declares `range = {lo:?}..{hi:?}`, which is not a \
                     range of finite numbers with start < end",
                    self.function
                ),
                None if every => panic!(
                    "check of `{}` has no value for `{arg}`, and `{name}` declares no range: give \
                     one in the attribute (`check({arg} = <a value or lo..hi>)`) or put \
                     `#[tangent(range = lo..hi)]` on that field",
                    self.function
                ),
                None => {}
            }
        }
        let mut x = base;
        x.assign_flat(&values);
        (x, scales)
    }

    fn record<T: Tangent>(&mut self, arg: &str, x: &T, slot: bool, scales: Vec<f64>) {
        self.drawn.push(Drawn {
            names: crate::names::<T>(arg),
            values: crate::flatten(x),
            scales,
            slot,
        });
    }

    /// splitmix64, mapped to `[lo, hi)`.
    fn draw(&mut self, lo: f64, hi: f64) -> f64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        let u = (z >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * u
    }

    /// Checks the companions at the point `x` (the differentiated
    /// arguments, packed as the VJP returns their cotangents), along a
    /// random direction scaled to `x` and a random cotangent. A failure is
    /// recorded; when all points are done, [`Property::next_case`] panics
    /// with the worst one: its point, direction and worst component.
    #[track_caller]
    pub fn gradient<X: Tangent, R: Tangent>(
        &mut self,
        x: X,
        f: impl Fn(&X) -> R,
        jvp: impl Fn(&X, &X) -> (R, R),
        vjp: impl Fn(&X, &R) -> (R, X),
    ) {
        let y = crate::flatten(&f(&x));
        if let Some(i) = y.iter().position(|v| !v.is_finite()) {
            // (`check(..)` labels the lengths it draws slices at.)
            let short = if self.function.contains("(slices of 1)") {
                ", or draw slices of two or more elements (`min_len = 2` in `check(..)`)"
            } else {
                ""
            };
            let what = format!(
                "`{}` is {} here: the ranges reach outside the function's domain; narrow them{short}",
                self.output_names::<R>()[i],
                y[i]
            );
            self.fail(f64::INFINITY, &what);
            return;
        }
        // The direction's components are scaled to the point's, with a
        // floor of a tenth of the component's range (or 0.1 where it has
        // none): a parameter of 3e-5 is stepped at its own scale, not by
        // 0.1 into a region where the function is not defined.
        let mut scales: Vec<f64> = (self.drawn.iter().filter(|d| d.slot))
            .flat_map(|d| d.scales.iter().copied())
            .collect();
        if scales.len() != X::DIM {
            scales = vec![1.0; X::DIM];
        }
        let v = X::read_flat(
            &crate::flatten(&x)
                .iter()
                .zip(&scales)
                .map(|(xi, s)| self.draw(-1.0, 1.0) * xi.abs().max(0.1 * s))
                .collect::<Vec<_>>(),
        );
        let w = R::read_flat(
            &(0..R::DIM)
                .map(|_| self.draw(-1.0, 1.0))
                .collect::<Vec<_>>(),
        );
        self.direction = crate::flatten(&v);
        let report = super::gradient(&f, &jvp, &vjp, &x, &v, &w);
        if report.fd_smooth {
            self.compared += 1;
        }
        if let Err(e) = report.result() {
            let why = self.explain(&e, &report, &x, &v, &w, &f, &jvp, &vjp);
            // How far past its tolerance, to keep the worst point.
            let severity = match e {
                CheckError::FiniteDifference { error, tolerance } => error / tolerance,
                CheckError::DotProduct { relative, .. } => relative / super::DOT_RTOL,
                CheckError::Primal | CheckError::NotFinite => f64::INFINITY,
            };
            self.fail(severity, &format!("{e}\n  {why}"));
        }
    }

    fn output_names<R: Tangent>(&self) -> Vec<String> {
        crate::names::<R>(self.function)
    }

    /// Where the failure is: the output component furthest from finite
    /// differences, the input component whose cotangent breaks the
    /// dot-product identity, or the output whose primal bits differ.
    #[allow(clippy::too_many_arguments)]
    fn explain<X: Tangent, R: Tangent>(
        &self,
        e: &CheckError,
        report: &Report,
        x: &X,
        v: &X,
        w: &R,
        f: &impl Fn(&X) -> R,
        jvp: &impl Fn(&X, &X) -> (R, R),
        vjp: &impl Fn(&X, &R) -> (R, X),
    ) -> String {
        let outs = self.output_names::<R>();
        let worst =
            |d: &[f64]| (0..d.len()).fold(0, |k, i| if d[i].abs() > d[k].abs() { i } else { k });
        match e {
            CheckError::FiniteDifference { .. } | CheckError::NotFinite => {
                let d: Vec<f64> = report
                    .fd
                    .iter()
                    .zip(&report.jvp)
                    .map(|(a, b)| {
                        if (a - b).is_nan() {
                            f64::INFINITY
                        } else {
                            a - b
                        }
                    })
                    .collect();
                let i = worst(&d);
                format!(
                    "worst component: `{}`: JVP {}, central difference {}",
                    outs[i], report.jvp[i], report.fd[i]
                )
            }
            CheckError::DotProduct { .. } => {
                // (Jᵀw)ᵢ against ⟨J·eᵢ, w⟩, one JVP per input scalar.
                let bar = crate::flatten(&vjp(x, w).1);
                let d: Vec<f64> = X::basis()
                    .zip(&bar)
                    .map(|(e, b)| jvp(x, &e).1.dot(w) - b)
                    .collect();
                let i = worst(&d);
                let ins = self.slot_names();
                format!(
                    "worst component: the cotangent of `{}`: VJP {}, transposed JVP {}",
                    ins.get(i).map_or("?", String::as_str),
                    bar[i],
                    bar[i] + d[i]
                )
            }
            CheckError::Primal => {
                let y = crate::flatten(&f(x));
                let (y1, y2) = (crate::flatten(&jvp(x, v).0), crate::flatten(&vjp(x, w).0));
                let i = (0..y.len())
                    .find(|&i| {
                        y[i].to_bits() != y1[i].to_bits() || y[i].to_bits() != y2[i].to_bits()
                    })
                    .unwrap_or(0);
                format!(
                    "worst component: `{}`: f {:?}, JVP's primal {:?}, VJP's primal {:?}",
                    outs[i], y[i], y1[i], y2[i]
                )
            }
        }
    }

    fn slot_names(&self) -> Vec<String> {
        self.drawn
            .iter()
            .filter(|d| d.slot)
            .flat_map(|d| d.names.iter().cloned())
            .collect()
    }

    /// Records a failure at the current point, keeping the worst.
    fn fail(&mut self, severity: f64, what: &str) {
        self.failed += 1;
        if self.worst.as_ref().is_some_and(|(s, _)| *s >= severity) {
            return;
        }
        let mut point = String::new();
        for d in &self.drawn {
            for (n, v) in d.names.iter().zip(&d.values) {
                let _ = write!(point, " {n} = {v:?},");
            }
        }
        point.pop();
        let mut direction = String::new();
        for (n, v) in self.slot_names().iter().zip(&self.direction) {
            let _ = write!(direction, " {n} = {v:?},");
        }
        direction.pop();
        if !direction.is_empty() {
            direction = format!("\n  direction:{direction}");
        }
        let message = format!("point {}:\n  {what}\n  point:{point}{direction}", self.case);
        self.worst = Some((severity, message));
    }

    #[track_caller]
    fn finish(&mut self) {
        self.finished = true;
        if let Some((_, worst)) = &self.worst {
            panic!(
                "derivative check of `{}` failed at {} of {} points (ADRIFT_CHECK_SEED={} \
                 reproduces it); the worst is {worst}",
                self.function, self.failed, self.total, self.seed
            );
        }
        if self.total == 0 {
            panic!(
                "derivative check of `{}` has no points to check: `cases` (or \
                 ADRIFT_CHECK_CASES) is 0",
                self.function
            );
        }
        let need = (MIN_COMPARED * self.total as f64).ceil() as usize;
        if self.compared < need && self.skipped > 0 {
            panic!(
                "derivative check of `{}`: finite differences were compared at only {} of {} \
                 points ({} had no result, `None`; at the others the stencil straddled a kink or \
                 a branch switch); choose ranges where the function has a result, so the check \
                 looks at the derivative",
                self.function, self.compared, self.total, self.skipped
            );
        }
        if self.compared < need {
            panic!(
                "derivative check of `{}`: finite differences were compared at only {} of {} \
                 points (at the others the stencil straddled a kink or a branch switch); narrow \
                 the ranges to where the function is smooth, so the check looks at the derivative",
                self.function, self.compared, self.total
            );
        }
    }
}

/// A property dropped before its last point (a loop of its own that never
/// sees `next_case` return `false`) still gives its verdict: failures are
/// never lost.
impl Drop for Property {
    fn drop(&mut self) {
        if !self.finished && !std::thread::panicking() {
            self.finish();
        }
    }
}
