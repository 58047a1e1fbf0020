//! The arguments of `#[differentiable(..)]`.
//!
//! - `#[differentiable]`: differentiate with respect to every `f64`, array,
//!   tuple and struct argument.
//! - `#[differentiable(wrt(a, p))]`: only `a` and `p` get tangent and
//!   cotangent slots; the other differentiable arguments are constant.
//!
//! A single argument can also be marked `#[constant]` in the signature.

use proc_macro2::TokenStream;
use syn::Ident;

#[derive(Default)]
pub struct Attr {
    pub wrt: Option<Vec<Ident>>,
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
        } else {
            Err(meta.error(
                "unknown option of `#[differentiable]`; supported: `wrt(arg, ..)` \
                 (differentiate only with respect to these arguments)",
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
    fn parse_any_ident(input: syn::parse::ParseStream) -> syn::Result<Ident> {
        input.parse()
    }
}
