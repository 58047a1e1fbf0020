//! Trims with chosen unknowns (`adrift::ode::trim`): a rear-driven car
//! held at a speed against drag and rolling resistance, its drive torque
//! free, the distance it covers left out. The trim is checked against its
//! closed form, its gradient against central differences of whole
//! re-trims, its stability against the car's modes, and bad specs get
//! errors that say what to write.

use adrift::Error;
use adrift::ode::{TrimOptions, TrimSpec, trim, trim_gradient};
use adrift::{Tangent, differentiable, rhs};

#[derive(Clone, Copy, Debug, Tangent)]
struct Car {
    mass: f64,
    /// ½ρ c_d A.
    drag: f64,
    rolling: f64,
    radius: f64,
    /// Each wheel's inertia.
    inertia: f64,
    b: f64,
    c: f64,
    mu: f64,
    /// The rear axle's drive torque.
    torque: f64,
}

const G: f64 = 9.81;

/// States: speed u, distance s, front and rear wheel speeds.
#[differentiable]
fn driven(_t: f64, x: [f64; 4], p: &Car) -> [f64; 4] {
    let u = x[0];
    let fz = 0.5 * p.mass * G;
    let slip_f = (x[2] * p.radius - u) / u;
    let slip_r = (x[3] * p.radius - u) / u;
    let fx_f = p.mu * fz * (p.c * (p.b * slip_f).atan()).sin();
    let fx_r = p.mu * fz * (p.c * (p.b * slip_r).atan()).sin();
    let resist = p.drag * u * u + p.rolling * p.mass * G;
    [
        (fx_f + fx_r - resist) / p.mass,
        u,
        -fx_f * p.radius / p.inertia,
        (p.torque - fx_r * p.radius) / p.inertia,
    ]
}
rhs!(Driven = driven; 4, Car);

fn car() -> Car {
    Car {
        mass: 1500.0,
        drag: 0.4,
        rolling: 0.012,
        radius: 0.31,
        inertia: 1.2,
        b: 12.0,
        c: 1.65,
        mu: 1.0,
        torque: 0.0,
    }
}

const SPEC: TrimSpec = TrimSpec {
    fixed: &[0],
    free: &["torque"],
    ignorable: &[1],
};

fn start(u: f64) -> [f64; 4] {
    [u, 0.0, u / 0.31, u / 0.31]
}

/// The car trimmed at 25 m/s by the default options.
fn trimmed(p: &Car) -> adrift::ode::Trim<4, Car> {
    trim(&Driven, 0.0, start(25.0), p, &SPEC, &TrimOptions::default()).unwrap()
}

#[test]
fn the_drive_torque_balances_drag_and_rolling_resistance() {
    let p = car();
    let tr = trimmed(&p);
    // The rear tyre carries the whole resistance; the front rolls free.
    let resist = p.drag * 625.0 + p.rolling * p.mass * G;
    assert!(
        (tr.p.torque - resist * p.radius).abs() < 1e-9 * resist,
        "{tr:?}"
    );
    assert_eq!(tr.free, vec![tr.p.torque]);
    assert!((tr.x[2] * p.radius - 25.0).abs() < 1e-10);
    assert!(tr.x[3] * p.radius > 25.0, "a driven wheel slips forward");
    assert_eq!(
        (tr.x[0], tr.x[1]),
        (25.0, 0.0),
        "held and ignorable states keep their values"
    );
    assert!(tr.residual < 1e-8 && tr.iterations < 10, "{tr:?}");
    // Three modes (speed, two wheel spins), all decaying: the car's own.
    assert_eq!(tr.eigenvalues.len(), 3);
    assert!(tr.stable, "{:?}", tr.eigenvalues);
}

#[test]
fn the_trims_gradient_is_central_differences_of_re_trims() {
    let p = car();
    let o = TrimOptions::default();
    let tr = trim(&Driven, 0.0, start(25.0), &p, &SPEC, &o).unwrap();
    // y = the rear wheel's speed + the torque (mixed units on purpose).
    let w = [0.0, 0.0, 0.0, 1.0];
    let g = trim_gradient(&Driven, &tr, w, &[1.0]).unwrap();
    let y = |q: &Car, u: f64| {
        let t = trim(&Driven, 0.0, start(u), q, &SPEC, &o).unwrap();
        t.x[3] + t.p.torque
    };
    let names = adrift::names::<Car>("");
    let gp = adrift::flatten(&g.p);
    for (k, name) in names.iter().enumerate() {
        let v = adrift::get(&p, name).unwrap();
        let h = 1e-6 * v.abs().max(1e-3);
        let (mut a, mut b) = (p, p);
        adrift::set(&mut a, name, v + h).unwrap();
        adrift::set(&mut b, name, v - h).unwrap();
        let fd = (y(&a, 25.0) - y(&b, 25.0)) / (2.0 * h);
        if name == "torque" {
            // Solved for, not an input: the trim does not depend on its start.
            assert_eq!(gp[k], 0.0);
            assert!(fd.abs() < 1e-6, "{fd}");
            continue;
        }
        assert!(
            (fd - gp[k]).abs() <= 1e-6 * fd.abs().max(1.0),
            "{name}: adjoint {} vs differences {fd}",
            gp[k]
        );
    }
    // The held speed: d y / d u.
    let h = 1e-6 * 25.0;
    let fd = (y(&p, 25.0 + h) - y(&p, 25.0 - h)) / (2.0 * h);
    assert!((fd - g.x[0]).abs() <= 1e-6 * fd.abs(), "{} vs {fd}", g.x[0]);
    assert_eq!((g.x[2], g.x[3]), (0.0, 0.0), "unknown states are no inputs");
}

