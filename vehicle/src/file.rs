//! Vehicles as TOML files, in exactly the schema of the seed sedan:
//!
//! ```toml
//! mass = 1500.0          # kg
//! yaw_inertia = 2250.0   # kg m^2
//! lf = 1.2               # m, CG to front axle
//! lr = 1.5               # m, CG to rear axle
//! speed = 25.0           # m/s, held constant
//! rear_scale = 1.0       # scale on the rear lateral force, k_r
//! [front_tyre]
//! b = 8.0
//! c = 1.3
//! e = 0.97
//! mu = 1.0
//! [rear_tyre]
//! b = 12.0
//! c = 1.3
//! e = 0.97
//! mu = 1.0
//! ```
//!
//! Unknown and missing keys are errors, and so is a value outside its
//! physical range ([`RANGES`]): a car of 1 kg to 100 t at 0.001–150 m/s,
//! axles 0.01–20 m from the CG, and magic-formula coefficients a real tyre
//! can have, whose fastest mode ([`MAX_RATE`]) an explicit integrator can
//! follow. Only regular files of at most [`MAX_FILE_BYTES`] are read (a
//! vehicle file is a few hundred bytes: a device or a FIFO is refused
//! before it is opened), and [`Vehicle::save`] replaces a file whole.

use crate::error::Error;
use crate::single_track::Vehicle;
use crate::tyre::Tyre;
use std::io::Read;
use std::path::Path;

/// The largest vehicle file read, in bytes (a vehicle file is about 400).
pub const MAX_FILE_BYTES: u64 = 64 * 1024;

/// The fastest linear mode a vehicle may have, 1/s
/// ([`crate::linear::fastest_rate`]). Dopri5 follows a mode of rate `λ` with
/// steps of at most `2/λ`; a car stiff over its run is integrated by the
/// L-stable KenCarp4 instead ([`crate::manoeuvre::Settings::integrator_for`]),
/// whose steps it does not limit. Beyond this rate (a 0.1 kg m² yaw inertia
/// at walking pace) the fast mode is 10⁹ times faster than a second and the
/// iteration matrices lose the digits the gradients need: refused by name.
pub const MAX_RATE: f64 = 1e9;

/// The physical range of every vehicle value: `(key, low, high, as written
/// in messages)`, bounds included. Outside them the model is no car (a
/// negative mass) or the numbers leave what the integrator can resolve.
/// In the order of [`adrift::flatten`]:
///
/// ```
/// use adrift_vehicle::{file::RANGES, single_track::Vehicle};
/// let keys: Vec<&str> = RANGES.iter().map(|r| r.0).collect();
/// assert_eq!(keys, adrift::names::<Vehicle>(""));
/// // The built-in sedan is inside every range.
/// assert!(Vehicle::sedan().validate().is_ok());
/// ```
pub const RANGES: [(&str, f64, f64, &str); 14] = [
    ("mass", 1.0, 1e5, "in [1, 1e5] kg"),
    ("yaw_inertia", 0.1, 1e7, "in [0.1, 1e7] kg m²"),
    ("lf", 0.01, 20.0, "in [0.01, 20] m"),
    ("lr", 0.01, 20.0, "in [0.01, 20] m"),
    ("speed", 0.001, 150.0, "in [0.001, 150] m/s"),
    ("front_tyre.b", 0.01, 100.0, "in [0.01, 100]"),
    ("front_tyre.c", 0.1, 2.5, "in [0.1, 2.5]"),
    ("front_tyre.e", -10.0, 1.0, "in [-10, 1]"),
    ("front_tyre.mu", 0.01, 5.0, "in [0.01, 5]"),
    ("rear_tyre.b", 0.01, 100.0, "in [0.01, 100]"),
    ("rear_tyre.c", 0.1, 2.5, "in [0.1, 2.5]"),
    ("rear_tyre.e", -10.0, 1.0, "in [-10, 1]"),
    ("rear_tyre.mu", 0.01, 5.0, "in [0.01, 5]"),
    ("rear_scale", 1e-4, 1e3, "in [1e-4, 1e3]"),
];

impl Vehicle {
    /// Parses and validates a vehicle; `origin` names the source in errors.
    ///
    /// ```
    /// use adrift_vehicle::single_track::Vehicle;
    ///
    /// let car = Vehicle::sedan();
    /// assert_eq!(Vehicle::from_toml(&car.to_toml(), "sedan").unwrap(), car);
    /// let err = Vehicle::from_toml(&car.to_toml().replace("mass = 1500.0", "mass = -1.0"), "bad.toml");
    /// assert_eq!(err.unwrap_err().to_string(), "`mass` must be in [1, 1e5] kg (got -1)");
    /// ```
    pub fn from_toml(text: &str, origin: &str) -> Result<Vehicle, Error> {
        let car: Vehicle = toml::from_str(text).map_err(|e| Error::Parse {
            origin: match e.span() {
                Some(span) => format!("{origin} line {}", line_of(text, span.start)),
                None => origin.to_string(),
            },
            reason: e.message().trim().replace('\n', " "),
        })?;
        car.validate()?;
        Ok(car)
    }

