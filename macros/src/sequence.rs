//! Element access through `Option`: `xs.first()`, `xs.last()` and
//! `xs.get(i)` of a slice or an array, with the value taken at once
//! (`.unwrap()`, `.expect(..)`, `.copied().unwrap_or(d)`), are rewritten to
//! indexing, which the companions differentiate like any element:
//!
//! - `xs.first().unwrap()` → `xs[0]`, `xs.last().unwrap()` → `xs[xs.len() - 1]`,
//!   `xs.get(i).unwrap()` → `xs[i]` (each panics on a missing element, as
//!   the `unwrap` does);
//! - `xs.get(i).copied().unwrap_or(d)` → `if i < xs.len() { xs[i] } else { d }`,
//!   and `first`/`last` with a default likewise.
//!
//! The receiver is repeated, so only a place (`xs`, `car.wheels`) is
//! rewritten; `Option` values kept for later stay refused.

use crate::loops::strip;
use syn::{Expr, parse_quote};

/// The indexing form of `m`, if `m` takes an element's value at once;
/// `is_sequence` says whether a receiver named by a plain identifier is an
/// array, a slice or a `Vec` (a user's own type with a `get` or `first`
/// method keeps its method).
pub fn desugar(m: &syn::ExprMethodCall, is_sequence: impl Fn(&str) -> bool) -> Option<Expr> {
    let end = m.method.to_string();
    let default = match (end.as_str(), m.args.len()) {
        ("unwrap", 0) | ("expect", 1) => None,
        ("unwrap_or", 1) => Some(&m.args[0]),
        _ => return None,
    };
    // `.copied()` / `.cloned()` between: the value either way.
    let mut inner = strip(&m.receiver);
    if let Expr::MethodCall(c) = inner
        && c.args.is_empty()
        && (c.method == "copied" || c.method == "cloned")
    {
        inner = strip(&c.receiver);
    }
    let Expr::MethodCall(access) = inner else {
        return None;
    };
    let xs = strip(&access.receiver);
    if !matches!(xs, Expr::Path(_) | Expr::Field(_) | Expr::Index(_)) {
        return None;
    }
    if let Expr::Path(p) = xs
        && let Some(id) = p.path.get_ident()
        && !is_sequence(&id.to_string())
    {
        return None;
    }
    let (index, present): (Expr, Expr) =
        match (access.method.to_string().as_str(), access.args.len()) {
            ("first", 0) => (parse_quote!(0), parse_quote!(#xs.len() > 0)),
            ("last", 0) => (parse_quote!(#xs.len() - 1), parse_quote!(#xs.len() > 0)),
            ("get", 1) => {
                let i = &access.args[0];
                (parse_quote!(#i), parse_quote!((#i) < #xs.len()))
            }
            _ => return None,
        };
    Some(match default {
        None => parse_quote!(#xs[#index]),
        // `unwrap_or(&d)` of the reference (no `.copied()`): the value `d`.
        Some(d) => {
            let d = match strip(d) {
                Expr::Reference(r) => &*r.expr,
                d => d,
            };
            parse_quote!(if #present { #xs[#index] } else { #d })
        }
    })
}