#[test]
fn bad_specs_say_what_to_write() {
    let p = car();
    let o = TrimOptions::default();
    let err = |spec: TrimSpec| {
        trim(&Driven, 0.0, start(25.0), &p, &spec, &o)
            .unwrap_err()
            .to_string()
    };
    let m = err(TrimSpec {
        fixed: &[0],
        free: &[],
        ignorable: &[1],
    });
    assert!(m.contains("need as many free parameters"), "{m}");
    let m = err(TrimSpec {
        fixed: &[0],
        free: &["torq"],
        ignorable: &[1],
    });
    assert!(
        m.contains("no parameter named `torq`") && m.contains("torque"),
        "{m}"
    );
    let m = err(TrimSpec {
        fixed: &[7],
        free: &["torque"],
        ignorable: &[1],
    });
    assert!(m.contains("state 7 does not exist"), "{m}");
    let m = err(TrimSpec {
        fixed: &[0],
        free: &["torque"],
        ignorable: &[0],
    });
    assert!(m.contains("listed twice"), "{m}");
    let m = err(TrimSpec {
        fixed: &[0, 2],
        free: &["torque", "torque"],
        ignorable: &[1],
    });
    assert!(m.contains("freed twice"), "{m}");
    let with = |spec: TrimSpec| trim(&Driven, 0.0, start(25.0), &p, &spec, &o);
    // The distance's row kept in: ṡ = u ≠ 0 depends on no unknown.
    let r = with(TrimSpec {
        ignorable: &[],
        ..SPEC
    });
    assert!(
        matches!(&r, Err(Error::TrimSingular { equations, .. }) if equations == &[1]),
        "{r:?}"
    );
    assert!(
        r.unwrap_err()
            .to_string()
            .contains("declare the state ignorable")
    );
    // A free parameter the kept equations do not see: named.
    let m = with(TrimSpec {
        free: &["inertia"],
        ..SPEC
    })
    .unwrap_err()
    .to_string();
    assert!(
        m.contains("`inertia` enters none of the kept equations"),
        "{m}"
    );
    // A state declared ignorable that the equations depend on (the front
    // wheel's speed sets its slip): refused, not a false trim.
    let m = with(TrimSpec {
        ignorable: &[1, 2],
        ..SPEC
    })
    .unwrap_err()
    .to_string();
    assert!(m.contains("state 2 is declared ignorable"), "{m}");
    // Hostile numbers.
    let bad = TrimOptions {
        rtol: f64::NAN,
        ..o.clone()
    };
    assert!(trim(&Driven, 0.0, start(25.0), &p, &SPEC, &bad).is_err());
    for bad in [
        TrimOptions {
            max_iterations: 0,
            ..o.clone()
        },
        TrimOptions {
            rtol: 10.0,
            ..o.clone()
        },
    ] {
        let m = trim(&Driven, 0.0, start(25.0), &p, &SPEC, &bad)
            .unwrap_err()
            .to_string();
        assert!(
            m.contains("max_iterations must be") || m.contains("must be below 1"),
            "{m}"
        );
    }
    let mut s = start(25.0);
    s[2] = f64::INFINITY;
    assert!(trim(&Driven, 0.0, s, &p, &SPEC, &o).is_err());
    let tr = trim(&Driven, 0.0, start(25.0), &p, &SPEC, &o).unwrap();
    assert!(trim_gradient(&Driven, &tr, [0.0; 4], &[]).is_err());
    assert!(trim_gradient(&Driven, &tr, [f64::NAN, 0.0, 0.0, 0.0], &[1.0]).is_err());
}

#[test]
fn the_linearisation_at_the_trim_has_the_trims_modes_and_the_distances_zero() {
    let p = car();
    let tr = trimmed(&p);
    let l = adrift::ode::linearise(&Driven, 0.0, tr.x, &tr.p).unwrap();
    // The distance adds a zero mode (ṡ = u feeds nothing back).
    assert_eq!(l.eigenvalues.len(), 4);
    assert!(
        l.eigenvalues.iter().any(|e| e.norm() < 1e-9),
        "{:?}",
        l.eigenvalues
    );
    let mut a: Vec<f64> = tr.eigenvalues.iter().map(|e| e.re).collect();
    let mut b: Vec<f64> = (l.eigenvalues.iter().map(|e| e.re))
        .filter(|r| r.abs() > 1e-9)
        .collect();
    a.sort_by(f64::total_cmp);
    b.sort_by(f64::total_cmp);
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() <= 1e-9 * x.abs(), "{a:?} vs {b:?}");
    }
    // The wheel-spin modes are the fast ones: Dopri5's steps there are
    // bounded by 3.3 / ρ.
    assert!(l.spectral_radius() > 100.0, "{}", l.spectral_radius());
    let mut bad = tr.x;
    bad[0] = f64::NAN;
    assert!(adrift::ode::linearise(&Driven, 0.0, bad, &tr.p).is_err());
    assert!(adrift::ode::linearise(&Driven, f64::INFINITY, tr.x, &tr.p).is_err());
}

