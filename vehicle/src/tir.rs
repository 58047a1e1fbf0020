//! A reader of TNO/ADAMS tyre property files (`.tir`, Magic Formula 6.1):
//! `[SECTION]` headers, `KEY = value` lines with `$` and `!` comments,
//! quoted strings, empty values (`INFLPRES =`), and the `[UNITS]` section,
//! whose length, force and pressure units are converted to SI. `FITTYP`
//! must be 61. Errors name the file, the line and the key.
//!
//! A coefficient the model needs and the file lacks is an error (a tyre
//! without its `PKY1` would corner with no stiffness); a missing scaling
//! factor is 1, the neutral value; keys the model does not use are read and
//! ignored (`[INERTIA]`, `[STRUCTURAL]`, turn slip, `Mx`, `My`, …), and
//! lines without a key (`[SHAPE]`'s table) are skipped in sections the model
//! does not read. Coefficients the formulas divide by (`LFZO`, `LMUY`,
//! `PKY2`) are refused at zero.
//!
//! What a fitting tool wrote is never refused for being unusual: a value
//! outside the ranges fitted files usually hold ([`USUAL`]) is read as
//! written and reported in [`TirFile::warnings`]. A file is refused when it
//! cannot be evaluated: its forces or their slopes are not finite, or are
//! absurd ([`ABSURD`]), somewhere over its own ranges, and the message names
//! the coefficient that does it.

use crate::error::Error;
use crate::mf61::{Aligning, Lateral, Longitudinal, Mf61, Scaling};
use adrift::Tangent;
use std::collections::HashMap;

/// The sections the reader takes values from.
const READ: [&str; 14] = [
    "UNITS",
    "MODEL",
    "DIMENSION",
    "OPERATING_CONDITIONS",
    "VERTICAL",
    "VERTICAL_FORCE_RANGE",
    "LONG_SLIP_RANGE",
    "SLIP_ANGLE_RANGE",
    "INCLINATION_ANGLE_RANGE",
    "INFLATION_PRESSURE_RANGE",
    "SCALING_COEFFICIENTS",
    "LONGITUDINAL_COEFFICIENTS",
    "LATERAL_COEFFICIENTS",
    "ALIGNING_COEFFICIENTS",
];

/// What a `.tir` file says that the steady-state model uses.
#[derive(Clone, Debug, PartialEq)]
pub struct TirFile {
    pub mf61: Mf61,
    /// `[OPERATING_CONDITIONS] INFLPRES` (Pa), if the file gives one.
    pub inflpres: Option<f64>,
    /// `[MODEL] TYRESIDE` as written (`LEFT` or `RIGHT`, any case), if given.
    pub tyreside: Option<String>,
    /// `[MODEL] LONGVL` (m/s) and `VXLOW` (m/s), if given.
    pub longvl: Option<f64>,
    pub vxlow: Option<f64>,
    /// The ranges the file was fitted over, where it gives them: load
    /// (`FZMIN`, `FZMAX`, N), slip (`KPUMIN`, `KPUMAX`), slip angle
    /// (`ALPMIN`, `ALPMAX`, rad), inclination (`CAMMIN`, `CAMMAX`, rad),
    /// pressure (`PRESMIN`, `PRESMAX`, Pa).
    pub ranges: Ranges,
    /// Values read as written that lie outside the ranges fitted MF 6.1
    /// files usually hold ([`USUAL`]), each naming its key: worth a look,
    /// not a reason to refuse what a fitting tool produced.
    pub warnings: Vec<Warning>,
}

/// A coefficient outside the range fitted MF 6.1 files usually hold: the
/// file is read as written, and the value reported.
#[derive(Clone, Debug, PartialEq)]
pub struct Warning {
    /// The file and line (`file:line`).
    pub origin: String,
    pub key: &'static str,
    pub value: f64,
    /// The usual open range `(low, high)`.
    pub usual: (f64, f64),
}

impl std::fmt::Display for Warning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}: {} = {} is outside the range fitted MF 6.1 files usually hold ({} < {} < {}); \
             read as written",
            self.origin,
            self.key,
            crate::error::exact(self.value),
            crate::error::exact(self.usual.0),
            self.key,
            crate::error::exact(self.usual.1)
        )
    }
}

/// The ranges the shape, peak, stiffness and curvature coefficients of
/// fitted MF 6.1 files usually lie in (`section`, `key`, low, high, open):
/// a shape factor C near 1.3–1.7, a peak μ near 1, a cornering stiffness of
/// tens of times the load, a curvature E at most 1 (which the formulas
/// clamp it to). Real files leave them (an FSAE tyre's fitted `QCZ1` is
/// 58.8), so a value outside is a [`Warning`], never a refusal; what the
/// reader refuses is a file whose forces or slopes are not finite, or
/// absurd, over its own ranges ([`parse`]).
pub const USUAL: [(&str, &str, f64, f64); 10] = [
    ("LONGITUDINAL_COEFFICIENTS", "PCX1", 0.0, 3.0),
    ("LONGITUDINAL_COEFFICIENTS", "PDX1", -5.0, 5.0),
    ("LONGITUDINAL_COEFFICIENTS", "PKX1", -1e3, 1e3),
    ("LATERAL_COEFFICIENTS", "PCY1", 0.0, 3.0),
    ("LATERAL_COEFFICIENTS", "PDY1", -5.0, 5.0),
    ("LATERAL_COEFFICIENTS", "PKY1", -1e3, 1e3),
    ("LATERAL_COEFFICIENTS", "PEY1", -100.0, 10.0),
    ("LATERAL_COEFFICIENTS", "PKY2", -100.0, 100.0),
    ("LATERAL_COEFFICIENTS", "PKY4", 0.0, 10.0),
    ("ALIGNING_COEFFICIENTS", "QCZ1", 0.0, 3.0),
];

