//! Iterator chains over arrays, rewritten into the loops they mean before
//! lowering, so they are differentiated like the loops (and closures) an
//! engineer could have written instead:
//!
//! ```text
//! xs.iter().sum::<f64>()            { let mut acc = 0.0; for v in xs { acc += v; } acc }
//! xs.iter().product::<f64>()        { let mut acc = 1.0; for v in xs { acc *= v; } acc }
//! xs.iter().map(|v| e).sum::<f64>() { let f = |v| e; let mut acc = 0.0; for v in xs { acc += f(v); } acc }
//! xs.iter().map(f64::sin).sum()     (a function path is called by name: f64::sin(v))
//! xs.iter().fold(init, |a, v| e)    { let f = |a, v| e; let mut acc = init; for v in xs { acc = f(acc, v); } acc }
//! xs.map(|v| e)  (an array)         { let f = |v| e; let mut out = zeros; for (i, &v) in xs.iter().enumerate() { out[i] = f(v); } out }
//! ```
//!
//! (The zeros of `xs.map(..)` are `[T::zero(); N]` with `T` inferred from
//! the closure's result, so the element type may change: `wheels.map(|w| w.load)`.)
//!
//! (`into_iter()` and `&xs` likewise; the element type must be `f64` for
//! `sum` and `product`, as `0.0` starts them.)

use quote::quote_spanned;
use syn::spanned::Spanned;
use syn::{Expr, ExprMethodCall};

/// The loop form of `m`, if it is one of the chains above.
pub(crate) fn desugar(m: &ExprMethodCall) -> Option<Expr> {
    let span = m.method.span();
    let name = m.method.to_string();
    let (arr, map) = match name.as_str() {
        "sum" | "product" if m.args.is_empty() => match &*m.receiver {
            Expr::MethodCall(inner) if inner.method == "map" && inner.args.len() == 1 => {
                (array_of(&inner.receiver)?, Some(&inner.args[0]))
            }
            r => (array_of(r)?, None),
        },
        "fold" if m.args.len() == 2 => {
            let (init, f) = (&m.args[0], &m.args[1]);
            let arr = array_of(&m.receiver)?;
            let (def, call) = callee(f);
            return Some(syn::parse_quote_spanned! {span=> {
                let __adrift_arr = #arr;
                #def
                let mut __adrift_acc = #init;
                for __adrift_v in __adrift_arr {
                    __adrift_acc = #call(__adrift_acc, __adrift_v);
                }
                __adrift_acc
            }});
        }
        "map" if m.args.len() == 1 && array_of(&m.receiver).is_none() => {
            let arr = &m.receiver;
            let (def, call) = callee(&m.args[0]);
            return Some(syn::parse_quote_spanned! {span=> {
                let __adrift_arr = #arr;
                #def
                let mut __adrift_out = ::adrift::__private::zero_array_like(&__adrift_arr);
                for (__adrift_i, &__adrift_v) in __adrift_arr.iter().enumerate() {
                    __adrift_out[__adrift_i] = #call(__adrift_v);
                }
                __adrift_out
            }});
        }
        _ => return None,
    };
    let (start, op) = if name == "sum" {
        (quote_spanned!(span=> 0.0), quote_spanned!(span=> +=))
    } else {
        (quote_spanned!(span=> 1.0), quote_spanned!(span=> *=))
    };
    let (def, elem) = match map {
        Some(f) => {
            let (def, call) = callee(f);
            (def, quote_spanned!(span=> #call(__adrift_v)))
        }
        None => (quote_spanned!(span=>), quote_spanned!(span=> __adrift_v)),
    };
    Some(syn::parse_quote_spanned! {span=> {
        let __adrift_arr = #arr;
        #def
        let mut __adrift_acc = #start;
        for __adrift_v in __adrift_arr {
            __adrift_acc #op #elem;
        }
        __adrift_acc
    }})
}

/// How the chain calls `f`: a closure is bound first (and inlined at the
/// call); a function path (`f64::sin`, a `#[differentiable]` helper) is
/// called by name.
fn callee(f: &Expr) -> (proc_macro2::TokenStream, proc_macro2::TokenStream) {
    match f {
        Expr::Path(p) => (quote_spanned!(f.span()=>), quote_spanned!(f.span()=> #p)),
        f => (
            quote_spanned!(f.span()=> let __adrift_f = #f;),
            quote_spanned!(f.span()=> __adrift_f),
        ),
    }
}

/// `xs` of `xs.iter()`, `xs.into_iter()`.
fn array_of(e: &Expr) -> Option<&Expr> {
    match e {
        Expr::MethodCall(m)
            if (m.method == "iter" || m.method == "into_iter") && m.args.is_empty() =>
        {
            Some(&m.receiver)
        }
        _ => None,
    }
}
