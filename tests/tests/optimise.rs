//! Constrained optimisation (`adrift::optimise`) on problems whose optima
//! are known in closed form or by the KKT conditions: the optimum, the
//! active set, the multipliers (as d objective*/d limit, checked against
//! re-solving with the limit moved) and the refusals.

use adrift::Error;
use adrift::optimise::Variable;
use adrift::optimise::{Constraint, Limit, Optimum, Outputs, Problem, Sense, Settings, optimise};

fn var(name: &str, start: f64, lo: f64, hi: f64) -> Variable {
    Variable {
        name: name.into(),
        start,
        bounds: (lo, hi),
    }
}

fn problem(sense: Sense, variables: Vec<Variable>, constraints: Vec<(&str, Limit)>) -> Problem {
    Problem {
        objective: "f".into(),
        sense,
        variables,
        constraints: constraints
            .into_iter()
            .map(|(n, limit)| Constraint {
                name: n.into(),
                limit,
            })
            .collect(),
    }
}

/// Rosenbrock's function with the disc `x² + y² ≤ b` as its constraint.
fn rosenbrock(v: &[f64]) -> Result<Outputs, Error> {
    let (x, y) = (v[0], v[1]);
    Ok(Outputs {
        objective: (1.0 - x).powi(2) + 100.0 * (y - x * x).powi(2),
        d_objective: vec![
            -2.0 * (1.0 - x) - 400.0 * x * (y - x * x),
            200.0 * (y - x * x),
        ],
        constraints: vec![x * x + y * y],
        d_constraints: vec![vec![2.0 * x, 2.0 * y]],
    })
}

fn rosenbrock_in(b: f64) -> Optimum {
    let p = problem(
        Sense::Minimise,
        vec![var("x", -1.0, -2.0, 2.0), var("y", 1.5, -2.0, 2.0)],
        vec![("x² + y²", Limit::AtMost(b))],
    );
    optimise(&p, rosenbrock, &Settings::default()).unwrap()
}

#[test]
fn rosenbrock_on_a_disc_meets_the_kkt_conditions() {
    let o = rosenbrock_in(1.0);
    let (x, y) = (o.values[0], o.values[1]);
    // The known optimum (0.7864, 0.6177), on the circle.
    assert!(
        (x - 0.786415).abs() < 1e-5 && (y - 0.617698).abs() < 1e-5,
        "{o:?}"
    );
    assert!((x * x + y * y - 1.0).abs() < 1e-6);
    let c = &o.constraints[0];
    assert!(c.active && o.at_bound.is_empty());
    // Stationarity: ∇f + λ∇c = 0 with λ = −d f*/d b.
    let lambda = -c.d_objective_d_limit.unwrap();
    assert!(lambda > 0.0);
    let g = rosenbrock(&o.values).unwrap();
    for k in 0..2 {
        let r = g.d_objective[k] + lambda * g.d_constraints[0][k];
        assert!(r.abs() < 1e-5, "stationarity residual {r}");
    }
    // The multiplier is the optimum's slope in the limit: re-solve.
    let h = 1e-4;
    let fd = (rosenbrock_in(1.0 + h).objective - rosenbrock_in(1.0 - h).objective) / (2.0 * h);
    assert!(
        (c.d_objective_d_limit.unwrap() - fd).abs() < 1e-4 * fd.abs(),
        "{} vs {fd}",
        c.d_objective_d_limit.unwrap()
    );
    assert!(o.gradient_norm <= 1e-6 && o.max_violation <= 1e-6);
    // Cost pinned as counts: a handful of outer iterations.
    assert!(o.outer_iterations <= 12, "{o:?}");
    assert!(o.evaluations < 400, "{}", o.evaluations);
}

#[test]
fn an_at_least_constraint_and_its_multiplier() {
    // min x² + y² with x + 2y ≥ b: the optimum is b(1, 2)/5, f* = b²/5.
    let b = 2.0;
    let p = problem(
        Sense::Minimise,
        vec![var("x", 3.0, -5.0, 5.0), var("y", -1.0, -5.0, 5.0)],
        vec![("x + 2y", Limit::AtLeast(b))],
    );
    let o = optimise(
        &p,
        |v: &[f64]| {
            Ok(Outputs {
                objective: v[0] * v[0] + v[1] * v[1],
                d_objective: vec![2.0 * v[0], 2.0 * v[1]],
                constraints: vec![v[0] + 2.0 * v[1]],
                d_constraints: vec![vec![1.0, 2.0]],
            })
        },
        &Settings::default(),
    )
    .unwrap();
    assert!((o.values[0] - 0.4).abs() < 1e-6 && (o.values[1] - 0.8).abs() < 1e-6);
    assert!((o.objective - b * b / 5.0).abs() < 1e-6);
    assert!(o.constraints[0].active);
    assert!((o.constraints[0].d_objective_d_limit.unwrap() - 2.0 * b / 5.0).abs() < 1e-5);
}

#[test]
fn bounds_are_reached_exactly_and_named() {
    // min x + y on [1, 3] × [−2, 2]: the corner (1, −2).
    let p = problem(
        Sense::Minimise,
        vec![var("x", 2.0, 1.0, 3.0), var("y", 2.0, -2.0, 2.0)],
        vec![],
    );
    let o = optimise(
        &p,
        |v: &[f64]| {
            Ok(Outputs {
                objective: v[0] + v[1],
                d_objective: vec![1.0, 1.0],
                constraints: vec![],
                d_constraints: vec![],
            })
        },
        &Settings::default(),
    )
    .unwrap();
    assert!((o.values[0] - 1.0).abs() < 1e-12 && (o.values[1] + 2.0).abs() < 1e-12);
    assert_eq!(o.at_bound, vec![(0, 1.0), (1, -2.0)]);
}