/// A file's valid input ranges (`None`: not given).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Ranges {
    pub fz: (Option<f64>, Option<f64>),
    pub kappa: (Option<f64>, Option<f64>),
    pub alpha: (Option<f64>, Option<f64>),
    pub gamma: (Option<f64>, Option<f64>),
    pub pressure: (Option<f64>, Option<f64>),
}

impl TirFile {
    /// The inflation pressure to use when none is given: `INFLPRES`, else
    /// `NOMPRES` (Pa).
    /// Whether the file describes a right-side tyre (`TYRESIDE = RIGHT`;
    /// absent, it is a left one, MF-Tyre's default).
    pub fn right_side(&self) -> bool {
        self.tyreside
            .as_deref()
            .is_some_and(|s| s.trim().eq_ignore_ascii_case("RIGHT"))
    }

    pub fn pressure(&self) -> f64 {
        self.inflpres.unwrap_or(self.mf61.nompres)
    }
}

/// A value as written: a number, a quoted string, or nothing.
#[derive(Clone, Debug, PartialEq)]
enum Value {
    Number(f64),
    Text(String),
    Empty,
}

struct Entries<'a> {
    file: &'a str,
    map: HashMap<(String, String), (Value, usize)>,
    /// Length, force and pressure factors to SI.
    length: f64,
    force: f64,
    pressure: f64,
}

/// An error at `file:line` (`line` 0: the file as a whole).
fn err(file: &str, line: usize, reason: String) -> Error {
    Error::Parse {
        origin: if line == 0 {
            file.to_string()
        } else {
            format!("{file}:{line}")
        },
        reason,
    }
}

impl Entries<'_> {
    fn get(&self, section: &str, key: &str) -> Option<&(Value, usize)> {
        self.map.get(&(section.to_string(), key.to_string()))
    }

    /// A number the model needs.
    fn number(&self, section: &str, key: &str) -> Result<f64, Error> {
        match self.get(section, key) {
            Some((Value::Number(v), _)) => Ok(*v),
            Some((Value::Text(s), line)) => Err(err(
                self.file,
                *line,
                format!("{key} must be a number, not '{s}'"),
            )),
            Some((Value::Empty, line)) => Err(err(
                self.file,
                *line,
                format!("{key} has no value, and the model needs it"),
            )),
            None => Err(Error::Parse {
                origin: self.file.to_string(),
                reason: format!("[{section}] {key} is missing, and the model needs it"),
            }),
        }
    }

    /// A number that may be absent or empty.
    fn optional(&self, section: &str, key: &str) -> Result<Option<f64>, Error> {
        match self.get(section, key) {
            None | Some((Value::Empty, _)) => Ok(None),
            Some(_) => self.number(section, key).map(Some),
        }
    }

    fn scaling(&self, key: &str) -> Result<f64, Error> {
        Ok(self.optional("SCALING_COEFFICIENTS", key)?.unwrap_or(1.0))
    }

    fn text(&self, section: &str, key: &str) -> Option<String> {
        match self.get(section, key) {
            Some((Value::Text(s), _)) => Some(s.clone()),
            Some((Value::Number(v), _)) => Some(v.to_string()),
            _ => None,
        }
    }
}

/// The most bytes a `.tir` file may have (1 MiB): real files are under
/// 100 KB, and [`parse`] reads one of this size in under 0.1 s; a 30 MB
/// text took 2.1 s and 640 MB.
pub const MAX_BYTES: usize = 1 << 20;

/// The most `KEY = value` entries a `.tir` file may have: real files have
/// under 1000.
pub const MAX_KEYS: usize = 10_000;

