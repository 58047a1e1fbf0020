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
        // Far outside what fitted files hold, or no force together (a
        // newcomer's hangs and grinds).
        (
            with_line("PKY1", "PKY1 = -1e308"),
            "PKY1 = -1e308 is outside the range",
        ),
        (with_line("PDY1", "PDY1 = 1e308"), "outside the range"),
        (
            with_line("PKY4", "PKY4 = 1e300"),
            "PKY4 = 1e300 is outside the range",
        ),
        (
            with_line("PCY1", "PCY1 = 0"),
            "PCY1 = 0 is outside the range",
        ),
        (
            with_line("PEY1", "PEY1 = -1e300"),
            "PEY1 = -1e300 is outside the range",
        ),
        (
            with_line("LKY", "LKY = 1e308"),
            "no finite force or slope at FNOMIN",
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