#[test]
fn maximise_with_an_inactive_constraint() {
    // max −(x − 1)² − (y + 0.5)² with x ≤ 4: the constraint does not bind.
    let p = problem(
        Sense::Maximise,
        vec![var("x", 0.0, -3.0, 3.0), var("y", 0.0, -3.0, 3.0)],
        vec![("x", Limit::AtMost(4.0))],
    );
    let o = optimise(
        &p,
        |v: &[f64]| {
            Ok(Outputs {
                objective: -(v[0] - 1.0).powi(2) - (v[1] + 0.5).powi(2),
                d_objective: vec![-2.0 * (v[0] - 1.0), -2.0 * (v[1] + 0.5)],
                constraints: vec![v[0]],
                d_constraints: vec![vec![1.0, 0.0]],
            })
        },
        &Settings::default(),
    )
    .unwrap();
    assert!((o.values[0] - 1.0).abs() < 1e-6 && (o.values[1] + 0.5).abs() < 1e-6);
    assert!(o.objective > o.start_objective);
    let c = &o.constraints[0];
    assert!(!c.active && c.d_objective_d_limit == Some(0.0));
}

fn linear(v: &[f64]) -> Result<Outputs, Error> {
    Ok(Outputs {
        objective: v[0] * v[0],
        d_objective: vec![2.0 * v[0]],
        constraints: vec![v[0]],
        d_constraints: vec![vec![1.0]],
    })
}

#[test]
fn an_infeasible_constraint_is_an_error_naming_it() {
    let p = problem(
        Sense::Minimise,
        vec![var("x", 1.0, 0.0, 3.0)],
        vec![("x", Limit::AtLeast(4.0))],
    );
    let e = optimise(&p, linear, &Settings::default()).unwrap_err();
    let m = e.to_string();
    assert!(m.contains("`x ≥ 4` still violated"), "{m}");
    assert!(!m.contains('\n'));
}

#[test]
fn a_design_the_model_cannot_run_is_reported_with_its_parameters() {
    // max x on [0, 3], but the model fails beyond 2: the optimiser must not
    // hand back a number it never computed.
    let p = problem(Sense::Maximise, vec![var("x", 0.5, 0.0, 3.0)], vec![]);
    let e = optimise(
        &p,
        |v: &[f64]| {
            if v[0] > 2.0 {
                return Err(Error::InvalidArgument("no steady state".into()));
            }
            Ok(Outputs {
                objective: v[0],
                d_objective: vec![1.0],
                constraints: vec![],
                d_constraints: vec![],
            })
        },
        &Settings::default(),
    )
    .unwrap_err();
    let m = e.to_string();
    assert!(
        m.contains("cannot be evaluated at x = ") && m.contains("no steady state"),
        "{m}"
    );
    // Not finite outputs are named.
    let nan = |_: &[f64]| {
        Ok(Outputs {
            objective: f64::NAN,
            d_objective: vec![0.0],
            constraints: vec![],
            d_constraints: vec![],
        })
    };
    let m = optimise(&p, nan, &Settings::default())
        .unwrap_err()
        .to_string();
    assert!(
        m.contains("f or its gradient is not finite at x = 0.5"),
        "{m}"
    );
}

#[test]
fn bad_problems_are_refused() {
    let s = Settings::default();
    let cases: Vec<(Problem, &str)> = vec![
        (
            problem(Sense::Minimise, vec![], vec![]),
            "no design variable",
        ),
        (
            problem(Sense::Minimise, vec![var("x", 4.0, 0.0, 3.0)], vec![]),
            "outside its bounds",
        ),
        (
            problem(
                Sense::Minimise,
                vec![var("x", 1.0, 0.0, f64::INFINITY)],
                vec![],
            ),
            "finite bounds",
        ),
        (
            problem(Sense::Minimise, vec![var("x", 1.0, 3.0, 0.0)], vec![]),
            "finite bounds",
        ),
        (
            problem(
                Sense::Minimise,
                vec![var("x", 1.0, 0.0, 3.0), var("x", 1.0, 0.0, 3.0)],
                vec![],
            ),
            "twice",
        ),
        (
            problem(
                Sense::Minimise,
                vec![var("x", 1.0, 0.0, 3.0)],
                vec![("x", Limit::AtMost(f64::NAN))],
            ),
            "not finite",
        ),
    ];
    for (p, want) in cases {
        let m = optimise(&p, linear, &s).unwrap_err().to_string();
        assert!(m.contains(want), "{m}");
    }
    // A wrong-shaped output is refused, not indexed out of range.
    let p = problem(Sense::Minimise, vec![var("x", 1.0, 0.0, 3.0)], vec![]);
    let m = optimise(&p, linear, &s).unwrap_err().to_string();
    assert!(m.contains("wrong shape"), "{m}");
}

/// Findings of a newcomer's review, each a case that once gave a wrong
/// answer or a false refusal.
#[test]
fn a_design_driven_onto_a_bound_comes_back_when_a_constraint_pulls() {
    // max x on [0, 2] with x ≤ 1: the objective pulls to the bound x = 2,
    // the constraint back to 1, with the right multiplier. (The trap of a
    // design stuck on a bound whose gradient points in shows on the car:
    // `reviewed_cases` in adrift-vehicle's optimise tests.)
    let p = problem(
        Sense::Maximise,
        vec![var("x", 0.5, 0.0, 2.0)],
        vec![("x", Limit::AtMost(1.0))],
    );
    let o = optimise(&p, linear_objective, &Settings::default()).unwrap();
    assert!((o.values[0] - 1.0).abs() < 1e-6, "{o:?}");
    assert!(o.at_bound.is_empty() && o.constraints[0].active);
    assert!((o.constraints[0].d_objective_d_limit.unwrap() - 1.0).abs() < 1e-5);
}

