//! The double-track vehicle file: TOML, `version = 2`, `model =
//! "double_track"` (the single-track files of [`crate::file`], which carry
//! no version, keep working as they are), and the built-in presets from
//! published parameter sets ([`civic_si`], [`acura_tsx`]), each file citing
//! its source.
//!
//! ```toml
//! version = 2
//! model = "double_track"
//! mass = 1450.0
//! # … every field of `DoubleTrack`, each in its physical range …
//! [front_tyre]
//! model = "pacejka"        # b, c, e, mu as in a single-track file
//! b = 4.591
//! c = 1.3
//! e = 0.97
//! mu = 1.0
//! [rear_tyre]
//! model = "mf61"           # a .tir file, relative to this file's directory
//! tir = "rear.tir"
//! pressure = 230000.0      # Pa; the .tir file's INFLPRES (else NOMPRES) if omitted
//! ```

use crate::double_track::{AxleTyre, DoubleTrack};
use crate::error::{Error, num};
use crate::file::MAX_FILE_BYTES;
use crate::mf61::Mf61;
use crate::tyre::Tyre;
use adrift::Tangent;
use std::path::Path;

/// The physical range of every double-track value (`key`, low, high, as
/// written in messages); tyres as in [`crate::file::RANGES`].
pub const RANGES: [(&str, f64, f64, &str); 18] = [
    ("mass", 1.0, 1e5, "in [1, 1e5] kg"),
    ("yaw_inertia", 0.1, 1e7, "in [0.1, 1e7] kg m²"),
    ("roll_inertia", 0.1, 1e7, "in [0.1, 1e7] kg m²"),
    ("lf", 0.01, 20.0, "in [0.01, 20] m"),
    ("lr", 0.01, 20.0, "in [0.01, 20] m"),
    ("track_f", 0.0, 10.0, "in [0, 10] m"),
    ("track_r", 0.0, 10.0, "in [0, 10] m"),
    ("cg_height", 0.0, 10.0, "in [0, 10] m"),
    ("rc_height_f", -5.0, 10.0, "in [-5, 10] m"),
    ("rc_height_r", -5.0, 10.0, "in [-5, 10] m"),
    ("roll_stiffness_f", 0.0, 1e8, "in [0, 1e8] N m/rad"),
    ("roll_stiffness_r", 0.0, 1e8, "in [0, 1e8] N m/rad"),
    ("roll_damping_f", 0.0, 1e7, "in [0, 1e7] N m s/rad"),
    ("roll_damping_r", 0.0, 1e7, "in [0, 1e7] N m s/rad"),
    ("speed", 0.001, 150.0, "in [0.001, 150] m/s"),
    ("steer_ratio", 0.1, 100.0, "in [0.1, 100]"),
    ("ackermann", 0.0, 1.0, "in [0, 1]"),
    ("pressure", 1e4, 1e7, "in [1e4, 1e7] Pa"),
];

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct FileV2 {
    version: u32,
    model: String,
    mass: f64,
    yaw_inertia: f64,
    roll_inertia: f64,
    lf: f64,
    lr: f64,
    track_f: f64,
    track_r: f64,
    cg_height: f64,
    rc_height_f: f64,
    rc_height_r: f64,
    roll_stiffness_f: f64,
    roll_stiffness_r: f64,
    roll_damping_f: f64,
    roll_damping_r: f64,
    speed: f64,
    steer_ratio: f64,
    ackermann: f64,
    roll: bool,
    front_tyre: TyreSpec,
    rear_tyre: TyreSpec,
}

#[derive(serde::Deserialize)]
#[serde(tag = "model", rename_all = "lowercase", deny_unknown_fields)]
enum TyreSpec {
    Pacejka { b: f64, c: f64, e: f64, mu: f64 },
    Mf61 { tir: String, pressure: Option<f64> },
}

fn line_of(text: &str, offset: usize) -> usize {
    1 + text[..offset.min(text.len())].matches('\n').count()
}

impl DoubleTrack {
    /// Parses and validates a version-2 vehicle file; `origin` names it in
    /// errors and `dir` is where a tyre's `tir` path is relative to.
    ///
    /// ```
    /// use adrift_vehicle::double_track::DoubleTrack;
    /// use adrift_vehicle::double_track_file::civic_si;
    /// let car = civic_si();
    /// assert_eq!(DoubleTrack::from_toml(&car.to_toml().unwrap(), "civic", std::path::Path::new(".")).unwrap(), car);
    /// ```
    pub fn from_toml(text: &str, origin: &str, dir: &Path) -> Result<DoubleTrack, Error> {
        Self::from_toml_with_warnings(text, origin, dir).map(|(car, _)| car)
    }