/// A triple root: Newton converges only linearly (steps shrinking by 2/3),
/// which is not the round-off stagnation the stop accepts: it either
/// reaches the tolerance or says it did not converge.
#[adrift::differentiable]
fn cubic(_t: f64, x: [f64; 1], c: &f64) -> [f64; 1] {
    let d = x[0] - c;
    [-d * d * d]
}
adrift::rhs!(Cubic = cubic; 1, f64);

#[test]
fn slow_convergence_is_not_taken_for_round_off() {
    let o = TrimOptions::default();
    let m = trim(&Cubic, 0.0, [2.0], &1.0, &TrimSpec::default(), &o)
        .unwrap_err()
        .to_string();
    assert!(
        m.contains("did not converge") && m.contains("state 0"),
        "{m}"
    );
    // With iterations enough, (2/3)^n reaches the step tolerance.
    let more = TrimOptions {
        max_iterations: 200,
        ..o
    };
    let tr = trim(&Cubic, 0.0, [2.0], &1.0, &TrimSpec::default(), &more).unwrap();
    assert!((tr.x[0] - 1.0).abs() <= 1e-9, "{tr:?}");
}

#[test]
fn a_bare_scalar_parameter_is_named_by_the_empty_string() {
    // ẋ = k − x, held at x = 2 by freeing k (whose name is "").
    let spec = TrimSpec {
        fixed: &[0],
        free: &["k"],
        ignorable: &[],
    };
    let m = trim(&Cubic, 0.0, [2.0], &1.0, &spec, &TrimOptions::default())
        .unwrap_err()
        .to_string();
    assert!(m.contains("empty string"), "{m}");
    let spec = TrimSpec {
        fixed: &[0],
        free: &[""],
        ignorable: &[],
    };
    let tr = trim(&Cubic, 0.0, [2.0], &1.0, &spec, &TrimOptions::default());
    // (−(2 − c)³ = 0 at c = 2: a triple root in c, found slowly or refused.)
    assert!(tr.is_ok() || tr.unwrap_err().to_string().contains("did not converge"));
}

/// ẋ = −2x: its trim is exactly 0, which Newton lands on in one step.
#[adrift::differentiable]
fn decay(_t: f64, x: [f64; 1], k: &f64) -> [f64; 1] {
    [-k * x[0]]
}
adrift::rhs!(Decay = decay; 1, f64);

#[test]
fn a_trim_exactly_at_zero_under_pure_relative_control() {
    let o = TrimOptions {
        atol: 0.0,
        ..TrimOptions::default()
    };
    let tr = trim(&Decay, 0.0, [1.0], &2.0, &TrimSpec::default(), &o).unwrap();
    assert_eq!(tr.x, [0.0]);
}

/// `s` reads as ignorable where `v = 0` (its term `−0.1·s·v` vanishes), and
/// `v` relaxes to 1: at the trim the speed's equation depends on `s`.
#[adrift::differentiable]
fn creeping(_t: f64, x: [f64; 3], push: &f64) -> [f64; 3] {
    let (u, v, s) = (x[0], x[1], x[2]);
    [push - 0.01 * u * u - 0.1 * s * v, 1.0 - v, u]
}
adrift::rhs!(Creeping = creeping; 3, f64);

#[test]
fn an_ignorable_state_is_checked_at_the_trim_too() {
    let spec = TrimSpec {
        fixed: &[0],
        free: &[""],
        ignorable: &[2],
    };
    let m = trim(
        &Creeping,
        0.0,
        [20.0, 0.0, 5.0],
        &0.0,
        &spec,
        &TrimOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(m.contains("state 2 is declared ignorable"), "{m}");
}

#[test]
fn a_failed_trim_names_the_unknown_once_and_shows_its_digits() {
    let m = trim(
        &Cubic,
        0.0,
        [2.0],
        &1.0,
        &TrimSpec::default(),
        &TrimOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(m.contains("state 0 moved most") && !m.contains("``"), "{m}");
    // The creep shows: the two values differ in the digits printed.
    let from_to: Vec<&str> = m
        .split(" from ")
        .nth(1)
        .unwrap()
        .split(':')
        .next()
        .unwrap()
        .split(" to ")
        .collect();
    assert_ne!(from_to[0], from_to[1], "{m}");
}