fn linear_objective(v: &[f64]) -> Result<Outputs, Error> {
    Ok(Outputs {
        objective: v[0],
        d_objective: vec![1.0],
        constraints: vec![v[0]],
        d_constraints: vec![vec![1.0]],
    })
}

#[test]
fn a_limit_of_zero_means_what_it_says() {
    // min x on [−1, 1] with x ≥ 0, and the same with x ≥ 1e-9.
    for b in [0.0, 1e-9] {
        let p = problem(
            Sense::Minimise,
            vec![var("x", 0.7, -1.0, 1.0)],
            vec![("x", Limit::AtLeast(b))],
        );
        let o = optimise(&p, linear_objective, &Settings::default()).unwrap();
        assert!((o.values[0] - b).abs() < 1e-9, "{b}: {o:?}");
        assert!((o.constraints[0].d_objective_d_limit.unwrap() - 1.0).abs() < 1e-5);
    }
}

#[test]
fn the_start_is_reported_as_given_and_huge_ranges_are_refused() {
    // A start on a bound is moved inside for the search, but the start's
    // objective is the objective at the start.
    let p = problem(Sense::Maximise, vec![var("x", 1.0, 0.0, 1.0)], vec![]);
    let f = |v: &[f64]| {
        Ok(Outputs {
            objective: v[0],
            d_objective: vec![1.0],
            constraints: vec![],
            d_constraints: vec![],
        })
    };
    let o = optimise(&p, f, &Settings::default()).unwrap();
    assert_eq!(o.start_objective, 1.0);
    assert_eq!(o.values[0], 1.0);
    let p = problem(Sense::Maximise, vec![var("x", 1.0, -1e308, 1e308)], vec![]);
    let m = optimise(&p, f, &Settings::default())
        .unwrap_err()
        .to_string();
    assert!(m.contains("finite bounds"), "{m}");
    for tolerance in [1e-15, 0.5, f64::NAN] {
        let s = Settings {
            tolerance,
            ..Settings::default()
        };
        let m = optimise(&p, f, &s).unwrap_err().to_string();
        assert!(
            m.contains("finite bounds") || m.contains("tolerance"),
            "{m}"
        );
    }
}

/// The second review's findings.
#[test]
fn a_vanishing_constraint_gradient_has_no_multiplier() {
    // min x with x² ≤ 0: the optimum is 0, but f* = −√b has an infinite
    // slope in the limit there.
    let p = problem(
        Sense::Minimise,
        vec![var("x", 0.5, -1.0, 1.0)],
        vec![("x²", Limit::AtMost(0.0))],
    );
    let o = optimise(
        &p,
        |v: &[f64]| {
            Ok(Outputs {
                objective: v[0],
                d_objective: vec![1.0],
                constraints: vec![v[0] * v[0]],
                d_constraints: vec![vec![2.0 * v[0]]],
            })
        },
        &Settings::default(),
    );
    let o = o.unwrap();
    assert!(o.values[0].abs() < 1e-2, "{o:?}");
    let c = &o.constraints[0];
    assert!(c.active && c.d_objective_d_limit.is_none(), "{o:?}");
}

#[test]
fn a_constraint_that_only_touches_is_not_active() {
    // min x on [0, 1] with x ≤ 0: the bound holds the design at 0, where
    // the constraint touches its limit without a pull.
    let p = problem(
        Sense::Minimise,
        vec![var("x", 0.5, 0.0, 1.0)],
        vec![("x", Limit::AtMost(0.0))],
    );
    let o = optimise(&p, linear_objective, &Settings::default()).unwrap();
    assert_eq!(o.at_bound, vec![(0, 0.0)]);
    let c = &o.constraints[0];
    assert!(
        !c.active && c.d_objective_d_limit.unwrap().abs() < 1e-6,
        "{o:?}"
    );
}

#[test]
fn the_evaluation_limit_is_an_error() {
    let s = Settings {
        max_evaluations: 5,
        ..Settings::default()
    };
    let m = optimise(
        &problem(
            Sense::Minimise,
            vec![var("x", -1.0, -2.0, 2.0), var("y", 1.5, -2.0, 2.0)],
            vec![("x² + y²", Limit::AtMost(1.0))],
        ),
        rosenbrock,
        &s,
    )
    .unwrap_err()
    .to_string();
    assert!(m.contains("evaluation limit (5"), "{m}");
}

/// A budget spent with a constraint still unmet says so, and that it may
/// not be met from this start, rather than only that the model may be
/// near the edge of what it can run (an overshoot limit held on a bound
/// where the overshoot falls out of the box).
#[test]
fn an_evaluation_limit_names_the_constraints_still_unmet() {
    let s = Settings {
        max_evaluations: 12,
        ..Settings::default()
    };
    // min x on [0, 1] with x² ≥ 4: infeasible in the box, the violation
    // falling out through the upper bound (given the budget, its verdict
    // is that no move within the bounds reduces the violation).
    let p = problem(
        Sense::Minimise,
        vec![var("x", 0.5, 0.0, 1.0)],
        vec![("x²", Limit::AtLeast(4.0))],
    );
    let f = |v: &[f64]| {
        Ok(Outputs {
            objective: v[0],
            d_objective: vec![1.0],
            constraints: vec![v[0] * v[0]],
            d_constraints: vec![vec![2.0 * v[0]]],
        })
    };
    // Twelve evaluations end it in its third outer iteration, at x = 1.
    let m = optimise(&p, f, &s).unwrap_err().to_string();
    assert!(m.contains("evaluation limit (12"), "{m}");
    assert!(
        m.contains("`x² ≥ 4` still violated there") && m.contains("start elsewhere"),
        "{m}"
    );
}

