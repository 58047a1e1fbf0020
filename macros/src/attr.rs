//! The arguments of `#[differentiable(..)]`.
//!
//! - `#[differentiable]`: differentiate with respect to every `f64`, array,
//!   tuple and struct argument.
//! - `#[differentiable(wrt(a, p))]`: only `a` and `p` get tangent and
//!   cotangent slots; the other differentiable arguments are constant.
//!
//! - `#[differentiable(custom(jvp = f_fwd, vjp = f_rev))]`: the macro does
//!   not read the body; `f_fwd` and `f_rev` are hand-written derivatives with
//!   the generated signatures (see emit.rs), and calls to `f` from other
//!   differentiable functions chain through them.
//!
//! - `#[differentiable(order = 2)]`: the generated `f_jvp` is differentiated
//!   again (`f_jvp_jvp`, `f_jvp_vjp`) and `f_hvp` gives Hessian-vector
//!   products.
//!
//! - `#[differentiable(check(x = -1.0..1.0, tyre = Tyre::NOMINAL, cases = 64))]`:
//!   also writes a `#[test]` (`f_derivatives`) that checks the companions at
//!   points drawn from these ranges (see check.rs).
//!
//! A single argument can also be marked `#[constant]` in the signature.

use proc_macro2::TokenStream;
use syn::Ident;

#[derive(Default)]
pub struct Attr {
    pub wrt: Option<Vec<Ident>>,
    pub custom: Option<Custom>,
    /// `order = 2`: also differentiate the generated `f_jvp` (second order).
    pub order2: bool,
    /// `check(..)`: a property test of the companions.
    pub check: Option<Check>,
}

/// `check(arg = value or lo..hi, .., cases = n, min_len = k)`.
pub struct Check {
    pub values: Vec<(Ident, syn::Expr)>,
    pub cases: Option<syn::LitInt>,
    /// The shortest slice drawn (a path needs two points, say).
    pub min_len: Option<syn::LitInt>,
    pub span: proc_macro2::Span,
}

/// Hand-written derivatives.
pub struct Custom {
    pub jvp: syn::Path,
    pub vjp: syn::Path,
    pub span: proc_macro2::Span,
}

pub fn parse(tokens: TokenStream) -> syn::Result<Attr> {
    let mut attr = Attr::default();
    if tokens.is_empty() {
        return Ok(attr);
    }
    let parser = syn::meta::parser(|meta| {
        if meta.path.is_ident("wrt") {
            if attr.wrt.is_some() {
                return Err(meta.error("`wrt` given twice"));
            }
            let content;
            syn::parenthesized!(content in meta.input);
            let names = content.parse_terminated(Ident::parse_any_ident, syn::Token![,])?;
            attr.wrt = Some(names.into_iter().collect());
            Ok(())
        } else if meta.path.is_ident("order") {
            let lit: syn::LitInt = meta.value()?.parse()?;
            match lit.base10_parse::<u32>()? {
                1 => {}
                2 => attr.order2 = true,
                _ => return Err(syn::Error::new(lit.span(), "`order` is 1 or 2")),
            }
            Ok(())
        } else if meta.path.is_ident("check") {
            if attr.check.is_some() {
                return Err(meta.error("`check` given twice"));
            }
            let span = meta.path.segments[0].ident.span();
            let mut check = Check {
                values: Vec::new(),
                cases: None,
                min_len: None,
                span,
            };
            if meta.input.is_empty() || meta.input.peek(syn::Token![,]) {
                attr.check = Some(check);
                return Ok(());
            }
            let content;
            syn::parenthesized!(content in meta.input);
            while !content.is_empty() {
                let name: Ident = content.parse().map_err(|e| {
                    syn::Error::new(
                        e.span(),
                        "`check(..)` takes `argument = value` or `argument = lo..hi`",
                    )
                })?;
                content.parse::<syn::Token![=]>()?;
                let e: syn::Expr = content.parse()?;
                // `cases = n` and `min_len = k`: counts, at least 1.
                let count = match &e {
                    syn::Expr::Lit(syn::ExprLit {
                        lit: syn::Lit::Int(n),
                        ..
                    }) if name == "cases" || name == "min_len" => Some(n),
                    _ => None,
                };
                if let Some(n) = count {
                    if n.base10_parse::<usize>()? == 0 {
                        let why = if name == "cases" {
                            "`cases = 0` checks nothing: give at least one point (256 by default)"
                        } else {
                            "`min_len = 0` would draw empty slices: give the shortest length the \
                             function takes (1 by default)"
                        };
                        return Err(syn::Error::new(n.span(), why));
                    }
                    if name == "cases" {
                        check.cases = Some(n.clone());
                    } else {
                        check.min_len = Some(n.clone());
                    }
                } else if check.values.iter().any(|(n, _)| *n == name) {
                    return Err(syn::Error::new(
                        name.span(),
                        format!("`{name}` given twice"),
                    ));
                } else {
                    check.values.push((name, e));
                }
                if content.is_empty() {
                    break;
                }
                content.parse::<syn::Token![,]>()?;
            }
            attr.check = Some(check);
            Ok(())
        } else if meta.path.is_ident("custom") {
            let span = meta.path.segments[0].ident.span();
            let (mut jvp, mut vjp) = (None, None);
            meta.parse_nested_meta(|m| {
                if m.path.is_ident("jvp") {
                    jvp = Some(m.value()?.parse::<syn::Path>()?);
                } else if m.path.is_ident("vjp") {
                    vjp = Some(m.value()?.parse::<syn::Path>()?);
                } else {
                    return Err(m.error("`custom(..)` takes `jvp = path` and `vjp = path`"));
                }
                Ok(())
            })?;
            match (jvp, vjp) {
                (Some(jvp), Some(vjp)) => {
                    attr.custom = Some(Custom { jvp, vjp, span });
                    Ok(())
                }
                _ => Err(syn::Error::new(
                    span,
                    "`custom(..)` needs both rules: `custom(jvp = my_jvp, vjp = my_vjp)`",
                )),
            }
        } else {
            Err(meta.error(
                "unknown option of `#[differentiable]`; supported: `wrt(arg, ..)` \
                 (differentiate only with respect to these arguments), \
                 `custom(jvp = .., vjp = ..)` (hand-written derivatives), `order = 2` \
                 (second derivatives: `f_hvp`, `f_jvp_jvp`, `f_jvp_vjp`), \
                 `check(arg = lo..hi, ..)` (a property test of the companions)",
            ))
        }
    });
    syn::parse::Parser::parse2(parser, tokens)?;
    Ok(attr)
}

trait ParseAnyIdent {
    fn parse_any_ident(input: syn::parse::ParseStream) -> syn::Result<Ident>;
}

impl ParseAnyIdent for Ident {
    /// (Any identifier, `self` too: `wrt(self, alpha)` on a method.)
    fn parse_any_ident(input: syn::parse::ParseStream) -> syn::Result<Ident> {
        <Ident as syn::ext::IdentExt>::parse_any(input)
    }
}
