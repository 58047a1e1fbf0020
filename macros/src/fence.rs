//! The fence: what a differentiable body may contain, and how an unsupported
//! construct is named in its error message (at its smallest span).

use proc_macro2::{Span, TokenStream};
use quote::{ToTokens, quote};
use syn::spanned::Spanned;
use syn::{BinOp, Expr};

/// What the body may contain, for error messages.
pub const SUPPORTED: &str = "supported: `let` and `let mut` bindings (shadowing, type \
     ascription, tuple/array/struct destructuring), assignment and `+= -= *= /= %=` to locals, \
     array elements and fields, `+ - * / %` and unary `-`, comparisons and `&& || !`, `if`/`else` \
     and `match` (also as values), early `return`, `for` loops over ranges and arrays, `while` \
     and `loop`, `break` (also `break value` from `loop`) and `continue` as statements, f64 \
     intrinsics (`x.sin()`, `f64::atan2(y, x)`, ..), `const` items and constant paths, field \
     access, array indexing with integer indices, calls to other `#[differentiable]` functions \
     and methods, closures called in the body, array, tuple and struct expressions, and \
     constant arrays `[0.0; N]`";

pub(crate) fn construct(e: &Expr) -> (&'static str, Span) {
    match e {
        Expr::If(x) => ("`if` expressions are", x.if_token.span),
        Expr::Match(x) => ("`match` expressions are", x.match_token.span),
        Expr::ForLoop(x) => ("`for` loops are", x.for_token.span),
        Expr::While(x) => ("`while` loops are", x.while_token.span),
        Expr::Loop(x) => ("`loop` is", x.loop_token.span),
        Expr::Closure(x) => ("closures are", x.or1_token.span),
        Expr::Assign(x) => ("assignment (mutation) is", x.eq_token.span),
        Expr::Macro(x) => ("macro calls are", x.mac.path.span()),
        Expr::Block(x) if x.label.is_some() => (
            "labelled blocks (`'a: { .. break 'a; .. }`) are",
            x.block.brace_token.span.open(),
        ),
        Expr::Block(x) => ("nested blocks are", x.block.brace_token.span.open()),
        Expr::Unsafe(x) => ("`unsafe` blocks are", x.unsafe_token.span),
        Expr::Return(x) => ("early `return` is", x.return_token.span),
        Expr::Break(x) => ("`break` is", x.break_token.span),
        Expr::Continue(x) => ("`continue` is", x.continue_token.span),
        Expr::Range(x) => ("ranges are", x.span()),
        Expr::Reference(x) => (
            "references (`&x`) outside call arguments are",
            x.and_token.span,
        ),
        Expr::Try(x) => ("the `?` operator is", x.question_token.span),
        Expr::Async(x) => ("`async` blocks are", x.async_token.span),
        Expr::Await(x) => ("`.await` is", x.await_token.span),
        Expr::Let(x) => ("`let` in conditions is", x.let_token.span),
        Expr::Index(x) => ("this indexing is", x.span()),
        _ => ("this expression is", e.span()),
    }
}

pub(crate) fn is_compound_assign(op: &BinOp) -> bool {
    matches!(
        op,
        BinOp::AddAssign(_)
            | BinOp::SubAssign(_)
            | BinOp::MulAssign(_)
            | BinOp::DivAssign(_)
            | BinOp::RemAssign(_)
            | BinOp::BitXorAssign(_)
            | BinOp::BitAndAssign(_)
            | BinOp::BitOrAssign(_)
            | BinOp::ShlAssign(_)
            | BinOp::ShrAssign(_)
    )
}

/// Tokens of a constant that are safe as a method receiver: an unsuffixed
/// float literal gets its `_f64` suffix (`2.0.ln()` would not type-check).
pub fn receiver_safe(ts: &TokenStream) -> TokenStream {
    if let Ok(lit) = syn::parse2::<syn::LitFloat>(ts.clone()) {
        if lit.suffix().is_empty() {
            let mut digits = lit.base10_digits().to_string();
            if digits.ends_with('.') {
                digits.push('0');
            }
            let l = syn::LitFloat::new(&format!("{digits}_f64"), lit.span());
            return l.into_token_stream();
        }
        return ts.clone();
    }
    match syn::parse2::<Expr>(ts.clone()) {
        Ok(Expr::Path(_)) | Ok(Expr::Lit(_)) | Ok(Expr::Paren(_)) | Ok(Expr::Field(_)) => {
            ts.clone()
        }
        _ => quote!((#ts)),
    }
}
