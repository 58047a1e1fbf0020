//! Input signals for manoeuvres: a steer (or any input) `u(t, q)` whose
//! parameters `q` — amplitude, frequency, dwell, ramp rate, break times —
//! are differentiable like a model's, with the times where it has kinks.
//!
//! Each signal is piecewise smooth between its [`breakpoints`](Step::breakpoints):
//! `on(segment, t)` is the formula of one segment, extended smoothly beyond
//! it, and `segment(t)` says which segment holds `t`. An integrator that steps
//! onto every breakpoint and evaluates each step's stages with that step's
//! segment (the integrator keeps them before a breakpoint the step ends on) sees a smooth map per
//! step, so its derivatives stay exact across kinks (the guide's "Inputs and
//! breakpoints"). `at(t)` is the signal itself. `new` checks the parameters
//! (`check()`); a signal built field by field (its fields are public, for
//! `Tangent`) that fails `check()` has NaN breakpoints, which the
//! integrator refuses by name.
//!
//! ```
//! use adrift::ode::input::SineWithDwell;
//!
//! // FMVSS 126: 0.7 Hz, 500 ms dwell at the second peak, 90° at the wheel.
//! let s = SineWithDwell::fmvss126(90f64.to_radians()).unwrap();
//! let [start, peak, dwell_end, end] = s.breakpoints();
//! assert_eq!(start, 0.0);
//! assert!((peak - 0.75 / 0.7).abs() < 1e-15 && (dwell_end - peak - 0.5).abs() < 1e-15);
//! assert!((s.at(peak + 0.2) + 90f64.to_radians()).abs() < 1e-15); // held at the second peak
//! assert_eq!(s.at(end + 1.0), 0.0);
//! // d u / d amplitude at t = 0.3 s, on the segment holding 0.3 s:
//! let seg = s.segment(0.3);
//! let (_, (bar_s, _)) = s.on_vjp(seg, 0.3, 1.0);
//! assert!((bar_s.amplitude - (2.0 * std::f64::consts::PI * 0.7 * 0.3).sin()).abs() < 1e-15);
//! ```

use crate::{Error, Tangent, differentiable};
use std::f64::consts::TAU;

/// The segment of `t` among ascending `breakpoints`: the number of them at
/// or before `t` (a breakpoint starts the segment after it).
fn segment_of(breakpoints: &[f64], t: f64) -> usize {
    breakpoints.iter().filter(|&&b| b <= t).count()
}

fn finite(what: &str, x: f64) -> Result<(), Error> {
    if x.is_finite() {
        Ok(())
    } else {
        Err(Error::InvalidInput(format!(
            "{what} is {x}, not a finite number"
        )))
    }
}

fn positive(what: &str, x: f64) -> Result<(), Error> {
    finite(what, x)?;
    if x > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidInput(format!(
            "{what} must be positive, not {x}"
        )))
    }
}

/// A step from 0 to `amplitude` starting at `t0`, rising linearly over
/// `rise` seconds (ISO 7401 asks for a steer rate; a zero rise time is a
/// jump, which no derivative crosses: use a short rise instead).
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct Step {
    pub t0: f64,
    pub rise: f64,
    pub amplitude: f64,
}

#[differentiable]
impl Step {
    /// Segment `0` before the step, `1` on the rise, `2` after it.
    pub fn on(&self, segment: usize, t: f64) -> f64 {
        match segment {
            0 => 0.0,
            1 => self.amplitude * (t - self.t0) / self.rise,
            _ => self.amplitude,
        }
    }

    #[differentiable(skip)]
    pub fn new(t0: f64, rise: f64, amplitude: f64) -> Result<Step, Error> {
        let s = Step {
            t0,
            rise,
            amplitude,
        };
        s.check().map(|()| s)
    }

    /// The start and end of the rise (NaN for a step that fails
    /// [`Step::check`], so an integrator refuses it).
    pub fn breakpoints(&self) -> [f64; 2] {
        if !(self.rise > 0.0) {
            return [f64::NAN, f64::NAN];
        }
        [self.t0, self.t0 + self.rise]
    }

    /// Whether the fields describe a step (for one built field by field).
    #[differentiable(skip)]
    pub fn check(&self) -> Result<(), Error> {
        finite("the step's start time", self.t0)?;
        positive("the step's rise time", self.rise)?;
        finite("the step's amplitude", self.amplitude)
    }

    #[differentiable(skip)]
    pub fn segment(&self, t: f64) -> usize {
        segment_of(&self.breakpoints(), t)
    }

