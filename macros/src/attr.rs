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
//! A single argument can also be marked `#[constant]` in the signature.

use proc_macro2::TokenStream;
use syn::Ident;

#[derive(Default)]
pub struct Attr {
    pub wrt: Option<Vec<Ident>>,
    pub custom: Option<Custom>,
    /// `order = 2`: also differentiate the generated `f_jvp` (second order).
    pub order2: bool,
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
                 (second derivatives: `f_hvp`, `f_jvp_jvp`, `f_jvp_vjp`)",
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
