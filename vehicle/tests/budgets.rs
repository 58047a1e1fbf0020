//! Inputs within every documented limit whose cost grew without bound are
//! bounded by a count: refused before the work with an estimate, or
//! stopped when a budget of model calls is spent. Counts, not times: the
//! times are measured by hand and given in the guide.

use adrift_vehicle::error::Error;
use adrift_vehicle::identify::{
    MAX_FIT_CALLS, MAX_ROWS, Measurement, Parameter, identify, identify_within, synthetic,
    typical_fit_calls,
};
use adrift_vehicle::manoeuvre::Settings;
use adrift_vehicle::single_track::Vehicle;

/// A CSV of `rows` samples (time, steer, yaw_rate).
fn csv(rows: usize) -> String {
    let mut s = String::from("time,steer,yaw_rate\n");
    for k in 0..rows {
        let t = k as f64 * 1e-3;
        s.push_str(&format!("{t},{},{}\n", 0.01 * t, 0.02 * t));
    }
    s
}

/// `handling fit` at the old 100 000-row limit took 56 s: a measurement
/// holds at most 20 000 rows, and the row past it is named.
#[test]
fn a_measurement_holds_at_most_max_rows() {
    assert_eq!(MAX_ROWS, 20_000);
    let m = Measurement::parse(&csv(MAX_ROWS), "m.csv").unwrap();
    assert_eq!(m.trace.times.len(), MAX_ROWS);
    let e = Measurement::parse(&csv(MAX_ROWS + 1), "m.csv")
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("m.csv:20002: more than 20000 rows"), "{e}");
}

fn free(names: &[&str]) -> Vec<Parameter> {
    names
        .iter()
        .map(|n| Parameter {
            name: (*n).into(),
            bounds: None,
        })
        .collect()
}

/// Every parameter of the single-track car, unbounded: the data cannot
/// determine them all, and the fit wanders to cars that take a great many
/// steps (on 10 000 rows it ran for 347 s, and over 300 s from the true
/// car). It stops once its budget of model calls is spent, and says so.
#[test]
fn a_fit_stops_when_its_budget_is_spent() {
    let car = Vehicle::sedan();
    let m = synthetic(&car, 0.03, 3.0, 300).unwrap();
    let all = [
        "mass",
        "yaw_inertia",
        "lf",
        "lr",
        "rear_scale",
        "front_tyre.b",
        "front_tyre.c",
        "front_tyre.e",
        "front_tyre.mu",
        "rear_tyre.b",
        "rear_tyre.c",
        "rear_tyre.e",
        "rear_tyre.mu",
    ];
    let mut start = car;
    start.rear_tyre.b = 8.0;
    let budget = 2_000_000;
    assert!(typical_fit_calls(m.trace.times.len(), all.len()) < budget);
    let s = Settings::default();
    match identify_within(&start, &m, &free(&all), &[], &s, budget) {
        Err(Error::OverBudget {
            calls,
            budget: b,
            spent: true,
            ..
        }) => {
            assert_eq!(b, budget);
            // Stopped promptly: once spent, each trial fails at its first call.
            assert!(calls >= budget && calls < budget + 100_000, "{calls}");
        }
        other => panic!("{:?}", other.map(|f| f.values)),
    }
    // A fit the data determine finishes well within the same budget.
    let f = identify_within(&start, &m, &free(&["rear_tyre.b"]), &[], &s, budget).unwrap();
    assert!((f.values[0] - 12.0).abs() < 1e-6, "{:?}", f.values);
}

/// A fit whose typical cost (a dozen evaluations of a step per sample in
/// each direction) passes the budget is refused before any run, with the
/// rows that would do.
#[test]
fn a_fit_beyond_its_budget_is_refused_up_front() {
    let car = Vehicle::sedan();
    let m = Measurement::parse(&csv(MAX_ROWS), "m.csv").unwrap();
    let names = ["rear_tyre.b", "front_tyre.b", "yaw_inertia"];
    let typical = typical_fit_calls(MAX_ROWS, names.len());
    assert!(typical < MAX_FIT_CALLS);
    let s = Settings::default();
    let e = identify_within(&car, &m, &free(&names), &[], &s, typical - 1).unwrap_err();
    let text = e.to_string();
    match e {
        Error::OverBudget {
            calls,
            spent: false,
            ..
        } => assert_eq!(calls, typical),
        other => panic!("{other:?}"),
    }
    assert!(
        text.starts_with("the fit would take about")
            && text.contains("thin the data to at most 19999 rows"),
        "{text}"
    );
    // The default budget: a library caller's measurement is not held to
    // the CSV's row limit, but to the budget.
    let mut big = m.clone();
    for k in MAX_ROWS..150_000 {
        big.trace.times.push(k as f64 * 1e-3);
        big.trace.steer.push(0.01);
        big.channels[0].1.push(0.0);
    }
    match identify(&car, &big, &free(&names), &[], &s) {
        Err(Error::OverBudget { spent: false, .. }) => {}
        other => panic!("{:?}", other.map(|f| f.values)),
    }
}