/// Reads a `.tir` file's text; `file` names it in messages. A text of more
/// than [`MAX_BYTES`] bytes or [`MAX_KEYS`] keys is refused
/// ([`Error::TooLarge`]) before it is read further.
///
/// ```
/// use adrift_vehicle::tir;
///
/// let text = include_str!("../tests/fixtures/mf61/MagicFormula61_Parameters.tir");
/// let t = tir::parse(text, "MagicFormula61_Parameters.tir").unwrap();
/// assert_eq!((t.mf61.fnomin, t.mf61.lat.pky1), (6752.0, -28.3155));
/// assert_eq!(t.pressure(), 260000.0);
/// // Errors name the file, the line and the key:
/// let bad = text.replace("PKY1                     =    -28.3155", "PKY1 = fast");
/// let e = tir::parse(&bad, "bad.tir").unwrap_err().to_string();
/// assert!(e.starts_with("bad.tir:") && e.contains("PKY1 must be a number"), "{e}");
/// ```
pub fn parse(text: &str, file: &str) -> Result<TirFile, Error> {
    if text.len() > MAX_BYTES {
        return Err(Error::TooLarge {
            what: file.to_string(),
            count: text.len() as u64,
            limit: MAX_BYTES as u64,
            unit: "bytes",
            why: "not a tyre property file (real ones are under 100 KB)".into(),
        });
    }
    let mut map: HashMap<(String, String), (Value, usize)> = HashMap::new();
    let mut section = String::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let body = strip_comment(raw).trim();
        if body.is_empty() {
            continue;
        }
        if let Some(rest) = body.strip_prefix('[') {
            let Some(name) = rest.strip_suffix(']') else {
                return Err(err(
                    file,
                    line,
                    format!("a section header must end with ']': {}", clip(body)),
                ));
            };
            section = name.trim().to_ascii_uppercase();
            continue;
        }
        let Some((key, value)) = body.split_once('=') else {
            // Sections the model does not read may hold tables (`[SHAPE]`'s
            // `{radial width}` rows); in one it reads, a line must be a key.
            if !section.is_empty() && !READ.contains(&section.as_str()) {
                continue;
            }
            return Err(err(
                file,
                line,
                format!("expected KEY = value, found {}", clip(body)),
            ));
        };
        let key = key.trim().to_ascii_uppercase();
        if key.is_empty() || !key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(err(file, line, format!("{} is not a key", clip(&key))));
        }
        let value = value.trim();
        let value = if value.is_empty() {
            Value::Empty
        } else if let Some(q) = value.strip_prefix('\'') {
            match q.strip_suffix('\'') {
                Some(s) => Value::Text(s.trim().to_string()),
                None => return Err(err(file, line, format!("{key}: an unclosed quote"))),
            }
        } else {
            match value.parse::<f64>() {
                Ok(v) if v.is_finite() => Value::Number(v),
                _ => Value::Text(value.to_string()),
            }
        };
        if section.is_empty() {
            return Err(err(file, line, format!("{key} comes before any [SECTION]")));
        }
        if let Some((_, first)) = map.get(&(section.clone(), key.clone())) {
            return Err(err(
                file,
                line,
                format!("{key} is given twice in [{section}] (first on line {first})"),
            ));
        }
        if map.len() == MAX_KEYS {
            return Err(Error::TooLarge {
                what: file.to_string(),
                count: MAX_KEYS as u64 + 1,
                limit: MAX_KEYS as u64,
                unit: "keys",
                why: format!(
                    "not a tyre property file (real ones have under 1000; key {} is on line \
                     {line})",
                    MAX_KEYS + 1
                ),
            });
        }
        map.insert((section.clone(), key), (value, line));
    }
    let mut t = Entries {
        file,
        map,
        length: 1.0,
        force: 1.0,
        pressure: 1.0,
    };
    units(&mut t)?;
    match t.optional("MODEL", "FITTYP")? {
        Some(61.0) => {}
        Some(v) => {
            let line = t.get("MODEL", "FITTYP").map_or(0, |e| e.1);
            return Err(err(
                file,
                line,
                format!("FITTYP = {v}: only Magic Formula 6.1 files (FITTYP = 61) are read"),
            ));
        }
        None => {
            return Err(Error::Parse {
                origin: file.to_string(),
                reason:
                    "[MODEL] FITTYP is missing: only Magic Formula 6.1 files (FITTYP = 61) are read"
                        .into(),
            });
        }
    }
    let scale = Scaling {
        lfzo: t.scaling("LFZO")?,
        lcx: t.scaling("LCX")?,
        lmux: t.scaling("LMUX")?,
        lex: t.scaling("LEX")?,
        lkx: t.scaling("LKX")?,
        lhx: t.scaling("LHX")?,
        lvx: t.scaling("LVX")?,
        lcy: t.scaling("LCY")?,
        lmuy: t.scaling("LMUY")?,
        ley: t.scaling("LEY")?,
        lky: t.scaling("LKY")?,
        lhy: t.scaling("LHY")?,
        lvy: t.scaling("LVY")?,
        ltr: t.scaling("LTR")?,
        lres: t.scaling("LRES")?,
        lxal: t.scaling("LXAL")?,
        lyka: t.scaling("LYKA")?,
        lvyka: t.scaling("LVYKA")?,
        ls: t.scaling("LS")?,
        lkyc: t.scaling("LKYC")?,
        lkzc: t.scaling("LKZC")?,
    };
    let long = Longitudinal {
        pcx1: t.number("LONGITUDINAL_COEFFICIENTS", "PCX1")?,
        pdx1: t.number("LONGITUDINAL_COEFFICIENTS", "PDX1")?,
        pdx2: t.number("LONGITUDINAL_COEFFICIENTS", "PDX2")?,
        pdx3: t.number("LONGITUDINAL_COEFFICIENTS", "PDX3")?,
        pex1: t.number("LONGITUDINAL_COEFFICIENTS", "PEX1")?,
        pex2: t.number("LONGITUDINAL_COEFFICIENTS", "PEX2")?,
        pex3: t.number("LONGITUDINAL_COEFFICIENTS", "PEX3")?,
        pex4: t.number("LONGITUDINAL_COEFFICIENTS", "PEX4")?,
        pkx1: t.number("LONGITUDINAL_COEFFICIENTS", "PKX1")?,
        pkx2: t.number("LONGITUDINAL_COEFFICIENTS", "PKX2")?,
        pkx3: t.number("LONGITUDINAL_COEFFICIENTS", "PKX3")?,
        phx1: t.number("LONGITUDINAL_COEFFICIENTS", "PHX1")?,
        phx2: t.number("LONGITUDINAL_COEFFICIENTS", "PHX2")?,
        pvx1: t.number("LONGITUDINAL_COEFFICIENTS", "PVX1")?,
        pvx2: t.number("LONGITUDINAL_COEFFICIENTS", "PVX2")?,
        ppx1: t.number("LONGITUDINAL_COEFFICIENTS", "PPX1")?,
        ppx2: t.number("LONGITUDINAL_COEFFICIENTS", "PPX2")?,
        ppx3: t.number("LONGITUDINAL_COEFFICIENTS", "PPX3")?,
        ppx4: t.number("LONGITUDINAL_COEFFICIENTS", "PPX4")?,
        rbx1: t.number("LONGITUDINAL_COEFFICIENTS", "RBX1")?,
        rbx2: t.number("LONGITUDINAL_COEFFICIENTS", "RBX2")?,
        rbx3: t.number("LONGITUDINAL_COEFFICIENTS", "RBX3")?,
        rcx1: t.number("LONGITUDINAL_COEFFICIENTS", "RCX1")?,
        rex1: t.number("LONGITUDINAL_COEFFICIENTS", "REX1")?,
        rex2: t.number("LONGITUDINAL_COEFFICIENTS", "REX2")?,
        rhx1: t.number("LONGITUDINAL_COEFFICIENTS", "RHX1")?,
    };
    let lat = Lateral {
        pcy1: t.number("LATERAL_COEFFICIENTS", "PCY1")?,
        pdy1: t.number("LATERAL_COEFFICIENTS", "PDY1")?,
        pdy2: t.number("LATERAL_COEFFICIENTS", "PDY2")?,
        pdy3: t.number("LATERAL_COEFFICIENTS", "PDY3")?,
        pey1: t.number("LATERAL_COEFFICIENTS", "PEY1")?,
        pey2: t.number("LATERAL_COEFFICIENTS", "PEY2")?,
        pey3: t.number("LATERAL_COEFFICIENTS", "PEY3")?,
        pey4: t.number("LATERAL_COEFFICIENTS", "PEY4")?,
        pey5: t.number("LATERAL_COEFFICIENTS", "PEY5")?,
        pky1: t.number("LATERAL_COEFFICIENTS", "PKY1")?,
        pky2: t.number("LATERAL_COEFFICIENTS", "PKY2")?,
        pky3: t.number("LATERAL_COEFFICIENTS", "PKY3")?,
        pky4: t.number("LATERAL_COEFFICIENTS", "PKY4")?,
        pky5: t.number("LATERAL_COEFFICIENTS", "PKY5")?,
        pky6: t.number("LATERAL_COEFFICIENTS", "PKY6")?,
        pky7: t.number("LATERAL_COEFFICIENTS", "PKY7")?,
        phy1: t.number("LATERAL_COEFFICIENTS", "PHY1")?,
        phy2: t.number("LATERAL_COEFFICIENTS", "PHY2")?,
        pvy1: t.number("LATERAL_COEFFICIENTS", "PVY1")?,
        pvy2: t.number("LATERAL_COEFFICIENTS", "PVY2")?,
        pvy3: t.number("LATERAL_COEFFICIENTS", "PVY3")?,
        pvy4: t.number("LATERAL_COEFFICIENTS", "PVY4")?,
        ppy1: t.number("LATERAL_COEFFICIENTS", "PPY1")?,
        ppy2: t.number("LATERAL_COEFFICIENTS", "PPY2")?,
        ppy3: t.number("LATERAL_COEFFICIENTS", "PPY3")?,
        ppy4: t.number("LATERAL_COEFFICIENTS", "PPY4")?,
        ppy5: t.number("LATERAL_COEFFICIENTS", "PPY5")?,
        rby1: t.number("LATERAL_COEFFICIENTS", "RBY1")?,
        rby2: t.number("LATERAL_COEFFICIENTS", "RBY2")?,
        rby3: t.number("LATERAL_COEFFICIENTS", "RBY3")?,
        rby4: t.number("LATERAL_COEFFICIENTS", "RBY4")?,
        rcy1: t.number("LATERAL_COEFFICIENTS", "RCY1")?,
        rey1: t.number("LATERAL_COEFFICIENTS", "REY1")?,
        rey2: t.number("LATERAL_COEFFICIENTS", "REY2")?,
        rhy1: t.number("LATERAL_COEFFICIENTS", "RHY1")?,
        rhy2: t.number("LATERAL_COEFFICIENTS", "RHY2")?,
        rvy1: t.number("LATERAL_COEFFICIENTS", "RVY1")?,
        rvy2: t.number("LATERAL_COEFFICIENTS", "RVY2")?,
        rvy3: t.number("LATERAL_COEFFICIENTS", "RVY3")?,
        rvy4: t.number("LATERAL_COEFFICIENTS", "RVY4")?,
        rvy5: t.number("LATERAL_COEFFICIENTS", "RVY5")?,
        rvy6: t.number("LATERAL_COEFFICIENTS", "RVY6")?,
    };
    let align = Aligning {
        qbz1: t.number("ALIGNING_COEFFICIENTS", "QBZ1")?,
        qbz2: t.number("ALIGNING_COEFFICIENTS", "QBZ2")?,
        qbz3: t.number("ALIGNING_COEFFICIENTS", "QBZ3")?,
        qbz4: t.number("ALIGNING_COEFFICIENTS", "QBZ4")?,
        qbz5: t.number("ALIGNING_COEFFICIENTS", "QBZ5")?,
        qbz9: t.number("ALIGNING_COEFFICIENTS", "QBZ9")?,
        qbz10: t.number("ALIGNING_COEFFICIENTS", "QBZ10")?,
        qcz1: t.number("ALIGNING_COEFFICIENTS", "QCZ1")?,
        qdz1: t.number("ALIGNING_COEFFICIENTS", "QDZ1")?,
        qdz2: t.number("ALIGNING_COEFFICIENTS", "QDZ2")?,
        qdz3: t.number("ALIGNING_COEFFICIENTS", "QDZ3")?,
        qdz4: t.number("ALIGNING_COEFFICIENTS", "QDZ4")?,
        qdz6: t.number("ALIGNING_COEFFICIENTS", "QDZ6")?,
        qdz7: t.number("ALIGNING_COEFFICIENTS", "QDZ7")?,
        qdz8: t.number("ALIGNING_COEFFICIENTS", "QDZ8")?,
        qdz9: t.number("ALIGNING_COEFFICIENTS", "QDZ9")?,
        qdz10: t.number("ALIGNING_COEFFICIENTS", "QDZ10")?,
        qdz11: t.number("ALIGNING_COEFFICIENTS", "QDZ11")?,
        qez1: t.number("ALIGNING_COEFFICIENTS", "QEZ1")?,
        qez2: t.number("ALIGNING_COEFFICIENTS", "QEZ2")?,
        qez3: t.number("ALIGNING_COEFFICIENTS", "QEZ3")?,
        qez4: t.number("ALIGNING_COEFFICIENTS", "QEZ4")?,
        qez5: t.number("ALIGNING_COEFFICIENTS", "QEZ5")?,
        qhz1: t.number("ALIGNING_COEFFICIENTS", "QHZ1")?,
        qhz2: t.number("ALIGNING_COEFFICIENTS", "QHZ2")?,
        qhz3: t.number("ALIGNING_COEFFICIENTS", "QHZ3")?,
        qhz4: t.number("ALIGNING_COEFFICIENTS", "QHZ4")?,
        ppz1: t.number("ALIGNING_COEFFICIENTS", "PPZ1")?,
        ppz2: t.number("ALIGNING_COEFFICIENTS", "PPZ2")?,
        ssz1: t.number("ALIGNING_COEFFICIENTS", "SSZ1")?,
        ssz2: t.number("ALIGNING_COEFFICIENTS", "SSZ2")?,
        ssz3: t.number("ALIGNING_COEFFICIENTS", "SSZ3")?,
        ssz4: t.number("ALIGNING_COEFFICIENTS", "SSZ4")?,
    };

    let positive = |v: f64, section: &str, key: &str| {
        if v > 0.0 {
            Ok(v)
        } else {
            let line = t.get(section, key).map_or(0, |e| e.1);
            Err(err(file, line, format!("{key} must be positive, not {v}")))
        }
    };
    let mf61 = Mf61 {
        fnomin: positive(
            t.number("VERTICAL", "FNOMIN")? * t.force,
            "VERTICAL",
            "FNOMIN",
        )?,
        r0: positive(
            t.number("DIMENSION", "UNLOADED_RADIUS")? * t.length,
            "DIMENSION",
            "UNLOADED_RADIUS",
        )?,
        nompres: positive(
            t.number("OPERATING_CONDITIONS", "NOMPRES")? * t.pressure,
            "OPERATING_CONDITIONS",
            "NOMPRES",
        )?,
        scale,
        long,
        lat,
        align,
    };
    let mut warnings = Vec::new();
    for (section, key, lo, hi) in USUAL {
        let Ok(v) = t.number(section, key) else {
            continue;
        };
        if !(v > lo && v < hi) {
            let line = t.get(section, key).map_or(0, |e| e.1);
            warnings.push(Warning {
                origin: format!("{file}:{line}"),
                key,
                value: v,
                usual: (lo, hi),
            });
        }
    }
    // Coefficients the formulas divide by: zero would give an infinite
    // stiffness or force, or a NaN derivative, at every operating point.
    // The nominal load FNOMIN·LFZO must be positive as FNOMIN is.
    if mf61.scale.lfzo.is_nan() || mf61.scale.lfzo <= 0.0 {
        let line = t.get("SCALING_COEFFICIENTS", "LFZO").map_or(0, |e| e.1);
        let v = mf61.scale.lfzo;
        return Err(err(
            file,
            line,
            format!("LFZO scales the nominal load and must be positive, not {v}"),
        ));
    }
    for (section, key, v) in [
        ("SCALING_COEFFICIENTS", "LMUY", mf61.scale.lmuy),
        ("LATERAL_COEFFICIENTS", "PKY2", mf61.lat.pky2),
    ] {
        if v == 0.0 {
            let line = t.get(section, key).map_or(0, |e| e.1);
            return Err(err(
                file,
                line,
                format!("{key} divides in the Magic Formula and cannot be 0"),
            ));
        }
    }
    // The side the coefficients describe; the other side runs them mirrored.
    let tyreside = t.text("MODEL", "TYRESIDE");
    if let Some(side) = &tyreside {
        let upper = side.trim().to_ascii_uppercase();
        if upper != "LEFT" && upper != "RIGHT" {
            let line = t.get("MODEL", "TYRESIDE").map_or(0, |e| e.1);
            return Err(err(
                file,
                line,
                format!(
                    "TYRESIDE = {side}: only LEFT or RIGHT (the side the file describes) is read"
                ),
            ));
        }
    }
    let inflpres = t
        .optional("OPERATING_CONDITIONS", "INFLPRES")?
        .map(|p| p * t.pressure);
    if let Some(p) = inflpres {
        positive(p, "OPERATING_CONDITIONS", "INFLPRES")?;
    }
    let ranges = Ranges {
        fz: (
            t.optional("VERTICAL_FORCE_RANGE", "FZMIN")?
                .map(|v| v * t.force),
            t.optional("VERTICAL_FORCE_RANGE", "FZMAX")?
                .map(|v| v * t.force),
        ),
        kappa: (
            t.optional("LONG_SLIP_RANGE", "KPUMIN")?,
            t.optional("LONG_SLIP_RANGE", "KPUMAX")?,
        ),
        alpha: (
            t.optional("SLIP_ANGLE_RANGE", "ALPMIN")?,
            t.optional("SLIP_ANGLE_RANGE", "ALPMAX")?,
        ),
        gamma: (
            t.optional("INCLINATION_ANGLE_RANGE", "CAMMIN")?,
            t.optional("INCLINATION_ANGLE_RANGE", "CAMMAX")?,
        ),
        pressure: (
            t.optional("INFLATION_PRESSURE_RANGE", "PRESMIN")?
                .map(|v| v * t.pressure),
            t.optional("INFLATION_PRESSURE_RANGE", "PRESMAX")?
                .map(|v| v * t.pressure),
        ),
    };
    // Coefficients valid one by one can still give no force together (a
    // 1e308 overflowing), or forces no tyre makes (PVY1 = 1e300 shifts Fy
    // by 1e304 N): the file is refused by the key that does it, not a
    // solver later with "non-finite stage cotangent".
    evaluate(&t, &mf61, &ranges, inflpres.unwrap_or(mf61.nompres))?;
    Ok(TirFile {
        mf61,
        inflpres,
        tyreside,
        longvl: t.optional("MODEL", "LONGVL")?.map(|v| v * t.length),
        vxlow: t.optional("MODEL", "VXLOW")?.map(|v| v * t.length),
        ranges,
        warnings,
    })
}