    /// The signal at `t` (NaN if it fails `check()`).
    pub fn at(&self, t: f64) -> f64 {
        let b = self.breakpoints();
        // NaN compares false: an invalid signal's breakpoints.
        if !(b[0] > f64::NEG_INFINITY) {
            return f64::NAN;
        }
        let segment: usize = self.segment(t);
        self.on(segment, t)
    }
}

/// A ramp at `rate` (units per second) from `t0`, held from `t1` on (a slowly
/// increasing steer, a ramp steer).
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct Ramp {
    pub t0: f64,
    pub t1: f64,
    pub rate: f64,
}

#[differentiable]
impl Ramp {
    /// Segment `0` before `t0`, `1` on the ramp, `2` held.
    pub fn on(&self, segment: usize, t: f64) -> f64 {
        match segment {
            0 => 0.0,
            1 => self.rate * (t - self.t0),
            _ => self.rate * (self.t1 - self.t0),
        }
    }

    #[differentiable(skip)]
    pub fn new(t0: f64, t1: f64, rate: f64) -> Result<Ramp, Error> {
        let r = Ramp { t0, t1, rate };
        r.check().map(|()| r)
    }

    /// Whether the fields describe a ramp (for one built field by field).
    #[differentiable(skip)]
    pub fn check(&self) -> Result<(), Error> {
        finite("the ramp's start time", self.t0)?;
        finite("the ramp's end time", self.t1)?;
        finite("the ramp's rate", self.rate)?;
        if self.t1 <= self.t0 {
            return Err(Error::InvalidInput(format!(
                "the ramp ends at {} s, not after its start at {} s",
                self.t1, self.t0
            )));
        }
        Ok(())
    }

    /// The start and end of the ramp (NaN for a ramp that fails
    /// [`Ramp::check`], so an integrator refuses it).
    pub fn breakpoints(&self) -> [f64; 2] {
        if !(self.t1 > self.t0) {
            return [f64::NAN, f64::NAN];
        }
        [self.t0, self.t1]
    }

    #[differentiable(skip)]
    pub fn segment(&self, t: f64) -> usize {
        segment_of(&self.breakpoints(), t)
    }

    /// The signal at `t` (NaN if it fails `check()`).
    pub fn at(&self, t: f64) -> f64 {
        let b = self.breakpoints();
        // NaN compares false: an invalid signal's breakpoints.
        if !(b[0] > f64::NEG_INFINITY) {
            return f64::NAN;
        }
        let segment: usize = self.segment(t);
        self.on(segment, t)
    }
}

/// `cycles` periods of `amplitude · sin(2π f (t − t0))` from `t0`, zero
/// before and after (a one-period sine steer; `cycles` need not be whole).
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct Sine {
    pub t0: f64,
    pub amplitude: f64,
    pub frequency: f64,
    pub cycles: f64,
}

#[differentiable]
impl Sine {
    /// Segment `0` before, `1` the sine, `2` after (held at the end value).
    pub fn on(&self, segment: usize, t: f64) -> f64 {
        match segment {
            0 => 0.0,
            1 => self.amplitude * (TAU * self.frequency * (t - self.t0)).sin(),
            _ => self.amplitude * (TAU * self.cycles).sin(),
        }
    }

    #[differentiable(skip)]
    pub fn new(t0: f64, amplitude: f64, frequency: f64, cycles: f64) -> Result<Sine, Error> {
        let s = Sine {
            t0,
            amplitude,
            frequency,
            cycles,
        };
        s.check().map(|()| s)
    }

    /// Whether the fields describe a sine (for one built field by field).
    #[differentiable(skip)]
    pub fn check(&self) -> Result<(), Error> {
        finite("the sine's start time", self.t0)?;
        finite("the sine's amplitude", self.amplitude)?;
        positive("the sine's frequency", self.frequency)?;
        positive("the sine's number of cycles", self.cycles)?;
        // Its end, t0 + cycles/frequency, must be a time too (a frequency
        // of 1e-310 puts it at infinity, which simulate refused naming
        // this check).
        let end = self.t0 + self.cycles / self.frequency;
        if !end.is_finite() {
            return Err(Error::InvalidInput(format!(
                "the sine ends at t0 + cycles/frequency = {end} (t0 {}, {} cycles at {} Hz): \
                 give a frequency and cycles whose ratio is a finite time",
                self.t0, self.cycles, self.frequency
            )));
        }
        Ok(())
    }

    /// The start and end of the sine (NaN for one that fails
    /// [`Sine::check`], so an integrator refuses it).
    pub fn breakpoints(&self) -> [f64; 2] {
        if !(self.frequency > 0.0 && self.cycles > 0.0) {
            return [f64::NAN, f64::NAN];
        }
        [self.t0, self.t0 + self.cycles / self.frequency]
    }

