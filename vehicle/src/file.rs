//! Vehicles as TOML files, in exactly the schema of the seed sedan:
//!
//! ```toml
//! mass = 1500.0          # kg
//! yaw_inertia = 2250.0   # kg m^2
//! lf = 1.2               # m, CG to front axle
//! lr = 1.5               # m, CG to rear axle
//! speed = 25.0           # m/s, held constant
//! rear_scale = 1.0       # scale on the rear lateral force (the notebook's k_r)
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
//! Unknown and missing keys are errors, and so is a value that is not
//! physical: every value must be finite, and mass, yaw inertia, axle
//! distances, speed, rear scale and the tyres' B, C and μ positive.

use crate::error::Error;
use crate::single_track::Vehicle;
use crate::tyre::Tyre;
use std::path::Path;

impl Vehicle {
    /// Parses and validates a vehicle; `origin` names the source in errors.
    ///
    /// ```
    /// use adrift_vehicle::single_track::Vehicle;
    ///
    /// let car = Vehicle::sedan();
    /// assert_eq!(Vehicle::from_toml(&car.to_toml(), "sedan").unwrap(), car);
    /// let err = Vehicle::from_toml(&car.to_toml().replace("mass = 1500.0", "mass = -1.0"), "bad.toml");
    /// assert_eq!(err.unwrap_err().to_string(), "`mass` must be positive (got -1)");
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

    /// Reads and validates a vehicle file.
    ///
    /// ```
    /// use adrift_vehicle::single_track::Vehicle;
    /// let path = std::env::temp_dir().join("adrift-doc-sedan.toml");
    /// Vehicle::sedan().save(&path).unwrap();
    /// assert_eq!(Vehicle::load(&path).unwrap(), Vehicle::sedan());
    /// let missing = Vehicle::load(std::path::Path::new("/no/such/car.toml")).unwrap_err();
    /// assert!(missing.to_string().starts_with("/no/such/car.toml: "));
    /// ```
    pub fn load(path: &Path) -> Result<Vehicle, Error> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::Io {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        Vehicle::from_toml(&text, &path.display().to_string())
    }

    /// Writes the vehicle in the file schema, with units.
    pub fn save(&self, path: &Path) -> Result<(), Error> {
        self.validate()?;
        std::fs::write(path, self.to_toml()).map_err(|e| Error::Io {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })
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
             rear_scale = {:?}       # scale on the rear lateral force (the notebook's k_r)\n{}{}",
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

    /// Checks that every value is finite and the physical ones positive.
    ///
    /// ```
    /// use adrift_vehicle::single_track::Vehicle;
    /// let mut car = Vehicle::sedan();
    /// car.front_tyre.mu = f64::NAN;
    /// assert_eq!(car.validate().unwrap_err().to_string(), "`front_tyre.mu` must be finite (got NaN)");
    /// ```
    pub fn validate(&self) -> Result<(), Error> {
        let t = |prefix: &'static str, t: &Tyre| {
            [
                (format!("{prefix}.b"), t.b, true),
                (format!("{prefix}.c"), t.c, true),
                (format!("{prefix}.e"), t.e, false),
                (format!("{prefix}.mu"), t.mu, true),
            ]
        };
        let checks = [
            ("mass".to_string(), self.mass, true),
            ("yaw_inertia".to_string(), self.yaw_inertia, true),
            ("lf".to_string(), self.lf, true),
            ("lr".to_string(), self.lr, true),
            ("speed".to_string(), self.speed, true),
            ("rear_scale".to_string(), self.rear_scale, true),
        ]
        .into_iter()
        .chain(t("front_tyre", &self.front_tyre))
        .chain(t("rear_tyre", &self.rear_tyre));
        for (key, value, positive) in checks {
            if !value.is_finite() {
                return Err(Error::Invalid {
                    key,
                    reason: "must be finite",
                    value,
                });
            }
            if positive && value <= 0.0 {
                return Err(Error::Invalid {
                    key,
                    reason: "must be positive",
                    value,
                });
            }
        }
        Ok(())
    }
}

fn line_of(text: &str, offset: usize) -> usize {
    1 + text[..offset.min(text.len())].matches('\n').count()
}
