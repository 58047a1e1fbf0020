//! Design optimisation of the single-track car: minimise or maximise one
//! [`Metric`] over chosen vehicle parameters with bounds, subject to
//! inequality constraints on other metrics — `adrift::optimise`'s
//! augmented Lagrangian around L-BFGS, fed by the metrics' exact gradients.
//!
//! For the one-parameter search for a target gain, see
//! [`crate::design::target_gain`].

use crate::error::Error;
use crate::metric::{Conditions, Metric, evaluate};
use crate::single_track::Vehicle;
use adrift::optimise::{Constraint, Limit, Optimum, Outputs, Problem, Sense, Settings, Variable};

/// A design variable: a vehicle parameter by its [`adrift::names`] name,
/// with bounds (`None`: half to twice its value at the start).
#[derive(Clone, Debug, PartialEq)]
pub struct Parameter {
    pub name: String,
    pub bounds: Option<(f64, f64)>,
}

/// The optimised design.
#[derive(Clone, Debug)]
pub struct Design {
    /// The car at the optimum.
    pub car: Vehicle,
    pub objective: Metric,
    pub sense: Sense,
    /// The constrained metrics, in order.
    pub constrained: Vec<Metric>,
    /// The bounds used, per parameter.
    pub bounds: Vec<(f64, f64)>,
    /// The variables' start values.
    pub start: Vec<f64>,
    /// The constraints' values at the start.
    pub start_constraints: Vec<f64>,
    /// The optimum, its active constraints and how it was reached.
    pub optimum: Optimum,
}

/// Optimises `objective` over `params` of `car` subject to `constraints`
/// on other metrics, all measured at `conditions`.
///
/// ```
/// use adrift::optimise::{Limit, Sense, Settings};
/// use adrift_vehicle::metric::{Conditions, Metric};
/// use adrift_vehicle::optimise::{optimise, Parameter};
/// use adrift_vehicle::single_track::Vehicle;
/// // The highest linear yaw-rate gain over the rear axle's stiffness that
/// // still understeers by K_us ≥ 0.002 rad/(m/s²):
/// let d = optimise(
///     &Vehicle::sedan(),
///     &[Parameter { name: "rear_scale".into(), bounds: Some((0.5, 2.0)) }],
///     Metric::LinearGain,
///     Sense::Maximise,
///     &[(Metric::KUs, Limit::AtLeast(0.002))],
///     &Conditions::default(),
///     &Settings::default(),
/// ).unwrap();
/// let k = &d.optimum.constraints[0];
/// assert!(k.active && (k.value - 0.002).abs() < 1e-8);
/// assert!(d.car.rear_scale < 1.0); // a softer rear: less understeer, more gain
/// ```
pub fn optimise(
    car: &Vehicle,
    params: &[Parameter],
    objective: Metric,
    sense: Sense,
    constraints: &[(Metric, Limit)],
    conditions: &Conditions,
    settings: &Settings,
) -> Result<Design, Error> {
    car.validate()?;
    conditions.settings.validate()?;
    let names = adrift::names::<Vehicle>("");
    let mut variables = Vec::new();
    for p in params {
        let name = p.name.trim();
        let start = adrift::get(car, name).ok_or_else(|| {
            Error::Argument(format!(
                "no parameter `{}`; the names are {}",
                crate::error::clip_to(name, 60),
                names.join(", ")
            ))
        })?;
        let bounds = match p.bounds {
            Some(b) => b,
            None if start > 0.0 => (0.5 * start, 2.0 * start),
            None => {
                return Err(Error::Argument(format!(
                    "`{name}` starts at {}: give it bounds (the default, half to twice the \
                     start, needs a positive start)",
                    crate::error::num(start)
                )));
            }
        };
        // Both ends must be cars: a bound outside a parameter's physical
        // range (a default one too: twice E = 0.97 passes E ≤ 1) is refused
        // here, with the range, rather than met mid-search.
        for end in [bounds.0, bounds.1] {
            let mut c = *car;
            if adrift::set(&mut c, name, end).is_ok()
                && let Err(e) = c.validate()
            {
                return Err(Error::Argument(format!(
                    "the {} bounds [{}, {}] of `{name}` leave the physical range: {e}{}",
                    if p.bounds.is_some() {
                        "given"
                    } else {
                        "default"
                    },
                    crate::error::num(bounds.0),
                    crate::error::num(bounds.1),
                    if p.bounds.is_some() {
                        ""
                    } else {
                        " (give bounds inside it)"
                    }
                )));
            }
        }
        variables.push(Variable {
            name: name.to_string(),
            start,
            bounds,
        });
    }
    let mut metrics = vec![objective];
    metrics.extend(constraints.iter().map(|c| c.0));
    let problem = Problem {
        objective: objective.name().to_string(),
        sense,
        variables: variables.clone(),
        constraints: (constraints.iter())
            .map(|(m, limit)| Constraint {
                name: m.name().to_string(),
                limit: *limit,
            })
            .collect(),
    };
    let at = |theta: &[f64]| -> Result<Vehicle, Error> {
        let mut c = *car;
        for (v, &t) in variables.iter().zip(theta) {
            adrift::set(&mut c, &v.name, t).map_err(|e| Error::Argument(e.to_string()))?;
        }
        Ok(c)
    };
    let entries = |d: &Vehicle| -> Vec<f64> {
        (variables.iter())
            .map(|v| adrift::get(d, &v.name).unwrap_or(f64::NAN))
            .collect()
    };
    let mut start_constraints = Vec::new();
    let run = |theta: &[f64]| -> Result<Outputs, adrift::Error> {
        let wrap = |e: Error| adrift::Error::InvalidArgument(e.to_string());
        let c = at(theta).map_err(wrap)?;
        let m = evaluate(&c, &metrics, conditions).map_err(wrap)?;
        Ok(Outputs {
            objective: m[0].0,
            d_objective: entries(&m[0].1),
            constraints: m[1..].iter().map(|v| v.0).collect(),
            d_constraints: m[1..].iter().map(|v| entries(&v.1)).collect(),
        })
    };
    let mut first = true;
    let optimum = adrift::optimise::optimise(
        &problem,
        |theta: &[f64]| {
            let o = run(theta)?;
            if first {
                start_constraints.clone_from(&o.constraints);
                first = false;
            }
            Ok(o)
        },
        settings,
    )
    .map_err(|e| Error::Argument(e.to_string()))?;
    Ok(Design {
        car: at(&optimum.values)?,
        objective,
        sense,
        constrained: constraints.iter().map(|c| c.0).collect(),
        bounds: variables.iter().map(|v| v.bounds).collect(),
        start: variables.iter().map(|v| v.start).collect(),
        start_constraints,
        optimum,
    })
}