    #[differentiable(skip)]
    pub fn segment(&self, t: f64) -> usize {
        segment_of(&self.breakpoints(), t)
    }

    /// The signal at `t` (NaN if it fails `check()`).
    pub fn at(&self, t: f64) -> f64 {
        let b = self.breakpoints();
        // NaN compares false: an invalid signal's breakpoints.
        if !(b[0] > f64::NEG_INFINITY) {
            return f64::NAN;
        }
        let segment: usize = self.segment(t);
        self.on(segment, t)
    }
}

/// The FMVSS 126 / UN R140 sine with dwell: `amplitude · sin(2π f (t − t0))`
/// up to the second peak (¾ period), held at `−amplitude` for `dwell`
/// seconds, then the last quarter period, then zero. A positive amplitude
/// steers left first.
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct SineWithDwell {
    pub t0: f64,
    pub amplitude: f64,
    pub frequency: f64,
    pub dwell: f64,
}

#[differentiable]
impl SineWithDwell {
    /// Segments: `0` before, `1` to the second peak, `2` the dwell, `3` the
    /// last quarter, `4` after.
    pub fn on(&self, segment: usize, t: f64) -> f64 {
        match segment {
            0 => 0.0,
            1 => self.amplitude * (TAU * self.frequency * (t - self.t0)).sin(),
            2 => -self.amplitude,
            3 => self.amplitude * (TAU * self.frequency * (t - self.t0 - self.dwell)).sin(),
            _ => 0.0,
        }
    }

    #[differentiable(skip)]
    pub fn new(t0: f64, amplitude: f64, frequency: f64, dwell: f64) -> Result<Self, Error> {
        let s = SineWithDwell {
            t0,
            amplitude,
            frequency,
            dwell,
        };
        s.check().map(|()| s)
    }

    /// Whether the fields describe a sine with dwell (for one built field
    /// by field).
    #[differentiable(skip)]
    pub fn check(&self) -> Result<(), Error> {
        finite("the start time", self.t0)?;
        finite("the amplitude", self.amplitude)?;
        positive("the frequency", self.frequency)?;
        finite("the dwell", self.dwell)?;
        if self.dwell < 0.0 {
            return Err(Error::InvalidInput(format!(
                "the dwell must not be negative, not {}",
                self.dwell
            )));
        }
        // Every breakpoint a finite time: a frequency of 1e-310 puts the
        // peak at infinity, which only the integrator would then refuse.
        let end = self.t0 + 1.0 / self.frequency + self.dwell;
        if !end.is_finite() {
            return Err(Error::InvalidInput(format!(
                "the steer is completed at t0 + 1/frequency + dwell = {end} (t0 {}, {} Hz, dwell \
                 {} s): give a frequency and dwell whose times are finite",
                self.t0, self.frequency, self.dwell
            )));
        }
        Ok(())
    }

    /// The test's own figures: 0.7 Hz, 500 ms dwell, from t = 0.
    #[differentiable(skip)]
    pub fn fmvss126(amplitude: f64) -> Result<Self, Error> {
        SineWithDwell::new(0.0, amplitude, 0.7, 0.5)
    }

    /// Start of steer, the second peak (start of the dwell), its end, and
    /// the completion of steer (COS).
    pub fn breakpoints(&self) -> [f64; 4] {
        // NaN for a steer that fails `check`, so an integrator refuses it.
        if !(self.frequency > 0.0 && self.dwell >= 0.0) {
            return [f64::NAN, f64::NAN, f64::NAN, f64::NAN];
        }
        let peak = self.t0 + 0.75 / self.frequency;
        [
            self.t0,
            peak,
            peak + self.dwell,
            self.t0 + 1.0 / self.frequency + self.dwell,
        ]
    }

    #[differentiable(skip)]
    pub fn segment(&self, t: f64) -> usize {
        segment_of(&self.breakpoints(), t)
    }

    /// The signal at `t` (NaN if it fails `check()`).
    pub fn at(&self, t: f64) -> f64 {
        let b = self.breakpoints();
        // NaN compares false: an invalid signal's breakpoints.
        if !(b[0] > f64::NEG_INFINITY) {
            return f64::NAN;
        }
        let segment: usize = self.segment(t);
        self.on(segment, t)
    }
}