/// A minimum at a kink (|x − 0.3|): no gradient there vanishes, so the
/// optimiser must not print an optimum it cannot verify — unless it lands
/// on the kink itself.
#[test]
fn a_kink_is_not_passed_off_as_an_optimum() {
    let p = problem(Sense::Minimise, vec![var("x", 0.8, 0.0, 1.0)], vec![]);
    let r = optimise(
        &p,
        |v: &[f64]| {
            Ok(Outputs {
                objective: (v[0] - 0.3).abs(),
                d_objective: vec![(v[0] - 0.3).signum()],
                constraints: vec![],
                d_constraints: vec![],
            })
        },
        &Settings::default(),
    );
    match r {
        Ok(o) => assert!((o.values[0] - 0.3).abs() < 1e-9, "{o:?}"),
        Err(e) => assert!(e.to_string().contains("not smooth"), "{e}"),
    }
}

/// A constraint with a limit other than 0 holds to the tolerance in its
/// own terms: its excess over the limit at most `tolerance` of the limit,
/// whatever the box.
fn holds(value: f64, limit: Limit, tolerance: f64) -> bool {
    let excess = match limit {
        Limit::AtMost(b) => value - b,
        Limit::AtLeast(b) => b - value,
    };
    excess <= tolerance * limit.value().abs()
}

/// On a wide box the constraint's scale once came from its slope over the
/// whole range: with bounds ±1e9 the violation of x ≥ 1 was divided by
/// 2e6, and x = 0.506 passed as an optimum with the constraint "active";
/// with ±1e15 the answer was x = 0.5, the unconstrained minimum. The
/// variables are now measured in a typical size (the start's, or 1) where
/// the box is far wider than that, and every constraint is met in its own
/// units before a result is returned.
#[test]
fn a_wide_box_does_not_drown_a_constraint() {
    for half in [1e3, 1e9, 1e15] {
        for start in [0.0, 0.2, 3.0] {
            let p = problem(
                Sense::Minimise,
                vec![var("x", start, -half, half)],
                vec![("x", Limit::AtLeast(1.0))],
            );
            let f = |v: &[f64]| {
                Ok(Outputs {
                    objective: (v[0] - 0.5).powi(2),
                    d_objective: vec![2.0 * (v[0] - 0.5)],
                    constraints: vec![v[0]],
                    d_constraints: vec![vec![1.0]],
                })
            };
            for tolerance in [1e-6, 1e-2] {
                let s = Settings {
                    tolerance,
                    ..Settings::default()
                };
                let o = optimise(&p, f, &s)
                    .unwrap_or_else(|e| panic!("±{half} from {start}, tol {tolerance}: {e}"));
                let x = o.values[0];
                assert!(
                    holds(x, Limit::AtLeast(1.0), tolerance),
                    "±{half} from {start}, tol {tolerance}: x = {x}"
                );
                assert!((x - 1.0).abs() <= tolerance, "±{half}: x = {x}");
                let c = &o.constraints[0];
                assert!(c.active && o.at_bound.is_empty(), "{o:?}");
                // f* = (b − 1/2)²: d f*/d b = 1 at b = 1.
                let m = c.d_objective_d_limit.unwrap();
                assert!((m - 1.0).abs() < 10.0 * tolerance, "±{half}: {m}");
            }
        }
    }
}

#[test]
fn a_wide_box_in_two_variables_finds_the_closest_feasible_point() {
    // min x² + y² with x + y ≥ 1: the optimum is (0.5, 0.5), f* = b²/2.
    // On ±1e9 the whole unit the start (0, 0) falls short was once scaled
    // to a violation of 5e-7, met, and the search stalled there.
    for half in [1e9, 1e15] {
        let p = problem(
            Sense::Minimise,
            vec![var("x", 0.0, -half, half), var("y", 0.0, -half, half)],
            vec![("x + y", Limit::AtLeast(1.0))],
        );
        let o = optimise(
            &p,
            |v: &[f64]| {
                Ok(Outputs {
                    objective: v[0] * v[0] + v[1] * v[1],
                    d_objective: vec![2.0 * v[0], 2.0 * v[1]],
                    constraints: vec![v[0] + v[1]],
                    d_constraints: vec![vec![1.0, 1.0]],
                })
            },
            &Settings::default(),
        )
        .unwrap_or_else(|e| panic!("±{half}: {e}"));
        let (x, y) = (o.values[0], o.values[1]);
        assert!(
            (x - 0.5).abs() < 1e-6 && (y - 0.5).abs() < 1e-6,
            "±{half}: {o:?}"
        );
        assert!(holds(x + y, Limit::AtLeast(1.0), 1e-6));
        let c = &o.constraints[0];
        assert!(c.active, "{o:?}");
        assert!((c.d_objective_d_limit.unwrap() - 1.0).abs() < 1e-5, "{o:?}");
    }
}

