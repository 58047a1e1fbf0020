//! ISO 7401's frequency response from the linearisation at straight
//! running: the yaw-rate and lateral-acceleration gain and phase against the
//! road-wheel steer at any frequency, the resonance frequency, the
//! peak-to-steady gain ratio and the phase lags at 1 Hz — each with its
//! exact gradient with respect to every vehicle parameter, for any
//! [`Model`] (the single-track car, or the four-wheel car with roll).
//!
//! At the straight-running steady state `x*` (`f(x*, 0, p) = 0`: `x* = 0`
//! for a symmetric car) the Jacobian `A = f_x` and input vector `b = f_δ`
//! give `H(jω) = c (jωI − A)⁻¹ b` for the yaw rate (`c = e_r`) and the
//! lateral velocity; the lateral acceleration is `jω H_v + U H_r`. With
//! `y = M⁻¹ b` and `z = M⁻ᵀ c` (`M = jωI − A`), `dH = zᵀ (dA y + db)`, and
//! `∇_p (wᵀ (f_x v + f_δ s))` is one Hessian-vector product of the model
//! (real and imaginary parts: four), chained through `x*(p)` by the
//! implicit function theorem.
//!
//! The resonance is where `∂G/∂ω = 0` (`G` the yaw-rate gain), with
//! `∂H/∂ω = −j cᵀ M⁻² b` and `∂²H/∂ω² = −2 cᵀ M⁻³ b`: a grid to 5 Hz, then
//! Newton; its gradient by the implicit function theorem,
//! `dω*/dp = −∂_p(∂_ω G) / ∂²_ω G`, and the peak's by the envelope
//! theorem. A car whose gain only falls with frequency has no resonance
//! (`None`), and its peak ratio is 1.
//!
//! `frequency::frequency_point` measures the same curves in the time domain
//! (sine runs of the nonlinear model); at small amplitude the two agree
//! (`vehicle/tests/frequency.rs`).

use crate::car::{Model, SingleTrack};
use crate::circular::{add, jacobian, solve, steady};
use crate::error::{Error, num};
use crate::single_track::Vehicle;
use adrift::Tangent;
use nalgebra::{Complex, DMatrix, DVector};
use std::f64::consts::TAU;

type C = Complex<f64>;

/// A complex quantity and its gradient as (real part's, imaginary part's).
type WithGradient<P> = (C, (P, P));

/// Gain and phase of one response at one frequency, with their gradients
/// with respect to the vehicle's parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Response<P = Vehicle> {
    /// `|H|`: 1/s for the yaw rate, (m/s²)/rad for the lateral acceleration.
    pub gain: f64,
    /// `arg H`, rad in (−π, π]; negative: the response lags the steer.
    pub phase: f64,
    pub d_gain: P,
    pub d_phase: P,
}

/// The yaw-rate and lateral-acceleration responses at one frequency.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point<P = Vehicle> {
    /// Hz.
    pub frequency: f64,
    pub yaw_rate: Response<P>,
    pub lateral_accel: Response<P>,
}

/// A car linearised at straight running, checked once: what every
/// frequency reuses. [`Linearised`] is the single-track car's.
#[derive(Clone, Debug)]
pub struct LinearisedModel<M: Model<N>, const N: usize> {
    car: M::P,
    x: [f64; N],
    j: DMatrix<f64>,
    a: DMatrix<C>,
    b: DVector<C>,
}

/// The single-track car linearised at straight running.
pub type Linearised = LinearisedModel<SingleTrack, 2>;

/// A complex vector as its real and imaginary parts.
fn parts<const N: usize>(v: &DVector<C>) -> ([f64; N], [f64; N]) {
    let (mut re, mut im) = ([0.0; N], [0.0; N]);
    for i in 0..N {
        (re[i], im[i]) = (v[i].re, v[i].im);
    }
    (re, im)
}