/// A piecewise-linear table (a measured steering trace): `values[i]` at
/// `times[i]`, linear between, held before the first and after the last.
/// Both the values and the times are differentiable.
///
/// ```
/// use adrift::ode::input::{Table, table_on_vjp};
///
/// let trace = Table::new([0.0, 0.5, 1.0], [0.0, 0.1, 0.05]).unwrap();
/// assert!((trace.at(0.75) - 0.075).abs() < 1e-15);
/// // d u(0.75) / d values = the interpolation weights.
/// let (_, (bar, _)) = table_on_vjp(&trace, trace.segment(0.75), 0.75, 1.0);
/// assert_eq!(bar.values, [0.0, 0.5, 0.5]);
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct Table<const N: usize> {
    pub times: [f64; N],
    pub values: [f64; N],
}

impl<const N: usize> Table<N> {
    /// A table with strictly increasing, finite times and finite values.
    pub fn new(times: [f64; N], values: [f64; N]) -> Result<Self, Error> {
        let t = Table { times, values };
        t.check().map(|()| t)
    }

    /// Whether the fields describe a table (for one built field by field).
    pub fn check(&self) -> Result<(), Error> {
        let (times, values) = (&self.times, &self.values);
        if N < 2 {
            return Err(Error::InvalidInput(
                "a table needs at least two points".into(),
            ));
        }
        for (i, (&t, &v)) in times.iter().zip(values).enumerate() {
            finite(&format!("time {i}"), t)?;
            finite(&format!("value {i}"), v)?;
            if i > 0 && t <= times[i - 1] {
                return Err(Error::InvalidInput(format!(
                    "times must increase: time {i} ({t} s) is not after time {} ({} s)",
                    i - 1,
                    times[i - 1]
                )));
            }
        }
        Ok(())
    }

    /// The times (NaN if they do not increase, so an integrator refuses
    /// the table; [`table_breakpoints`] is the same, differentiable).
    pub fn breakpoints(&self) -> [f64; N] {
        table_breakpoints(self)
    }

    pub fn segment(&self, t: f64) -> usize {
        segment_of(&self.times, t)
    }

    pub fn at(&self, t: f64) -> f64 {
        table_on(self, self.segment(t), t)
    }
}

/// The formula of segment `segment` of `table`: `0` before the first time
/// (held), `i` between times `i − 1` and `i`, `N` after the last (held). (A
/// free function: the macro takes const parameters on functions, not on
/// `impl` blocks.)
#[differentiable]
pub fn table_on<const N: usize>(table: &Table<N>, segment: usize, t: f64) -> f64 {
    if segment == 0 {
        return table.values[0];
    }
    if segment >= N {
        return table.values[N - 1];
    }
    let (t0, t1) = (table.times[segment - 1], table.times[segment]);
    let w = (t - t0) / (t1 - t0);
    table.values[segment - 1] * (1.0 - w) + table.values[segment] * w
}

/// The table's value at `t` (its segment chosen by `t`), differentiable: a
/// model reads a measured trace with `table_at(&p.trace, t)` and declares
/// `table_breakpoints(&p.trace)` as its breakpoints.
///
/// ```
/// use adrift::ode::input::{Table, table_at, table_at_jvp};
///
/// let trace = Table::new([0.0, 1.0], [0.0, 2.0]).unwrap();
/// assert_eq!(table_at(&trace, 0.25), 0.5);
/// // Moving the second time to 1 + ε lowers the slope: d u(0.25)/d t₁ = −0.5.
/// let dt = Table { times: [0.0, 1.0], values: [0.0, 0.0] };
/// assert!((table_at_jvp(&trace, 0.25, &dt, 0.0).1 + 0.5).abs() < 1e-15);
/// ```
#[differentiable]
pub fn table_at<const N: usize>(table: &Table<N>, t: f64) -> f64 {
    let segment: usize = table.segment(t);
    table_on::<N>(table, segment, t)
}

/// A table's breakpoints, its times — NaN if they do not increase (a table
/// built field by field that fails [`Table::check`]), so an integrator
/// refuses it rather than integrate a trace that goes back in time. A model
/// reading `p.trace` declares `table_breakpoints(&p.trace)`.
///
/// ```
/// use adrift::ode::input::{Table, table_breakpoints};
/// let good = Table::new([0.0, 1.0, 2.0], [0.0, 1.0, 0.0]).unwrap();
/// assert_eq!(table_breakpoints(&good), [0.0, 1.0, 2.0]);
/// let bad = Table { times: [0.0, 2.0, 1.0], values: [0.0; 3] };
/// assert!(table_breakpoints(&bad).iter().all(|t| t.is_nan()));
/// ```
#[differentiable]
pub fn table_breakpoints<const N: usize>(table: &Table<N>) -> [f64; N] {
    let mut ok = true;
    for i in 1..N {
        if !(table.times[i] > table.times[i - 1]) {
            ok = false;
        }
    }
    let mut out = table.times;
    if !ok {
        for i in 0..N {
            out[i] = f64::NAN;
        }
    }
    out
}
