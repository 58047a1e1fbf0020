//! The deterministic generator of `tests/tests/generated_corpus.rs`: random
//! differentiable functions mixing intrinsics, branches, loops, mutation,
//! early returns and calls, and the natural forms (iterator chains, early
//! exits, closures, methods, passive fields, lookups, pattern bindings,
//! `loop` values, array `map`), each checked by `corpus!` (finite
//! differences, the dot-product identity, bit-equal primals).
//!
//! The corpus is checked in; `cargo run -p adrift-tests --bin gen-corpus`
//! rewrites it, and the test `generated_corpus_is_current` fails if the
//! checked-in file differs from what this generator writes.

use std::fmt::Write;

/// The seed of the checked-in corpus.
pub const SEED: u64 = 0x00AD_7F17;
/// The number of functions in the checked-in corpus.
pub const COUNT: usize = 500;

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    fn pick<'a>(&mut self, v: &[&'a str]) -> &'a str {
        v[self.below(v.len())]
    }
    fn chance(&mut self, percent: usize) -> bool {
        self.below(100) < percent
    }
}

const CONSTS: &[&str] = &[
    "0.5_f64",
    "1.5_f64",
    "2.0_f64",
    "-0.75_f64",
    "0.3_f64",
    "std::f64::consts::FRAC_PI_4",
];

struct Gen {
    rng: Rng,
    /// The mutable f64 locals in scope.
    vars: Vec<String>,
    next: usize,
}

impl Gen {
    fn atom(&mut self) -> String {
        let r = self.rng.below(10);
        if r < 6 && !self.vars.is_empty() {
            self.vars[self.rng.below(self.vars.len())].clone()
        } else if r < 8 {
            format!("x[{}]", self.rng.below(3))
        } else if r < 9 {
            "y".to_string()
        } else {
            self.rng.pick(CONSTS).to_string()
        }
    }

    /// A smooth, bounded-growth function of `e`, defined on all of ℝ.
    fn unary(&mut self, e: &str) -> String {
        let c = self.rng.pick(CONSTS);
        match self.rng.below(16) {
            0 => format!("({e}).sin()"),
            1 => format!("({e}).cos()"),
            2 => format!("({e}).atan()"),
            3 => format!("({e}).tanh()"),
            4 => format!("({e}).mul_add({c}, 0.25)"),
            5 => format!("(({e}) * ({e}) + 1.0).sqrt()"),
            6 => format!("(({e}) * ({e}) + 1.0).ln()"),
            7 => format!("({e}).tanh().exp()"),
            8 => format!("({e}).hypot(1.0)"),
            9 => format!("({e}).atan2(2.0)"),
            10 => format!("(({e}) * ({e}) + 1.0).powf(0.75)"),
            11 => format!("({e}).tanh().powi(2)"),
            12 => format!("1.0 / (1.0 + ({e}) * ({e}))"),
            13 => format!("f64::sin_cos({e}).1"),
            14 => format!("({e}).abs()"),
            _ => format!("({e}).max({c})"),
        }
    }

    fn expr(&mut self, depth: usize) -> String {
        if depth == 0 {
            return self.atom();
        }
        match self.rng.below(6) {
            0 | 1 => {
                let e = self.expr(depth - 1);
                self.unary(&e)
            }
            2 => format!("{} + {}", self.expr(depth - 1), self.expr(depth - 1)),
            3 => format!("{} - {}", self.expr(depth - 1), self.expr(depth - 1)),
            4 => format!("({}) * ({})", self.expr(depth - 1), self.expr(depth - 1)),
            _ => {
                let d = self.expr(depth - 1);
                format!("({}) / (1.0 + ({d}) * ({d}))", self.expr(depth - 1))
            }
        }
    }

    /// A bounded expression: mutation in loops cannot blow up.
    fn bounded(&mut self) -> String {
        let e = self.expr(2);
        match self.rng.below(3) {
            0 => format!("({e}).tanh()"),
            1 => format!("({e}).sin()"),
            _ => format!("({e}).atan()"),
        }
    }

    fn fresh(&mut self) -> String {
        self.next += 1;
        format!("v{}", self.next)
    }

    fn target(&mut self) -> String {
        self.vars[self.rng.below(self.vars.len())].clone()
    }