impl<M: Model<N>, const N: usize> LinearisedModel<M, N> {
    /// `car` linearised at its straight-running steady state; an error for
    /// a car outside the physical ranges, or one that is not stable going
    /// straight (a linear mode grows: it has no frequency response).
    ///
    /// ```
    /// use adrift_vehicle::{single_track::Vehicle, transfer::Linearised};
    /// let lin = Linearised::of(&Vehicle::sedan()).unwrap();
    /// let p = lin.at(1.0).unwrap();
    /// assert!(p.yaw_rate.phase < 0.0); // the yaw rate lags the steer at 1 Hz
    /// assert!(p.yaw_rate.d_phase.yaw_inertia < 0.0); // a larger inertia lags more
    /// ```
    pub fn of(car: &M::P) -> Result<Self, Error> {
        M::validate(car)?;
        let x = steady::<M, N>([0.0; N], 0.0, car).map_err(|e| {
            Error::Argument(format!("the car has no straight-running steady state: {e}"))
        })?;
        let j = jacobian::<M, N>(x, 0.0, car);
        let fb = M::jvp(x, 0.0, car, [0.0; N], 1.0, &M::P::zero());
        crate::manoeuvre::check_finite(
            "the linearisation",
            &j.iter().chain(&fb).copied().collect::<Vec<_>>(),
        )?;
        // Every eigenvalue in the open left half-plane.
        let eig = crate::circular::eigenvalues(&j).ok_or_else(|| {
            Error::Argument(
                "the car's linearisation has no eigenvalues (a non-finite entry)".into(),
            )
        })?;
        // Undamped: a real part at round-off of the eigenvalue's own size
        // (a pure oscillation), not of the fastest mode's.
        if let Some(e) = eig
            .iter()
            .find(|e| e.im != 0.0 && e.re.abs() <= 1e-12 * e.norm())
        {
            return Err(Error::Argument(format!(
                "the car has an undamped mode going straight at {} m/s (eigenvalue {} ± {}i): its \
                 response never settles, so it has no frequency response (a roll damping of 0?)",
                num(M::speed(car)),
                num(e.re),
                num(e.im.abs())
            )));
        }
        if let Some(e) = eig.iter().find(|e| e.re.is_nan() || e.re >= 0.0) {
            return Err(Error::Argument(format!(
                "the car is not stable going straight at {} m/s (its linearisation has the \
                 eigenvalue {} + {}i): it has no frequency response",
                num(M::speed(car)),
                num(e.re),
                num(e.im)
            )));
        }
        Ok(LinearisedModel {
            car: *car,
            x,
            a: j.map(|v| C::new(v, 0.0)),
            j,
            b: DVector::from_iterator(N, fb.iter().map(|&v| C::new(v, 0.0))),
        })
    }

    /// `M = jωI − A`, LU-factored.
    fn m(&self, w: f64) -> nalgebra::LU<C, nalgebra::Dyn, nalgebra::Dyn> {
        (DMatrix::from_diagonal_element(N, N, C::new(0.0, w)) - &self.a).lu()
    }

    /// `∇_p (zᵀ (A_p y + b_p s))` as (real, imaginary) parts, total along
    /// the straight-running state `x*(p)`.
    fn contract(&self, z: &DVector<C>, y: &DVector<C>, s: f64) -> (M::P, M::P) {
        let (zr, zi) = parts::<N>(z);
        let (yr, yi) = parts::<N>(y);
        let zero = M::P::zero();
        let one = |v: [f64; N], s: f64, w: [f64; N]| {
            let (gx, _, mut gp) = M::hvp(self.x, 0.0, &self.car, v, s, &zero, w);
            // x*_p = −J⁻¹ f_p, so gx·x*_p = −(J⁻ᵀ gx)ᵀ f_p.
            if let Some(mu) = solve(&self.j, gx, true) {
                add(&mut gp, -1.0, &M::vjp(self.x, 0.0, &self.car, mu).2);
            }
            gp
        };
        let mut re = one(yr, s, zr);
        add(&mut re, -1.0, &one(yi, 0.0, zi));
        let mut im = one(yi, 0.0, zr);
        add(&mut im, 1.0, &one(yr, s, zi));
        (re, im)
    }

    /// `H` of the lateral velocity and yaw rate at `w`, their gradients,
    /// and `(y, z_r)` for the resonance.
    fn transfer(&self, w: f64) -> Result<[WithGradient<M::P>; 2], Error> {
        let lu = self.m(w);
        let bad = || Error::Argument(format!("jωI − A is singular at {} Hz", num(w / TAU)));
        let y = lu.solve(&self.b).ok_or_else(bad)?;
        let lut = (DMatrix::from_diagonal_element(N, N, C::new(0.0, w)) - &self.a)
            .transpose()
            .lu();
        let mut out = Vec::with_capacity(2);
        for k in 0..2 {
            let mut e = DVector::zeros(N);
            e[k] = C::new(1.0, 0.0);
            let z = lut.solve(&e).ok_or_else(bad)?;
            out.push((y[k], self.contract(&z, &y, 1.0)));
        }
        Ok([out[0], out[1]])
    }