/// The most force per unit of load, and the most slope in slip per unit of
/// load, a tyre is taken to make (`|F| ≤ 100 Fz`, `|∂F/∂α|, |∂F/∂κ| ≤
/// 1e4 Fz` per radian; `Mz` likewise times the radius, with `Fz` at least
/// `FNOMIN`). Real tyres have μ below 4 and stiffnesses of tens of times
/// the load: beyond these a coefficient, not a tyre, is speaking.
pub const ABSURD: (f64, f64) = (100.0, 1e4);

/// What is wrong at a point, if anything: `(what, value)`.
fn fault(t: &Mf61, q: &crate::mf61::Point) -> Option<(String, f64)> {
    use crate::mf61::{Point, forces_jvp};
    let along = |f: fn(&mut Point)| {
        let mut dq = Point::zero();
        f(&mut dq);
        forces_jvp(t, q, &Mf61::zero(), &dq)
    };
    let (f, by_alpha) = along(|d| d.alpha = 1.0);
    let (_, by_kappa) = along(|d| d.kappa = 1.0);
    let (_, by_load) = along(|d| d.fz = 1.0);
    let load = q.fz.max(t.fnomin);
    let (fmax, kmax) = (ABSURD.0 * load, ABSURD.1 * load);
    let checks = [
        ("Fx", f.fx, fmax),
        ("Fy", f.fy, fmax),
        ("Mz", f.mz, fmax * t.r0),
        ("∂Fx/∂κ", by_kappa.fx, kmax),
        ("∂Fy/∂κ", by_kappa.fy, kmax),
        ("∂Fx/∂α", by_alpha.fx, kmax),
        ("∂Fy/∂α", by_alpha.fy, kmax),
        ("∂Mz/∂α", by_alpha.mz, kmax * t.r0),
        ("∂Mz/∂κ", by_kappa.mz, kmax * t.r0),
        // The load slopes only need to be numbers: a steep one is the
        // solver's cost, bounded where it arises (the car's fastest mode).
        ("∂Fx/∂Fz", by_load.fx, f64::INFINITY),
        ("∂Fy/∂Fz", by_load.fy, f64::INFINITY),
        ("∂Mz/∂Fz", by_load.mz, f64::INFINITY),
    ];
    checks
        .into_iter()
        .find(|(_, v, max)| v.is_nan() || v.abs() > *max)
        .map(|(what, v, _)| (what.to_string(), v))
}