/// The window a wide box is searched in moves out when its edge, not a
/// bound, holds the design: a minimum 1e12 away and a bound 1e15 away are
/// both reached from a start of 0 (whose window is ±10).
#[test]
fn a_window_edge_is_not_a_bound() {
    let p = problem(Sense::Minimise, vec![var("x", 0.0, -1e15, 1e15)], vec![]);
    let far = |v: &[f64]| {
        Ok(Outputs {
            objective: (v[0] - 1e12).powi(2),
            d_objective: vec![2.0 * (v[0] - 1e12)],
            constraints: vec![],
            d_constraints: vec![],
        })
    };
    let o = optimise(&p, far, &Settings::default()).unwrap();
    assert!((o.values[0] - 1e12).abs() < 1e-6 * 1e12, "{o:?}");
    assert!(o.at_bound.is_empty() && o.evaluations < 1000, "{o:?}");
    let down = |v: &[f64]| {
        Ok(Outputs {
            objective: v[0],
            d_objective: vec![1.0],
            constraints: vec![],
            d_constraints: vec![],
        })
    };
    let o = optimise(&p, down, &Settings::default()).unwrap();
    assert_eq!(o.values[0], -1e15);
    assert_eq!(o.at_bound, vec![(0, -1e15)]);
    assert!(o.evaluations < 1000, "{o:?}");
}

/// A start far from the optimum of a wide box: the objective's scale came
/// from its slope at the start, 1e9 per unit there, and the stationarity
/// test was measured against it, so x = 9.36 (where the scaled gradient
/// was 1.8e-8) passed as an optimum of `(x − 0.5)²` with `x ≥ 1`, the
/// constraint inactive (from −5e8, 7.4; at tolerance 1e-2, 4e4; at 1e-10
/// it stalled instead). The scales are now measured again where the
/// design has moved to, and every start converges to x = 1 with its
/// multiplier.
#[test]
fn a_far_start_in_a_wide_box_converges_to_the_optimum() {
    let f = |v: &[f64]| {
        Ok(Outputs {
            objective: (v[0] - 0.5).powi(2),
            d_objective: vec![2.0 * (v[0] - 0.5)],
            constraints: vec![v[0]],
            d_constraints: vec![vec![1.0]],
        })
    };
    for half in [1e9, 1e15] {
        for start in [5e8, -5e8, 1e6, 0.2] {
            let p = problem(
                Sense::Minimise,
                vec![var("x", start, -half, half)],
                vec![("x", Limit::AtLeast(1.0))],
            );
            for tolerance in [1e-6, 1e-2, 1e-10] {
                let s = Settings {
                    tolerance,
                    ..Settings::default()
                };
                let o = optimise(&p, f, &s)
                    .unwrap_or_else(|e| panic!("±{half} from {start}, tol {tolerance}: {e}"));
                let x = o.values[0];
                let at = format!("±{half} from {start}, tol {tolerance}: {o:?}");
                assert!(holds(x, Limit::AtLeast(1.0), tolerance), "{at}");
                assert!((x - 1.0).abs() <= tolerance, "{at}");
                let c = &o.constraints[0];
                assert!(c.active && o.at_bound.is_empty(), "{at}");
                let m = c.d_objective_d_limit.unwrap();
                assert!((m - 1.0).abs() < 10.0 * tolerance, "{at}");
                assert!(o.evaluations < 2000, "{at}");
            }
        }
    }
}

/// The same in two variables: min x² + y² with x + y ≥ 1 from far starts
/// is (0.5, 0.5) with the multiplier 1 (from (5e8, 5e8) it was once
/// (6.67, 6.67), the constraint inactive).
#[test]
fn a_far_start_in_two_variables_converges_to_the_optimum() {
    let f = |v: &[f64]| {
        Ok(Outputs {
            objective: v[0] * v[0] + v[1] * v[1],
            d_objective: vec![2.0 * v[0], 2.0 * v[1]],
            constraints: vec![v[0] + v[1]],
            d_constraints: vec![vec![1.0, 1.0]],
        })
    };
    for half in [1e9, 1e15] {
        for (x0, y0) in [(5e8, 5e8), (-5e8, 3e8), (1e6, -2e6), (0.2, 0.2)] {
            let p = problem(
                Sense::Minimise,
                vec![var("x", x0, -half, half), var("y", y0, -half, half)],
                vec![("x + y", Limit::AtLeast(1.0))],
            );
            for tolerance in [1e-6, 1e-2] {
                let s = Settings {
                    tolerance,
                    ..Settings::default()
                };
                let o = optimise(&p, f, &s)
                    .unwrap_or_else(|e| panic!("±{half} from ({x0}, {y0}), tol {tolerance}: {e}"));
                let (x, y) = (o.values[0], o.values[1]);
                let at = format!("±{half} from ({x0}, {y0}), tol {tolerance}: {o:?}");
                assert!(holds(x + y, Limit::AtLeast(1.0), tolerance), "{at}");
                assert!(
                    (x - 0.5).abs() <= tolerance && (y - 0.5).abs() <= tolerance,
                    "{at}"
                );
                let c = &o.constraints[0];
                assert!(c.active && o.at_bound.is_empty(), "{at}");
                let m = c.d_objective_d_limit.unwrap();
                assert!((m - 1.0).abs() < 10.0 * tolerance, "{at}");
            }
        }
    }
}