/// FMVSS 126 on a four-wheel car with every value in range but the
/// extremes (100 t, yaw and roll inertias of 0.1 kg m², roll stiffnesses
/// of 1e8 N m/rad): its fastest mode (about 8e6 1/s) is below MAX_RATE, so
/// the file is read and KenCarp4 chosen, but each run took 20 000 steps and
/// the series 29–62 s. The series' runs spend one budget, each its share
/// of what is left, and the first to pass its share is refused by count,
/// with the cost.
#[test]
fn a_dwell_series_beyond_its_step_budget_is_refused() {
    use adrift_vehicle::double_track_file::civic_si;
    use adrift_vehicle::sine_dwell::series_four;
    let mut car = civic_si();
    car.mass = 1e5;
    car.yaw_inertia = 0.1;
    car.roll_inertia = 0.1;
    car.roll_stiffness_f = 1e8;
    car.roll_stiffness_r = 1e8;
    car.validate().unwrap();
    let s = Settings::default();
    let e = series_four(&car, &s).unwrap_err();
    let text = e.to_string();
    match e {
        Error::TooManySteps {
            max_steps, needed, ..
        } => {
            // Its share: at most a sixth of the 8 s at 47 µs a step.
            assert!(max_steps <= (8.0 / 6.0 / 47e-6) as usize, "{max_steps}");
            assert!(needed > 2.0 * max_steps as f64, "{needed}");
        }
        other => panic!("{other:?}"),
    }
    assert!(
        text.starts_with("a sine-with-dwell run of this car would take about")
            && text.contains("the series is held to 8 s")
            && text.contains("raise the yaw or roll inertia"),
        "{text}"
    );
    // The preset itself runs its whole series within the budget.
    let series = series_four(&civic_si(), &s).unwrap();
    assert_eq!(series.runs.len(), 11);
}

/// The same on the single-track car: 100 t on a yaw inertia of 0.1 kg m²
/// with tyres of B = 100, μ = 2 at 10 m/s. Its runs are the model's true
/// solution (with μ = 5 the 218.5° run spun up to 3.9e4 rad/s, 836 000
/// Dopri5 steps), and the series took minutes; it is refused by count once
/// a run passes its share, as the four-wheel car's is. The sedan's series,
/// a few hundred steps a run, is not touched by it.
#[test]
fn a_single_track_dwell_series_beyond_its_step_budget_is_refused() {
    use adrift_vehicle::sine_dwell::series;
    use adrift_vehicle::tyre::Tyre;
    let tyre = Tyre {
        b: 100.0,
        c: 1.3,
        e: 0.97,
        mu: 2.0,
    };
    let car = Vehicle {
        mass: 1e5,
        yaw_inertia: 0.1,
        lf: 1.0,
        lr: 1.0,
        speed: 10.0,
        front_tyre: tyre,
        rear_tyre: tyre,
        ..Vehicle::sedan()
    };
    let s = Settings::default();
    let e = series(&car, 16.0, &s).unwrap_err();
    let text = e.to_string();
    match e {
        Error::TooManySteps {
            max_steps, needed, ..
        } => {
            assert!(max_steps <= (8.0 / 6.0 / 7e-6) as usize, "{max_steps}");
            assert!(needed > max_steps as f64, "{needed}");
        }
        other => panic!("{other:?}"),
    }
    assert!(text.contains("raise the yaw inertia"), "{text}");
    let sedan = series(&Vehicle::sedan(), 16.0, &s).unwrap();
    assert_eq!(sedan.runs.len(), 21);
}

/// A fit's bounds are cars at both ends, as `optimise`'s are: with
/// 1e-300..1e300 on the rear tyre's B the search stepped to a car whose run
/// failed, reported after 3–4 s as "the model cannot be run at the start"
/// (the start is the true car).
#[test]
fn fit_bounds_outside_the_physical_range_are_refused_up_front() {
    let car = Vehicle::sedan();
    let m = synthetic(&car, 0.02, 2.0, 30).unwrap();
    let free = [Parameter {
        name: "rear_tyre.b".into(),
        bounds: Some((1e-300, 1e300)),
    }];
    let e = identify(&car, &m, &free, &[], &Settings::default()).unwrap_err();
    assert!(
        e.to_string()
            .contains("the bounds [1e-300, 1e300] of `rear_tyre.b` leave the physical range"),
        "{e}"
    );
}
