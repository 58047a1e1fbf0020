//! `handling` under hostile input, class by class: counts and files that
//! would exhaust memory or block, numbers that used to be silently wrong,
//! writes that fail or race, and arguments that parse oddly. Every case
//! asserts the exit code, one line on stderr, no NaN or infinity on stdout,
//! and what is left on disk. A case that hangs fails after a time limit.

use adrift_vehicle::plots::FILES;
use adrift_vehicle::single_track::Vehicle;
use proptest::prelude::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Runs `handling` with `args`, stdout to `stdout_to` if given (e.g.
/// `/dev/full`), failing if it runs for more than a minute.
fn run(args: &[&str], stdout_to: Option<&Path>) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_handling"));
    cmd.args(args).stdin(Stdio::null()).stderr(Stdio::piped());
    match stdout_to {
        Some(p) => cmd.stdout(std::fs::OpenOptions::new().write(true).open(p).unwrap()),
        None => cmd.stdout(Stdio::piped()),
    };
    let mut child = cmd.spawn().expect("the handling binary runs");
    let (mut out, mut err) = (child.stdout.take(), child.stderr.take());
    let read = |p: Option<Box<dyn std::io::Read + Send>>| {
        std::thread::spawn(move || {
            let mut v = Vec::new();
            if let Some(mut p) = p {
                let _ = p.read_to_end(&mut v);
            }
            v
        })
    };
    let out = read(out.take().map(|p| Box::new(p) as _));
    let err = read(err.take().map(|p| Box::new(p) as _));
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!("{args:?} still running after 60 s");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    Output {
        status,
        stdout: out.join().unwrap(),
        stderr: err.join().unwrap(),
    }
}

fn text(v: &[u8]) -> String {
    String::from_utf8_lossy(v).into_owned()
}

/// No number on stdout is NaN or infinite.
fn no_bad_numbers(out: &str) -> bool {
    !out.split(|c: char| !c.is_alphanumeric())
        .any(|w| w == "NaN" || w == "inf" || w == "Infinity")
}

/// The arguments for a failure message, long ones cut.
fn shown(args: &[&str]) -> Vec<String> {
    args.iter().map(|a| a.chars().take(60).collect()).collect()
}

/// Exit 2, one line on stderr naming `needle`, nothing on stdout.
fn refused(args: &[&str], needle: &str) {
    let o = run(args, None);
    let args = shown(args);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
    assert!(err.starts_with("handling: "), "{args:?}: {err}");
    assert!(err.contains(needle), "{args:?}: `{needle}` not in {err}");
    assert!(err.len() < 420, "{args:?}: {} bytes", err.len());
    assert!(o.stdout.is_empty(), "{args:?} printed {}", text(&o.stdout));
}

/// Exit 0, nothing on stderr, finite numbers on stdout; returns stdout.
fn accepted(args: &[&str]) -> String {
    let o = run(args, None);
    let args = shown(args);
    let out = text(&o.stdout);
    assert!(o.status.success(), "{args:?}: {}", text(&o.stderr));
    assert!(o.stderr.is_empty(), "{args:?}: {}", text(&o.stderr));
    assert!(no_bad_numbers(&out), "{args:?}: {out}");
    out
}

/// A fresh directory for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("adrift-hostile-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The sedan's file with `from` replaced by `to`, written into `dir`.
fn car_file(dir: &Path, name: &str, from: &str, to: &str) -> String {
    let body = Vehicle::sedan().to_toml();
    assert!(body.contains(from), "{from}");
    let p = dir.join(name);
    std::fs::write(&p, body.replacen(from, to, 1)).unwrap();
    p.to_str().unwrap().to_string()
}