    /// [`DoubleTrack::from_toml`], with the warnings of its MF 6.1 tyre
    /// files ([`crate::tir::Warning`]: coefficients outside the usual
    /// ranges, read as written).
    pub fn from_toml_with_warnings(
        text: &str,
        origin: &str,
        dir: &Path,
    ) -> Result<(DoubleTrack, Vec<crate::tir::Warning>), Error> {
        let warnings = std::cell::RefCell::new(Vec::new());
        let f: FileV2 = toml::from_str(text).map_err(|e| Error::Parse {
            origin: match e.span() {
                Some(span) => format!("{origin} line {}", line_of(text, span.start)),
                None => origin.to_string(),
            },
            reason: e.message().trim().replace('\n', " "),
        })?;
        let bad = |reason: String| Error::Parse {
            origin: origin.to_string(),
            reason,
        };
        if f.version != 2 || f.model != "double_track" {
            return Err(bad(format!(
                "version {} model \"{}\": this reader takes version 2, model \"double_track\" \
                 (a single-track file has no version)",
                f.version, f.model
            )));
        }
        let axle = |t: &TyreSpec| -> Result<AxleTyre, Error> {
            Ok(match t {
                TyreSpec::Pacejka { b, c, e, mu } => AxleTyre {
                    mf: false,
                    simple: Tyre {
                        b: *b,
                        c: *c,
                        e: *e,
                        mu: *mu,
                    },
                    mf61: Mf61::zero(),
                    pressure: 0.0,
                    right_side: false,
                },
                TyreSpec::Mf61 { tir, pressure } => {
                    let file = crate::tir::load(&dir.join(tir)).map_err(|e| {
                        Error::Argument(format!("{origin}: its MF 6.1 tyre file `{tir}`: {e}"))
                    })?;
                    warnings.borrow_mut().extend(file.warnings.iter().cloned());
                    AxleTyre {
                        mf: true,
                        simple: Tyre::ZERO,
                        mf61: file.mf61,
                        pressure: pressure.unwrap_or(file.pressure()),
                        right_side: file.right_side(),
                    }
                }
            })
        };
        let car = DoubleTrack {
            mass: f.mass,
            yaw_inertia: f.yaw_inertia,
            roll_inertia: f.roll_inertia,
            lf: f.lf,
            lr: f.lr,
            track_f: f.track_f,
            track_r: f.track_r,
            cg_height: f.cg_height,
            rc_height_f: f.rc_height_f,
            rc_height_r: f.rc_height_r,
            roll_stiffness_f: f.roll_stiffness_f,
            roll_stiffness_r: f.roll_stiffness_r,
            roll_damping_f: f.roll_damping_f,
            roll_damping_r: f.roll_damping_r,
            speed: f.speed,
            steer_ratio: f.steer_ratio,
            ackermann: f.ackermann,
            front: axle(&f.front_tyre)?,
            rear: axle(&f.rear_tyre)?,
            roll: f.roll,
        };
        car.validate()?;
        Ok((car, warnings.into_inner()))
    }

    /// Reads a version-2 vehicle file (a regular file of at most 64 KiB).
    pub fn load(path: &Path) -> Result<DoubleTrack, Error> {
        let text = crate::file::read_bounded(path, MAX_FILE_BYTES, "a vehicle file")?;
        let dir = path.parent().unwrap_or(Path::new("."));
        DoubleTrack::from_toml(&text, &path.display().to_string(), dir)
    }