    /// The responses at `frequency` Hz (0 is the steady state), with their
    /// gradients.
    pub fn at(&self, frequency: f64) -> Result<Point<M::P>, Error> {
        if !(frequency.is_finite() && (0.0..=20.0).contains(&frequency)) {
            return Err(Error::Argument(format!(
                "the frequency must be in [0, 20] Hz (got {})",
                num(frequency)
            )));
        }
        let w = TAU * frequency;
        let u = M::speed(&self.car);
        let [(hv, (dv_re, dv_im)), (hr, (dr_re, dr_im))] = self.transfer(w)?;
        // a_y = jω v + U r: dH_ay = jω dH_v + U dH_r + H_r dU.
        let h_ay = C::new(0.0, w) * hv + hr * u;
        let mut day_re = dr_re;
        day_re.scale(u);
        add(&mut day_re, -w, &dv_im);
        add(&mut day_re, hr.re, &M::unit_speed());
        let mut day_im = dr_im;
        day_im.scale(u);
        add(&mut day_im, w, &dv_re);
        add(&mut day_im, hr.im, &M::unit_speed());
        let response = |h: C, (d_re, d_im): (M::P, M::P)| {
            let g = h.norm();
            let mut d_gain = d_re;
            d_gain.scale(h.re / g);
            add(&mut d_gain, h.im / g, &d_im);
            let mut d_phase = d_im;
            d_phase.scale(h.re / (g * g));
            add(&mut d_phase, -h.im / (g * g), &d_re);
            Response {
                gain: g,
                phase: h.im.atan2(h.re),
                d_gain,
                d_phase,
            }
        };
        let point = Point {
            frequency,
            yaw_rate: response(hr, (dr_re, dr_im)),
            lateral_accel: response(h_ay, (day_re, day_im)),
        };
        let mut all = vec![
            point.yaw_rate.gain,
            point.yaw_rate.phase,
            point.lateral_accel.gain,
            point.lateral_accel.phase,
        ];
        for g in [
            &point.yaw_rate.d_gain,
            &point.yaw_rate.d_phase,
            &point.lateral_accel.d_gain,
            &point.lateral_accel.d_phase,
        ] {
            all.extend(adrift::flatten(g));
        }
        crate::manoeuvre::check_finite("a linearised frequency response", &all)?;
        Ok(point)
    }

    /// The yaw-rate gain `G(ω)` and its first two derivatives in `ω`, with
    /// `(H, H', y, y₂, z, z₂)` for the resonance's gradient.
    #[allow(clippy::type_complexity)]
    fn gain_slopes(&self, w: f64) -> Option<(f64, f64, f64, [C; 2], [DVector<C>; 4])> {
        let lu = self.m(w);
        let lut = (DMatrix::from_diagonal_element(N, N, C::new(0.0, w)) - &self.a)
            .transpose()
            .lu();
        let y = lu.solve(&self.b)?;
        let y2 = lu.solve(&y)?;
        let y3 = lu.solve(&y2)?;
        let mut e = DVector::zeros(N);
        e[1] = C::new(1.0, 0.0);
        let z = lut.solve(&e)?;
        let z2 = lut.solve(&z)?;
        let h = y[1];
        let h1 = C::new(0.0, -1.0) * y2[1];
        let h2 = y3[1] * -2.0;
        let g = h.norm();
        let g1 = (h.conj() * h1).re / g;
        let g2 = (h1.norm_sqr() + (h.conj() * h2).re) / g - g1 * g1 / g;
        Some((g, g1, g2, [h, h1], [y, y2, z, z2]))
    }