/// Class 1: a count or a file that could exhaust memory, run for hours or
/// block is refused at once.
#[test]
fn resources_are_bounded() {
    let dir = scratch("resources");
    for (args, needle) in [
        (
            vec!["sweep", "speed", "--points", "18446744073709551615"],
            "not in 2..=10000",
        ),
        (
            vec!["sweep", "steer", "--points", "1000000000000"],
            "not in 2..=10000",
        ),
        (
            vec!["sweep", "rear-scale", "--points", "1000000000"],
            "not in 2..=10000",
        ),
        (
            vec!["sweep", "speed", "--points", "10001"],
            "not in 2..=10000",
        ),
        (vec!["sweep", "speed", "--points", "0"], "not in 2..=10000"),
        (vec!["sweep", "speed", "--points", "-5"], "--points"),
        (
            vec!["step-steer", "--audit", "-1"],
            "a finite move of at least 0",
        ),
        (
            vec!["step-steer", "--audit", "nan"],
            "a finite move of at least 0",
        ),
        // Any move accepted at the audit's cost is `off`.
        (vec!["step-steer", "--audit", "inf"], "`off` takes no audit"),
        (
            vec!["step-steer", "--audit", "sometimes"],
            "auto, always, off",
        ),
        (
            vec![
                "step-steer",
                "--steer-deg",
                "1",
                "--t-end",
                "4",
                "--max-steps",
                "0",
            ],
            "--max-steps",
        ),
        (
            vec![
                "step-steer",
                "--steer-deg",
                "1",
                "--t-end",
                "4",
                "--max-steps",
                "100000001",
            ],
            "--max-steps",
        ),
        (vec!["--max-steps", "18446744073709551616"], "--max-steps"),
        (
            vec![
                "step-steer",
                "--steer-deg",
                "1",
                "--t-end",
                "4",
                "--max-steps",
                "3",
                "--solver",
                "explicit",
            ],
            "this run needs at least 15 steps",
        ),
        // Auto cannot refuse up front (KenCarp4 may need fewer steps than
        // Dopri5's stability bound): it says where the steps ran out.
        (
            vec![
                "step-steer",
                "--steer-deg",
                "1",
                "--t-end",
                "4",
                "--max-steps",
                "3",
            ],
            "maximum number of steps (3) reached at t = ",
        ),
        // In the command's terms: its flags, not the library's fields.
        (
            vec![
                "step-steer",
                "--steer-deg",
                "1",
                "--t-end",
                "4",
                "--max-steps",
                "3",
            ],
            "; raise `--max-steps` or loosen `--rtol`",
        ),
        (
            vec!["--vehicle", "/dev/zero"],
            "/dev/zero: not a regular file",
        ),
        (vec!["--vehicle", "/dev/stdin"], "not a regular file"),
        (vec!["--vehicle", "/"], "/: not a regular file"),
    ] {
        refused(&args, needle);
    }
    // A FIFO nobody writes to: refused, not waited on.
    let fifo = dir.join("car.fifo");
    if Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .is_ok_and(|s| s.success())
    {
        refused(&["--vehicle", fifo.to_str().unwrap()], "not a regular file");
    }
    let big = dir.join("big.toml");
    std::fs::write(
        &big,
        format!("{}\n# {}", Vehicle::sedan().to_toml(), "x".repeat(70_000)),
    )
    .unwrap();
    refused(&["--vehicle", big.to_str().unwrap()], "larger than 64 KiB");
    let junk = dir.join("junk.toml");
    std::fs::write(&junk, [0u8, 159, 146, 150, 255]).unwrap();
    refused(&["--vehicle", junk.to_str().unwrap()], "not UTF-8");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Class 2: a number is right or refused — checked against independent
/// values (the linear theory, the study's own sedan figures).
#[test]
fn no_silently_wrong_number() {
    let dir = scratch("numbers");
    // A 1e-14° step: the gain is the linear one, not 63 times it.
    let out = accepted(&[
        "step-steer",
        "--steer-deg",
        "1e-14",
        "--t-end",
        "4",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let steer = 1e-14_f64.to_radians();
    let gain = v["yaw_rate"].as_f64().unwrap() / steer;
    let lin = adrift_vehicle::linear::Linear::of(&Vehicle::sedan()).unwrap();
    assert!((gain / lin.yaw_rate_gain - 1.0).abs() < 2e-3, "gain {gain}");
    let d_steer = v["d_yaw_rate"]["steer"].as_f64().unwrap();
    assert!((d_steer - gain).abs() < 1e-6 * gain, "d r/d δ = {d_steer}");
    // The metrics are the linear ones; their steer derivatives cancel below
    // round-off, and are 0 and listed as such.
    let m = &v["metrics"];
    assert!(
        (m["response_time"].as_f64().unwrap() - 0.1692).abs() < 1e-3,
        "{m}"
    );
    assert_eq!(m["unresolved"].as_array().unwrap().len(), 3, "{m}");
    assert_eq!(m["d_response_time"]["steer"].as_f64(), Some(0.0));
    for (args, needle) in [
        (
            vec!["step-steer", "--steer-deg", "1e-300", "--t-end", "4"],
            "too small to resolve",
        ),
        (
            vec!["optimise", "--target-gain", "1"],
            "at rear_scale 1000 (the range ends at it)",
        ),
        (
            vec!["optimise", "--target-gain", "1e300"],
            "at rear_scale 0.0001 (the range ends at it)",
        ),
        (
            vec![
                "step-steer",
                "--steer-deg",
                "1",
                "--t-end",
                "4",
                "--rtol",
                "1e300",
                "--atol",
                "1e300",
            ],
            "rtol",
        ),
        (
            vec![
                "step-steer",
                "--steer-deg",
                "1",
                "--t-end",
                "4",
                "--atol",
                "1e300",
            ],
            "atol",
        ),
        (
            vec![
                "step-steer",
                "--steer-deg",
                "1",
                "--t-end",
                "4",
                "--rtol",
                "0",
            ],
            "rtol",
        ),
    ] {
        refused(&args, needle);
    }
    // Steer derivatives that cancel below round-off are 0 and said to be.
    let out = accepted(&["sensitivity", "--steer-deg", "1e-14"]);
    let steer_row = out.lines().find(|l| l.starts_with("steer ")).unwrap();
    assert!(steer_row.contains("below round-off"), "{out}");
    let front_mu = out
        .lines()
        .find(|l| l.starts_with("front_tyre.mu"))
        .unwrap();
    assert!(front_mu.trim_end().ends_with("+1.2919"), "{front_mu}");
    accepted(&[
        "sweep", "steer", "--from", "1e-9", "--to", "2e-9", "--points", "2",
    ]);
    // Every audit mode gives the sedan's gradients (its run is resolved).
    let audited: Vec<String> = ["auto", "always", "off", "1e-6"]
        .iter()
        .map(|a| accepted(&["sensitivity", "--steer-deg", "1", "--audit", a]))
        .collect();
    assert!(audited.iter().all(|o| *o == audited[0]), "{audited:?}");
    // Zero steer has no step response to differentiate.
    refused(
        &["step-steer", "--steer-deg", "0", "--t-end", "4"],
        "non-zero steer",
    );
    refused(
        &["step-steer", "--steer-deg", "5e-324", "--t-end", "4"],
        "non-zero steer",
    );
    // The peak is found wherever the run ends (401 samples over 1000 s).
    for t_end in ["4", "1000"] {
        let out = accepted(&["step-steer", "--steer-deg", "1", "--t-end", t_end]);
        assert!(
            out.contains("overshoot 10.4 % at 0.371 s"),
            "{t_end}: {out}"
        );
    }
    refused(
        &["step-steer", "--steer-deg", "1", "--t-end", "1001"],
        "end time must be in (0, 1000]",
    );
    // A car stiff over its run is integrated by the stiff solver, and the
    // report says so; one beyond MAX_RATE (a 0.1 kg m² yaw inertia at a
    // crawl) is named as such.
    let stiff = car_file(
        &dir,
        "stiff.toml",
        "yaw_inertia = 2250.0",
        "yaw_inertia = 0.1",
    );
    let out = accepted(&[
        "step-steer",
        "--vehicle",
        &stiff,
        "--steer-deg",
        "1",
        "--t-end",
        "2",
    ]);
    assert!(out.contains("yaw rate"), "{out}");
    let beyond = dir.join("beyond.toml");
    let body = Vehicle::sedan()
        .to_toml()
        .replacen("yaw_inertia = 2250.0", "yaw_inertia = 0.1", 1)
        .replacen("speed = 25.0", "speed = 0.001", 1);
    std::fs::write(&beyond, body).unwrap();
    refused(
        &["--vehicle", beyond.to_str().unwrap()],
        "fastest mode has a rate of",
    );
    // The target the old loop called impossible.
    let out = accepted(&["optimise", "--target-gain", "10"]);
    assert!(out.contains("gives the target gain 10"), "{out}");
    // A verdict needs a run long enough to judge.
    let over = car_file(&dir, "over.toml", "rear_scale = 1.0", "rear_scale = 0.5");
    refused(
        &["critical-speed", "--vehicle", &over, "--t-end", "1e-300"],
        "too short to tell",
    );
    let out = accepted(&["critical-speed", "--vehicle", &over]);
    assert!(out.contains("settles") && out.contains("diverges"), "{out}");
    // A valid but soft rear: the study runs (its checks step inside the range).
    let soft = car_file(&dir, "soft.toml", "rear_scale = 1.0", "rear_scale = 0.001");
    let report = dir.join("soft-report");
    let out = accepted(&["--vehicle", &soft, "--out", report.to_str().unwrap()]);
    let wrote = format!("wrote {} files", adrift_vehicle::plots::FILES.len());
    assert!(out.contains(&wrote), "{out}");
    // Pure relative error control from rest works.
    let out = accepted(&[
        "step-steer",
        "--steer-deg",
        "1",
        "--t-end",
        "4",
        "--atol",
        "0",
    ]);
    assert!(out.contains("yaw rate 5.2"), "{out}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Class 3: a failed write is an error, and report files are whole.
#[test]
fn no_lost_or_corrupted_output() {
    let dir = scratch("writes");
    let full = Path::new("/dev/full");
    if full.exists() {
        for args in [
            vec!["vehicle"],
            vec!["step-steer", "--steer-deg", "1", "--t-end", "4", "--json"],
            vec!["step-steer", "--steer-deg", "1", "--t-end", "4"],
            vec!["sweep", "speed", "--points", "3"],
            vec!["--help"],
        ] {
            let o = run(&args, Some(full));
            let err = text(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
            assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
            assert!(
                err.contains("standard output") && err.contains("No space left"),
                "{args:?}: {err}"
            );
        }
    }
    // A link planted in the report directory is replaced, not followed.
    let out = dir.join("report");
    std::fs::create_dir_all(&out).unwrap();
    let victim = dir.join("victim.txt");
    std::fs::write(&victim, "keep me").unwrap();
    std::os::unix::fs::symlink(&victim, out.join("step_steer.csv")).unwrap();
    accepted(&["--out", out.to_str().unwrap()]);
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep me");
    let csv = out.join("step_steer.csv");
    assert!(
        !std::fs::symlink_metadata(&csv)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    assert!(
        std::fs::read_to_string(&csv)
            .unwrap()
            .starts_with("time_s,")
    );
    // A run that cannot complete its report leaves the old one as it was,
    // and no temporaries: a directory sits where the fourth figure goes, so
    // not even the first three are replaced.
    let stuck = dir.join("stuck");
    std::fs::create_dir_all(stuck.join(FILES[3])).unwrap();
    std::fs::write(stuck.join(FILES[3]).join("inside"), "x").unwrap();
    let o = run(&["--out", stuck.to_str().unwrap()], None);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    assert_eq!(text(&o.stderr).lines().count(), 1);
    let left: Vec<String> = std::fs::read_dir(&stuck)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(left, [FILES[3]], "left behind: {left:?}");
    // --out naming a file.
    let file = dir.join("a-file");
    std::fs::write(&file, "x").unwrap();
    refused(&["--out", file.to_str().unwrap()], "a-file");
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "x");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Several studies writing one report directory at once leave only whole
/// files, each one run's.
#[test]
fn concurrent_runs_leave_whole_files() {
    let dir = scratch("concurrent");
    let out = dir.join("report");
    let children: Vec<_> = (0..4)
        .map(|_| {
            Command::new(env!("CARGO_BIN_EXE_handling"))
                .args(["--out", out.to_str().unwrap()])
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for c in children {
        let o = c.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", text(&o.stderr));
    }
    for f in FILES {
        let body = std::fs::read_to_string(out.join(f)).unwrap();
        if f.ends_with(".svg") {
            assert_eq!(body.matches("<svg").count(), 1, "{f}: spliced");
            assert!(
                body.starts_with("<svg") && body.trim_end().ends_with("</svg>"),
                "{f}"
            );
        } else if f.ends_with(".html") {
            assert_eq!(body.matches("<!DOCTYPE html>").count(), 1, "{f}: spliced");
            assert!(body.trim_end().ends_with("</html>"), "{f}");
        } else {
            let lines: Vec<&str> = body.lines().collect();
            assert_eq!(lines.len(), 402, "{f}: 401 samples and a header");
            assert!(lines.iter().all(|l| l.split(',').count() == 6), "{f}");
        }
    }
    let names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), FILES.len(), "temporaries left: {names:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Class 4: negative numbers are values; messages stay one short line
/// and name the user's input.
#[test]
fn parsing_and_messages() {
    let dir = scratch("parsing");
    let out = accepted(&["step-steer", "--steer-deg", "-1e-3", "--t-end", "1"]);
    assert!(out.contains("step steer -0.001°"), "{out}");
    accepted(&["step-steer", "--steer-deg", "-1", "--t-end", "1"]);
    accepted(&[
        "sweep", "steer", "--from", "-2", "--to", "2", "--points", "5",
    ]);
    let long = "x".repeat(60_000);
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec![
                "step-steer".into(),
                "--steer-deg".into(),
                "1".into(),
                "--t-end".into(),
                "4".into(),
                "--rtol".into(),
                "-1e-6".into(),
            ],
            "rtol must be in [1e-14, 1e-4] (got -1e-6)",
        ),
        (
            vec!["limit".into(), "--departure".into(), "-1e-2".into()],
            "departure must be in [1e-6, 1) (got -0.01)",
        ),
        (
            vec!["limit".into(), "--departure".into(), "0".into()],
            "departure",
        ),
        (
            vec!["limit".into(), "--departure".into(), "1".into()],
            "departure",
        ),
        (
            vec!["critical-speed".into(), "--margin".into(), "0".into()],
            "margin",
        ),
        (
            vec!["critical-speed".into(), "--margin".into(), "-0.5".into()],
            "margin",
        ),
        (
            vec![
                "step-steer".into(),
                "--steer-deg".into(),
                "".into(),
                "--t-end".into(),
                "4".into(),
            ],
            "--steer-deg",
        ),
        (
            vec![
                "step-steer".into(),
                "--steer-deg".into(),
                "1".into(),
                "--t-end".into(),
                "0".into(),
            ],
            "end time",
        ),
        (
            vec![
                "step-steer".into(),
                "--steer-deg".into(),
                "1".into(),
                "--t-end".into(),
                "nan".into(),
            ],
            "end time",
        ),
        (
            vec![
                "step-steer".into(),
                "--steer-deg".into(),
                "1".into(),
                "--t-end".into(),
                "-inf".into(),
            ],
            "end time",
        ),
        (
            vec![
                "step-steer".into(),
                "--steer-deg".into(),
                "--json".into(),
                "--t-end".into(),
                "4".into(),
            ],
            "--steer-deg",
        ),
        (
            vec![
                "step-steer".into(),
                "--steer-deg".into(),
                long.clone(),
                "--t-end".into(),
                "4".into(),
            ],
            "--steer-deg",
        ),
        (
            vec![
                "sweep".into(),
                "speed".into(),
                "--points".into(),
                "abc".into(),
            ],
            "--points",
        ),
        (vec!["--frobnicate".into()], "--frobnicate"),
        (vec!["study".into(), "step-steer".into()], "step-steer"),
        (
            vec!["--vehicle".into(), format!("/no/such/{long}")],
            "/no/such/xxx",
        ),
        (
            vec!["--vehicle".into(), "/no/such\ndir/car.toml".into()],
            "/no/such\\ndir/car.toml",
        ),
        (
            vec!["optimise".into(), "--target-gain".into(), "0".into()],
            "target",
        ),
        (
            vec!["optimise".into(), "--target-gain".into(), "nan".into()],
            "target",
        ),
        (
            vec![
                "sweep".into(),
                "speed".into(),
                "--from".into(),
                "inf".into(),
            ],
            "finite",
        ),
    ];
    for (args, needle) in &cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        refused(&args, needle);
    }
    // Vehicle values: the key, what is physical, the value in a few digits.
    let sedan = Vehicle::sedan().to_toml();
    let (huge, large) = (
        format!("mass = \"{}\"", "x".repeat(70_000)),
        format!("mass = \"{}\"", "y".repeat(30_000)),
    );
    let files: Vec<(&str, &str, &str)> = vec![
        (
            "e = 0.97",
            "e = 1e300",
            "`front_tyre.e` must be in [-10, 1] (got 1e300)",
        ),
        (
            "mass = 1500.0",
            "mass = 5e-324",
            "`mass` must be in [1, 1e5] kg (got 5e-324)",
        ),
        (
            "mass = 1500.0",
            "mass = 0.1",
            "`mass` must be in [1, 1e5] kg (got 0.1)",
        ),
        (
            "speed = 25.0",
            "speed = 150.000001",
            "`speed` must be in [0.001, 150] m/s (got 150.000001)",
        ),
        (
            "mass = 1500.0",
            "mass = 1e6",
            "`mass` must be in [1, 1e5] kg",
        ),
        (
            "yaw_inertia = 2250.0",
            "yaw_inertia = -2250.0",
            "`yaw_inertia` must be in [0.1, 1e7]",
        ),
        ("lf = 1.2", "lf = 0.0", "`lf` must be in [0.01, 20] m"),
        ("lr = 1.5", "lr = 25.0", "`lr` must be in [0.01, 20] m"),
        (
            "speed = 25.0",
            "speed = 0.0005",
            "`speed` must be in [0.001, 150] m/s",
        ),
        (
            "speed = 25.0",
            "speed = 300.0",
            "`speed` must be in [0.001, 150] m/s",
        ),
        (
            "rear_scale = 1.0",
            "rear_scale = 0.0",
            "`rear_scale` must be in [1e-4, 1e3]",
        ),
        (
            "rear_scale = 1.0",
            "rear_scale = 5000.0",
            "`rear_scale` must be in [1e-4, 1e3]",
        ),
        (
            "b = 8.0",
            "b = 1000.0",
            "`front_tyre.b` must be in [0.01, 100]",
        ),
        ("c = 1.3", "c = 0.0", "`front_tyre.c` must be in [0.1, 2.5]"),
        (
            "mu = 1.0",
            "mu = 50.0",
            "`front_tyre.mu` must be in [0.01, 5]",
        ),
        (
            "b = 12.0",
            "b = nan",
            "`rear_tyre.b` must be in [0.01, 100] (got NaN)",
        ),
        (
            "e = 0.97\nmu = 1.0\n",
            "e = 0.97\nmu = inf\n",
            "`front_tyre.mu` must be in [0.01, 5] (got inf)",
        ),
        ("mass = 1500.0", "mass = \"heavy\"", "invalid type"),
        ("mass = 1500.0", &huge, "larger than 64 KiB"),
        ("mass = 1500.0", &large, "invalid type"),
        (
            "mass = 1500.0",
            "mass = 1500.0\nmass = 1600.0",
            "duplicate key",
        ),
        ("mass = 1500.0", "mäss = 1500.0", "invalid unquoted key"),
        ("mass = 1500.0", "\"mäss\" = 1500.0", "unknown field `mäss`"),
        ("mass = 1500.0", "[mass]\nx = 1.0", "invalid type"),
        ("mass = 1500.0", "mass = [1500.0]", "invalid type"),
        (
            "[rear_tyre]",
            "[rear_tyre]\n[rear_tyre.extra]",
            "unknown field",
        ),
    ];
    for (k, (from, to, needle)) in files.iter().enumerate() {
        assert!(sedan.contains(from), "{from}");
        let p = car_file(&dir, &format!("car{k}.toml"), from, to);
        refused(&["--vehicle", &p], needle);
        refused(
            &[
                "step-steer",
                "--vehicle",
                &p,
                "--steer-deg",
                "1",
                "--t-end",
                "1",
            ],
            needle,
        );
    }
    // Messages with long user text are cut.
    let p = car_file(
        &dir,
        "long.toml",
        "mass = 1500.0",
        &format!("mass = \"{}\"", "y".repeat(30_000)),
    );
    let o = run(&["--vehicle", &p], None);
    assert!(text(&o.stderr).len() < 420);
    // Help shows the bounds it enforces.
    let help = accepted(&["sweep", "--help"]);
    assert!(help.contains("2 to 10000"), "{help}");
    let help = accepted(&["step-steer", "--help"]);
    assert!(help.contains("1 to 100000000"), "{help}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// One line of a vehicle file, mutated.
fn mutate(body: &str, line: usize, how: u8, junk: &str) -> String {
    let mut lines: Vec<String> = body.lines().map(str::to_string).collect();
    let i = line % lines.len();
    match how % 6 {
        0 => {
            lines.remove(i);
        }
        1 => {
            let l = lines[i].clone();
            lines.insert(i, l);
        }
        2 => {
            if let Some((k, _)) = lines[i].split_once('=') {
                lines[i] = format!("{k}= {junk}");
            }
        }
        3 => lines[i].push_str(junk),
        4 => lines[i] = junk.to_string(),
        _ => {
            let cut = (junk.len() * 7) % (lines[i].chars().count() + 1);
            lines[i] = lines[i].chars().take(cut).collect();
        }
    }
    lines.join("\n")
}

/// A valid result or exit 2 with one line, for any file.
fn judged(path: &Path) {
    let o = run(
        &[
            "step-steer",
            "--vehicle",
            path.to_str().unwrap(),
            "--steer-deg",
            "1",
            "--t-end",
            "0.5",
        ],
        None,
    );
    let (out, err) = (text(&o.stdout), text(&o.stderr));
    match o.status.code() {
        Some(0) => assert!(
            err.is_empty() && no_bad_numbers(&out) && out.contains("step steer"),
            "{out}{err}"
        ),
        Some(2) => {
            assert!(out.is_empty(), "{out}");
            assert_eq!(err.lines().count(), 1, "{err}");
            assert!(err.starts_with("handling: ") && err.len() < 420, "{err}");
        }
        c => panic!("exit {c:?}: {err}"),
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_as_a_vehicle_file(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        let dir = scratch("bytes");
        let p = dir.join("car.toml");
        std::fs::write(&p, &bytes).unwrap();
        judged(&p);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn mutated_vehicle_files(
        line in 0usize..30,
        how in any::<u8>(),
        junk in prop_oneof![
            any::<f64>().prop_map(|v| format!("{v:e}")),
            "[ -~]{0,40}",
            Just("nan".to_string()),
            Just("-inf".to_string()),
            Just("1e-320".to_string()),
            Just("\"".to_string()),
            Just("[".to_string()),
        ],
    ) {
        let dir = scratch("mutated");
        let p = dir.join("car.toml");
        std::fs::write(&p, mutate(&Vehicle::sedan().to_toml(), line, how, &junk)).unwrap();
        judged(&p);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

/// Inputs within every other limit whose cost grew with a count are
/// bounded by it: refused up front, one line with the count, the limit
/// and the cost, and accepted at the limit. Counts, not times: the times
/// are measured by hand and in the guide.
#[test]
fn costly_counts_are_bounded() {
    // steady-state-circular: 10 000 --ay values on an MF 6.1 four-wheel car
    // took 21 s and 2.5 GB (515 MB of JSON); at most 200 are taken.
    let values = |n: usize| {
        (0..n)
            .map(|k| format!("{}", 0.5 + 5.0 * k as f64 / n as f64))
            .collect::<Vec<_>>()
            .join(",")
    };
    let preset = concat!(env!("CARGO_MANIFEST_DIR"), "/presets/civic_si.toml");
    for car in [&[][..], &["--vehicle", preset][..]] {
        let many = values(201);
        let args = [&["steady-state-circular", "--ay", &many, "--json"][..], car].concat();
        refused(
            &args,
            "--ay has 201 values, more than the 200 allowed: each is a steady state",
        );
    }
    let most = values(200);
    let out = accepted(&["steady-state-circular", "--ay", &most, "--json"]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v.as_array().map(Vec::len), Some(200));
    refused(&["steady-state-circular", "--ay", ""], "--ay");
    // A condition flag out of range is refused whether or not the metrics
    // use it (`--ay 1e9` ran a step-steer optimisation and exited 0).
    refused(
        &[
            "optimise",
            "--minimise",
            "response_time",
            "--params",
            "rear_scale",
            "--ay",
            "1e9",
        ],
        "at most 30 m/s²",
    );
    // fit: 100 000 rows took 56 s; at most 20 000 are read.
    let dir = scratch("costly");
    let csv = |rows: usize| {
        let mut s = String::from("time,steer,yaw_rate\n");
        for k in 0..rows {
            let t = k as f64 * 1e-3;
            s.push_str(&format!("{t},{},{}\n", 0.01 * t, 0.02 * t));
        }
        let p = dir.join(format!("{rows}.csv"));
        std::fs::write(&p, s).unwrap();
        p.to_str().unwrap().to_string()
    };
    refused(
        &["fit", "--data", &csv(20_001), "--params", "rear_tyre.b"],
        "20001.csv:20002: more than 20000 rows",
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
