//! `Tangent`'s named access and unit directions: `basis()` is the identity's
//! columns, `get`/`set`/`unit` address a scalar by the name `names` gives
//! it (nested structs, arrays of structs, tuples), and `set` keeps every
//! passive field.

use adrift::Tangent;

#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
enum Side {
    Left,
    Right,
}

#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
struct Wheel {
    steered: bool,
    side: Side,
    k: f64,
    c: [f64; 2],
}

#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
struct Car {
    wheels: [Wheel; 2],
    n: usize,
    mass: f64,
    pair: (f64, [f64; 1]),
}

fn car() -> Car {
    let w = |side, k| Wheel {
        steered: true,
        side,
        k,
        c: [k + 1.0, k + 2.0],
    };
    Car {
        wheels: [w(Side::Left, 1.0), w(Side::Right, 10.0)],
        n: 2,
        mass: 1500.0,
        pair: (0.5, [0.25]),
    }
}

#[test]
fn basis_is_the_identity_in_flatten_order() {
    let e: Vec<Car> = Car::basis().collect();
    assert_eq!(e.len(), Car::DIM);
    for (i, d) in e.iter().enumerate() {
        let f = adrift::flatten(d);
        for (j, v) in f.iter().enumerate() {
            assert_eq!(*v, if i == j { 1.0 } else { 0.0 });
        }
    }
}

#[test]
fn every_name_reads_sets_and_directs_its_own_scalar() {
    let names = adrift::names::<Car>("");
    assert_eq!(names[0], "wheels[0].k");
    assert!(names.contains(&"pair.1[0]".to_string()));
    for (i, name) in names.iter().enumerate() {
        let mut c = car();
        assert_eq!(adrift::get(&c, name), Some(adrift::flatten(&c)[i]));
        adrift::set(&mut c, name, -7.125).unwrap();
        let mut expect = adrift::flatten(&car());
        expect[i] = -7.125;
        assert_eq!(adrift::flatten(&c), expect, "{name}");
        // The passive fields are the primal's.
        assert_eq!(
            (c.n, c.wheels[1].side, c.wheels[0].steered),
            (2, Side::Right, true)
        );
        let u: Car = adrift::unit(name).unwrap();
        assert_eq!(
            adrift::flatten(&u),
            Car::basis().nth(i).map(|b| adrift::flatten(&b)).unwrap()
        );
    }
    let err = adrift::set(&mut car(), "wheels[2].k", 1.0)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("wheels[2].k") && err.contains("wheels[1].k"),
        "{err}"
    );
    assert!(adrift::get(&car(), "n").is_none()); // passive: no scalar
}