/// The coefficient names of [`Mf61`] as `.tir` keys (`lat.pvy1` → `PVY1`),
/// with the section each is read from.
pub(crate) fn key_of(name: &str) -> (&'static str, String) {
    let (group, field) = name.split_once('.').unwrap_or(("", name));
    let section = match group {
        "scale" => "SCALING_COEFFICIENTS",
        "long" => "LONGITUDINAL_COEFFICIENTS",
        "lat" => "LATERAL_COEFFICIENTS",
        "align" => "ALIGNING_COEFFICIENTS",
        _ => match field {
            "fnomin" => return ("VERTICAL", "FNOMIN".into()),
            "r0" => return ("DIMENSION", "UNLOADED_RADIUS".into()),
            _ => return ("OPERATING_CONDITIONS", "NOMPRES".into()),
        },
    };
    (section, field.to_ascii_uppercase())
}

/// The coefficient to blame for `bad`: of those whose neutral value (0, or
/// 1 for a scaling factor) mends it, the largest in magnitude; else the
/// largest. Returns its `.tir` section, key and value.
pub(crate) fn blame(mf61: &Mf61, bad: impl Fn(&Mf61) -> bool) -> (&'static str, String, f64) {
    let names = adrift::names::<Mf61>("");
    let flat = adrift::flatten(mf61);
    let mut order: Vec<usize> = (0..flat.len())
        .filter(|&k| !matches!(names[k].as_str(), "fnomin" | "r0" | "nompres"))
        .collect();
    order.sort_by(|&a, &b| flat[b].abs().total_cmp(&flat[a].abs()));
    let neutral = |name: &str| if name.starts_with("scale.") { 1.0 } else { 0.0 };
    let k = order
        .iter()
        .copied()
        .find(|&k| {
            let mut v = flat.clone();
            v[k] = neutral(&names[k]);
            !bad(&Mf61::read_flat(&v))
        })
        .unwrap_or(order[0]);
    let (section, key) = key_of(&names[k]);
    (section, key, flat[k])
}

