//! The derivative rules: one table serves both modes.
//!
//! Each entry states the *local partials* of one operator or `f64`
//! intrinsic, ∂yₒ/∂xᵢ for every output o and differentiable input i, as
//! expressions in the primal inputs `x[i]`, the integer arguments `n[j]` and
//! the primal output `y`. Nothing else is rule-specific:
//!
//! - the JVP emits `dot_y = Σᵢ ∂y/∂xᵢ · dot_xᵢ` (jvp.rs),
//! - the VJP emits `bar_xᵢ += ∂y/∂xᵢ · bar_y` for every i (vjp.rs),
//!
//! so the two modes cannot disagree, and a new intrinsic is one entry here.
//!
//! Non-smooth points take a documented one-sided choice:
//! - `abs`: d|x|/dx = +1 at x = ±0 (the right derivative);
//! - `signum`: 0 everywhere (the right derivative at 0, as `signum(0.0) = 1`);
//! - `min`, `max`: the derivative flows to the argument equal to the result;
//!   on a tie it flows to the receiver (`a` in `a.min(b)`);
//! - `hypot`: 0 at the origin (a subgradient);
//! - `floor`, `ceil`, `round`, `round_ties_even`, `trunc`: 0 (the right
//!   derivative at a jump, and the derivative everywhere else); `fract`,
//!   `%` and `rem_euclid`: slope 1 in the dividend, the right derivative at
//!   a jump; `clamp`: the derivative flows to the argument the result
//!   equals, the clamped value first on a tie; `copysign`: ±1 by the signs
//!   the primal compares, 0 in the sign source;
//! - `sqrt`, `cbrt` at 0, `ln` at 0, `powf` w.r.t. the exponent at a base
//!   < 0: the derivative is infinite or undefined and comes out as ±inf or
//!   NaN, as the mathematics says; nothing is clamped silently;
//! - `powf` at a zero base: the limits from a > 0 (the table at its rule),
//!   with 0 for the exponent's `0·ln 0` where y = 0, and a zero tangent
//!   contributes exactly 0 even where a partial is infinite (`Strong`).

use proc_macro2::TokenStream;
use quote::quote;

/// One local partial derivative ∂y/∂x, in a form the emitters can combine
/// readably (`dot_x / (1.0 + x * x)` rather than `(1.0 / (1.0 + x * x)) * dot_x`).
#[derive(Clone)]
pub enum Partial {
    /// The input does not affect the output locally.
    Zero,
    One,
    MinusOne,
    /// ∂ = the expression.
    Times(TokenStream),
    /// ∂ = 1 / the expression.
    Over(TokenStream),
    /// ∂ = numerator / denominator. Terms of one row over the same
    /// denominator share a single division: the JVP writes
    /// `(n₁·dot₁ + n₂·dot₂) / d`, the VJP `n·(bar / d)` for each input (the
    /// same `bar / d` each time, which the compiler computes once). For
    /// `a / b` that is one division where `1/b` and `−y/b` took two.
    Ratio(TokenStream, TokenStream),
    /// A `Ratio` whose numerator is exactly 0 where the output is flat
    /// along this input (`a / b` at `a = 0` is 0 for every `b`): there an
    /// infinite tangent or cotangent contributes 0, not `0·∞ = NaN`. A
    /// lifted wheel's `(fz.max(0.0) / fz0).powf(p)` with p < 1 sends an
    /// infinite cotangent into the ratio; the load `fz0`'s gradient is 0.
    /// Elsewhere it is `Ratio` (the guard takes the other branch only
    /// where the product would be NaN, so `order = 2` keeps its terms).
    FlatRatio(TokenStream, TokenStream),
    /// ∂ = 1 where the condition holds, else 0 (no multiplication by 0,
    /// so an infinite tangent on the other side does not make a NaN).
    When(TokenStream),
    /// ∂ = 0 where the condition holds, else 1.
    Unless(TokenStream),
    /// ∂ = the expression, which may be infinite or NaN at a singular point
    /// of the rule (`powf` at a zero base). There a zero tangent (JVP) or
    /// cotangent (VJP) contributes exactly 0 — a strong zero, 0·∞ = 0 — so
    /// an input that is not perturbed cannot make a NaN; a nonzero one
    /// meets the infinite partial honestly. Where the partial is finite it
    /// is `Times`, also when differentiated again (`order = 2`): the guard
    /// only takes the other branch where the product would be NaN.
    Strong(TokenStream),
    /// `x as f64` of a value whose type the macro cannot see (a field):
    /// 1 if it is an `f64`, 0 if it is an integer (passive), decided by the
    /// type (`adrift::__private::CastF64`), so no derivative is dropped.
    Cast,
}