    /// ISO 7401's frequency-response characteristics, with gradients.
    ///
    /// ```
    /// use adrift_vehicle::{single_track::Vehicle, transfer::Linearised};
    /// let mut car = Vehicle::sedan();
    /// car.speed = 33.0; // 120 km/h: less damped, the yaw gain peaks
    /// let s = Linearised::of(&car).unwrap().summary().unwrap();
    /// let f = s.resonance.unwrap();
    /// assert!(f.frequency > 0.3 && f.frequency < 2.0 && s.peak_ratio > 1.0);
    /// // More yaw inertia lowers the resonance.
    /// assert!(f.d_frequency.yaw_inertia < 0.0);
    /// ```
    pub fn summary(&self) -> Result<Summary<M::P>, Error> {
        let steady = self.at(0.0)?;
        let at_1hz = self.at(1.0)?;
        let g0 = steady.yaw_rate.gain;
        let lost = |w: f64| {
            Error::Argument(format!(
                "the yaw-rate gain's peak near {} Hz could not be located (a singular \
                 linearisation or Newton on its slope did not converge)",
                num(w / TAU)
            ))
        };
        // The largest gain on a grid to 5 Hz, then Newton on ∂G/∂ω = 0.
        let top = TAU * 5.0;
        let n = 500;
        let (mut best, mut w) = (g0, 0.0);
        for i in 1..=n {
            let wi = top * i as f64 / n as f64;
            let g = self.gain_slopes(wi).ok_or_else(|| lost(wi))?.0;
            if g > best {
                (best, w) = (g, wi);
            }
        }
        let interior = w > 0.0 && w < top && best > g0 * (1.0 + 1e-9);
        let resonance = if interior {
            let mut converged = false;
            for _ in 0..50 {
                let (_, g1, g2, ..) = self.gain_slopes(w).ok_or_else(|| lost(w))?;
                if g2.is_nan() || g2 >= 0.0 {
                    break;
                }
                let step = -g1 / g2;
                w += step;
                if step.abs() <= 1e-14 * w {
                    converged = true;
                    break;
                }
            }
            if !(converged && w > 0.0 && w < top) {
                return Err(lost(w));
            }
            let (g, _, g2, [h, h1], [y, y2, z, z2]) = self.gain_slopes(w).ok_or_else(|| lost(w))?;
            // dH = zᵀ(dA y + db); dH' = −j (zᵀ dA y₂ + z₂ᵀ (dA y + db)).
            let (dh_re, dh_im) = self.contract(&z, &y, 1.0);
            let (a_re, a_im) = self.contract(&z, &y2, 0.0);
            let (b_re, b_im) = self.contract(&z2, &y, 1.0);
            let mut s_re = a_re;
            s_re.accumulate(&b_re);
            let mut s_im = a_im;
            s_im.accumulate(&b_im);
            // −j (s_re + j s_im) = s_im − j s_re.
            let (dh1_re, mut dh1_im) = (s_im, s_re);
            dh1_im.scale(-1.0);
            // ∂_p G' = Re(conj(dH) H' + conj(H) dH') / G at G' = 0.
            let mut d_g1 = dh_re;
            d_g1.scale(h1.re);
            add(&mut d_g1, h1.im, &dh_im);
            add(&mut d_g1, h.re, &dh1_re);
            add(&mut d_g1, h.im, &dh1_im);
            d_g1.scale(1.0 / g);
            let mut d_frequency = d_g1;
            d_frequency.scale(-1.0 / (g2 * TAU));
            let mut d_gain = dh_re;
            d_gain.scale(h.re / g);
            add(&mut d_gain, h.im / g, &dh_im);
            Some(Resonance {
                frequency: w / TAU,
                d_frequency,
                gain: g,
                d_gain,
            })
        } else {
            None
        };
        let (peak_ratio, d_peak_ratio) = match &resonance {
            Some(r) => {
                let ratio = r.gain / g0;
                let mut d = steady.yaw_rate.d_gain;
                d.scale(-ratio);
                d.accumulate(&r.d_gain);
                d.scale(1.0 / g0);
                (ratio, d)
            }
            None => (1.0, M::P::zero()),
        };
        let mut all = vec![peak_ratio];
        all.extend(adrift::flatten(&d_peak_ratio));
        if let Some(r) = &resonance {
            all.extend([r.frequency, r.gain]);
            all.extend(adrift::flatten(&r.d_frequency));
        }
        crate::manoeuvre::check_finite("the frequency-response summary", &all)?;
        Ok(Summary {
            steady,
            at_1hz,
            resonance,
            peak_ratio,
            d_peak_ratio,
        })
    }
}

/// The yaw-rate gain's peak.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Resonance<P = Vehicle> {
    /// Hz.
    pub frequency: f64,
    pub d_frequency: P,
    /// The yaw-rate gain there, 1/s.
    pub gain: f64,
    pub d_gain: P,
}

/// ISO 7401 §14's characteristic values of the frequency response (road
/// wheel steer as the input).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Summary<P = Vehicle> {
    /// At 0 Hz: the steady gains (phase 0).
    pub steady: Point<P>,
    /// At 1 Hz: the phase lags ISO 7401 reports.
    pub at_1hz: Point<P>,
    /// `None` where the yaw-rate gain only falls with frequency (to 5 Hz).
    pub resonance: Option<Resonance<P>>,
    /// The peak yaw-rate gain over the steady one (1 without a resonance).
    pub peak_ratio: f64,
    pub d_peak_ratio: P,
}