/// Without constraints too: the minimum of `(x − 3)²` and of `(x − 3)⁴`
/// from starts far from it. (From 5e8 on ±1e9 the quartic's was once
/// x = 1.08e6 at tolerance 1e-6: its slope there, 5e18, was 1e-8 of the
/// start's. A quartic's minimum is flat, so its x is known to about the
/// cube root of the tolerance.)
#[test]
fn a_far_start_finds_an_unconstrained_minimum() {
    for power in [2, 4] {
        let f = move |v: &[f64]| {
            Ok(Outputs {
                objective: (v[0] - 3.0).powi(power),
                d_objective: vec![f64::from(power) * (v[0] - 3.0).powi(power - 1)],
                constraints: vec![],
                d_constraints: vec![],
            })
        };
        for start in [5e8, -5e8, 1e6, 1e3] {
            for tolerance in [1e-6, 1e-10] {
                let p = problem(Sense::Minimise, vec![var("x", start, -1e9, 1e9)], vec![]);
                let s = Settings {
                    tolerance,
                    ..Settings::default()
                };
                let o = optimise(&p, f, &s)
                    .unwrap_or_else(|e| panic!("power {power} from {start}, tol {tolerance}: {e}"));
                let error = (o.values[0] - 3.0).abs();
                let within = if power == 2 { 3.0 * tolerance } else { 0.2 };
                assert!(
                    error <= within,
                    "power {power} from {start}, tol {tolerance}: {o:?}"
                );
                assert!(o.at_bound.is_empty() && o.evaluations < 1000, "{o:?}");
            }
        }
    }
}

/// A small limit is met in its own units, not in a floor's: `x ≤ −1e-9`
/// on [0, 10] (infeasible) came back `Ok` at x = 1.9e-10 with the floor
/// of 1e-3 of the start's value allowing 5e-9, and `x − 1 ≤ −1e-8` on
/// [1, 1e9] at x = 1, its limit missed by all of itself.
#[test]
fn a_small_nonzero_limit_is_not_met_by_a_floor() {
    let cases: [(f64, f64, f64, f64); 2] = [(5.0, 0.0, 10.0, -1e-9), (5.0, 1.0, 1e9, -1e-8)];
    for (start, lo, hi, limit) in cases {
        let p = problem(
            Sense::Minimise,
            vec![var("x", start, lo, hi)],
            vec![("g", Limit::AtMost(limit))],
        );
        let f = |v: &[f64]| {
            Ok(Outputs {
                objective: -v[0],
                d_objective: vec![-1.0],
                constraints: vec![v[0] - lo],
                d_constraints: vec![vec![1.0]],
            })
        };
        match optimise(&p, f, &Settings::default()) {
            // Infeasible: the lower bound holds back the step onto the
            // limit (1e-9 against a scale of 0.01 in the first). Never
            // an optimum.
            Err(e) => {
                let e = e.to_string();
                let said = e.contains("leaves the bounds, so within them they cannot be met");
                assert!(said, "{e}")
            }
            Ok(o) => panic!("[{lo}, {hi}], g ≤ {limit}: an optimum at {:?}", o.values),
        }
    }
}

/// From a start where the objective is flat (x² from 0) its scale is small
/// and the scaled multiplier large: complementarity taken as their product
/// with a slack of 2e-12 never passed, and `x ≥ 1000` spent its 20 000
/// evaluations at the optimum, reported as "near the edge of the designs
/// the model can run". Either the pull or the slack must be small.
#[test]
fn a_flat_start_reaches_its_constrained_optimum() {
    for half in [1e4, 1e9] {
        let p = problem(
            Sense::Minimise,
            vec![var("x", 0.0, -half, half)],
            vec![("x", Limit::AtLeast(1000.0))],
        );
        let o = optimise(&p, linear, &Settings::default()).unwrap();
        let x = o.values[0];
        assert!(holds(x, Limit::AtLeast(1000.0), 1e-6), "x = {x}");
        assert!((x - 1000.0).abs() < 1e-3, "x = {x}");
        assert!(o.evaluations < 2000, "{} evaluations", o.evaluations);
    }
}

/// `x + y ≥ 1e8` from (0, 0) on ±1e9 is feasible, but its violation's
/// slope per unit of the start is 1e-8 of it, below what the search
/// follows: the error must not say that no move reduces the violation.
#[test]
fn a_limit_far_from_the_start_is_not_called_a_local_minimum_of_the_violation() {
    let p = problem(
        Sense::Minimise,
        vec![var("x", 0.0, -1e9, 1e9), var("y", 0.0, -1e9, 1e9)],
        vec![("x + y", Limit::AtLeast(1e8))],
    );
    let f = |v: &[f64]| {
        Ok(Outputs {
            objective: (v[0] - 0.5).powi(2) + (v[1] - 3.0).powi(2),
            d_objective: vec![2.0 * (v[0] - 0.5), 2.0 * (v[1] - 3.0)],
            constraints: vec![v[0] + v[1]],
            d_constraints: vec![vec![1.0, 1.0]],
        })
    };
    match optimise(&p, f, &Settings::default()) {
        Ok(o) => assert!(holds(o.values[0] + o.values[1], Limit::AtLeast(1e8), 1e-6)),
        Err(e) => {
            let m = e.to_string();
            assert!(!m.contains("no move within the bounds reduces"), "{m}");
            assert!(
                m.contains("too slowly") && m.contains("start from a design"),
                "{m}"
            );
        }
    }
}