/// Evaluates the forces and their slopes over the file's own ranges (load,
/// slip, slip angle, inclination and pressure: their ends and middles, or
/// FNOMIN, 0 and the pressure in use where a range is not given) and
/// refuses a file that gives no finite or no plausible ([`ABSURD`]) value
/// somewhere there, naming the coefficient whose neutral value (0, or 1
/// for a scaling factor) puts it right, else the largest one.
fn evaluate(t: &Entries<'_>, mf61: &Mf61, r: &Ranges, pressure: f64) -> Result<(), Error> {
    let three = |(lo, hi): (Option<f64>, Option<f64>), mid: f64| -> Vec<f64> {
        let mut v = vec![mid];
        v.extend(lo.filter(|x| x.is_finite()));
        v.extend(hi.filter(|x| x.is_finite()));
        v
    };
    let fzs: Vec<f64> = three(r.fz, mf61.fnomin)
        .into_iter()
        .filter(|&f| f > 0.0)
        .collect();
    let kappas = three(r.kappa, 0.0);
    let alphas = three(r.alpha, 0.0);
    let gammas = three(r.gamma, 0.0);
    let pressures: Vec<f64> = three(r.pressure, pressure)
        .into_iter()
        .filter(|&p| p > 0.0)
        .collect();
    let mut points = Vec::new();
    for &fz in &fzs {
        for &gamma in &gammas {
            for &p in &pressures {
                let at = |kappa, alpha| crate::mf61::Point {
                    fz,
                    kappa,
                    alpha,
                    gamma,
                    vx: 16.7,
                    p,
                };
                for &kappa in &kappas {
                    for &alpha in &alphas {
                        points.push(at(kappa, alpha));
                    }
                }
                // Where each curve is steepest: its argument 0, at slip
                // −SHx and slip angle −SHy (the slope there is the stiffness
                // Kxκ or Kyα; a huge LKY makes Fy a step, flat at every
                // other point).
                let fz0 = mf61.fnomin * mf61.scale.lfzo;
                let dfz = (fz - fz0) / fz0;
                let shx = (mf61.long.phx1 + mf61.long.phx2 * dfz) * mf61.scale.lhx;
                let shy = crate::mf61::lateral_parts(mf61, &at(0.0, 0.0), gamma).shy;
                for (kappa, alpha) in [(-shx, 0.0), (0.0, -shy)] {
                    if kappa.is_finite() && alpha.is_finite() {
                        points.push(at(kappa, alpha));
                    }
                }
            }
        }
    }
    let Some((q, (what, value))) = points.iter().find_map(|q| fault(mf61, q).map(|f| (*q, f)))
    else {
        return Ok(());
    };
    let (section, key, blamed) = blame(mf61, |m| fault(m, &q).is_some());
    let line = t.get(section, &key).map_or(0, |e| e.1);
    let how = if value.is_finite() {
        "an absurd value"
    } else {
        "no finite value"
    };
    Err(err(
        t.file,
        line,
        format!(
            "{key} = {} gives {what} {how} ({}) over the file's ranges, at Fz {} N, κ {}, α {} rad, \
             γ {} rad, {} Pa: check {key}",
            crate::error::exact(blamed),
            crate::error::num(value),
            crate::error::num(q.fz),
            crate::error::num(q.kappa),
            crate::error::num(q.alpha),
            crate::error::num(q.gamma),
            crate::error::num(q.p)
        ),
    ))
}

