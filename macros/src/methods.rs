//! `#[differentiable]` on an inherent `impl` block: every function in it is
//! differentiated as if annotated one by one, with its companions beside it
//! (`Tyre::fy_jvp`, `Tyre::fy_vjp`, and the hidden `Tyre::__fy_jvp_full`
//! that other differentiable code calls for `t.fy(..)` or `Tyre::fy(&t, ..)`).
//!
//! A function of the block that is not differentiable (a constructor from
//! a file, a `Display` helper) opts out with `#[differentiable(skip)]`.
//!
//! Trait impls are refused: a trait's `impl` may hold only the trait's own
//! items, so the companions have nowhere to live. A trait method can forward
//! to an annotated inherent method.

use proc_macro2::TokenStream;
use quote::quote;
use syn::{ImplItem, ItemImpl};

pub fn expand_impl(attr: TokenStream, imp: ItemImpl) -> TokenStream {
    if let Some((_, path, _)) = &imp.trait_ {
        return syn::Error::new_spanned(
            path,
            "`#[differentiable]` on a trait impl is not supported: its companions cannot live \
             in a trait's `impl`. Annotate an inherent method (`impl Tyre { #[differentiable] \
             fn fy(&self, ..) }`) and call it from the trait method",
        )
        .to_compile_error();
    }
    if !imp.generics.params.is_empty() || imp.generics.where_clause.is_some() {
        return syn::Error::new_spanned(
            &imp.generics,
            "`#[differentiable]` on a generic `impl` is not supported: write it for a concrete type",
        )
        .to_compile_error();
    }
    let mut items = Vec::new();
    for it in imp.items {
        match it {
            ImplItem::Fn(mut f) => {
                // A function's own `#[differentiable(..)]` gives its options.
                let own = f
                    .attrs
                    .iter()
                    .position(|a| a.path().is_ident("differentiable"));
                let a = match own.map(|i| f.attrs.remove(i)) {
                    Some(own) => match own.meta {
                        syn::Meta::Path(_) => TokenStream::new(),
                        // `#[differentiable(skip)]`: an ordinary function of the block.
                        syn::Meta::List(l) if l.tokens.to_string() == "skip" => {
                            items.push(quote!(#f));
                            continue;
                        }
                        syn::Meta::List(l) => l.tokens,
                        syn::Meta::NameValue(nv) => {
                            items.push(
                                syn::Error::new_spanned(nv, "write `#[differentiable(..)]`")
                                    .to_compile_error(),
                            );
                            continue;
                        }
                    },
                    None => attr.clone(),
                };
                let item = syn::ItemFn {
                    attrs: f.attrs,
                    vis: f.vis,
                    sig: f.sig,
                    block: Box::new(f.block),
                };
                items.push(crate::expand_fn(a, item, true));
            }
            other => items.push(quote!(#other)),
        }
    }
    let (attrs, unsafety, self_ty) = (&imp.attrs, &imp.unsafety, &imp.self_ty);
    quote! {
        #(#attrs)*
        #unsafety impl #self_ty { #(#items)* }
    }
}