/// A limit far below the constraint's own size or slope (`1e6·x ≤ 1e-9`,
/// `x² ≤ 1e-18`, `x ≤ 1e-9` on [−10, 10]) is met in its own terms, not
/// only to the search's resolution at that size (σ = 2e4 for the first):
/// each came back refused, or stalled as "not smooth", before the Newton
/// steps onto the limits. The optimum is known: the limit's root.
#[test]
fn a_limit_far_below_its_constraint_s_size_is_met_in_its_own_terms() {
    type Case = (&'static str, Limit, fn(f64) -> (f64, f64), f64, f64);
    let cases: [Case; 4] = [
        ("1e6 x", Limit::AtMost(1e-9), |x| (1e6 * x, 1e6), 1e-15, 1.0),
        ("x²", Limit::AtMost(1e-18), |x| (x * x, 2.0 * x), 1e-9, 1.0),
        ("x", Limit::AtMost(1e-9), |x| (x, 1.0), 1e-9, 1.0),
        ("x", Limit::AtLeast(1e-9), |x| (x, 1.0), 1e-9, -1.0),
    ];
    for (name, limit, g, optimum, target) in cases {
        for start in [0.5, 5.0, -3.0] {
            let p = problem(
                Sense::Minimise,
                vec![var("x", start, -10.0, 10.0)],
                vec![(name, limit)],
            );
            let f = |v: &[f64]| {
                let (c, dc) = g(v[0]);
                Ok(Outputs {
                    objective: (v[0] - target).powi(2),
                    d_objective: vec![2.0 * (v[0] - target)],
                    constraints: vec![c],
                    d_constraints: vec![vec![dc]],
                })
            };
            let o = optimise(&p, f, &Settings::default())
                .unwrap_or_else(|e| panic!("{name} {limit} from {start}: {e}"));
            let x = o.values[0];
            assert!(
                holds(g(x).0, limit, 1e-6),
                "{name} {limit} from {start}: {o:?}"
            );
            assert!(
                (x - optimum).abs() <= 1e-6 * optimum,
                "{name} {limit} from {start}: x = {x}"
            );
            assert!(o.constraints[0].active, "{o:?}");
            assert!(o.evaluations < 600, "{name} from {start}: {o:?}");
        }
    }
}

/// A variable started at 0 in a box far wider than its window (y in
/// [0, 1e7], a window of 10) with its optimum at 1e6: its slope at the
/// start, 2e-6 per unit, read as stationary beside x's, and `Ok` came back
/// at y = 1e-5 with the objective at 1 (its minimum is 0; with `x/1e-6 +
/// y/1e6 ≤ 1`, at 1 instead of 0.5 and a multiplier of −2.7e-8 instead of
/// −1). The box past the window is looked at before a design is returned,
/// and the scales are measured again where the design has grown.
#[test]
fn a_variable_whose_optimum_lies_far_past_its_start_window_reaches_it() {
    let p = problem(
        Sense::Minimise,
        vec![var("x", 0.0, 0.0, 10.0), var("y", 0.0, 0.0, 1e7)],
        vec![],
    );
    let f = |v: &[f64]| {
        Ok(Outputs {
            objective: (v[0] - 1.0).powi(2) + (v[1] / 1e6 - 1.0).powi(2),
            d_objective: vec![2.0 * (v[0] - 1.0), 2.0 * (v[1] / 1e6 - 1.0) / 1e6],
            constraints: vec![],
            d_constraints: vec![],
        })
    };
    let o = optimise(&p, f, &Settings::default()).unwrap();
    assert!((o.values[0] - 1.0).abs() < 1e-5, "{o:?}");
    assert!((o.values[1] / 1e6 - 1.0).abs() < 1e-5, "{o:?}");
    assert!(o.objective < 1e-9 && o.evaluations < 200, "{o:?}");
    // With a constraint the way on lies along it, in both variables.
    let p = problem(
        Sense::Minimise,
        vec![var("x", 0.0, 0.0, 10e-6), var("y", 0.0, 0.0, 1e7)],
        vec![("x/1e-6 + y/1e6", Limit::AtMost(1.0))],
    );
    let f = |v: &[f64]| {
        let (a, b) = (v[0] / 1e-6, v[1] / 1e6);
        Ok(Outputs {
            objective: (a - 1.0).powi(2) + (b - 1.0).powi(2),
            d_objective: vec![2.0 * (a - 1.0) / 1e-6, 2.0 * (b - 1.0) / 1e6],
            constraints: vec![a + b],
            d_constraints: vec![vec![1e6, 1e-6]],
        })
    };
    let o = optimise(&p, f, &Settings::default()).unwrap();
    assert!((o.values[0] / 1e-6 - 0.5).abs() < 1e-5, "{o:?}");
    assert!((o.values[1] / 1e6 - 0.5).abs() < 1e-5, "{o:?}");
    assert!((o.objective - 0.5).abs() < 1e-5, "{o:?}");
    let m = o.constraints[0].d_objective_d_limit.unwrap();
    assert!((m + 1.0).abs() < 1e-4, "{o:?}");
}

/// Smooth problems that stalled and were refused as "not smooth": a
/// window edge L-BFGS stopped 1e-7 short of with the slope pointing out
/// (`(x/1e9 − 2)²` from 0 on [0, 1e10], held at x = 10), and an optimum
/// on a bound where the slope vanishes (`(x − 3)²` on [3, 1e6] and
/// [3, 1e12] from the top, stalled at 3.00003 and 3.00025).
#[test]
fn a_window_edge_or_a_flat_bound_does_not_stall_the_search() {
    let p = problem(Sense::Minimise, vec![var("x", 0.0, 0.0, 1e10)], vec![]);
    let f = |v: &[f64]| {
        Ok(Outputs {
            objective: (v[0] / 1e9 - 2.0).powi(2),
            d_objective: vec![2.0 * (v[0] / 1e9 - 2.0) / 1e9],
            constraints: vec![],
            d_constraints: vec![],
        })
    };
    let o = optimise(&p, f, &Settings::default()).unwrap();
    assert!((o.values[0] / 2e9 - 1.0).abs() < 1e-6, "{o:?}");
    for hi in [1e6, 1e12] {
        let p = problem(Sense::Minimise, vec![var("x", hi, 3.0, hi)], vec![]);
        let f = |v: &[f64]| {
            Ok(Outputs {
                objective: (v[0] - 3.0).powi(2),
                d_objective: vec![2.0 * (v[0] - 3.0)],
                constraints: vec![],
                d_constraints: vec![],
            })
        };
        let o = optimise(&p, f, &Settings::default()).unwrap_or_else(|e| panic!("{hi}: {e}"));
        assert!((o.values[0] - 3.0).abs() < 1e-6, "{o:?}");
    }
}

/// `x² ≤ 0` from 0.5 (min (x − 1)²) came to x = 5.9e-5 and printed a
/// multiplier of −17 000: the sensitivity at the limit is unbounded, and
/// the number was only how near the search had come.
#[test]
fn a_vanishing_constraint_gradient_has_no_multiplier_from_any_start() {
    for start in [0.5, 0.0, -1.5] {
        let p = problem(
            Sense::Minimise,
            vec![var("x", start, -2.0, 2.0)],
            vec![("x²", Limit::AtMost(0.0))],
        );
        let f = |v: &[f64]| {
            Ok(Outputs {
                objective: (v[0] - 1.0).powi(2),
                d_objective: vec![2.0 * (v[0] - 1.0)],
                constraints: vec![v[0] * v[0]],
                d_constraints: vec![vec![2.0 * v[0]]],
            })
        };
        let o = optimise(&p, f, &Settings::default()).unwrap();
        assert!(o.values[0].abs() < 1e-2, "{o:?}");
        let c = &o.constraints[0];
        assert!(
            c.active && c.d_objective_d_limit.is_none(),
            "from {start}: {o:?}"
        );
    }
}

/// `(a x)² + (y/a)²` with `a x + y/a ≥ 2` from (0, 0), x in [−1, 1] and y
/// in ±1e7, a = 1e4: the optimum (1e-4, 1e4), f = 2, d f*/d b = 2. The
/// way on lies along the constraint (y up, x down with it): the look past
/// y's window moves back onto the limit the design was on, and `Ok` came
/// back at f = 3.07 (a multiplier of 3.46) before it did.
#[test]
fn the_way_on_along_an_active_constraint_is_looked_at() {
    let a = 1e4;
    let p = problem(
        Sense::Minimise,
        vec![var("x", 0.0, -1.0, 1.0), var("y", 0.0, -1e7, 1e7)],
        vec![("a x + y/a", Limit::AtLeast(2.0))],
    );
    let f = move |v: &[f64]| {
        let (x, y) = (v[0], v[1]);
        Ok(Outputs {
            objective: (a * x).powi(2) + (y / a).powi(2),
            d_objective: vec![2.0 * a * a * x, 2.0 * y / (a * a)],
            constraints: vec![a * x + y / a],
            d_constraints: vec![vec![a, 1.0 / a]],
        })
    };
    let o = optimise(&p, f, &Settings::default()).unwrap();
    assert!((o.objective - 2.0).abs() < 1e-5, "{o:?}");
    assert!((o.values[1] / 1e4 - 1.0).abs() < 1e-5, "{o:?}");
    let m = o.constraints[0].d_objective_d_limit.unwrap();
    assert!((m - 2.0).abs() < 1e-4, "{o:?}");
}

/// Active constraints are put on their limits in their own terms, and a
/// small gradient is no sign of a vanishing one: `−x` with `1e6·x ≤ 1e-9`
/// came back 11 % inside the limit (x = 8.9e-16), and `−x` with `xy ≤
/// 1e-12`, y in [1e-6, 1], printed no multiplier where it is −1e6. And a
/// feasible `eˣ ≥ 1e-9` the search leaves unresolved is not called
/// infeasible within the bounds.
#[test]
fn active_limits_are_met_in_their_own_terms_and_small_gradients_keep_their_multiplier() {
    let p = problem(
        Sense::Minimise,
        vec![var("x", 0.5, -1.0, 1.0)],
        vec![("1e6 x", Limit::AtMost(1e-9))],
    );
    let f = |v: &[f64]| {
        Ok(Outputs {
            objective: -v[0],
            d_objective: vec![-1.0],
            constraints: vec![1e6 * v[0]],
            d_constraints: vec![vec![1e6]],
        })
    };
    let o = optimise(&p, f, &Settings::default()).unwrap();
    assert!((o.values[0] / 1e-15 - 1.0).abs() < 1e-6, "{o:?}");
    let p = problem(
        Sense::Minimise,
        vec![var("x", 0.5, 0.0, 1.0), var("y", 0.5, 1e-6, 1.0)],
        vec![("xy", Limit::AtMost(1e-12))],
    );
    let f = |v: &[f64]| {
        Ok(Outputs {
            objective: -v[0],
            d_objective: vec![-1.0, 0.0],
            constraints: vec![v[0] * v[1]],
            d_constraints: vec![vec![v[1], v[0]]],
        })
    };
    let o = optimise(&p, f, &Settings::default()).unwrap();
    assert!((o.values[0] / 1e-6 - 1.0).abs() < 1e-5, "{o:?}");
    let m = o.constraints[0].d_objective_d_limit.expect("a multiplier");
    assert!((m / -1e6 - 1.0).abs() < 1e-4, "{o:?}");
    let p = problem(
        Sense::Minimise,
        vec![var("x", 0.0, -100.0, 100.0)],
        vec![("exp x", Limit::AtLeast(1e-9))],
    );
    let f = |v: &[f64]| {
        Ok(Outputs {
            objective: v[0],
            d_objective: vec![1.0],
            constraints: vec![v[0].exp()],
            d_constraints: vec![vec![v[0].exp()]],
        })
    };
    match optimise(&p, f, &Settings::default()) {
        Ok(o) => assert!((o.values[0] - 1e-9f64.ln()).abs() < 1e-5, "{o:?}"),
        Err(e) => assert!(!e.to_string().contains("leaves the bounds"), "{e}"),
    }
}
