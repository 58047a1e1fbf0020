//! `#[differentiable]` on an inline `mod`: every function in it that returns
//! a value is differentiated, so a model's helpers are annotated by living
//! beside it (`load_factor` next to the tyre force that calls it).
//!
//! - A function returning a decision (`bool`, an integer, `()`, a reference,
//!   `String`, an `Option` of an index, ..) is left as it is: it has no derivative, and
//!   differentiable code calls it on the primal values (see `lower.rs`).
//! - A function with its own `#[differentiable(..)]` takes those options
//!   instead of the module's; `#[differentiable(skip)]` leaves it as it is.
//! - `impl` blocks and traits are annotated on their own, as outside a module;
//!   inline modules inside are read the same way.

use crate::methods::Own;
use proc_macro2::TokenStream;
use quote::quote;
use syn::{Item, ItemMod};

pub fn expand_mod(attr: TokenStream, mut m: ItemMod) -> TokenStream {
    let Some((brace, items)) = m.content.take() else {
        return syn::Error::new_spanned(
            &m,
            "`#[differentiable]` on `mod m;` cannot see the file's items: write the module inline \
             (`mod m { .. }`), or annotate its functions",
        )
        .to_compile_error();
    };
    if let Ok(a) = crate::attr::parse(attr.clone())
        && let Some(c) = a.check
    {
        return syn::Error::new(
            c.span,
            "`check(..)` names one function's arguments: put it on that function's own \
             `#[differentiable(check(..))]` inside the module",
        )
        .to_compile_error();
    }
    let mut out = Vec::new();
    for it in items {
        match it {
            Item::Fn(mut f) => match crate::methods::own_options(&mut f.attrs) {
                // Its own options (the module's are not merged in).
                Own::Options(a) => out.push(Item::Verbatim(crate::expand_fn(a, f, false, false))),
                Own::Skip => out.push(Item::Fn(f)),
                Own::Error(e) => out.push(Item::Verbatim(e)),
                // (A `const`, `unsafe`, `async` or `extern` fn is not
                // differentiable: left as it is.)
                Own::None
                    if returns_value(&f.sig.output)
                        && f.sig.constness.is_none()
                        && f.sig.unsafety.is_none()
                        && f.sig.asyncness.is_none()
                        && f.sig.abi.is_none() =>
                {
                    out.push(Item::Verbatim(crate::expand_fn(
                        attr.clone(),
                        f,
                        false,
                        false,
                    )));
                }
                Own::None => out.push(Item::Fn(f)),
            },
            Item::Mod(inner) if inner.content.is_some() => {
                out.push(Item::Verbatim(expand_mod(attr.clone(), inner)));
            }
            other => out.push(other),
        }
    }
    m.content = Some((brace, out));
    quote!(#m)
}

/// Whether a function's result can carry a derivative: not a decision
/// (`bool`, an integer), nothing, a borrow, text or a container the macro
/// refuses.
fn returns_value(out: &syn::ReturnType) -> bool {
    let syn::ReturnType::Type(_, ty) = out else {
        return false;
    };
    // `Option<R>` of a value (not of an index): differentiated through `R`.
    if let Some(r) = crate::option::payload(out) {
        return is_value(r);
    }
    is_value(ty)
}

fn is_value(ty: &syn::Type) -> bool {
    const NOT_VALUES: &[&str] = &[
        "bool", "usize", "isize", "u8", "u16", "u32", "u64", "u128", "i8", "i16", "i32", "i64",
        "i128", "String", "str", "char", "Option", "Result", "Vec",
    ];
    match ty {
        syn::Type::Reference(_) | syn::Type::Never(_) | syn::Type::ImplTrait(_) => false,
        syn::Type::Tuple(t) => !t.elems.is_empty(),
        syn::Type::Path(p) => p
            .path
            .segments
            .last()
            .is_none_or(|s| !NOT_VALUES.contains(&s.ident.to_string().as_str())),
        _ => true,
    }
}