    /// Checks every value against its range ([`RANGES`]; tyres as in
    /// [`crate::file::RANGES`]); roll needs positive track widths.
    pub fn validate(&self) -> Result<(), Error> {
        let values = [
            self.mass,
            self.yaw_inertia,
            self.roll_inertia,
            self.lf,
            self.lr,
            self.track_f,
            self.track_r,
            self.cg_height,
            self.rc_height_f,
            self.rc_height_r,
            self.roll_stiffness_f,
            self.roll_stiffness_r,
            self.roll_damping_f,
            self.roll_damping_r,
            self.speed,
            self.steer_ratio,
            self.ackermann,
        ];
        for ((key, lo, hi, range), value) in RANGES.iter().zip(values) {
            if !(value >= *lo && value <= *hi) {
                return Err(Error::Invalid {
                    key: key.to_string(),
                    range,
                    value,
                });
            }
        }
        let l = self.lf + self.lr;
        let g = crate::GRAVITY;
        let loads = [
            0.5 * self.mass * g * self.lr / l,
            0.5 * self.mass * g * self.lf / l,
        ];
        for ((name, t), fz) in [("front_tyre", &self.front), ("rear_tyre", &self.rear)]
            .into_iter()
            .zip(loads)
        {
            if t.mf {
                let (_, lo, hi, range) = RANGES[17];
                if !(t.pressure >= lo && t.pressure <= hi) {
                    return Err(Error::Invalid {
                        key: format!("{name}.pressure"),
                        range,
                        value: t.pressure,
                    });
                }
                // Coefficients a .tir reader accepts one by one can still
                // give no force (all zero, or 1e308 overflowing): refused
                // here, before a solver meets a NaN.
                let zero = crate::double_track::AxleTyre::zero();
                for alpha in [0.0, 0.05, -0.05] {
                    let (f, df) = crate::double_track::wheel_force_jvp(
                        alpha, fz, t, self.speed, 1.0, 0.0, &zero, 0.0,
                    );
                    if !(f.is_finite() && df.is_finite()) {
                        return Err(Error::Argument(format!(
                            "the {name}'s MF 6.1 coefficients give no finite force at its static \
                             load ({} N, slip {alpha} rad): check its .tir file",
                            crate::error::num(fz)
                        )));
                    }
                }
                continue;
            }
            let tyre = [t.simple.b, t.simple.c, t.simple.e, t.simple.mu];
            for ((key, lo, hi, range), value) in crate::file::RANGES[5..9].iter().zip(tyre) {
                if !(value >= *lo && value <= *hi) {
                    return Err(Error::Invalid {
                        key: format!("{name}.{}", &key["front_tyre.".len()..]),
                        range,
                        value,
                    });
                }
            }
        }
        if self.roll && !(self.track_f > 0.0 && self.track_r > 0.0) {
            return Err(Error::Argument(
                "roll and load transfer need positive track widths (track_f, track_r)".into(),
            ));
        }
        let h_ra = (self.rc_height_f * self.lr + self.rc_height_r * self.lf) / (self.lf + self.lr);
        let arm = self.cg_height - h_ra;
        if self.roll
            && self.roll_stiffness_f + self.roll_stiffness_r <= self.mass * crate::GRAVITY * arm
        {
            return Err(Error::Argument(format!(
                "the roll stiffness ({} N m/rad in all) does not hold the body up: it must exceed \
                 m g (h − h_ra) = {} N m/rad",
                crate::error::num(self.roll_stiffness_f + self.roll_stiffness_r),
                crate::error::num(self.mass * crate::GRAVITY * arm)
            )));
        }
        // The solver's cost is set by the car's fastest mode: bounded here,
        // before any run, as the single-track file bounds its own.
        let j = crate::circular::jacobian::<crate::circular::FourWheel, 4>([0.0; 4], 0.0, self);
        let rate = crate::circular::eigenvalues(&j)
            .map_or(f64::NAN, |e| e.iter().map(|e| e.norm()).fold(0.0, f64::max));
        if rate.is_nan() {
            return Err(Error::Argument(
                "the car's linearisation going straight is not finite (its forces' slopes \
                 overflow): check the tyre coefficients"
                    .into(),
            ));
        }
        if rate > crate::file::MAX_RATE {
            return Err(Error::StiffCar {
                rate,
                cause: self.stiff_cause(loads),
            });
        }
        Ok(())
    }

