//! Labelled loops: `break 'outer` and `continue 'outer` from inner loops,
//! differentiated through the iterations the primal ran.

// Index loops are the form under test.
#![allow(clippy::needless_range_loop)]

use adrift::differentiable;

/// The first grid cell (row by row) whose value passes a threshold,
/// accumulated until then: `break 'rows` ends both loops.
#[differentiable(check(g = -1.0..1.0, t = 0.0..0.8))]
pub fn scan(g: [[f64; 3]; 3], t: f64) -> f64 {
    let mut acc = 0.0;
    'rows: for i in 0..3 {
        for j in 0..3 {
            let v = g[i][j] * g[i][j] + 0.1 * t;
            if v > t {
                acc += v.sqrt();
                break 'rows;
            }
            acc += 0.5 * v;
        }
        acc *= 0.9;
    }
    acc
}

/// `continue 'outer` skips the rest of a row, and of the outer body.
#[differentiable(check(g = -1.0..1.0, k = 0.5..2.0))]
pub fn rows_until_negative(g: [[f64; 3]; 4], k: f64) -> f64 {
    let mut acc = 0.0;
    'outer: for row in g {
        let mut s = 0.0;
        for x in row {
            if x < 0.0 {
                acc += k * s;
                continue 'outer;
            }
            s += (k * x).sin();
        }
        acc += s * s;
    }
    acc
}

/// A Newton solve per load case inside `loop` / `while` with labels, and
/// the label of the innermost loop named in its own `break`.
#[differentiable(check(loads = 0.1..2.0, c = 1.0..3.0))]
pub fn deflections(loads: [f64; 3], c: f64) -> f64 {
    let mut total = 0.0;
    let mut case = 0;
    'cases: while case < 3 {
        let f = loads[case];
        let mut x = f / c;
        let mut it = 0;
        'newton: loop {
            // c x + x³ = f
            let r = c * x + x * x * x - f;
            x -= r / (c + 3.0 * x * x);
            it += 1;
            if r.abs() < 1e-13 {
                break 'newton;
            }
            if it > 50 {
                break 'cases;
            }
        }
        total += x;
        case += 1;
    }
    total
}

#[test]
fn a_labelled_break_ends_both_loops() {
    let g = [[0.1, 0.2, 0.9], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]];
    // Row 0: 0.01 and 0.04 stay under the threshold 0.5, then 0.81 passes.
    let want = 0.5 * (0.01 + 0.05) + 0.5 * (0.04 + 0.05) + (0.81f64 + 0.05).sqrt();
    assert!((scan(g, 0.5) - want).abs() < 1e-15);
    let (y, (_, dt)) = scan_vjp(g, 0.5, 1.0);
    assert_eq!(y, scan(g, 0.5));
    let d = 0.5 * 0.1 + 0.5 * 0.1 + 0.1 * 0.5 / (0.86f64).sqrt();
    assert!((dt - d).abs() < 1e-14, "{dt} against {d}");
}
