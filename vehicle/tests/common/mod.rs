//! What the double-track tests share: central differences of a metric in
//! every parameter of a four-wheel car, and a gradient's entry by name.
//! (Each test binary uses some of it.)
#![allow(dead_code)]

use adrift::Tangent;
use adrift_vehicle::double_track::DoubleTrack;

/// Central differences of `m(car)` in every parameter against `grad`.
pub fn check(
    what: &str,
    car: &DoubleTrack,
    grad: &DoubleTrack,
    skip: &[&str],
    m: impl Fn(&DoubleTrack) -> f64,
) {
    let flat = adrift::flatten(car);
    let g = adrift::flatten(grad);
    let value = m(car);
    let scale = g
        .iter()
        .zip(&flat)
        .fold(0.0f64, |a, (g, p)| a.max((g * p).abs()));
    for (j, name) in adrift::names::<DoubleTrack>("").iter().enumerate() {
        if skip.contains(&name.as_str()) {
            assert_eq!(g[j], 0.0, "{what}: {name}");
            continue;
        }
        if flat[j] == 0.0 {
            // An MF 6.1 coefficient of a car on simple tyres: unused.
            assert_eq!(g[j], 0.0, "{what}: {name}");
            continue;
        }
        let h = 1e-5 * flat[j].abs();
        // car + e·unit (read_flat alone would lose the passive flags).
        let at = |e: f64| {
            let mut v = vec![0.0; flat.len()];
            v[j] = e;
            let mut c = *car;
            c.accumulate(&DoubleTrack::read_flat(&v));
            m(&c)
        };
        let fd = (at(h) - at(-h)) / (2.0 * h);
        let tol =
            1e-5 * g[j].abs() + 1e-7 * scale / flat[j].abs() + 1e-12 * value.abs() / flat[j].abs();
        assert!(
            (fd - g[j]).abs() <= tol,
            "{what}, {name}: fd {fd} vs {}",
            g[j]
        );
    }
}

/// The entry of a gradient named `name` (a test's typo fails by name).
pub fn entry<T: Tangent>(g: &T, name: &str) -> f64 {
    adrift::get(g, name).unwrap_or_else(|| panic!("no entry {name}"))
}
