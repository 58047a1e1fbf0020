//! Early exits from loops: `break` and `continue` (also on conditions that
//! read active values), `loop` with `break`, `break value`, and `return`
//! inside a loop. The derivative is that of the iterations the primal ran.
//! Each under finite differences, the dot-product identity and bit-equal
//! primals.

use adrift_tests::corpus;

corpus! {
    // The motivating case: Newton for the slip ratio κ at which a tyre
    // force D·sin(C·atan(B·κ)) reaches a demand, stopping when converged.
    newton_break(b: f64 = 8.0..12.0, c: f64 = 1.4..1.8, demand: f64 = 0.1..0.8) -> f64 {
        let mut k = 0.0;
        for _ in 0..50 {
            let r = (c * (b * k).atan()).sin() - demand;
            if r.abs() < 1e-13 {
                break;
            }
            let dr = (c * (b * k).atan()).cos() * c * b / (1.0 + (b * k) * (b * k));
            k -= r / dr;
        }
        k
    }
    // The same with a run-time iteration cap.
    newton_runtime_cap(b: f64 = 8.0..12.0, demand: f64 = 0.1..0.8) -> f64 {
        let n = if demand > 0.5 { 40 } else { 30 };
        let mut k = 0.0;
        for _ in 0..n {
            let r = (b * k).atan() - demand;
            if r.abs() < 1e-13 {
                break;
            }
            k -= r * (1.0 + (b * k) * (b * k)) / b;
        }
        k
    }
    // `continue` skips the rest of an iteration; a later `break` on an
    // accumulated (active) value.
    continue_and_break(x: [f64; 6] = [-1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0]) -> f64 {
        let mut s = 0.0;
        for (i, v) in x.iter().enumerate() {
            if *v < 0.0 {
                continue;
            }
            s += v * v.sin() + i as f64 * 0.1;
            if s > 1.5 {
                break;
            }
            s *= 1.1;
        }
        s
    }
    // `loop` with a `break` value.
    loop_value(x: f64 = 0.5..4.0) -> f64 {
        let mut y = x;
        let mut n = 0;
        let root = loop {
            n += 1;
            let next = 0.5 * (y + x / y);
            if (next - y).abs() < 1e-12 || n > 60 {
                break next;
            }
            y = next;
        };
        root * x
    }
    // `while` with `break` and `continue`.
    while_exits(x: f64 = 0.1..2.0, g: f64 = 0.5..0.9) -> f64 {
        let mut v = x;
        let mut t = 0.0;
        let mut i = 0;
        while i < 40 {
            i += 1;
            t += 0.1;
            if i % 3 == 0 {
                continue;
            }
            v *= g;
            if v < 1e-3 {
                break;
            }
        }
        v + t * x
    }
    // `return` from inside a loop, also from a nested one.
    return_in_loop(x: [f64; 4] = [0.1..1.0, 0.1..1.0, 0.1..1.0, 0.1..1.0], lim: f64 = 0.5..2.5) -> f64 {
        let mut s = 0.0;
        for i in 0..4 {
            for j in 0..4 {
                s += x[i] * x[j];
                if s > lim {
                    return s * lim;
                }
            }
        }
        s
    }
    // A `break` in an inner loop leaves only that loop.
    nested_break(x: [f64; 3] = [0.1..1.0, 0.1..1.0, 0.1..1.0]) -> f64 {
        let mut s = 0.0;
        for a in &x {
            let mut p = 1.0;
            for _ in 0..10 {
                p *= a;
                if p < 0.2 {
                    break;
                }
            }
            s += p;
        }
        s
    }
}

corpus! {
    // `return` inside a `loop` that is the function's tail: its value is the
    // result only if the loop did not return (a Newton solve that returns
    // when converged).
    return_from_tail_loop(d: f64 = -1.0..1.0) -> f64 {
        let mut s: f64 = 0.0;
        let mut n = 0;
        loop {
            let r = s.atan() - d;
            if r.abs() < 1e-13 || n >= 40 {
                return s * d.cos();
            }
            s -= r * (1.0 + s * s);
            n += 1;
        }
    }
    // `return` inside a `loop` whose value is bound, with `break value` too.
    return_from_bound_loop(d: f64 = -1.0..1.0, k: f64 = 0.5..1.5) -> f64 {
        let mut s = 0.0;
        let mut n = 0;
        let v = loop {
            n += 1;
            s = 0.5 * s + k * d.sin();
            if s > 0.6 {
                return s * 3.0;
            }
            if n > 8 {
                break s;
            }
        };
        v * 2.0 + 1.0
    }
}
