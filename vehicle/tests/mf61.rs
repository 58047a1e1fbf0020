//! MF 6.1 against the reference table (tests/fixtures/mf61, see its
//! README): every force and moment at 90 operating points, and seven
//! derivatives, within the tolerance the reference recommends; the
//! derivatives by the generated forward mode.

use adrift::Tangent;
use adrift_vehicle::mf61::{Forces, Mf61, Point, forces, forces_jvp};
use adrift_vehicle::tir;

fn tyre() -> Mf61 {
    let text = include_str!("fixtures/mf61/MagicFormula61_Parameters.tir");
    tir::parse(text, "MagicFormula61_Parameters.tir")
        .unwrap()
        .mf61
}

fn reference() -> serde_json::Value {
    serde_json::from_str(include_str!("fixtures/mf61/mf61_reference.json")).unwrap()
}

fn point(v: &serde_json::Value) -> Point {
    let f = |k: &str| v["inputs"][k].as_f64().unwrap();
    Point {
        fz: f("Fz"),
        kappa: f("kappa"),
        alpha: f("alpha"),
        gamma: f("gamma"),
        vx: f("Vx"),
        p: f("p"),
    }
}

fn value(f: &Forces, key: &str) -> f64 {
    match key {
        "Fx" => f.fx,
        "Fy" => f.fy,
        "Mz" => f.mz,
        "Fx0" => f.fx0,
        "Fy0" => f.fy0,
        "Mz0" => f.mz0,
        _ => unreachable!(),
    }
}

#[test]
fn forces_and_moments_match_the_reference() {
    let t = tyre();
    let r = reference();
    let points = r["points"].as_array().unwrap();
    assert_eq!(points.len(), 90);
    for key in ["Fx", "Fy", "Mz", "Fx0", "Fy0", "Mz0"] {
        let mut worst = 0.0_f64;
        for pt in points {
            let got = value(&forces(&t, &point(pt)), key);
            let want = pt["outputs"][key].as_f64().unwrap();
            let err = (got - want).abs();
            assert!(
                err <= 1e-9 * want.abs() + 1e-6,
                "{} {key}: {got} vs {want}",
                pt["id"]
            );
            worst = worst.max(err / want.abs().max(1e-300));
        }
        eprintln!("{key}: worst relative error {worst:.1e}");
    }
}

#[test]
fn derivatives_match_the_reference() {
    let t = tyre();
    let r = reference();
    let points = r["points"].as_array().unwrap();
    type Dir = (Mf61, Point);
    type Case = (&'static str, Dir, fn(&Forces) -> f64);
    let unit_point = |f: fn(&mut Point)| {
        let mut q = Point::zero();
        f(&mut q);
        (Mf61::zero(), q)
    };
    let unit_tyre = |f: fn(&mut Mf61)| {
        let mut d = Mf61::zero();
        f(&mut d);
        (d, Point::zero())
    };
    let cases: [Case; 7] = [
        ("dFy_dalpha", unit_point(|q| q.alpha = 1.0), |f| f.fy),
        ("dFy_dFz", unit_point(|q| q.fz = 1.0), |f| f.fy),
        ("dFx_dkappa", unit_point(|q| q.kappa = 1.0), |f| f.fx),
        ("dFy_dPKY1", unit_tyre(|d| d.lat.pky1 = 1.0), |f| f.fy),
        ("dFy_dPDY1", unit_tyre(|d| d.lat.pdy1 = 1.0), |f| f.fy),
        ("dFy_dPCY1", unit_tyre(|d| d.lat.pcy1 = 1.0), |f| f.fy),
        ("dFy_dPEY1", unit_tyre(|d| d.lat.pey1 = 1.0), |f| f.fy),
    ];
    for (key, (dt, dq), pick) in cases {
        let largest = points
            .iter()
            .map(|p| p["derivatives"][key].as_f64().unwrap().abs())
            .fold(0.0, f64::max);
        let mut worst = 0.0_f64;
        for pt in points {
            let (_, d) = forces_jvp(&t, &point(pt), &dt, &dq);
            let (got, want) = (pick(&d), pt["derivatives"][key].as_f64().unwrap());
            let err = (got - want).abs();
            assert!(
                err <= 1e-9 * want.abs() + 1e-9 * largest,
                "{} {key}: {got} vs {want}",
                pt["id"]
            );
            worst = worst.max(err / want.abs().max(1e-300));
        }
        eprintln!("{key}: worst relative error {worst:.1e}");
    }
}