/// The expressions a rule may use.
pub struct Ctx {
    /// The primal inputs (receiver first), safe as method receivers.
    pub x: Vec<TokenStream>,
    /// The integer arguments.
    pub n: Vec<TokenStream>,
    /// The primal output.
    pub y: TokenStream,
}

/// How the primal is written.
pub enum Form {
    /// `x0.name(x1, .., n0, ..)`.
    Method,
    Prefix,
    Infix(&'static str),
    /// `(x as f64)`.
    Cast,
}

pub struct Rule {
    /// The method name (`"sin"`), or the operator's name (`"mul"`).
    pub name: &'static str,
    pub form: Form,
    /// Number of differentiable inputs, the receiver included.
    pub arity: usize,
    /// Number of trailing integer arguments (`powi`'s exponent).
    pub int_args: usize,
    /// Number of outputs: 2 for `sin_cos` (a tuple), else 1.
    pub outputs: usize,
    /// `partials(ctx)[o][i]` = ∂yₒ/∂xᵢ.
    pub partials: fn(&Ctx) -> Vec<Vec<Partial>>,
}

impl Rule {
    /// The primal expression, exactly the operation the user wrote.
    pub fn primal(&self, x: &[TokenStream], n: &[TokenStream]) -> TokenStream {
        match self.form {
            Form::Prefix => {
                let a = &x[0];
                quote!(-#a)
            }
            Form::Infix(op) => {
                let (a, b) = (&x[0], &x[1]);
                let op: TokenStream = op.parse().expect("operator token");
                quote!(#a #op #b)
            }
            // (Through the value's own conversion: `f64::from(flag)` of a
            // bool field is no `as` cast.)
            Form::Cast => {
                let a = &x[0];
                quote!(::adrift::__private::value_f64(#a))
            }
            Form::Method => {
                let recv = &x[0];
                let rest = x[1..].iter().chain(n.iter());
                let m = proc_macro2::Ident::new(self.name, proc_macro2::Span::call_site());
                quote!(#recv.#m(#(#rest),*))
            }
        }
    }

    /// Whether input `i` can affect the output (its partial is not `Zero`).
    pub fn depends_on(&self, i: usize) -> bool {
        let dummy = Ctx {
            x: (0..self.arity).map(|_| quote!(x)).collect(),
            n: (0..self.int_args).map(|_| quote!(n)).collect(),
            y: quote!(y),
        };
        (self.partials)(&dummy)
            .iter()
            .any(|row| !matches!(row[i], Partial::Zero))
    }
}

macro_rules! rule {
    ($name:literal, $form:expr, $arity:literal, $ints:literal, $outs:literal, |$x:ident, $n:ident, $y:ident| $body:expr) => {
        Rule {
            name: $name,
            form: $form,
            arity: $arity,
            int_args: $ints,
            outputs: $outs,
            partials: {
                #[allow(unused_variables)]
                fn p(c: &Ctx) -> Vec<Vec<Partial>> {
                    let ($x, $n, $y) = (&c.x, &c.n, &c.y);
                    $body
                }
                p
            },
        }
    };
}

use Form::{Infix, Method, Prefix};
use Partial::*;

/// The operators `-x`, `a + b`, `a - b`, `a * b`, `a / b`.
/// `x as f64` of a value of unknown type (an integer or `f64` field).
pub static CAST_F64: Rule = rule!("as_f64", Form::Cast, 1, 0, 1, |x, n, y| vec![vec![
    Partial::Cast
]]);
pub static NEG: Rule = rule!("neg", Prefix, 1, 0, 1, |x, n, y| vec![vec![MinusOne]]);
pub static ADD: Rule = rule!("add", Infix("+"), 2, 0, 1, |x, n, y| vec![vec![One, One]]);
pub static SUB: Rule = rule!("sub", Infix("-"), 2, 0, 1, |x, n, y| vec![vec![
    One, MinusOne
]]);
/// The arithmetic whose result has its operands' type (a vector's sum,
/// negation or scaling is a vector; a quotient of one goes through
/// `adrift::linalg`, linalg.rs).
pub static LINEAR: &[&Rule] = &[&ADD, &SUB, &MUL, &NEG];

pub static MUL: Rule = rule!("mul", Infix("*"), 2, 0, 1, |x, n, y| {
    let (a, b) = (&x[0], &x[1]);
    vec![vec![Times(quote!(#b)), Times(quote!(#a))]]
});
pub static DIV: Rule = rule!("div", Infix("/"), 2, 0, 1, |x, n, y| {
    let b = &x[1];
    vec![vec![Over(quote!(#b)), FlatRatio(quote!(-#y), quote!(#b))]]
});

/// `a % b` on `f64` (truncated remainder, `a − b·trunc(a/b)`): ∂a = 1, and
/// ∂b = −trunc(a/b), the integer quotient, recovered as `(a − y)/b`
/// rounded (the subtraction and division are inexact, the quotient is not).
pub static REM: Rule = rule!("rem", Infix("%"), 2, 0, 1, |x, n, y| {
    let (a, b) = (&x[0], &x[1]);
    vec![vec![One, Times(quote!(-((#a - #y) / #b).round()))]]
});

/// The `f64` intrinsics, callable as `x.name(..)` or `f64::name(x, ..)`.
pub static INTRINSICS: &[Rule] = &[
    rule!("sin", Method, 1, 0, 1, |x, n, y| {
        let a = &x[0];
        vec![vec![Times(quote!(#a.cos()))]]
    }),
    rule!("cos", Method, 1, 0, 1, |x, n, y| {
        let a = &x[0];
        vec![vec![Times(quote!(-#a.sin()))]]
    }),
    rule!("tan", Method, 1, 0, 1, |x, n, y| vec![vec![Times(
        quote!(1.0 + #y * #y)
    )]]),
    rule!("asin", Method, 1, 0, 1, |x, n, y| {
        let a = &x[0];
        vec![vec![Over(quote!((1.0 - #a * #a).sqrt()))]]
    }),
    rule!("acos", Method, 1, 0, 1, |x, n, y| {
        let a = &x[0];
        vec![vec![Over(quote!(-(1.0 - #a * #a).sqrt()))]]
    }),
    rule!("atan", Method, 1, 0, 1, |x, n, y| {
        let a = &x[0];
        vec![vec![Over(quote!(1.0 + #a * #a))]]
    }),
    // y = a.atan2(b) = atan(a / b): ∂a = b / (a² + b²), ∂b = -a / (a² + b²).
    rule!("atan2", Method, 2, 0, 1, |x, n, y| {
        let (a, b) = (&x[0], &x[1]);
        vec![vec![
            Ratio(quote!(#b), quote!(#a * #a + #b * #b)),
            Ratio(quote!(-#a), quote!(#a * #a + #b * #b)),
        ]]
    }),
    rule!("sinh", Method, 1, 0, 1, |x, n, y| {
        let a = &x[0];
        vec![vec![Times(quote!(#a.cosh()))]]
    }),
    rule!("cosh", Method, 1, 0, 1, |x, n, y| {
        let a = &x[0];
        vec![vec![Times(quote!(#a.sinh()))]]
    }),
    rule!("tanh", Method, 1, 0, 1, |x, n, y| vec![vec![Times(
        quote!(1.0 - #y * #y)
    )]]),
    rule!("asinh", Method, 1, 0, 1, |x, n, y| {
        let a = &x[0];
        vec![vec![Over(quote!((#a * #a + 1.0).sqrt()))]]
    }),
    rule!("acosh", Method, 1, 0, 1, |x, n, y| {
        let a = &x[0];
        vec![vec![Over(quote!((#a * #a - 1.0).sqrt()))]]
    }),
    rule!("atanh", Method, 1, 0, 1, |x, n, y| {
        let a = &x[0];
        vec![vec![Over(quote!(1.0 - #a * #a))]]
    }),
    rule!("exp", Method, 1, 0, 1, |x, n, y| vec![vec![Times(
        quote!(#y)
    )]]),
    rule!("exp2", Method, 1, 0, 1, |x, n, y| {
        vec![vec![Times(quote!(#y * ::core::f64::consts::LN_2))]]
    }),
    rule!("exp_m1", Method, 1, 0, 1, |x, n, y| vec![vec![Times(
        quote!(#y + 1.0)
    )]]),
    rule!("ln", Method, 1, 0, 1, |x, n, y| {
        let a = &x[0];
        vec![vec![Over(quote!(#a))]]
    }),
    rule!("ln_1p", Method, 1, 0, 1, |x, n, y| {
        let a = &x[0];
        vec![vec![Over(quote!(1.0 + #a))]]
    }),
    rule!("log10", Method, 1, 0, 1, |x, n, y| {
        let a = &x[0];
        vec![vec![Over(quote!(#a * ::core::f64::consts::LN_10))]]
    }),
    rule!("log2", Method, 1, 0, 1, |x, n, y| {
        let a = &x[0];
        vec![vec![Over(quote!(#a * ::core::f64::consts::LN_2))]]
    }),
    // y = a.log(b) = ln a / ln b: ∂a = 1 / (a ln b), ∂b = -y / (b ln b).
    rule!("log", Method, 2, 0, 1, |x, n, y| {
        let (a, b) = (&x[0], &x[1]);
        vec![vec![
            Over(quote!(#a * #b.ln())),
            Times(quote!(-#y / (#b * #b.ln()))),
        ]]
    }),
    rule!("sqrt", Method, 1, 0, 1, |x, n, y| vec![vec![Over(
        quote!(2.0 * #y)
    )]]),
    rule!("cbrt", Method, 1, 0, 1, |x, n, y| vec![vec![Over(
        quote!(3.0 * #y * #y)
    )]]),
    // y = a.powi(k): ∂a = k a^(k-1); exactly 0 for k = 0 (also at a = 0,
    // where k a^(k-1) would be 0·inf).
    rule!("powi", Method, 1, 1, 1, |x, n, y| {
        let (a, k) = (&x[0], &n[0]);
        vec![vec![Times(
            quote!(if #k == 0 { 0.0 } else { f64::from(#k) * #a.powi(i32::wrapping_sub(#k, 1)) }),
        )]]
    }),
    // y = a.powf(b): ∂a = b a^(b-1), ∂b = y ln a. At a zero base, each
    // the limit from a > 0:
    //
    //   b > 1      y = 0    ∂a = 0     ∂b = 0
    //   b = 1      y = 0    ∂a = 1     ∂b = 0
    //   0 < b < 1  y = 0    ∂a = +∞    ∂b = 0
    //   b = 0      y = 1    ∂a = 0     ∂b = −∞
    //   b < 0      y = +∞   ∂a = −∞    ∂b = −∞
    //
    // ∂b = y ln a is 0·(−∞) where y = 0 and is defined as 0 there: the
    // limit (a^b ln a → 0 for b > 0), and exactly the derivative along
    // a = 0, where y = 0 for every b > 0 (JAX and PyTorch also give 0). At
    // b = 0 it is the honest −∞ (ln a; along a = 0, y jumps from 1 to 0 as
    // b leaves 0), where JAX and PyTorch give 0.
    //
    // ∂a = 0·0^(-1) at a = b = 0 is 0 (y = 1 for every a), guarded at that
    // point only: at a > 0 the second order (`order = 2` differentiates
    // this expression) must keep d(∂a)/db = a^(b-1) at b = 0.
    //
    // Both partials are `Strong`: where they are infinite (above) or NaN
    // (ln a at a < 0), a zero tangent or cotangent contributes exactly 0,
    // so an input that is not perturbed cannot poison the others' tangents
    // (a lifted wheel, `(fz.max(0.0) / fz0).powf(p)` at fz < 0, has zero
    // sensitivities); a nonzero one gets the infinity.
    //
    // Second order at a = 0: the branch y = 0 is constant, so the mixed
    // derivative ∂²y/∂a∂b is 0 there — the limit from a > 0 for b > 1 (for
    // b ≤ 1 that limit is −∞: ∂a is infinite there, or jumps as b crosses
    // 1); ∂²y/∂a² = b(b−1)a^(b−2) comes from this rule applied again.
    rule!("powf", Method, 2, 0, 1, |x, n, y| {
        let (a, b) = (&x[0], &x[1]);
        vec![vec![
            Strong(quote!(if #b == 0.0 && #a == 0.0 { 0.0 } else { #b * #a.powf(#b - 1.0) })),
            Strong(quote!(if #y == 0.0 { 0.0 } else { #y * #a.ln() })),
        ]]
    }),
    rule!("hypot", Method, 2, 0, 1, |x, n, y| {
        let (a, b) = (&x[0], &x[1]);
        vec![vec![
            Times(quote!(if #y == 0.0 { 0.0 } else { #a / #y })),
            Times(quote!(if #y == 0.0 { 0.0 } else { #b / #y })),
        ]]
    }),
    rule!("abs", Method, 1, 0, 1, |x, n, y| {
        let a = &x[0];
        vec![vec![Times(quote!(if #a < 0.0 { -1.0 } else { 1.0 }))]]
    }),
    rule!("signum", Method, 1, 0, 1, |x, n, y| vec![vec![Zero]]),
    rule!("min", Method, 2, 0, 1, |x, n, y| {
        let a = &x[0];
        vec![vec![When(quote!(#y == #a)), Unless(quote!(#y == #a))]]
    }),
    rule!("max", Method, 2, 0, 1, |x, n, y| {
        let a = &x[0];
        vec![vec![When(quote!(#y == #a)), Unless(quote!(#y == #a))]]
    }),
    // y = a.midpoint(b) = (a + b)/2, without overflow.
    rule!("midpoint", Method, 2, 0, 1, |x, n, y| vec![vec![
        Times(quote!(0.5)),
        Times(quote!(0.5))
    ]]),
    // y = a.div_euclid(b), an integer: piecewise constant, like `floor`.
    rule!("div_euclid", Method, 2, 0, 1, |x, n, y| vec![vec![
        Zero, Zero
    ]]),
    // y = a.mul_add(b, c) = a * b + c, rounded once.
    rule!("mul_add", Method, 3, 0, 1, |x, n, y| {
        let (a, b) = (&x[0], &x[1]);
        vec![vec![Times(quote!(#b)), Times(quote!(#a)), One]]
    }),
    rule!("recip", Method, 1, 0, 1, |x, n, y| vec![vec![Times(
        quote!(-#y * #y)
    )]]),
    rule!("to_degrees", Method, 1, 0, 1, |x, n, y| {
        vec![vec![Times(quote!((180.0 / ::core::f64::consts::PI)))]]
    }),
    rule!("to_radians", Method, 1, 0, 1, |x, n, y| {
        vec![vec![Times(quote!((::core::f64::consts::PI / 180.0)))]]
    }),
    // Piecewise constant: 0 between the jumps, where the step is a decision
    // (a table index), not a value that carries a derivative.
    rule!("floor", Method, 1, 0, 1, |x, n, y| vec![vec![Zero]]),
    rule!("ceil", Method, 1, 0, 1, |x, n, y| vec![vec![Zero]]),
    rule!("round", Method, 1, 0, 1, |x, n, y| vec![vec![Zero]]),
    rule!("round_ties_even", Method, 1, 0, 1, |x, n, y| vec![vec![
        Zero
    ]]),
    rule!("trunc", Method, 1, 0, 1, |x, n, y| vec![vec![Zero]]),
    // y = a − trunc(a): slope 1 between the jumps.
    rule!("fract", Method, 1, 0, 1, |x, n, y| vec![vec![One]]),
    // y = a.rem_euclid(b) = a − b·q, q an integer: ∂a = 1, ∂b = −q.
    rule!("rem_euclid", Method, 2, 0, 1, |x, n, y| {
        let (a, b) = (&x[0], &x[1]);
        vec![vec![One, Times(quote!(-((#a - #y) / #b).round()))]]
    }),
    // y = |a|·sign(b): ∂a = ±1 (+1 where a and b share a sign, so at a = ±0
    // the sign of a's zero decides, as the primal does), ∂b = 0.
    rule!("copysign", Method, 2, 0, 1, |x, n, y| {
        let (a, b) = (&x[0], &x[1]);
        vec![vec![
            Times(quote!(if #a.is_sign_negative() == #b.is_sign_negative() { 1.0 } else { -1.0 })),
            Zero,
        ]]
    }),
    // y = a.clamp(lo, hi): the derivative flows to the argument the result
    // equals — to `a` on a tie with a bound (inside the closed interval),
    // then to `lo`, then to `hi`.
    rule!("clamp", Method, 3, 0, 1, |x, n, y| {
        let (a, lo) = (&x[0], &x[1]);
        vec![vec![
            When(quote!(#y == #a)),
            When(quote!(#y != #a && #y == #lo)),
            When(quote!(#y != #a && #y != #lo)),
        ]]
    }),
    // y = a.sin_cos() = (sin a, cos a).
    rule!("sin_cos", Method, 1, 0, 2, |x, n, y| {
        vec![vec![Times(quote!(#y.1))], vec![Times(quote!(-#y.0))]]
    }),
];

/// The tests of a number (`x.is_finite()`): decisions, with no derivative.
pub const PREDICATES: [&str; 7] = [
    "is_finite",
    "is_nan",
    "is_infinite",
    "is_normal",
    "is_subnormal",
    "is_sign_positive",
    "is_sign_negative",
];

pub fn intrinsic(name: &str) -> Option<&'static Rule> {
    INTRINSICS.iter().find(|r| r.name == name)
}

/// The names of all intrinsics, for error messages.
pub fn intrinsic_names() -> String {
    INTRINSICS
        .iter()
        .map(|r| r.name)
        .collect::<Vec<_>>()
        .join(" ")
}