/// The `[UNITS]` section: factors to SI for length, force and pressure;
/// angles must be radians and mass kg, time seconds.
fn units(t: &mut Entries<'_>) -> Result<(), Error> {
    let file = t.file;
    let unit = |t: &Entries<'_>, key: &str, table: &[(&str, f64)]| -> Result<f64, Error> {
        let Some((value, line)) = t.get("UNITS", key) else {
            return Ok(1.0);
        };
        let name = match value {
            Value::Text(s) => s.to_ascii_lowercase(),
            Value::Empty => return Ok(1.0),
            Value::Number(v) => v.to_string(),
        };
        match table.iter().find(|(n, _)| *n == name) {
            Some((_, f)) => Ok(*f),
            None => Err(err(
                file,
                *line,
                format!(
                    "{key} = '{}' is not a unit this reader converts (it reads {})",
                    clip(&name),
                    table
                        .iter()
                        .map(|(n, _)| format!("'{n}'"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            )),
        }
    };
    t.length = unit(
        t,
        "LENGTH",
        &[
            ("meter", 1.0),
            ("metre", 1.0),
            ("m", 1.0),
            ("mm", 1e-3),
            ("millimeter", 1e-3),
            ("cm", 1e-2),
            ("centimeter", 1e-2),
            ("km", 1e3),
            ("inch", 0.0254),
            ("foot", 0.3048),
        ],
    )?;
    t.force = unit(
        t,
        "FORCE",
        &[
            ("newton", 1.0),
            ("n", 1.0),
            ("kn", 1e3),
            ("kilonewton", 1e3),
            ("pound_force", 4.448_221_615_260_5),
            ("lbf", 4.448_221_615_260_5),
        ],
    )?;
    t.pressure = unit(
        t,
        "PRESSURE",
        &[
            ("pascal", 1.0),
            ("pa", 1.0),
            ("kpa", 1e3),
            ("kilopascal", 1e3),
            ("bar", 1e5),
            ("psi", 6_894.757_293_168_36),
        ],
    )?;
    unit(
        t,
        "ANGLE",
        &[("radians", 1.0), ("radian", 1.0), ("rad", 1.0)],
    )?;
    unit(t, "MASS", &[("kg", 1.0), ("kilogram", 1.0)])?;
    unit(t, "TIME", &[("second", 1.0), ("sec", 1.0), ("s", 1.0)])?;
    Ok(())
}

/// The line before a `$` or `!` comment outside a quoted string.
fn strip_comment(line: &str) -> &str {
    let mut quoted = false;
    for (i, c) in line.char_indices() {
        match c {
            '\'' => quoted = !quoted,
            '$' | '!' if !quoted => return &line[..i],
            _ => {}
        }
    }
    line
}

/// Echoed file text, cut and with control characters escaped.
fn clip(s: &str) -> String {
    let mut out: String = s.chars().take(60).flat_map(char::escape_debug).collect();
    if s.chars().count() > 60 {
        out.push('…');
    }
    out
}

/// Reads a `.tir` file from disk (a regular file of at most [`MAX_BYTES`],
/// 1 MiB, with at most [`MAX_KEYS`] keys).
pub fn load(path: &std::path::Path) -> Result<TirFile, Error> {
    let text = crate::file::read_bounded(path, MAX_BYTES as u64, "a tyre property file")?;
    parse(&text, &path.display().to_string())
}

/// MF 6.1's default low-speed threshold `VXLOW` (m/s), for a file that
/// gives none: below it MF-Tyre and MFeval switch to their low-speed model,
/// which this crate does not reproduce.
pub const DEFAULT_VXLOW: f64 = 1.0;

/// The fastest forward speed a point is evaluated at, m/s: tyre speed
/// ratings end below 100 m/s (Y: 300 km/h), and far past it the speed's
/// powers in the formulas overflow (at 1.4e154 m/s, `Vx²`: Mz came out
/// 0.11 N m where it is 25).
pub const MAX_SPEED: f64 = 300.0;

impl TirFile {
    /// The low-speed threshold in force: the file's `VXLOW`, else MF 6.1's
    /// default [`DEFAULT_VXLOW`] (1 m/s).
    pub fn low_speed(&self) -> f64 {
        self.vxlow.unwrap_or(DEFAULT_VXLOW)
    }

    /// Whether the point `q` lies where the file was fitted (its ranges,
    /// and a forward speed of at least `VXLOW`, MF 6.1's default of 1 m/s
    /// when the file gives none: MFeval's low-speed model and input
    /// saturation are not reproduced, so outside them this model does not
    /// say what MFeval would); a negative speed (a wheel rolling backwards)
    /// is refused. The error names the input and its range, with every
    /// digit of the value that shows why (`18000.001 N`, not `18000 N`).
    ///
    /// ```
    /// use adrift_vehicle::{mf61::Point, tir};
    /// let t = tir::parse(include_str!("../tests/fixtures/mf61/MagicFormula61_Parameters.tir"), "t.tir").unwrap();
    /// let q = Point { fz: 18000.001, kappa: 0.0, alpha: 0.0, gamma: 0.0, vx: 16.7, p: 260000.0 };
    /// let e = t.check_point(&q).unwrap_err().to_string();
    /// assert!(e.contains("18000.001 N is outside the file's range"), "{e}");
    /// let slow = Point { fz: 4000.0, vx: 0.0, ..q };
    /// assert!(t.check_point(&slow).unwrap_err().to_string().contains("VXLOW"));
    /// ```
    pub fn check_point(&self, q: &crate::mf61::Point) -> Result<(), Error> {
        use crate::error::exact;
        let r = &self.ranges;
        let vxlow = self.low_speed();
        if q.vx.is_finite() && q.vx < 0.0 {
            return Err(Error::OutOfRange {
                what: "the speed",
                unit: "m/s",
                value: q.vx,
                range: format!(
                    "what this model takes: it is negative (a wheel rolling backwards is not \
                     modelled); give a forward speed of at least VXLOW = {} m/s",
                    exact(vxlow)
                ),
            });
        }
        let inputs = [
            ("the load Fz", "N", q.fz, r.fz),
            ("the longitudinal slip", "", q.kappa, r.kappa),
            ("the slip angle", "rad", q.alpha, r.alpha),
            ("the inclination", "rad", q.gamma, r.gamma),
            ("the pressure", "Pa", q.p, r.pressure),
        ];
        for (what, unit, v, (lo, hi)) in inputs {
            let below = lo.is_some_and(|lo| v < lo);
            let above = hi.is_some_and(|hi| v > hi);
            if !v.is_finite() || below || above {
                let range = match (lo, hi) {
                    (Some(lo), Some(hi)) => format!("[{}, {}]", exact(lo), exact(hi)),
                    (Some(lo), None) => format!("at least {}", exact(lo)),
                    (None, Some(hi)) => format!("at most {}", exact(hi)),
                    (None, None) => "finite".into(),
                };
                return Err(Error::OutOfRange {
                    what,
                    unit,
                    value: v,
                    range: format!("the file's range {range} {unit}").trim_end().into(),
                });
            }
        }
        if q.vx > MAX_SPEED {
            return Err(Error::OutOfRange {
                what: "the speed",
                unit: "m/s",
                value: q.vx,
                range: format!(
                    "what this model takes: at most {} m/s (MAX_SPEED), past any tyre's speed \
                     rating",
                    exact(MAX_SPEED)
                ),
            });
        }
        if !q.vx.is_finite() || q.vx < vxlow {
            let whose = if self.vxlow.is_some() {
                "the file's VXLOW"
            } else {
                "VXLOW, MF 6.1's default (the file gives none)"
            };
            return Err(Error::OutOfRange {
                what: "the speed",
                unit: "m/s",
                value: q.vx,
                range: format!(
                    "the model's range: at least {} m/s, {whose}; below it MF-Tyre's low-speed \
                     model applies, which this crate does not reproduce",
                    exact(vxlow)
                ),
            });
        }
        if q.fz <= 0.0 {
            return Err(Error::Argument(format!(
                "the load Fz must be positive (got {} N)",
                exact(q.fz)
            )));
        }
        if q.p <= 0.0 {
            return Err(Error::Argument(format!(
                "the pressure must be positive (got {} Pa)",
                exact(q.p)
            )));
        }
        Ok(())
    }
}
