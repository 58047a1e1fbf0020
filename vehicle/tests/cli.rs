//! The `handling` command as a user runs it: the default study writes
//! every plot and the CSV, `--json` output parses (into the library's own
//! types, bit for bit) and has the documented keys, and every kind of bad
//! input exits with code 2 and one line naming the problem.
//!
//! These live in the vehicle crate because only a package's own
//! integration tests are given the path of its binary.

use adrift_vehicle::json::StepSteerJson;
use adrift_vehicle::manoeuvre::{Settings, metrics, step_steer};
use adrift_vehicle::plots::FILES;
use adrift_vehicle::single_track::Vehicle;
use adrift_vehicle::tyre::Tyre;
use proptest::prelude::*;
use std::path::PathBuf;
use std::process::{Command, Output};

fn handling(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_handling"))
        .args(args)
        .output()
        .expect("the handling binary runs")
}

/// A fresh directory for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("adrift-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn stdout(o: &Output) -> String {
    String::from_utf8(o.stdout.clone()).unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8(o.stderr.clone()).unwrap()
}

#[test]
fn default_run_writes_every_plot_and_the_csv() {
    let dir = scratch("study");
    let out = dir.join("report");
    let o = handling(&["--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    assert!(text.contains("steady yaw rate 13.90 deg/s, sideslip -2.17 deg, lateral accel 0.62 g"));
    assert!(text.contains("PASS"));
    for f in FILES {
        let path = out.join(f);
        let body = std::fs::read_to_string(&path).unwrap_or_else(|_| panic!("{f} missing"));
        if f.ends_with(".svg") {
            assert!(
                body.starts_with("<svg") && body.trim_end().ends_with("</svg>"),
                "{f}"
            );
            assert!(
                body.contains("<polyline") || body.contains("<rect"),
                "{f} draws nothing"
            );
        } else if f == "index.html" {
            // One page: the report text, the headline table, every plot inline.
            assert!(body.starts_with("<!DOCTYPE html>") && body.trim_end().ends_with("</html>"));
            assert!(body.contains("steady yaw rate 13.90 deg/s"));
            assert!(body.contains("<table>") && body.contains("ISO 7401 yaw phase at 1 Hz"));
            let svgs = FILES.iter().filter(|n| n.ends_with(".svg")).count();
            assert_eq!(body.matches("<svg").count(), svgs);
            // Nothing fetched from elsewhere (the SVG namespace URI is a name, not a link).
            assert!(!body.contains("<script"));
            for link in ["src=\"http", "href=\"http", "url(http", "@import"] {
                assert!(!body.contains(link), "{link}");
            }
        } else {
            let mut lines = body.lines();
            let header = lines.next().unwrap();
            assert!(header.starts_with("time_s,"), "{header}");
            let rows: Vec<Vec<f64>> = lines
                .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
                .collect();
            assert_eq!(rows.len(), Settings::default().samples);
            assert!(rows.iter().all(|r| r.len() == header.split(',').count()));
            assert_eq!(rows.last().unwrap()[0], 4.0);
        }
        assert!(text.contains(f), "the report lists {f}");
    }
    // The `study` subcommand is the same run.
    let again = dir.join("again");
    let o = handling(&["study", "--out", again.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let r = v["step_steer"]["yaw_rate"].as_f64().unwrap();
    assert!((r.to_degrees() - 13.90).abs() < 0.005);
    assert!(v["gate"]["pass"].as_bool().unwrap());
    assert!(v["skipped"].as_array().unwrap().is_empty());
    for f in FILES {
        assert!(again.join(f).exists());
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn step_steer_json_has_the_documented_keys() {
    let o = handling(&["step-steer", "--steer-deg", "1", "--t-end", "4", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    for k in [
        "yaw_rate",
        "lateral_velocity",
        "sideslip_deg",
        "lateral_accel_g",
        "d_yaw_rate",
        "d_lateral_velocity",
        "steady",
    ] {
        assert!(v.get(k).is_some(), "missing {k}");
    }
    let names = [
        "mass",
        "yaw_inertia",
        "lf",
        "lr",
        "speed",
        "rear_scale",
        "steer",
        "front_tyre.b",
        "front_tyre.c",
        "front_tyre.e",
        "front_tyre.mu",
        "rear_tyre.b",
        "rear_tyre.c",
        "rear_tyre.e",
        "rear_tyre.mu",
    ];
    for g in ["d_yaw_rate", "d_lateral_velocity"] {
        let obj = v[g].as_object().unwrap();
        assert_eq!(obj.len(), names.len());
        for n in names {
            assert!(obj[n].is_f64(), "{g}.{n}");
        }
    }
    let steady = &v["steady"];
    for k in [
        "yaw_rate",
        "lateral_velocity",
        "stable",
        "eigenvalues",
        "d_yaw_rate",
    ] {
        assert!(steady.get(k).is_some(), "missing steady.{k}");
    }
    assert_eq!(steady["stable"], serde_json::Value::Bool(true));
    assert!(
        steady["eigenvalues"]
            .as_array()
            .unwrap()
            .iter()
            .all(|e| e.as_array().unwrap().len() == 2)
    );
    assert!((v["d_yaw_rate"]["rear_scale"].as_f64().unwrap() + 8.2360e-2).abs() < 1e-6);
    // An oversteering car diverges: no steady state, `null`.
    let dir = scratch("oversteer");
    let file = dir.join("soft.toml");
    let car = Vehicle {
        rear_scale: 0.35,
        ..Vehicle::sedan()
    };
    car.save(&file).unwrap();
    let o = handling(&[
        "step-steer",
        "--vehicle",
        file.to_str().unwrap(),
        "--steer-deg",
        "2",
        "--t-end",
        "6",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert!(v["steady"].is_null());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Every subcommand's `--json` is one parseable object or array.
#[test]
fn every_subcommand_speaks_json() {
    let runs: [&[&str]; 6] = [
        &[
            "sweep", "speed", "--from", "10", "--to", "40", "--points", "4",
        ],
        &[
            "sweep", "steer", "--from", "0.5", "--to", "4", "--points", "4",
        ],
        &[
            "sweep",
            "rear-scale",
            "--from",
            "0.8",
            "--to",
            "1.4",
            "--points",
            "3",
        ],
        &["sensitivity"],
        &["optimise", "--target-gain", "4.5"],
        &["limit"],
    ];
    for args in runs {
        let mut a = args.to_vec();
        a.push("--json");
        let o = handling(&a);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        let v: serde_json::Value =
            serde_json::from_str(&stdout(&o)).unwrap_or_else(|e| panic!("{args:?}: {e}"));
        assert!(v.is_object() || v.is_array(), "{args:?}");
    }
    let o = handling(&["optimise", "--target-gain", "4.5", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert!((v["gain"].as_f64().unwrap() - 4.5).abs() < 1e-8);
    // The critical speed needs an oversteering car.
    let dir = scratch("critical");
    let file = dir.join("soft.toml");
    Vehicle {
        rear_scale: 0.5,
        ..Vehicle::sedan()
    }
    .save(&file)
    .unwrap();
    let o = handling(&[
        "critical-speed",
        "--vehicle",
        file.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert!((v["critical_speed"].as_f64().unwrap() - 28.75).abs() < 0.01);
    std::fs::remove_dir_all(&dir).unwrap();
    // `vehicle` prints a file that loads back as the sedan.
    let o = handling(&["vehicle"]);
    assert_eq!(
        Vehicle::from_toml(&stdout(&o), "stdout").unwrap(),
        Vehicle::sedan()
    );
}

/// Bad input of every kind: exit code 2, nothing on stdout, one line on
/// stderr naming the problem, and never a panic.
#[test]
fn bad_input_exits_2_with_one_line() {
    let dir = scratch("bad");
    let write = |name: &str, text: String| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let sedan = Vehicle::sedan().to_toml();
    let unknown = write("unknown.toml", sedan.replace("lf = ", "grip = 2.0\nlf = "));
    let missing = write(
        "missing.toml",
        sedan.replace("mu = 1.0\n[rear_tyre]", "[rear_tyre]"),
    );
    let negative = write(
        "negative.toml",
        sedan.replace("mass = 1500.0", "mass = -1500.0"),
    );
    let garbage = write("garbage.toml", "this is not toml".into());
    let nan = write("nan.toml", sedan.replace("speed = 25.0", "speed = nan"));
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["--vehicle", "/nonexistent/car.toml"],
            "/nonexistent/car.toml",
        ),
        (vec!["--vehicle", &unknown], "unknown field `grip`"),
        (vec!["study", "--vehicle", &missing], "missing field `mu`"),
        (
            vec!["--vehicle", &negative],
            "`mass` must be in [1, 1e5] kg",
        ),
        (vec!["--vehicle", &garbage], "garbage.toml line 1"),
        (
            vec!["sensitivity", "--vehicle", &nan],
            "`speed` must be in [0.001, 150] m/s",
        ),
        (vec!["--frobnicate"], "--frobnicate"),
        (vec!["fly"], "fly"),
        (vec!["step-steer", "--t-end", "4"], "--steer-deg"),
        (
            vec!["step-steer", "--steer-deg", "one", "--t-end", "4"],
            "one",
        ),
        (
            vec!["step-steer", "--steer-deg", "1", "--t-end", "-4"],
            "end time",
        ),
        (
            vec!["step-steer", "--steer-deg", "120", "--t-end", "4"],
            "steer",
        ),
        (
            vec!["step-steer", "--steer-deg", "nan", "--t-end", "4"],
            "steer",
        ),
        (
            vec![
                "step-steer",
                "--steer-deg",
                "1",
                "--t-end",
                "4",
                "--rtol",
                "-1",
            ],
            "rtol",
        ),
        (vec!["sweep", "sideways"], "sideways"),
        (vec!["sweep", "speed", "--points", "1"], "points"),
        (vec!["optimise", "--target-gain", "-3"], "target"),
        (vec!["critical-speed"], "understeers"),
        (vec!["limit", "--departure", "2"], "departure"),
        (vec!["--out", "/proc/forbidden/report"], "/proc/forbidden"),
    ];
    for (args, needle) in cases {
        let o = handling(&args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(o.stdout.is_empty(), "{args:?} printed {}", stdout(&o));
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(err.starts_with("handling: "), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: `{needle}` not in {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

// The ranges of adrift-tests' `strategies`, restated: this crate's tests
// cannot use that crate (it depends on this one, and a dev-dependency cycle
// would give two incompatible copies of `Vehicle`).
fn tyre() -> impl Strategy<Value = Tyre> {
    (4.0..16.0, 1.1..1.9, -1.0..1.0, 0.5..1.3).prop_map(|(b, c, e, mu)| Tyre { b, c, e, mu })
}

fn vehicle() -> impl Strategy<Value = Vehicle> {
    (
        (800.0..3000.0, 800.0..5000.0, 0.8..2.0, 0.8..2.0, 5.0..50.0),
        tyre(),
        tyre(),
        0.3..2.0,
    )
        .prop_map(
            |((mass, yaw_inertia, lf, lr, speed), front_tyre, rear_tyre, rear_scale)| Vehicle {
                mass,
                yaw_inertia,
                lf,
                lr,
                speed,
                front_tyre,
                rear_tyre,
                rear_scale,
            },
        )
}

proptest! {
    // Each case starts a process: few cases, each a different car.
    #![proptest_config(ProptestConfig { cases: 8, ..ProptestConfig::default() })]

    /// The CLI's JSON reads back into `StepSteerJson` and equals, bit for
    /// bit, what the library computes for the same file and arguments.
    #[test]
    fn cli_json_round_trips(car in vehicle(), steer_deg in -3.0..3.0f64, t_end in 0.5..6.0f64) {
        let dir = scratch(&format!("rt-{}", steer_deg.to_bits()));
        let file = dir.join("car.toml");
        car.save(&file).unwrap();
        let (sd, te) = (format!("{steer_deg:?}"), format!("{t_end:?}"));
        let o = handling(&["step-steer", "--vehicle", file.to_str().unwrap(), "--steer-deg", &sd, "--t-end", &te, "--json"]);
        prop_assert!(o.status.success(), "{}", stderr(&o));
        let got: StepSteerJson = serde_json::from_str(&stdout(&o)).unwrap();
        let s = Settings::default();
        let r = step_steer(&car, steer_deg.to_radians(), t_end, &s).unwrap();
        let want = StepSteerJson::new(&r, metrics(&r, &s).ok().as_ref());
        prop_assert_eq!(got, want);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

/// `handling tyre`: the reference table's first point through the CLI, its
/// exact JSON keys, the plots, and bad input refused with one line.
#[test]
fn tyre_evaluates_an_operating_point() {
    let tir = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/mf61/MagicFormula61_Parameters.tir"
    );
    let base = [
        "tyre", "--tir", tir, "--fz", "3376", "--kappa", "-0.15", "--alpha", "-0.2", "--gamma", "0",
    ];
    let o = handling(&[&base[..], &["--json"]].concat());
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    for (key, want) in [
        ("Fx", -2136.149946154095),
        ("Fy", 2500.913894365061),
        ("Mz", 3.8252410373263657),
        ("Fx0", -3880.5084844768035),
        ("Fy0", 3571.7543620238425),
        ("Mz0", 1.1634294097293465),
    ] {
        let got = v[key].as_f64().unwrap();
        assert!(
            (got - want).abs() <= 1e-9 * want.abs() + 1e-6,
            "{key}: {got} vs {want}"
        );
    }
    let d = &v["derivatives"];
    for (key, want) in [
        ("dFy_dalpha", -3253.294855835878),
        ("dFy_dFz", 0.6947474760358354),
        ("dFx_dkappa", 9998.47973869056),
        ("dFy_dPKY1", 10.50852611562924),
        ("dFy_dPDY1", 2563.3982295379133),
        ("dFy_dPCY1", -596.511696290265),
        ("dFy_dPEY1", 148.4676407620559),
    ] {
        let got = d[key].as_f64().unwrap();
        assert!(
            (got - want).abs() <= 1e-9 * want.abs() + 1e-6,
            "{key}: {got} vs {want}"
        );
    }
    // Readable text, and the plots.
    let dir = std::env::temp_dir().join(format!("adrift-tyre-{}", std::process::id()));
    let o = handling(&[&base[..], &["--plot", dir.to_str().unwrap()]].concat());
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).contains("Fy 2500.91 N"), "{}", stdout(&o));
    for f in adrift_vehicle::plots::TYRE_FILES {
        let svg = std::fs::read_to_string(dir.join(f)).unwrap();
        assert!(svg.starts_with("<svg") && svg.len() > 5000, "{f}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
    // Bad input: one line, exit 2.
    for (args, needle) in [
        (
            vec![
                "tyre", "--tir", tir, "--fz", "30000", "--kappa", "0", "--alpha", "0", "--gamma",
                "0",
            ],
            "outside the file's range",
        ),
        (
            vec![
                "tyre", "--tir", tir, "--fz", "4000", "--kappa", "0", "--alpha", "2", "--gamma",
                "0",
            ],
            "slip angle",
        ),
        (
            vec![
                "tyre", "--tir", tir, "--fz", "4000", "--kappa", "0", "--alpha", "0", "--gamma",
                "0", "--vx", "0.5",
            ],
            "speed",
        ),
        (
            vec![
                "tyre", "--tir", tir, "--fz", "nan", "--kappa", "0", "--alpha", "0", "--gamma", "0",
            ],
            "load",
        ),
        (
            vec![
                "tyre",
                "--tir",
                "/nonexistent.tir",
                "--fz",
                "4000",
                "--kappa",
                "0",
                "--alpha",
                "0",
                "--gamma",
                "0",
            ],
            "/nonexistent.tir",
        ),
        (
            vec![
                "tyre",
                "--tir",
                "/dev/zero",
                "--fz",
                "4000",
                "--kappa",
                "0",
                "--alpha",
                "0",
                "--gamma",
                "0",
            ],
            "not a regular file",
        ),
    ] {
        let o = handling(&args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(needle), "`{needle}` not in {err}");
    }
}

/// The standard tests as subcommands: JSON with gradients, text, and bad
/// input refused with one line.
#[test]
fn standard_test_subcommands() {
    let o = handling(&["steady-state-circular", "--ay", "1,4", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v.as_array().unwrap().len(), 2);
    assert!(
        v[1]["d_understeer_gradient"]["rear_tyre.b"]
            .as_f64()
            .unwrap()
            > 0.0
    );
    // Linearised by default, sine runs on request: the same curve at a
    // small amplitude, and the summary from the linearisation in both.
    let dir = scratch("frequency");
    let plot = dir.join("fr");
    let mut phases = Vec::new();
    for extra in [&[][..], &["--time-domain", "--amplitude-deg", "0.05"][..]] {
        let mut args = vec!["frequency-response", "--freqs", "0.5,1", "--json"];
        args.extend(extra);
        args.extend(["--plot", plot.to_str().unwrap()]);
        let o = handling(&args);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
        let phase = v["points"][1]["yaw_rate"]["phase_deg"].as_f64().unwrap();
        assert!(phase < 0.0);
        assert!(v["peak_ratio"].as_f64().unwrap() >= 1.0);
        assert!(v["d_yaw_phase_1hz"]["yaw_inertia"].as_f64().unwrap() < 0.0);
        assert_eq!(v["plots"].as_array().unwrap().len(), 2);
        phases.push((phase, v["yaw_phase_1hz_deg"].as_f64().unwrap()));
    }
    // The linearised 1 Hz point is the summary's; the sine run measures it.
    assert_eq!(phases[0].0, phases[0].1);
    assert!((phases[1].0 - phases[0].0).abs() < 1e-2, "{phases:?}");
    for f in adrift_vehicle::plots::FREQUENCY_FILES {
        let svg = std::fs::read_to_string(plot.join(f)).unwrap();
        assert!(svg.contains("<svg") && svg.contains("ISO 7401"), "{f}");
    }
    let mut fast = adrift_vehicle::single_track::Vehicle::sedan();
    fast.speed = 33.0;
    let file = dir.join("fast.toml");
    std::fs::write(&file, fast.to_toml()).unwrap();
    let o = handling(&["frequency-response", "--vehicle", file.to_str().unwrap()]);
    assert!(stdout(&o).contains("resonance 0.80"), "{}", stdout(&o));
    let o = handling(&[
        "sine-with-dwell",
        "--json",
        "--plot",
        plot.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let svg = std::fs::read_to_string(plot.join(adrift_vehicle::plots::DWELL_FILES[0])).unwrap();
    assert!(svg.contains("FMVSS 126"));
    assert!(v["runs"].as_array().unwrap().len() >= 6 && v["worst"]["gradient"].is_object());
    assert_eq!(v["steer_ratio"].as_f64(), Some(16.0));
    // A preset's own steering ratio, unless one is given.
    let preset = concat!(env!("CARGO_MANIFEST_DIR"), "/presets/civic_si.toml");
    for (extra, ratio) in [(None, 16.08), (Some("15"), 15.0)] {
        let mut args = vec!["sine-with-dwell", "--json", "--vehicle", preset];
        args.extend(extra.map(|r| ["--steer-ratio", r]).into_iter().flatten());
        let o = handling(&args);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
        assert_eq!(v["steer_ratio"].as_f64(), Some(ratio));
    }
    let o = handling(&["sine-with-dwell"]);
    assert!(stdout(&o).contains("worst margin"), "{}", stdout(&o));
    for (args, needle) in [
        (
            vec!["steady-state-circular", "--ay", "100"],
            "lateral acceleration",
        ),
        (
            vec!["steady-state-circular", "--ay", "12"],
            "no steady state",
        ),
        (vec!["frequency-response", "--freqs", "-1"], "frequency"),
        (
            vec![
                "frequency-response",
                "--freqs",
                "1",
                "--time-domain",
                "--amplitude-deg",
                "0",
            ],
            "amplitude",
        ),
        (
            vec!["sine-with-dwell", "--steer-ratio", "0"],
            "steering ratio",
        ),
    ] {
        let o = handling(&args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(needle), "`{needle}` not in {err}");
    }
}

/// A version-2 (double-track) preset is taken by the single-track commands
/// through its yaw plane, and the report says so.
#[test]
fn presets_run_through_their_yaw_plane() {
    let preset = concat!(env!("CARGO_MANIFEST_DIR"), "/presets/civic_si.toml");
    let dir = std::env::temp_dir().join(format!("adrift-preset-{}", std::process::id()));
    let o = handling(&["--vehicle", preset, "--out", dir.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("civic_si.toml (its yaw plane)"),
        "{}",
        stdout(&o)
    );
    std::fs::remove_dir_all(&dir).unwrap();
    let o = handling(&[
        "steady-state-circular",
        "--vehicle",
        preset,
        "--ay",
        "4",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

/// ISO 4138 by either method from the command line: the constant-radius
/// points are on the circle, every point has its characteristic speed, and
/// `--plot` draws the curves.
#[test]
fn steady_state_circular_both_methods() {
    let dir = scratch("circular");
    let plot = dir.join("c");
    let o = handling(&[
        "steady-state-circular",
        "--radius",
        "100",
        "--ay",
        "2,4",
        "--json",
        "--plot",
        plot.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    for (p, ay) in v.as_array().unwrap().iter().zip([2.0, 4.0]) {
        assert_eq!(p["method"], "constant radius");
        assert!((p["speed"].as_f64().unwrap() - (ay * 100.0f64).sqrt()).abs() < 1e-12);
        assert_eq!(p["d_steer"]["speed"].as_f64(), Some(0.0));
        assert!(p["characteristic_speed"].as_f64().unwrap() > 15.0);
        assert!(p["sideslip_gradient"].as_f64().unwrap() < 0.0);
    }
    for f in adrift_vehicle::plots::CIRCULAR_FILES {
        let svg = std::fs::read_to_string(plot.join(f)).unwrap();
        assert!(svg.contains("<svg") && svg.contains("ISO 4138"), "{f}");
    }
    let o = handling(&["steady-state-circular", "--ay", "3"]);
    assert!(
        stdout(&o).contains("characteristic speed"),
        "{}",
        stdout(&o)
    );
    for args in [
        vec!["steady-state-circular", "--radius", "0"],
        vec!["steady-state-circular", "--radius", "20", "--ay", "12"],
    ] {
        let o = handling(&args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{err}");
    }
}

/// A double-track file takes ISO 4138 on the four-wheel car: the roll
/// gradient with its gradient over the four-wheel parameters.
#[test]
fn steady_state_circular_on_a_double_track_file() {
    let preset = concat!(env!("CARGO_MANIFEST_DIR"), "/presets/civic_si.toml");
    let o = handling(&[
        "steady-state-circular",
        "--vehicle",
        preset,
        "--ay",
        "2",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let p = &v[0];
    assert_eq!(p["model"], "double_track");
    assert!(p["roll_gradient"].as_f64().unwrap() > 0.0);
    assert!(p["d_roll_gradient"]["roll_stiffness_f"].as_f64().unwrap() < 0.0);
    assert!(
        p["d_understeer_gradient"]["front.simple.b"]
            .as_f64()
            .unwrap()
            < 0.0
    );
    assert!(p["characteristic_speed"].as_f64().unwrap() > 10.0);
    let o = handling(&["steady-state-circular", "--vehicle", preset, "--ay", "3"]);
    assert!(stdout(&o).contains("roll gradient"), "{}", stdout(&o));
}

/// A double-track file takes the four-wheel car's linearised frequency
/// response, gradients by the four-wheel parameters' names; its sine runs
/// are refused by name.
#[test]
fn frequency_response_on_a_double_track_file() {
    let preset = concat!(env!("CARGO_MANIFEST_DIR"), "/presets/acura_tsx.toml");
    let o = handling(&["frequency-response", "--vehicle", preset, "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["method"], "double-track linearisation");
    assert!(v["d_yaw_phase_1hz"]["roll_stiffness_f"].is_number());
    assert!(v["d_yaw_phase_1hz"]["front.simple.b"].as_f64().unwrap() != 0.0);
    let o = handling(&["frequency-response", "--vehicle", preset, "--time-domain"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--time-domain"), "{}", stderr(&o));
}

/// `step-steer` on a double-track file runs the four-wheel car: roll and
/// wheel loads, gradients by its parameters' names.
#[test]
fn step_steer_on_a_double_track_file() {
    let preset = concat!(env!("CARGO_MANIFEST_DIR"), "/presets/civic_si.toml");
    let args = [
        "step-steer",
        "--vehicle",
        preset,
        "--steer-deg",
        "2",
        "--t-end",
        "3",
        "--json",
    ];
    let o = handling(&args);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["model"], "double_track");
    assert!(v["roll_deg"].as_f64().unwrap() > 0.0);
    let loads: Vec<f64> = serde_json::from_value(v["wheel_loads"].clone()).unwrap();
    assert!(loads[1] > loads[0] && loads[3] > loads[2]);
    assert!(v["d_roll"]["car.roll_stiffness_f"].as_f64().unwrap() < 0.0);
    // --steer-deg holds the road wheel, which the ratio does not move.
    let d_ratio = v["d_yaw_rate"]["car.steer_ratio"].as_f64().unwrap();
    assert!(d_ratio.abs() < 1e-12, "{d_ratio}");
    let o = handling(&args[..7]);
    assert!(stdout(&o).contains("wheel loads"), "{}", stdout(&o));
}

/// `sine-with-dwell` on a double-track file runs the four-wheel series,
/// its gradients by the four-wheel parameters' names.
#[test]
fn sine_with_dwell_on_a_double_track_file() {
    let preset = concat!(env!("CARGO_MANIFEST_DIR"), "/presets/civic_si.toml");
    let o = handling(&["sine-with-dwell", "--vehicle", preset, "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert!(v["model"].as_str().unwrap().starts_with("double-track"));
    assert_eq!(v["steer_ratio"].as_f64(), Some(16.08));
    assert!(v["worst"]["gradient"]["roll_stiffness_f"].is_number());
    assert!(v["runs"].as_array().unwrap().len() >= 6);
}

/// A vehicle file with a version other than 2 is refused by its version,
/// not read as a single-track file with an unknown field.
#[test]
fn unknown_file_versions_are_refused_by_name() {
    let dir = scratch("versions");
    for v in ["3", "\"2\"", "2.0"] {
        let f = dir.join("car.toml");
        std::fs::write(&f, format!("version = {v}\nmodel = \"double_track\"\n")).unwrap();
        let o = handling(&[
            "step-steer",
            "--vehicle",
            f.to_str().unwrap(),
            "--steer-deg",
            "1",
            "--t-end",
            "1",
        ]);
        assert_eq!(o.status.code(), Some(2));
        let err = stderr(&o);
        assert!(err.contains("is not a vehicle file version"), "{v}: {err}");
        assert_eq!(err.lines().count(), 1);
    }
}

/// `handling fit`: a measurement of a known car, noisy, from a start off
/// the truth — the fitted values within two standard errors, the fitted car
/// written as a vehicle file, the plots drawn; bad CSVs refused in one line.
#[test]
fn fit_a_measured_manoeuvre() {
    use adrift_vehicle::identify::synthetic;
    let dir = scratch("fit");
    let truth = adrift_vehicle::single_track::Vehicle::sedan();
    let m = synthetic(&truth, 3f64.to_radians(), 3.0, 121).unwrap();
    // Fixed-seed noise: 1e-3 rad/s and 0.03 m/s².
    let mut state = 11u64;
    let mut noise = |s: f64| {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let u1 = ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let u2 = ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
        s * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    };
    let mut csv = String::from("time,steer,yaw_rate,lateral_accel\n");
    for i in 0..m.trace.times.len() {
        csv += &format!(
            "{},{},{},{}\n",
            m.trace.times[i],
            m.trace.steer[i],
            m.channels[0].1[i] + noise(1e-3),
            m.channels[1].1[i] + noise(0.03)
        );
    }
    let data = dir.join("run.csv");
    std::fs::write(&data, &csv).unwrap();
    let mut start = truth;
    start.rear_tyre.b = 15.0;
    start.front_tyre.mu = 0.9;
    let car = dir.join("start.toml");
    std::fs::write(&car, start.to_toml()).unwrap();
    let out = dir.join("fitted.toml");
    let plot = dir.join("plots");
    let o = handling(&[
        "fit",
        "--data",
        data.to_str().unwrap(),
        "--vehicle",
        car.to_str().unwrap(),
        "--params",
        "rear_tyre.b,front_tyre.mu",
        "--bounds",
        "rear_tyre.b=4:30",
        "--weights",
        "yaw_rate=1000,lateral_accel=33.3",
        "--out",
        out.to_str().unwrap(),
        "--plot",
        plot.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    for (k, want) in [(0, 12.0), (1, 1.0)] {
        let p = &v["params"][k];
        let (got, se) = (
            p["fitted"].as_f64().unwrap(),
            p["standard_error"].as_f64().unwrap(),
        );
        assert!((got - want).abs() <= 2.0 * se, "{p}");
    }
    assert_eq!(
        v["warnings"].as_array().unwrap().len(),
        0,
        "{}",
        v["warnings"]
    );
    let fitted = adrift_vehicle::single_track::Vehicle::load(&out).unwrap();
    assert!((fitted.rear_tyre.b - 12.0).abs() < 0.5);
    for c in ["yaw_rate", "lateral_accel"] {
        assert!(plot.join(format!("fit_{c}.svg")).exists());
    }
    let o = handling(&[
        "fit",
        "--data",
        data.to_str().unwrap(),
        "--params",
        "rear_tyre.b",
    ]);
    assert!(stdout(&o).contains("rear_tyre.b: 12"), "{}", stdout(&o));
    // Weights that claim less noise than there is, and a measurement cut
    // to start mid-manoeuvre: fitted, and warned about.
    let o = handling(&[
        "fit",
        "--data",
        data.to_str().unwrap(),
        "--params",
        "rear_tyre.b",
        "--weights",
        "yaw_rate=1e5,lateral_accel=1e4",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert!(
        v["warnings"][0]
            .as_str()
            .unwrap()
            .contains("does not describe these data"),
        "{v}"
    );
    let cut: String = std::iter::once("time,steer,yaw_rate,lateral_accel\n".to_string())
        .chain(csv.lines().skip(41).map(|l| format!("{l}\n")))
        .collect();
    let late = dir.join("late.csv");
    std::fs::write(&late, cut).unwrap();
    let o = handling(&[
        "fit",
        "--data",
        late.to_str().unwrap(),
        "--params",
        "rear_tyre.b",
    ]);
    assert!(
        stdout(&o).contains("starts going straight"),
        "{}",
        stdout(&o)
    );
    // Bad measurements and arguments: exit 2, one line, saying what.
    let bad = [
        ("time,yaw_rate\n0,0\n1,1\n2,2\n", "steer"),
        (
            "time,steer,yaw_rate\n0,0,0\n1,0,0\n0.5,0,0\n",
            "times must increase",
        ),
        ("time,steer,yaw_rate\n0,0,0\n1,0,nan\n2,0,0\n", "not finite"),
        ("time,steer,yaw_rate\n0,0,0\n1,0,0\n", "at least 3"),
        (
            "time,steer,yaw_rate,pitch\n0,0,0,0\n1,0,0,0\n2,0,0,0\n",
            "unknown column `pitch`",
        ),
        ("time,steer,yaw_rate\n0,0,0\n1,x,0\n2,0,0\n", "not a number"),
    ];
    for (text, needle) in bad {
        std::fs::write(&data, text).unwrap();
        let o = handling(&[
            "fit",
            "--data",
            data.to_str().unwrap(),
            "--params",
            "rear_tyre.b",
        ]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{text}: {err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(needle), "`{needle}` not in {err}");
    }
    std::fs::write(&data, &csv).unwrap();
    for (args, needle) in [
        (
            vec!["--params", "rear_tyre.z"],
            "no parameter `rear_tyre.z`",
        ),
        (
            vec!["--params", "rear_tyre.b", "--bounds", "rear_tyre.b=5"],
            "no valid value",
        ),
        (
            vec!["--params", "rear_tyre.b", "--bounds", "mass=1:2"],
            "does not fit",
        ),
        (
            vec!["--params", "rear_tyre.b", "--weights", "sideslip=1"],
            "does not have",
        ),
    ] {
        let mut a = vec!["fit", "--data", data.to_str().unwrap()];
        a.extend(args);
        let o = handling(&a);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{a:?}: {err}");
        assert!(err.contains(needle), "`{needle}` not in {err}");
    }
}

/// `handling optimise --minimise/--maximise`: the constrained design, its
/// JSON, the optimised vehicle file, and its refusals.
#[test]
fn optimise_a_constrained_design() {
    let dir = scratch("optimise");
    let out = dir.join("quick.toml");
    let o = handling(&[
        "optimise",
        "--minimise",
        "response_time",
        "--params",
        "front_tyre.b,rear_tyre.b,yaw_inertia",
        "--bounds",
        "yaw_inertia=2000:2500",
        "--constraint",
        "k_us>=0.003,overshoot<=0.05",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(j["objective"], "response_time");
    assert!(j["optimum"].as_f64().unwrap() < j["start"].as_f64().unwrap());
    let cons = j["constraints"].as_array().unwrap();
    assert!(cons.iter().all(|c| c["active"] == true), "{cons:?}");
    let vars = j["variables"].as_array().unwrap();
    assert_eq!(vars[1]["name"], "rear_tyre.b");
    assert_eq!(vars[1]["at_bound"], true);
    assert_eq!(vars[1]["bounds"][1], 24.0); // the default: twice the start
    assert!(j["gradient_norm"].as_f64().unwrap() <= 1e-6);
    // The written car is the optimum, and reads back.
    let car = adrift_vehicle::single_track::Vehicle::load(&out).unwrap();
    assert_eq!(car.front_tyre.b, vars[0]["optimum"].as_f64().unwrap());
    // Text names the active constraints and the iterations.
    let o = handling(&[
        "optimise",
        "--maximise",
        "linear_gain",
        "--params",
        "rear_scale",
        "--constraint",
        "k_us>=0.002",
    ]);
    let text = stdout(&o);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(text.contains("k_us >= 0.002") && text.contains("active: d linear_gain/d limit"));
    assert!(text.contains("outer iterations") && text.contains("projected gradient norm"));
    for (args, needle) in [
        (vec!["--minimise", "k_us"], "--params"),
        (
            vec!["--minimise", "k_us", "--maximise", "gain", "--params", "lf"],
            "cannot be used",
        ),
        (
            vec!["--minimise", "grip", "--params", "lf"],
            "no metric `grip`",
        ),
        (
            vec![
                "--minimise",
                "k_us",
                "--params",
                "lf",
                "--constraint",
                "k_us=1",
            ],
            ">=",
        ),
        (
            vec![
                "--minimise",
                "k_us",
                "--params",
                "lf",
                "--constraint",
                "k_us>=inf",
            ],
            "finite",
        ),
        (vec!["--minimise", "k_us", "--params", "lf,lf"], "twice"),
        (
            vec!["--minimise", "k_us", "--params", "lf", "--bounds", "lf=2:1"],
            "no valid value",
        ),
        (
            vec![
                "--minimise",
                "k_us",
                "--params",
                "lf",
                "--bounds",
                "lf=1.3:2",
            ],
            "outside its bounds",
        ),
        (
            vec!["--minimise", "k_us", "--params", "lf", "--tolerance", "0"],
            "tolerance",
        ),
        (
            vec!["--target-gain", "4", "--params", "lf"],
            "cannot be used",
        ),
    ] {
        let mut a = vec!["optimise"];
        a.extend(args);
        let o = handling(&a);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{a:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{a:?}: {err}");
        assert!(err.contains(needle), "{a:?}: `{needle}` not in {err}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A synthetic sedan run as a fit CSV (no noise), written into `dir`.
fn fit_csv(dir: &std::path::Path) -> PathBuf {
    let m =
        adrift_vehicle::identify::synthetic(&Vehicle::sedan(), 3f64.to_radians(), 2.0, 41).unwrap();
    let mut csv = String::from("time,steer,yaw_rate,lateral_accel\n");
    for i in 0..m.trace.times.len() {
        csv += &format!(
            "{},{},{},{}\n",
            m.trace.times[i], m.trace.steer[i], m.channels[0].1[i], m.channels[1].1[i]
        );
    }
    let data = dir.join("run.csv");
    std::fs::write(&data, csv).unwrap();
    data
}

/// Every command's outputs are staged and renamed into place only when all
/// were written: a run that fails leaves nothing behind (neither the
/// vehicle file of `fit --out` beside a plot directory that cannot be
/// made, nor a directory it created), and prints no result.
#[test]
fn a_failing_run_writes_nothing() {
    let dir = scratch("staged");
    let data = fit_csv(&dir);
    let out = dir.join("fitted.toml");
    let o = handling(&[
        "fit",
        "--data",
        data.to_str().unwrap(),
        "--params",
        "rear_tyre.b",
        "--out",
        out.to_str().unwrap(),
        "--plot",
        "/dev/full/x",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("/dev/full"), "{}", stderr(&o));
    assert!(!out.exists(), "fit --out was written by a failing run");
    assert!(stdout(&o).is_empty(), "{}", stdout(&o));
    // A plot directory whose parents it had to make: removed with them.
    let deep = dir.join("new").join("plots");
    let o = handling(&[
        "fit",
        "--data",
        data.to_str().unwrap(),
        "--params",
        "rear_tyre.b",
        "--out",
        dir.join("no-such-dir").join("f.toml").to_str().unwrap(),
        "--plot",
        deep.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(!dir.join("new").exists(), "a failing run left a directory");
    // The same run, its outputs writable: both are written.
    let o = handling(&[
        "fit",
        "--data",
        data.to_str().unwrap(),
        "--params",
        "rear_tyre.b",
        "--out",
        out.to_str().unwrap(),
        "--plot",
        deep.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.exists() && deep.join("fit_yaw_rate.svg").exists());
    // Every subcommand with --plot or --out into a path that cannot be made.
    let tir = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/mf61/MagicFormula61_Parameters.tir"
    );
    let cases: Vec<Vec<&str>> = vec![
        vec!["steady-state-circular", "--plot", "/dev/full/x"],
        vec!["frequency-response", "--plot", "/dev/full/x"],
        vec!["sine-with-dwell", "--plot", "/dev/full/x"],
        vec![
            "tyre",
            "--tir",
            tir,
            "--fz",
            "4000",
            "--kappa",
            "0",
            "--alpha",
            "0.02",
            "--gamma",
            "0",
            "--plot",
            "/dev/full/x",
        ],
        vec!["--out", "/dev/full/x"],
        vec![
            "optimise",
            "--minimise",
            "k_us",
            "--params",
            "rear_scale",
            "--out",
            "/dev/full/x",
        ],
    ];
    for args in cases {
        let o = handling(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stdout(&o).is_empty(), "{args:?} printed {}", stdout(&o));
        assert_eq!(stderr(&o).lines().count(), 1, "{args:?}");
    }
}

/// A dangling symbolic link where a directory of plots or a report should
/// go is named as such (it said "File exists (os error 17)").
#[test]
fn a_dangling_link_in_the_way_is_named() {
    let dir = scratch("dangling");
    let link = dir.join("report");
    std::os::unix::fs::symlink(dir.join("nowhere"), &link).unwrap();
    for args in [
        vec!["--out", link.to_str().unwrap()],
        vec!["steady-state-circular", "--plot", link.to_str().unwrap()],
    ] {
        let o = handling(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let e = stderr(&o);
        assert!(e.contains("is a dangling symbolic link"), "{args:?}: {e}");
        assert!(!e.contains("os error 17"), "{e}");
        assert!(!dir.join("nowhere").exists());
    }
}

/// Messages that misled, each now naming its cause in one line, exit 2.
#[test]
fn misleading_messages_name_their_cause() {
    let dir = scratch("misleading");
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let mut big = String::from("time,steer,yaw_rate\n");
    let mut zero = big.clone();
    for i in 0..20 {
        let y = if i == 5 { 1e308 } else { 0.01 * i as f64 };
        big += &format!("{},0.01,{y}\n", 0.1 * i as f64);
        zero += &format!("{},0,0.1\n", 0.1 * i as f64);
    }
    let big = write("big.csv", &big);
    let zero = write("zero.csv", &zero);
    let good = fit_csv(&dir);
    let bom = write(
        "bom.csv",
        &format!("\u{feff}{}", std::fs::read_to_string(&good).unwrap()),
    );
    let civic = concat!(env!("CARGO_MANIFEST_DIR"), "/presets/civic_si.toml");
    let quoted = write(
        "quoted.toml",
        &std::fs::read_to_string(civic)
            .unwrap()
            .replace("\nversion = 2\n", "\n\"version\" = 2\n"),
    );
    let tir = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/mf61/MagicFormula61_Parameters.tir"
    );
    let point = ["--kappa", "0", "--alpha", "0.02", "--gamma", "0"];
    let tyre = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = ["tyre", "--tir", tir].map(String::from).to_vec();
        v.extend(point.iter().chain(extra).map(|s| s.to_string()));
        v
    };
    let s = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let cases: Vec<(Vec<String>, &str, &str)> = vec![
        (
            s(&["fit", "--data", &big, "--params", "rear_tyre.b"]),
            "too large to fit",
            "positive weight",
        ),
        (
            s(&[
                "fit",
                "--data",
                &zero,
                "--params",
                "rear_tyre.b",
                "--bounds",
                "rear_tyre.b=-1e308:1e308",
            ]),
            "overflows",
            "starts at",
        ),
        (
            s(&[
                "fit",
                "--data",
                &zero,
                "--params",
                "rear_tyre.b,front_tyre.b",
            ]),
            "no information",
            "± ∞",
        ),
        (
            tyre(&["--fz", "18000.001"]),
            "18000.001 N is outside the file's range [0, 18000] N",
            "18000 N is",
        ),
        (
            s(&["steady-state-circular", "--ay", "9.8"]),
            "cannot hold a lateral acceleration of 9.8 m/s²",
            "Jacobian",
        ),
        (
            s(&["critical-speed", "--vehicle", civic]),
            "[rear_tyre]",
            "rear_scale",
        ),
    ];
    // Every case is run and each failure listed (each is its own defect).
    let mut failed = Vec::new();
    for (args, needle, not) in cases {
        let o = handling(&args.iter().map(String::as_str).collect::<Vec<_>>());
        let e = stderr(&o);
        if o.status.code() != Some(2)
            || e.lines().count() != 1
            || !e.contains(needle)
            || e.contains(not)
        {
            failed.push(format!(
                "{:?} ({:?}): wanted `{needle}`, not `{not}`: {e}",
                args.get(..2),
                o.status.code()
            ));
        }
    }
    // A BOM before the CSV header, as before the TOML one, is skipped.
    let o = handling(&["fit", "--data", &bom, "--params", "rear_tyre.b"]);
    if !o.status.success() {
        failed.push(format!("BOM: {}", stderr(&o)));
    }
    // A quoted key is the same key: the file is read as version 2.
    let o = handling(&[
        "step-steer",
        "--vehicle",
        &quoted,
        "--steer-deg",
        "1",
        "--t-end",
        "1",
    ]);
    if !stdout(&o).starts_with("double-track step steer") {
        failed.push(format!("quoted version: {}", stderr(&o)));
    }
    assert!(failed.is_empty(), "\n{}", failed.join("\n"));
}

/// Below the low-speed threshold (the file's VXLOW, else MF 6.1's default
/// of 1 m/s) and at negative speeds, `handling tyre` refuses the point (it
/// returned forces and moments, Mz 9.55 N m at −16.7 m/s).
#[test]
fn tyre_speeds_below_vxlow_are_refused() {
    let dir = scratch("vxlow");
    let text = include_str!("fixtures/mf61/MagicFormula61_Parameters.tir");
    let no_vxlow: String = text
        .lines()
        .filter(|l| !l.trim_start().starts_with("VXLOW"))
        .map(|l| format!("{l}\n"))
        .collect();
    let tir = dir.join("no_vxlow.tir");
    std::fs::write(&tir, no_vxlow).unwrap();
    let tir = tir.to_str().unwrap();
    let at = |vx: &str| {
        handling(&[
            "tyre", "--tir", tir, "--fz", "4000", "--kappa", "0", "--alpha", "0.02", "--gamma",
            "0", "--vx", vx,
        ])
    };
    for (vx, needle) in [
        ("0", "at least 1 m/s, VXLOW, MF 6.1's default"),
        ("1e-300", "at least 1 m/s, VXLOW, MF 6.1's default"),
        ("0.999", "at least 1 m/s"),
        (
            "-16.7",
            "-16.7 m/s is outside what this model takes: it is negative",
        ),
        // Far past any tyre the speed's powers overflow (Mz 0.11 N m at
        // 1.4e154 m/s, where it is 25).
        ("1.4e154", "at most 300 m/s (MAX_SPEED)"),
        ("300.001", "at most 300 m/s"),
    ] {
        let o = at(vx);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "--vx {vx}: {e}");
        assert_eq!(e.lines().count(), 1, "{e}");
        assert!(e.contains(needle), "--vx {vx}: `{needle}` not in {e}");
        assert!(stdout(&o).is_empty());
    }
    assert!(at("1").status.success());
    assert!(at("16.7").status.success());
}

/// A real fitted file's unusual value is read and warned of on stderr, by
/// key, while the result goes to stdout (an FSAE file's QCZ1 = 58.8187 was
/// refused); a tyre too steep in the load for any solver is refused before
/// the run, at once, with the key (PKY4 = 1e300 ground for a minute).
#[test]
fn tyre_files_warn_and_steep_tyres_are_refused_up_front() {
    let fsae = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/mf61/fsae_like.tir"
    );
    let o = handling(&[
        "tyre", "--tir", fsae, "--fz", "700", "--kappa", "0", "--alpha", "0.05", "--gamma", "0",
        "--vx", "15",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert_eq!(e.lines().count(), 1, "{e}");
    assert!(
        e.starts_with("handling: warning: ") && e.contains("QCZ1 = 58.8187 is outside"),
        "{e}"
    );
    assert!(
        stdout(&o).starts_with("MF 6.1 at Fz 700 N"),
        "{}",
        stdout(&o)
    );
    // A double-track car on a tyre whose force changes by 3e297 N per N of load.
    let dir = scratch("steep");
    let text = include_str!("fixtures/mf61/MagicFormula61_Parameters.tir");
    let steep: String = text
        .lines()
        .map(|l| {
            if l.starts_with("PKY4 ") {
                "PKY4 = 1e300\n".to_string()
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    std::fs::write(dir.join("steep.tir"), steep).unwrap();
    let car = adrift_vehicle::double_track_file::civic_si()
        .to_toml()
        .unwrap()
        .replacen(
            "[rear_tyre]\nmodel = \"pacejka\"\nb = 10.7496\nc = 1.3\ne = 0.97\nmu = 1.0",
            "[rear_tyre]\nmodel = \"mf61\"\ntir = \"steep.tir\"",
            1,
        );
    std::fs::write(dir.join("car.toml"), car).unwrap();
    let start = std::time::Instant::now();
    let o = handling(&[
        "step-steer",
        "--vehicle",
        dir.join("car.toml").to_str().unwrap(),
        "--steer-deg",
        "1",
        "--t-end",
        "2",
    ]);
    assert!(start.elapsed().as_secs() < 10, "{:?}", start.elapsed());
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert_eq!(e.lines().count(), 1, "{e}");
    assert!(
        e.contains("steps per second") && e.contains("from PKY4 = 1e300"),
        "{e}"
    );
}
