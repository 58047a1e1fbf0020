//! Lookup tables as engineers write them: the index is a float cast to an
//! integer (a decision, evaluated on the primal), the interpolation weight
//! carries the derivative. Checked like every form: finite differences
//! (kept inside one table cell), the dot-product identity, bit-equal
//! primals.

use adrift_tests::corpus;

/// An engine torque map over rpm, N m, every 1000 rpm from 0.
const TORQUE: [f64; 8] = [0.0, 120.0, 210.0, 260.0, 280.0, 275.0, 250.0, 200.0];
const STEP: f64 = 1000.0;

/// Linear interpolation in `TORQUE`, clamped to the table.
#[adrift::differentiable]
pub fn torque(rpm: f64) -> f64 {
    let x = (rpm / STEP).clamp(0.0, 6.999);
    let i = x.floor() as usize;
    let w = x - i as f64;
    TORQUE[i] * (1.0 - w) + TORQUE[i + 1] * w
}

corpus! {
    // Inside a cell (2400–2900 rpm), so the stencil never crosses a knot.
    table_cell(rpm: f64 = 2100.0..2900.0) -> f64 { torque(rpm) }
    // The table scaled by a differentiable gain, index from another input.
    scaled_table(rpm: f64 = 4100.0..4900.0, gain: f64 = 0.5..1.5) -> f64 {
        let k = (rpm / STEP) as usize;
        let w = rpm / STEP - k as f64;
        gain * (TORQUE[k] + w * (TORQUE[k + 1] - TORQUE[k]))
    }
    // An index cast inside a loop over a differentiable array.
    looped_table(x: [f64; 3] = [0.1..0.9, 1.1..1.9, 2.1..2.9]) -> f64 {
        let mut s = 0.0;
        for v in x {
            let i = v as usize;
            let w = v.fract();
            s += TORQUE[i] * (1.0 - w) + TORQUE[i + 1] * w;
        }
        s
    }
    // A signed index and a rounding cast.
    signed_index(x: f64 = -2.4..-1.6) -> f64 {
        let k = x.round() as i32;
        x * f64::from(k) + (k + 3) as f64 * x * x
    }
}

#[test]
fn interpolation_weight_carries_the_derivative() {
    // 2500 rpm: halfway between 210 and 260 N m, slope 50 N m / 1000 rpm.
    let (t, dt) = torque_jvp(2500.0, 1.0);
    assert_eq!(t, 235.0);
    assert!((dt - 0.05).abs() < 1e-15);
    let (_, (bar,)) = torque_vjp(2500.0, 1.0);
    assert!((bar - dt).abs() < 1e-15);
    // Beyond the table the clamp holds the end value: no slope.
    assert_eq!(torque_jvp(9000.0, 1.0).1, 0.0);
}

/// Assertions in a body: the plain function checks them, the companions
/// compute the same values without them.
#[adrift::differentiable]
pub fn checked_slip(kappa: f64, grip: f64) -> f64 {
    assert!(grip > 0.0, "grip must be positive");
    debug_assert!(kappa.abs() <= 1.0);
    let s = kappa / grip;
    debug_assert_ne!(s, f64::INFINITY);
    s * s.atan()
}

corpus! {
    asserted(kappa: f64 = -0.9..0.9, grip: f64 = 0.5..1.5) -> f64 { checked_slip(kappa, grip) }
}

#[test]
#[should_panic(expected = "grip must be positive")]
fn the_plain_function_keeps_its_assertions() {
    checked_slip(0.1, -1.0);
}