    fn assignment(&mut self, ind: &str, out: &mut String) {
        let t = self.target();
        let e = self.bounded();
        match self.rng.below(4) {
            0 => writeln!(out, "{ind}{t} = {e};"),
            1 => writeln!(out, "{ind}{t} += {e};"),
            2 => writeln!(out, "{ind}{t} -= 0.5 * {e};"),
            _ => writeln!(out, "{ind}{t} *= 0.5 + 0.25 * {e};"),
        }
        .expect("write to a String");
    }

    fn stmt(&mut self, out: &mut String, allow_return: bool) {
        let ind = "        ";
        let w = |out: &mut String, s: String| out.push_str(&s);
        match self.rng.below(29) {
            0 | 1 => {
                let v = self.fresh();
                let e = self.expr(2);
                w(out, format!("{ind}let mut {v} = {e};\n"));
                self.vars.push(v);
            }
            2 => self.assignment(ind, out),
            3 => {
                let (a, b) = (self.expr(1), self.expr(1));
                w(out, format!("{ind}if {a} > {b} {{\n"));
                self.assignment("            ", out);
                if self.rng.chance(60) {
                    w(out, format!("{ind}}} else {{\n"));
                    self.assignment("            ", out);
                }
                w(out, format!("{ind}}}\n"));
            }
            4 => {
                let v = self.fresh();
                let (a, b) = (self.expr(1), self.expr(1));
                let (p, q) = (self.expr(2), self.expr(2));
                w(
                    out,
                    format!("{ind}let mut {v} = if {a} < {b} {{ {p} }} else {{ {q} }};\n"),
                );
                self.vars.push(v);
            }
            5 => {
                let t = self.target();
                let e = self.unary(&format!("x[i] * {t}"));
                w(
                    out,
                    format!("{ind}for i in 0..3 {{\n{ind}    {t} = 0.5 * {t} + {e};\n{ind}}}\n"),
                );
            }
            6 => {
                let t = self.target();
                let e = self.unary("xi");
                w(
                    out,
                    format!(
                        "{ind}for xi in x {{\n{ind}    {t} = {t} * 0.75 + {e} * 0.5;\n{ind}}}\n"
                    ),
                );
            }
            7 => {
                let t = self.target();
                let e = self.bounded();
                w(
                    out,
                    format!(
                        "{ind}let mut k = 0;\n{ind}while k < 3 {{\n{ind}    {t} = 0.5 * {t} + 0.25 * {e};\n{ind}    k += 1;\n{ind}}}\n"
                    ),
                );
            }
            8 => {
                let t = self.target();
                let (a, b, c) = (self.bounded(), self.bounded(), self.bounded());
                w(
                    out,
                    format!(
                        "{ind}for i in 0..3 {{\n{ind}    match i {{\n{ind}        0 => {t} += {a},\n{ind}        1 => {t} -= 0.5 * {b},\n{ind}        _ => {t} *= 0.5 + 0.25 * {c},\n{ind}    }}\n{ind}}}\n"
                    ),
                );
            }
            9 => {
                let v = self.fresh();
                let (e, i) = (self.bounded(), self.rng.below(3));
                w(
                    out,
                    format!(
                        "{ind}let mut {v} = x;\n{ind}{v}[{i}] = {e};\n{ind}{v}[{}] += {v}[{i}] * 0.5;\n",
                        (i + 1) % 3
                    ),
                );
                let s = self.fresh();
                w(
                    out,
                    format!("{ind}let mut {s} = {v}[0] + {v}[1] * {v}[2];\n"),
                );
                self.vars.push(s);
            }
            10 => {
                let t = self.target();
                let u = self.atom();
                match self.rng.below(3) {
                    0 => w(out, format!("{ind}{t} = mix({t}, {u});\n")),
                    1 => {
                        let (p, q) = (self.fresh(), self.fresh());
                        w(
                            out,
                            format!(
                                "{ind}let [{p}, {q}] = rotate([{t}, {u}], 0.3);\n{ind}{t} = {p} - {q};\n"
                            ),
                        );
                    }
                    _ => w(
                        out,
                        format!(
                            "{ind}{t} += pacejka(({u}).tanh() * 0.2, 3000.0, &TYRE) / 3000.0;\n"
                        ),
                    ),
                }
            }
            // The natural forms: iterator chains, early exits, closures,
            // methods on structs with passive fields, lookup tables, pattern
            // bindings and computing guards, `loop` with a value, array map.
            12 => {
                let t = self.target();
                let e = self.unary("v * 0.5");
                w(
                    out,
                    format!("{ind}{t} += x.iter().map(|v| {e}).sum::<f64>() * 0.25;\n"),
                );
            }
            13 => {
                let t = self.target();
                let c = self.rng.pick(CONSTS);
                let e = self.unary(&format!("xi * {t}"));
                w(
                    out,
                    format!(
                        "{ind}for (i, &xi) in x.iter().enumerate() {{\n{ind}    if xi > {c} {{\n{ind}        continue;\n{ind}    }}\n{ind}    {t} = 0.5 * {t} + 0.25 * {e} + 0.1 * i as f64;\n{ind}    if {t} > 1.2 {{\n{ind}        break;\n{ind}    }}\n{ind}}}\n"
                    ),
                );
            }
            14 => {
                let t = self.target();
                let f = self.fresh();
                let (a, b) = (self.atom(), self.atom());
                let e = self.unary(&format!("a * {a}"));
                w(
                    out,
                    format!(
                        "{ind}let f{f} = |a: f64| {e};\n{ind}{t} = 0.5 * {t} + 0.5 * f{f}({b});\n"
                    ),
                );
            }
            15 => {
                let t = self.target();
                let wv = self.fresh();
                let (c, a) = (self.bounded(), self.atom());
                let flag = if self.rng.chance(50) { "true" } else { "false" };
                w(
                    out,
                    format!(
                        "{ind}let w{wv} = Wheel {{ c: 1.5 + {c}, steered: {flag} }};\n{ind}{t} += 0.3 * w{wv}.force({a}) + 0.1 * Wheel::grip(&w{wv}, {t});\n"
                    ),
                );
            }
            16 => {
                let t = self.target();
                let k = self.fresh();
                w(
                    out,
                    format!(
                        "{ind}let z{k} = ({t}).tanh() * 1.4 + 1.45;\n{ind}let k{k} = z{k}.floor() as usize;\n{ind}{t} += TABLE[k{k}] + (z{k} - k{k} as f64) * (TABLE[k{k} + 1] - TABLE[k{k}]);\n"
                    ),
                );
            }
            17 => {
                let t = self.target();
                let k = self.fresh();
                let (b, a) = (self.bounded(), self.atom());
                w(
                    out,
                    format!(
                        "{ind}let k{k} = (({t}).tanh() * 1.4 + 1.5).floor() as usize;\n{ind}match k{k} {{\n{ind}    0 => {t} += {b},\n{ind}    m if x[m] > {a} => {t} = 0.5 * {t} + 0.25 * x[m],\n{ind}    m => {t} -= 0.25 * x[m] * ({t}).tanh(),\n{ind}}}\n"
                    ),
                );
            }
            18 => {
                let t = self.target();
                let r = self.fresh();
                let e = self.bounded();
                w(
                    out,
                    format!(
                        "{ind}let mut it = 0;\n{ind}let r{r} = loop {{\n{ind}    it += 1;\n{ind}    let next = 0.5 * {t} + 0.25 * {e};\n{ind}    if it >= 3 {{\n{ind}        break next;\n{ind}    }}\n{ind}    {t} = next;\n{ind}}};\n{ind}{t} += 0.5 * r{r};\n"
                    ),
                );
            }
            19 => {
                let t = self.target();
                let m = self.fresh();
                let a = self.atom();
                let e = self.unary(&format!("v + {a}"));
                let (i, j) = (self.rng.below(3), self.rng.below(3));
                w(
                    out,
                    format!(
                        "{ind}let m{m} = x.map(|v| {e});\n{ind}{t} += 0.25 * m{m}[{i}] * m{m}[{j}];\n"
                    ),
                );
            }
            20 => {
                let t = self.target();
                let e = self.bounded();
                w(
                    out,
                    format!(
                        "{ind}let mut k = 0;\n{ind}while k < 5 {{\n{ind}    {t} = 0.75 * {t} + 0.25 * {e};\n{ind}    k += 1;\n{ind}    if {t} < -0.9 {{\n{ind}        break;\n{ind}    }}\n{ind}}}\n"
                    ),
                );
            }
            // A deferred `let`, assigned in both arms.
            21 => {
                let t = self.target();
                let d = self.fresh();
                let (a, b) = (self.expr(1), self.expr(1));
                let (p, q) = (self.bounded(), self.bounded());
                w(
                    out,
                    format!(
                        "{ind}let d{d};\n{ind}if {a} > {b} {{\n{ind}    d{d} = {p};\n{ind}}} else {{\n{ind}    d{d} = {q};\n{ind}}}\n{ind}{t} += 0.5 * d{d};\n"
                    ),
                );
            }
            // `for_each`, as the loop it means.
            22 => {
                let t = self.target();
                let e = self.unary("xi");
                w(
                    out,
                    format!("{ind}x.iter().for_each(|&xi| {t} = 0.75 * {t} + 0.25 * {e});\n"),
                );
            }
            // Windows zipped with the array, and a chunk.
            23 => {
                let t = self.target();
                let e = self.unary("v");
                w(
                    out,
                    format!(
                        "{ind}{t} += 0.25 * x.windows(2).zip(x.iter()).map(|(w, &v)| (w[1] - w[0]) * {e}).sum::<f64>() + 0.1 * x.chunks(3).map(|c| c[0] * c[2]).sum::<f64>();\n"
                    ),
                );
            }
            // An `Option` helper's value, in three forms.
            24 => {
                let t = self.target();
                let (a, b) = (self.atom(), self.atom());
                let g = self.fresh();
                w(
                    out,
                    match self.rng.below(3) {
                        0 => format!("{ind}{t} += 0.5 * guarded({a}, {b}).unwrap_or(0.25);\n"),
                        1 => format!(
                            "{ind}if let Some(g{g}) = guarded({a}, {b}) {{\n{ind}    {t} = 0.5 * {t} + 0.25 * g{g};\n{ind}}}\n"
                        ),
                        _ => format!(
                            "{ind}{t} -= 0.25 * guarded({b}, {a}).map_or(0.1, |g| g * g);\n"
                        ),
                    },
                );
            }
            // nalgebra values: constructors, products, `cross`, `dot`,
            // `transpose`, `determinant`, a rotation, elements.
            25 => {
                let t = self.target();
                let (a, b) = (self.atom(), self.atom());
                let g = self.fresh();
                w(
                    out,
                    match self.rng.below(3) {
                        0 => format!(
                            "{ind}let v{g} = Vector3::new(x[0], {a}, x[2]);\n{ind}{t} += 0.25 * v{g}.cross(&Vector3::new({b}, 0.3, x[1])).dot(&v{g});\n"
                        ),
                        1 => format!(
                            "{ind}let m{g} = Matrix2::new({a}, 0.5, x[1], 1.0);\n{ind}{t} -= 0.1 * (m{g} * m{g}.transpose()).determinant() + (m{g} * Vector2::new({b}, x[0])).y;\n"
                        ),
                        _ => format!(
                            "{ind}let r{g} = Rotation2::new({a});\n{ind}{t} += 0.5 * (r{g} * Vector2::new(x[0], {b}))[1];\n"
                        ),
                    },
                );
            }
            // A peak by `max_by`, and a labelled `break` out of two loops.
            26 => {
                let t = self.target();
                let (a, e) = (self.atom(), self.bounded());
                w(
                    out,
                    if self.rng.chance(50) {
                        format!(
                            "{ind}{t} += 0.5 * x.iter().map(|v| v * {a}).max_by(|p, q| p.total_cmp(q)).unwrap();\n"
                        )
                    } else {
                        format!(
                            "{ind}'outer: for i in 0..3 {{\n{ind}    for j in 0..2 {{\n{ind}        if x[i] * x[j] > 0.8 {{\n{ind}            break 'outer;\n{ind}        }}\n{ind}        {t} = 0.5 * {t} + 0.25 * {e};\n{ind}    }}\n{ind}}}\n"
                        )
                    },
                );
            }
            // A slice helper called with the argument, or with an array
            // literal of two elements; a `for` loop over windows.
            27 => {
                let t = self.target();
                let (a, b) = (self.atom(), self.atom());
                w(
                    out,
                    match self.rng.below(3) {
                        0 => format!("{ind}{t} += 0.25 * sweep(&x, {a});\n"),
                        1 => format!("{ind}{t} -= 0.1 * sweep(&[{a}, x[1]], {b}).tanh();\n"),
                        _ => format!(
                            "{ind}for w in x.windows(2) {{\n{ind}    {t} += 0.25 * (w[1] - w[0]) * {a};\n{ind}}}\n"
                        ),
                    },
                );
            }
            // A `Vec` local: collected, pushed under a condition, or a
            // helper's `Vec` result; read by index and iteration.
            28 => {
                let t = self.target();
                let a = self.atom();
                let g = self.fresh();
                w(
                    out,
                    match self.rng.below(3) {
                        0 => format!(
                            "{ind}let v{g}: Vec<f64> = x.iter().map(|v| v * {a}).collect();\n{ind}{t} += 0.25 * v{g}[1] + 0.1 * v{g}.iter().sum::<f64>();\n"
                        ),
                        1 => format!(
                            "{ind}let mut v{g} = Vec::new();\n{ind}for i in 0..3 {{\n{ind}    if x[i] > -0.5 {{\n{ind}        v{g}.push(x[i] * {a});\n{ind}    }}\n{ind}}}\n{ind}for e in &v{g} {{\n{ind}    {t} += 0.2 * e;\n{ind}}}\n"
                        ),
                        _ => format!(
                            "{ind}let v{g}: Vec<f64> = ramp(&x, {a});\n{ind}{t} -= 0.1 * v{g}[4] * v{g}[0];\n"
                        ),
                    },
                );
            }
            _ if allow_return && self.rng.chance(30) => {
                // `return` from inside a loop.
                let t = self.target();
                let e = self.expr(2);
                w(
                    out,
                    format!(
                        "{ind}for i in 0..3 {{\n{ind}    if x[i] * {t} > 1.1 {{\n{ind}        return {e};\n{ind}    }}\n{ind}}}\n"
                    ),
                );
            }
            _ => {
                if allow_return && self.rng.chance(50) {
                    let (a, e) = (self.expr(1), self.expr(2));
                    w(
                        out,
                        format!("{ind}if {a} > 1.2 {{\n{ind}    return {e};\n{ind}}}\n"),
                    );
                } else {
                    self.assignment(ind, out);
                }
            }
        }
    }