    /// Reads and validates a vehicle file: a regular file of at most
    /// [`MAX_FILE_BYTES`].
    ///
    /// ```
    /// use adrift_vehicle::single_track::Vehicle;
    /// let path = std::env::temp_dir().join("adrift-doc-sedan.toml");
    /// Vehicle::sedan().save(&path).unwrap();
    /// assert_eq!(Vehicle::load(&path).unwrap(), Vehicle::sedan());
    /// let missing = Vehicle::load(std::path::Path::new("/no/such/car.toml")).unwrap_err();
    /// assert!(missing.to_string().starts_with("/no/such/car.toml: "));
    /// let device = Vehicle::load(std::path::Path::new("/dev/zero")).unwrap_err();
    /// assert_eq!(device.to_string(), "/dev/zero: not a regular file");
    /// ```
    pub fn load(path: &Path) -> Result<Vehicle, Error> {
        let text = read_bounded(path, MAX_FILE_BYTES, "a vehicle file")?;
        Vehicle::from_toml(&text, &path.display().to_string())
    }

    /// Writes the vehicle in the file schema, with units, replacing `path`
    /// whole: a reader never sees half a file, and a link at `path` is
    /// replaced, not followed.
    pub fn save(&self, path: &Path) -> Result<(), Error> {
        self.validate()?;
        crate::output::write_atomic(path, self.to_toml().as_bytes())
    }

    /// The vehicle in the file schema, with units as comments. Numbers are
    /// written so that they read back bit-for-bit.
    pub fn to_toml(&self) -> String {
        let tyre = |name: &str, t: &Tyre| {
            format!(
                "[{name}]\nb = {:?}\nc = {:?}\ne = {:?}\nmu = {:?}\n",
                t.b, t.c, t.e, t.mu
            )
        };
        format!(
            "mass = {:?}          # kg\n\
             yaw_inertia = {:?}   # kg m^2\n\
             lf = {:?}               # m, CG to front axle\n\
             lr = {:?}               # m, CG to rear axle\n\
             speed = {:?}           # m/s, held constant\n\
             rear_scale = {:?}       # scale on the rear lateral force, k_r\n{}{}",
            self.mass,
            self.yaw_inertia,
            self.lf,
            self.lr,
            self.speed,
            self.rear_scale,
            tyre("front_tyre", &self.front_tyre),
            tyre("rear_tyre", &self.rear_tyre),
        )
    }

    /// Checks every value against its physical range ([`RANGES`]).
    ///
    /// ```
    /// use adrift_vehicle::single_track::Vehicle;
    /// let mut car = Vehicle::sedan();
    /// car.front_tyre.mu = f64::NAN;
    /// assert_eq!(car.validate().unwrap_err().to_string(), "`front_tyre.mu` must be in [0.01, 5] (got NaN)");
    /// car.front_tyre.mu = 1.0;
    /// car.mass = 5e-324;
    /// assert_eq!(car.validate().unwrap_err().to_string(), "`mass` must be in [1, 1e5] kg (got 5e-324)");
    /// ```
    pub fn validate(&self) -> Result<(), Error> {
        for ((key, lo, hi, range), value) in RANGES.iter().zip(adrift::flatten(self)) {
            if !(value >= *lo && value <= *hi) {
                return Err(Error::Invalid {
                    key: key.to_string(),
                    range,
                    value,
                });
            }
        }
        let rate = crate::linear::fastest_rate(self);
        if rate.is_nan() || rate > MAX_RATE {
            return Err(Error::TooStiff { rate });
        }
        Ok(())
    }
}

fn line_of(text: &str, offset: usize) -> usize {
    1 + text[..offset.min(text.len())].matches('\n').count()
}

/// The text of a regular file of at most `max` bytes (`what` it should be
/// names it in the size error): looked at before it is opened (opening a
/// FIFO blocks until a writer comes), read bounded, UTF-8 checked.
///
/// ```
/// use adrift_vehicle::file::read_bounded;
/// let e = read_bounded(std::path::Path::new("/dev/zero"), 100, "a vehicle file").unwrap_err();
/// assert_eq!(e.to_string(), "/dev/zero: not a regular file");
/// ```
pub fn read_bounded(path: &Path, max: u64, what: &str) -> Result<String, Error> {
    let io = |reason: String| Error::Io {
        path: path.to_path_buf(),
        reason,
    };
    let meta = std::fs::metadata(path).map_err(|e| io(e.to_string()))?;
    if !meta.is_file() {
        return Err(io("not a regular file".into()));
    }
    let file = std::fs::File::open(path).map_err(|e| io(e.to_string()))?;
    let mut bytes = Vec::new();
    file.take(max + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| io(e.to_string()))?;
    if bytes.len() as u64 > max {
        return Err(io(format!("larger than {} KiB: not {what}", max / 1024)));
    }
    String::from_utf8(bytes).map_err(|_| io("not UTF-8 text".into()))
}
