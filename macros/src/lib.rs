//! The macros of [adrift](https://docs.rs/adrift): `#[differentiable]` and
//! `#[derive(Tangent)]`. Use them through the `adrift` crate, which holds the
//! runtime the generated code calls.
//!
//! The pipeline of `#[differentiable]`, one file per stage:
//! `attr.rs` (options) → `sig.rs` (argument classes) → `lower.rs` (syn → the
//! IR of `ir.rs`, and the fence of what is accepted) → `activity.rs` →
//! `jvp.rs` / `vjp.rs` (the two transforms, both driven by `rules.rs`) →
//! `emit.rs` (the companion functions). Generated names live in `naming.rs`.

mod activity;
mod assign;
mod attr;
mod branch;
mod closure;
mod derive;
mod emit;
mod errors;
mod expr;
mod fence;
mod ir;
mod iter;
mod jvp;
mod loops;
mod lower;
mod naming;
mod render;
mod rules;
mod sig;
mod vjp;

#[cfg(test)]
mod snapshot;

use proc_macro::TokenStream;

/// Generates forward- and reverse-mode companions of a plain-`f64`
/// function. See the `adrift` crate for the contract and examples.
#[proc_macro_attribute]
pub fn differentiable(attr: TokenStream, item: TokenStream) -> TokenStream {
    expand(attr.into(), item.into()).into()
}

/// Implements `adrift::Tangent` (zero, addition, scaling, flattening) for a
/// struct whose fields are all `Tangent`.
#[proc_macro_derive(Tangent)]
pub fn derive_tangent(item: TokenStream) -> TokenStream {
    match syn::parse(item) {
        Ok(input) => derive::expand(&input).into(),
        Err(e) => e.to_compile_error().into(),
    }
}

/// The whole expansion of `#[differentiable(attr)] item`, as a function of
/// token streams so that it can be snapshot-tested in-process.
pub(crate) fn expand(
    attr: proc_macro2::TokenStream,
    item: proc_macro2::TokenStream,
) -> proc_macro2::TokenStream {
    let mut item: syn::ItemFn = match syn::parse2(item) {
        Ok(i) => i,
        Err(e) => {
            let mut e2 = syn::Error::new(
                e.span(),
                "`#[differentiable]` applies to a free function `fn f(x: f64, ..) -> R { .. }`",
            );
            e2.combine(e);
            return e2.to_compile_error();
        }
    };
    let mut errs = errors::Errors::default();
    let attr = match attr::parse(attr) {
        Ok(a) => a,
        Err(e) => {
            errs.extend(e);
            attr::Attr::default()
        }
    };
    let sig = sig::analyse(&item, &attr, &mut errs);
    // `#[constant]` marks are ours; the emitted `f` must not carry them.
    for input in item.sig.inputs.iter_mut() {
        if let syn::FnArg::Typed(pt) = input {
            pt.attrs.retain(|a| !a.path().is_ident("constant"));
        }
    }
    let mut names = naming::Names::new(&item);
    if let Some(custom) = &attr.custom {
        // Hand-written derivatives: the body is not read.
        let mut out = quote::quote!(#item);
        if let Some(s) = &sig {
            if s.args.iter().any(|a| a.is_diff() && a.constant) {
                errs.push(
                    custom.span,
                    "`custom(..)` rules take a slot for every differentiable argument: drop \
                     `wrt(..)` and `#[constant]`",
                );
            } else {
                let e = emit::Out {
                    item: &item,
                    sig: s,
                    order2: false,
                };
                out.extend(e.custom_companions(custom, &mut names));
            }
        }
        if let Some(e) = errs.combined() {
            out.extend(e.to_compile_error());
        }
        return out;
    }
    let body = match &sig {
        Some(s) if errs.is_empty() => lower::lower(s, &item.block, &mut names, &mut errs),
        _ => None,
    };
    let mut out = quote::quote!(#item);
    if let Some(s) = &sig {
        let e = emit::Out {
            item: &item,
            sig: s,
            order2: attr.order2,
        };
        let c = e.companions(body.as_ref(), &mut names);
        if attr.order2 && body.is_some() {
            // Second order: the JVP is itself a differentiable function.
            out.extend(expand(proc_macro2::TokenStream::new(), c.jvp));
        } else {
            out.extend(c.jvp);
        }
        out.extend(c.rest);
    }
    if let Some(e) = errs.combined() {
        out.extend(e.to_compile_error());
    }
    // A debugging aid: `ADRIFT_DEBUG_EXPAND=name cargo build` prints the
    // expansion of the function `name` (touch its file to re-expand).
    if std::env::var("ADRIFT_DEBUG_EXPAND").is_ok_and(|n| item.sig.ident == n) {
        eprintln!("{out}");
    }
    out
}