    /// Writes function `n` into `scalar` or `vector` (by its result).
    fn function(&mut self, n: usize, scalar: &mut String, vector_out: &mut String) {
        self.vars.clear();
        self.next = 0;
        let vector = self.rng.chance(25);
        let out = if vector { vector_out } else { scalar };
        writeln!(out, "    gen_{n:03} gen_{n:03}_jvp gen_{n:03}_vjp {{")
            .expect("write to a String");
        let v = self.fresh();
        let e = self.expr(2);
        writeln!(out, "        let mut {v} = {e};").expect("write to a String");
        self.vars.push(v);
        let stmts = 3 + self.rng.below(5);
        let mut returned = false;
        for _ in 0..stmts {
            let allow = !vector && !returned;
            let before = out.len();
            self.stmt(out, allow);
            returned |= out[before..].contains("return");
        }
        let (a, b) = (self.target(), self.target());
        let tail = if vector {
            format!("[{a} * {b}, {} + {a}]", self.expr(1))
        } else {
            format!("{a} * {b} + {}", self.expr(1))
        };
        writeln!(out, "        {tail}\n    }}").expect("write to a String");
    }
}

/// The corpus file for `seed` with `count` functions.
pub fn generate(seed: u64, count: usize) -> String {
    let mut g = Gen {
        rng: Rng(seed),
        vars: Vec::new(),
        next: 0,
    };
    let (mut scalar, mut vector) = (String::new(), String::new());
    for n in 0..count {
        g.function(n, &mut scalar, &mut vector);
    }
    let mut out = String::new();
    out.push_str(HEADER);
    out.push_str("adrift_tests::generated_corpus! {\n    mod scalar(x, y) -> f64;\n");
    out.push_str(&scalar);
    out.push_str("}\n\nadrift_tests::generated_corpus! {\n    mod vector(x, y) -> [f64; 2];\n");
    out.push_str(&vector);
    out.push_str("}\n");
    out
}

/// The generated file's opening: its docs, imports and the helpers the
/// random functions call. A file of its own so it reads (and is edited) as
/// Rust; it compiles as the head of `tests/tests/generated_corpus.rs`.
const HEADER: &str = include_str!("corpus_prelude.rs");