    /// What makes the car stiff: an MF 6.1 tyre whose forces change absurdly
    /// fast with the load (∂F/∂Fz beyond 1e4, a real tyre's is about its μ),
    /// named with the coefficient that does it; else the usual remedies.
    fn stiff_cause(&self, loads: [f64; 2]) -> String {
        let slope = |m: &Mf61, t: &AxleTyre, fz: f64| {
            let q = crate::mf61::Point {
                fz,
                kappa: 0.0,
                alpha: 0.0,
                gamma: 0.0,
                vx: self.speed,
                p: t.pressure,
            };
            let dq = crate::mf61::Point {
                fz: 1.0,
                ..crate::mf61::Point::zero()
            };
            let d = crate::mf61::forces_jvp(m, &q, &Mf61::zero(), &dq).1;
            d.fx.abs().max(d.fy.abs())
        };
        let steep = |s: f64| s.is_nan() || s > 1e4;
        for ((name, t), fz) in [("front", &self.front), ("rear", &self.rear)]
            .into_iter()
            .zip(loads)
        {
            if t.mf && steep(slope(&t.mf61, t, fz)) {
                let (_, key, value) = crate::tir::blame(&t.mf61, |m| steep(slope(m, t, fz)));
                return format!(
                    "the {name} tyre's force changes with its load by {} N per N at its static \
                     load ({} N), from {key} = {} in its .tir file: check {key}",
                    num(slope(&t.mf61, t, fz)),
                    num(fz),
                    crate::error::exact(value)
                );
            }
        }
        "raise the speed, mass or inertias, or lower the tyres' cornering stiffness or the roll \
         stiffness"
            .into()
    }

    /// The vehicle in the version-2 schema; numbers read back bit for bit.
    /// An MF 6.1 tyre is refused: the `.tir` path it came from is not kept
    /// (write `model = "mf61"`, `tir = "…"` by hand).
    pub fn to_toml(&self) -> Result<String, Error> {
        if self.front.mf || self.rear.mf {
            return Err(Error::Argument(
                "a car with an MF 6.1 tyre is written by hand: its .tir path is not kept".into(),
            ));
        }
        let tyre = |name: &str, t: &AxleTyre| {
            format!(
                "[{name}]\nmodel = \"pacejka\"\nb = {:?}\nc = {:?}\ne = {:?}\nmu = {:?}\n",
                t.simple.b, t.simple.c, t.simple.e, t.simple.mu
            )
        };
        let mut s = String::from("version = 2\nmodel = \"double_track\"\n");
        let fields = [
            ("mass", self.mass),
            ("yaw_inertia", self.yaw_inertia),
            ("roll_inertia", self.roll_inertia),
            ("lf", self.lf),
            ("lr", self.lr),
            ("track_f", self.track_f),
            ("track_r", self.track_r),
            ("cg_height", self.cg_height),
            ("rc_height_f", self.rc_height_f),
            ("rc_height_r", self.rc_height_r),
            ("roll_stiffness_f", self.roll_stiffness_f),
            ("roll_stiffness_r", self.roll_stiffness_r),
            ("roll_damping_f", self.roll_damping_f),
            ("roll_damping_r", self.roll_damping_r),
            ("speed", self.speed),
            ("steer_ratio", self.steer_ratio),
            ("ackermann", self.ackermann),
        ];
        for (k, v) in fields {
            s.push_str(&format!("{k} = {v:?}\n"));
        }
        s.push_str(&format!("roll = {}\n\n", self.roll));
        s.push_str(&tyre("front_tyre", &self.front));
        s.push('\n');
        s.push_str(&tyre("rear_tyre", &self.rear));
        Ok(s)
    }
}

fn preset(text: &str, name: &str) -> DoubleTrack {
    match DoubleTrack::from_toml(text, name, Path::new(".")) {
        Ok(car) => car,
        // The presets are tested; a broken one is a build defect.
        Err(e) => unreachable!("preset {name}: {e}"),
    }
}

/// The Honda Civic Si (`vehicle/presets/civic_si.toml`, which cites its
/// sources): axle cornering stiffnesses 52 623 / 75 567 N/rad, understeer
/// 5.50 deg/g.
///
/// ```
/// let car = adrift_vehicle::double_track_file::civic_si();
/// assert_eq!((car.mass, car.steer_ratio), (1450.0, 16.08));
/// ```
pub fn civic_si() -> DoubleTrack {
    preset(include_str!("../presets/civic_si.toml"), "civic_si.toml")
}

/// The 2007 Acura TSX (`vehicle/presets/acura_tsx.toml`, which cites its
/// sources): 82 865 / 114 450 N/rad, understeer 3.6 deg/g.
pub fn acura_tsx() -> DoubleTrack {
    preset(include_str!("../presets/acura_tsx.toml"), "acura_tsx.toml")
}
