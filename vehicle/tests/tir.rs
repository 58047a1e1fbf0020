//! The `.tir` reader on the example file and on the ways real files differ
//! from it: empty keys, other units, other FITTYPs, missing, repeated or
//! malformed keys — what is valid is read, the rest refused by file, line
//! and key.

use adrift_vehicle::mf61::{Point, forces};
use adrift_vehicle::tir::{self, TirFile};

const TEXT: &str = include_str!("fixtures/mf61/MagicFormula61_Parameters.tir");

fn parse(text: &str) -> Result<TirFile, String> {
    tir::parse(text, "t.tir").map_err(|e| e.to_string())
}

/// Replaces the first line whose key is `key` by `line`.
fn with_line(key: &str, line: &str) -> String {
    let mut done = false;
    TEXT.lines()
        .map(|l| {
            let k = l.split('=').next().unwrap_or("").trim();
            if !done && k == key {
                done = true;
                line.to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn the_example_file_is_read() {
    let t = parse(TEXT).unwrap();
    assert_eq!(t.mf61.r0, 0.3943);
    assert_eq!(t.mf61.nompres, 260000.0);
    assert_eq!(t.inflpres, Some(260000.0));
    assert_eq!(t.tyreside.as_deref(), Some("RIGHT"));
    assert_eq!((t.longvl, t.vxlow), (Some(16.6), Some(1.0)));
    assert_eq!(t.mf61.align.qbz10, 17.3439);
    assert_eq!(t.mf61.scale.lmuy, 1.0);
}

#[test]
fn an_empty_inflpres_falls_back_to_nompres() {
    let t = parse(&with_line("INFLPRES", "INFLPRES =")).unwrap();
    assert_eq!((t.inflpres, t.pressure()), (None, 260000.0));
    let t = parse(&with_line("INFLPRES", "INFLPRES = 230000 $ lower")).unwrap();
    assert_eq!(t.pressure(), 230000.0);
}

#[test]
fn other_units_are_converted_and_give_the_same_forces() {
    let si = parse(TEXT).unwrap();
    let mut text = with_line("LENGTH", "LENGTH = 'mm'");
    text = text.replace(
        "UNLOADED_RADIUS          =    0.3943",
        "UNLOADED_RADIUS = 394.3",
    );
    text = text.replace("FORCE                    =    'newton'", "FORCE = 'kN'");
    text = text.replace("FNOMIN                   =    6752", "FNOMIN = 6.752");
    text = text.replace("[UNITS]", "[UNITS]\nPRESSURE = 'kPa'");
    text = text.replace("INFLPRES                 =    260000", "INFLPRES = 260");
    text = text.replace("NOMPRES                  =    260000", "NOMPRES = 260");
    // The load and pressure ranges too: the reader evaluates the forces
    // over them.
    text = text.replace("FZMAX                    =    18000", "FZMAX = 18");
    text = text.replace("PRESMIN                  =    200000", "PRESMIN = 200");
    text = text.replace("PRESMAX                  =    400000", "PRESMAX = 400");
    let other = parse(&text).unwrap();
    let q = Point {
        fz: 5000.0,
        kappa: 0.05,
        alpha: 0.03,
        gamma: 0.01,
        vx: 16.7,
        p: 250000.0,
    };
    let (a, b) = (forces(&si.mf61, &q), forces(&other.mf61, &q));
    for (x, y) in [(a.fx, b.fx), (a.fy, b.fy), (a.mz, b.mz)] {
        assert!((x - y).abs() <= 1e-12 * x.abs(), "{x} vs {y}");
    }
}

#[test]
fn what_is_not_valid_is_refused_by_name() {
    let cases: Vec<(String, &str)> = vec![
        (
            with_line("FITTYP", "FITTYP = 62"),
            "FITTYP = 62: only Magic Formula 6.1",
        ),
        (
            with_line("FITTYP", "FITTYP = 'x'"),
            "FITTYP must be a number",
        ),
        (with_line("FITTYP", "$ no fittyp"), "FITTYP is missing"),
        (
            with_line("ANGLE", "ANGLE = 'degrees'"),
            "ANGLE = 'degrees' is not a unit",
        ),
        (
            with_line("LENGTH", "LENGTH = 'furlong'"),
            "LENGTH = 'furlong'",
        ),
        (
            with_line("PKY1", "$ PKY1 removed"),
            "[LATERAL_COEFFICIENTS] PKY1 is missing",
        ),
        (with_line("PKY1", "PKY1 = "), "PKY1 has no value"),
        (with_line("PDY1", "PDY1 = 1.0085e"), "PDY1 must be a number"),
        (with_line("PDY1", "PDY1 = nan"), "PDY1 must be a number"),
        (with_line("PDY2", "PDY1 = 1.0"), "PDY1 is given twice"),
        (
            with_line("FNOMIN", "FNOMIN = -6752"),
            "FNOMIN must be positive",
        ),
        (
            with_line("TYRESIDE", "TYRESIDE = 'RIGHT"),
            "an unclosed quote",
        ),
        (with_line("PCY1", "PCY1 1.4759"), "expected KEY = value"),
        (with_line("PCY1", "[LATERAL"), "must end with ']'"),
        (
            with_line("LFZO", "LFZO = 0"),
            "LFZO scales the nominal load",
        ),
        (with_line("LFZO", "LFZO = -1"), "must be positive"),
        (with_line("LMUY", "LMUY = 0"), "LMUY divides"),
        (with_line("PKY2", "PKY2 = 0.0"), "PKY2 divides"),
        (
            with_line("TYRESIDE", "TYRESIDE = 'SYMMETRIC'"),
            "TYRESIDE = SYMMETRIC: only LEFT or RIGHT",
        ),
        // No finite or no plausible force or slope over the file's own
        // ranges: refused by the key that does it.
        (with_line("PKY1", "PKY1 = -1e308"), "PKY1 = -1e308 gives"),
        (
            with_line("PDY1", "PDY1 = 1e308"),
            "PDY1 = 1e308 gives Fy no finite value",
        ),
        (with_line("LKY", "LKY = 1e308"), "LKY = 1e308 gives"),
        // PVY1 = 1e300 shifted Fy by 1e304 N and passed, to fail in a solver
        // with "non-finite stage cotangent … (component 0)".
        (
            with_line("PVY1", "PVY1 = 1e300"),
            "PVY1 = 1e300 gives Fy an absurd value",
        ),
        // LKY = 1e300 made Fy a step: "the car does not respond to the steer".
        (
            with_line("LKY", "LKY = 1e300"),
            "LKY = 1e300 gives ∂Fy/∂α an absurd value",
        ),
    ];
    for (text, needle) in cases {
        let e = parse(&text).unwrap_err();
        assert!(e.contains(needle), "`{needle}` not in {e}");
        assert!(e.starts_with("t.tir"), "{e}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }
    // A line number where there is a line.
    let e = parse(&with_line("PDY1", "PDY1 = fast")).unwrap_err();
    let line = TEXT
        .lines()
        .position(|l| l.trim_start().starts_with("PDY1"))
        .unwrap()
        + 1;
    assert!(e.starts_with(&format!("t.tir:{line}:")), "{e}");
    // Comments with `!` and `$`, quotes holding them, and blank lines are fine.
    // (TYRESIDE takes only LEFT or RIGHT: the refusal quotes the whole value.)
    let text = with_line("TYRESIDE", "TYRESIDE = 'RIGHT $ not a comment' ! a comment");
    let e = parse(&text).unwrap_err();
    assert!(e.contains("TYRESIDE = RIGHT $ not a comment: only"), "{e}");
    let text = with_line("TYRESIDE", "TYRESIDE = 'left' $ a comment");
    assert_eq!(parse(&text).unwrap().tyreside.as_deref(), Some("left"));
    assert!(!parse(&text).unwrap().right_side());
    // Not text at all.
    assert!(parse("\u{0}\u{1}garbage").is_err());
    assert!(tir::load(std::path::Path::new("/dev/zero")).is_err());
    assert!(tir::load(std::path::Path::new("/nonexistent.tir")).is_err());
}

/// Real files carry sections the model does not read, some of them tables
/// without keys (`[SHAPE]`): they are skipped; the same rows in a section the
/// model reads are refused.
#[test]
fn unread_table_sections_are_skipped() {
    let shape = "\n[SHAPE]\n{radial width}\n 1.0    0.0\n 1.0    0.4\n 0.9    0.9\n";
    let text = format!("{TEXT}{shape}");
    let with = parse(&text).unwrap();
    assert_eq!(with, parse(TEXT).unwrap());
    let e = parse(&with_line("PCY1", " 1.0    0.4")).unwrap_err();
    assert!(e.contains("expected KEY = value"), "{e}");
}

/// Values outside the ranges fitted files usually hold are read as written
/// and reported, by key, in the reader's typed list of warnings: a reader
/// must not refuse what a fitting tool produced. (It refused PKY4 = 1e300,
/// PCY1 = 0 and PEY1 = -1e300 outright, and a real FSAE file's QCZ1.)
#[test]
fn unusual_values_are_read_with_a_warning() {
    let fsae = include_str!("fixtures/mf61/fsae_like.tir");
    let t = tir::parse(fsae, "fsae_like.tir").unwrap();
    assert_eq!(t.mf61.align.qcz1, 58.8187);
    assert_eq!(t.mf61.fnomin, 1100.0);
    assert_eq!(t.warnings.len(), 1, "{:?}", t.warnings);
    let w = &t.warnings[0];
    assert_eq!((w.key, w.value, w.usual), ("QCZ1", 58.8187, (0.0, 3.0)));
    let line = fsae.lines().position(|l| l.starts_with("QCZ1")).unwrap() + 1;
    assert_eq!(
        w.to_string(),
        format!(
            "fsae_like.tir:{line}: QCZ1 = 58.8187 is outside the range fitted MF 6.1 files \
             usually hold (0 < QCZ1 < 3); read as written"
        )
    );
    // Its forces are the formula's at any point of its ranges.
    let q = Point {
        fz: 700.0,
        kappa: 0.02,
        alpha: 0.05,
        gamma: 0.0,
        vx: 15.0,
        p: 83000.0,
    };
    t.check_point(&q).unwrap();
    let f = forces(&t.mf61, &q);
    assert!(f.fx.is_finite() && f.fy.is_finite() && f.mz.is_finite());
    // The example file has none; each of these loads with one, naming it.
    assert!(parse(TEXT).unwrap().warnings.is_empty());
    for (key, line) in [
        ("PKY4", "PKY4 = 1e300"),
        ("PCY1", "PCY1 = 0"),
        ("PEY1", "PEY1 = -1e300"),
        ("QCZ1", "QCZ1 = 58.8187"),
    ] {
        let t = parse(&with_line(key, line)).unwrap();
        assert_eq!(t.warnings.len(), 1, "{line}");
        assert_eq!(t.warnings[0].key, key);
        assert!(
            t.warnings[0].to_string().starts_with("t.tir:"),
            "{}",
            t.warnings[0]
        );
    }
}

/// A tyre whose force changes with the load at 1e298 N per N (PKY4 =
/// 1e300) makes a car whose fastest mode no integrator follows: refused up
/// front with the rate, an estimate of the steps, and the key (a step steer
/// ground for a minute), while the same car on the example file runs.
#[test]
fn a_tyre_too_steep_in_the_load_is_refused_before_any_run() {
    use adrift_vehicle::double_track::DoubleTrack;
    use adrift_vehicle::manoeuvre::Settings;
    let dir = std::env::temp_dir().join(format!("adrift-tir-steep-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("ok.tir"), TEXT).unwrap();
    std::fs::write(dir.join("steep.tir"), with_line("PKY4", "PKY4 = 1e300")).unwrap();
    let car = adrift_vehicle::double_track_file::civic_si()
        .to_toml()
        .unwrap();
    let with = |tir: &str| {
        car.replacen(
            "[rear_tyre]\nmodel = \"pacejka\"\nb = 10.7496\nc = 1.3\ne = 0.97\nmu = 1.0",
            &format!("[rear_tyre]\nmodel = \"mf61\"\ntir = \"{tir}\""),
            1,
        )
    };
    let ok = DoubleTrack::from_toml(&with("ok.tir"), "ok.toml", &dir).unwrap();
    let start = std::time::Instant::now();
    adrift_vehicle::four_wheel::step_steer(&ok, 0.2, 1.0, &Settings::default()).unwrap();
    let e = DoubleTrack::from_toml(&with("steep.tir"), "steep.toml", &dir).unwrap_err();
    assert!(start.elapsed().as_secs() < 20);
    assert!(
        matches!(e, adrift_vehicle::Error::StiffCar { rate, .. } if rate > 1e200),
        "{e}"
    );
    let m = e.to_string();
    assert!(
        m.contains("steps per second") && m.contains("PKY4 = 1e300"),
        "{m}"
    );
    assert_eq!(m.lines().count(), 1);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A text beyond the size or key limits is refused before it is read
/// further (a 30 MB text of 2 million keys took 2.1 s and 640 MB to parse);
/// a file at the limits is read. Counts, not times: the limits are
/// `tir::MAX_BYTES` and `tir::MAX_KEYS`.
#[test]
fn files_beyond_the_size_and_key_limits_are_refused() {
    use adrift_vehicle::error::Error;
    // The example with padding keys in a section the model does not read.
    let padded = |keys: usize| {
        let mut t = format!("{TEXT}\n[PADDING]\n");
        for i in 0..keys {
            t.push_str(&format!("K{i} = 1\n"));
        }
        t
    };
    let own = TEXT.lines().filter(|l| tir_key(l)).count();
    assert!(own < 1000, "{own}");
    // At the key limit: read.
    parse(&padded(tir::MAX_KEYS - own)).unwrap();
    // One more: refused, naming the line of the key past the limit.
    let text = padded(tir::MAX_KEYS - own + 1);
    match tir::parse(&text, "t.tir") {
        Err(Error::TooLarge {
            count, limit, unit, ..
        }) => assert_eq!((count, limit, unit), (10_001, 10_000, "keys")),
        other => panic!("{other:?}"),
    }
    let e = parse(&text).unwrap_err();
    assert!(
        e.starts_with("t.tir has 10001 keys, more than the 10000 allowed")
            && e.contains(&format!("line {}", text.lines().count())),
        "{e}"
    );
    // Beyond the size limit, in comments that cost nothing else: refused by
    // size, whatever the keys.
    let mut big = TEXT.to_string();
    while big.len() <= tir::MAX_BYTES {
        big.push_str("$ a comment line of the kind every file has, repeated\n");
    }
    match tir::parse(&big, "big.tir") {
        Err(Error::TooLarge { count, limit, .. }) => {
            assert_eq!((count, limit), (big.len() as u64, 1 << 20))
        }
        other => panic!("{other:?}"),
    }
    let e = parse(&big).unwrap_err();
    assert!(e.contains("bytes, more than the 1048576 allowed"), "{e}");
    // Just under it: read.
    big.truncate(TEXT.len());
    while big.len() + 60 <= tir::MAX_BYTES {
        big.push_str("$ a comment line of the kind every file has, repeated\n");
    }
    parse(&big).unwrap();
}

/// Whether a line of the example is a `KEY = value` entry.
fn tir_key(line: &str) -> bool {
    let body = line.split(['$', '!']).next().unwrap_or("").trim();
    !body.starts_with('[') && body.contains('=')
}
