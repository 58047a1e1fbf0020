//! `#[differentiable]` on an inherent `impl` block: every function in it is
//! differentiated as if annotated one by one, with its companions beside it
//! (`Tyre::fy_jvp`, `Tyre::fy_vjp`, and the hidden `Tyre::__fy_jvp_full`
//! that other differentiable code calls for `t.fy(..)` or `Tyre::fy(&t, ..)`).
//!
//! A function of the block that is not differentiable (a constructor from
//! a file, a `Display` helper) opts out with `#[differentiable(skip)]`.
//!
//! A trait annotated as a whole (`#[differentiable] trait TyreModel { fn
//! fy(&self, alpha: f64, fz: f64) -> f64; }`) declares each method's
//! companions as trait items beside it (a default body is differentiated
//! as the default), and takes `adrift::Tangent` as a supertrait (an
//! implementor's fields carry derivatives). `#[differentiable]` on an `impl`
//! of such a trait then writes the companions inside it, so generic code
//! (`fn axle_fy<T: TyreModel>(t: &T, ..)`) differentiates through `t.fy(..)`.

use proc_macro2::TokenStream;
use quote::quote;
use syn::{ImplItem, ItemImpl};

pub fn expand_impl(attr: TokenStream, imp: ItemImpl) -> TokenStream {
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
                let a = match own_options(&mut f.attrs) {
                    Own::None => attr.clone(),
                    Own::Options(a) => a,
                    // `#[differentiable(skip)]`: an ordinary function of the block.
                    Own::Skip => {
                        items.push(quote!(#f));
                        continue;
                    }
                    Own::Error(e) => {
                        items.push(e);
                        continue;
                    }
                };
                let item = syn::ItemFn {
                    attrs: f.attrs,
                    vis: f.vis,
                    sig: f.sig,
                    block: Box::new(f.block),
                };
                items.push(crate::expand_fn(a, item, true, false));
            }
            other => items.push(quote!(#other)),
        }
    }
    let (attrs, unsafety, self_ty) = (&imp.attrs, &imp.unsafety, &imp.self_ty);
    let Some((bang, path, for_)) = &imp.trait_ else {
        return quote! {
            #(#attrs)*
            #unsafety impl #self_ty { #(#items)* }
        };
    };
    // A trait's impl holds the items the annotated trait declared, without
    // visibility.
    let items = match impl_items(quote!(#(#items)*)) {
        // (The order-1 stand-ins are the trait's, provided.)
        Ok(items) => items.into_iter().filter(|it| !stand_in(it)).map(|mut it| {
            if let ImplItem::Fn(f) = &mut it {
                f.vis = syn::Visibility::Inherited;
            }
            quote!(#it)
        }),
        Err(e) => return e.to_compile_error(),
    };
    quote! {
        #(#attrs)*
        #unsafety impl #bang #path #for_ #self_ty { #(#items)* }
    }
}

/// A function's own `#[differentiable(..)]` inside an annotated `impl`,
/// trait or module, taken off its attributes.
pub enum Own {
    /// None of its own: the enclosing item's options.
    None,
    /// `#[differentiable]` or `#[differentiable(opts)]`: these options.
    Options(TokenStream),
    /// `#[differentiable(skip)]`: left as it is.
    Skip,
    /// A malformed one, as its compile error.
    Error(TokenStream),
}

pub fn own_options(attrs: &mut Vec<syn::Attribute>) -> Own {
    let Some(i) = attrs
        .iter()
        .position(|a| a.path().is_ident("differentiable"))
    else {
        return Own::None;
    };
    match attrs.remove(i).meta {
        syn::Meta::Path(_) => Own::Options(TokenStream::new()),
        syn::Meta::List(l) if l.tokens.to_string() == "skip" => Own::Skip,
        syn::Meta::List(l) => Own::Options(l.tokens),
        syn::Meta::NameValue(nv) => Own::Error(
            syn::Error::new_spanned(nv, "write `#[differentiable(..)]`").to_compile_error(),
        ),
    }
}

/// Generated items, read back as the items of an `impl` block.
fn impl_items(tokens: TokenStream) -> syn::Result<Vec<ImplItem>> {
    let imp: ItemImpl = syn::parse2(quote!(impl __Adrift { #tokens }))?;
    Ok(imp.items)
}

/// `#[differentiable]` on a trait: each method's companions as trait items.
pub fn expand_trait(attr: TokenStream, mut tr: syn::ItemTrait) -> TokenStream {
    if !attr.is_empty() {
        return syn::Error::new_spanned(
            attr,
            "`#[differentiable]` on a trait takes no options; put them on the methods \
             (`#[differentiable(wrt(alpha))]`) or on the impls",
        )
        .to_compile_error();
    }
    if !tr.generics.params.is_empty() || tr.generics.where_clause.is_some() {
        return syn::Error::new_spanned(
            &tr.generics,
            "`#[differentiable]` on a generic trait is not supported: declare the trait without \
             parameters",
        )
        .to_compile_error();
    }
    // Implementors carry derivatives in their fields: `Tangent` (and so
    // `Copy`) is what the companions need of `Self`.
    let has_tangent = tr.supertraits.iter().any(|b| {
        matches!(b, syn::TypeParamBound::Trait(t)
            if t.path.segments.last().is_some_and(|s| s.ident == "Tangent"))
    });
    if !has_tangent {
        if tr.colon_token.is_none() {
            tr.colon_token = Some(Default::default());
        }
        tr.supertraits.push(syn::parse_quote!(::adrift::Tangent));
    }
    let mut items = Vec::new();
    for it in std::mem::take(&mut tr.items) {
        let syn::TraitItem::Fn(mut f) = it else {
            items.push(it);
            continue;
        };
        let a = match own_options(&mut f.attrs) {
            Own::None => TokenStream::new(),
            Own::Options(a) => a,
            Own::Skip => {
                items.push(syn::TraitItem::Fn(f));
                continue;
            }
            Own::Error(e) => {
                items.push(syn::TraitItem::Verbatim(e));
                continue;
            }
        };
        if f.sig.receiver().is_none() {
            let e = syn::Error::new_spanned(
                &f.sig,
                "a differentiable trait's methods take `&self` or `self` (the implementor's \
                 parameters); mark a function without a receiver `#[differentiable(skip)]`",
            )
            .to_compile_error();
            items.push(syn::TraitItem::Verbatim(e));
            continue;
        }
        let declared = f.default.is_none();
        let method = f.sig.ident.clone();
        let args: Vec<syn::Ident> = f
            .sig
            .inputs
            .iter()
            .filter_map(|a| match a {
                syn::FnArg::Typed(pt) => match &*pt.pat {
                    syn::Pat::Ident(pi) => Some(pi.ident.clone()),
                    _ => None,
                },
                syn::FnArg::Receiver(_) => None,
            })
            .collect();
        let item = syn::ItemFn {
            attrs: f.attrs,
            vis: syn::Visibility::Inherited,
            sig: f.sig,
            block: Box::new(f.default.unwrap_or_else(|| syn::parse_quote!({ loop {} }))),
        };
        let out = crate::expand_fn(a, item, true, declared);
        match impl_items(out) {
            Ok(generated) => items.extend(generated.into_iter().map(|mut g| {
                if !declared {
                    guard_default(&mut g, &method, &args);
                }
                trait_item(g, declared)
            })),
            Err(e) => items.push(syn::TraitItem::Verbatim(e.to_compile_error())),
        }
    }
    tr.items = items;
    quote!(#tr)
}

/// A default's forward companions (`f_jvp`, `f_pullback`; the others call
/// them) differentiate the trait's body. An impl that overrides the method
/// without differentiating it (`#[differentiable(skip)]`) would inherit
/// them and get the default's derivative beside its own value: they check
/// that their primal is the method's, bit for bit, and panic otherwise.
fn guard_default(item: &mut ImplItem, method: &syn::Ident, args: &[syn::Ident]) {
    let ImplItem::Fn(f) = item else {
        return;
    };
    let name = &f.sig.ident;
    if crate::naming::jvp(method) != *name && crate::naming::pullback(method) != *name {
        return;
    }
    let block = &f.block;
    let label = method.to_string();
    f.block = syn::parse_quote!({
        #[allow(clippy::redundant_closure_call)]
        let __adrift_out = (|| #block)();
        ::adrift::__private::same_primal(&__adrift_out.0, &Self::#method(self, #(#args),*), #label);
        __adrift_out
    });
}

/// An order-1 method's stand-in for `order = 2` callers (emit.rs): it
/// returns `!`.
fn stand_in(item: &ImplItem) -> bool {
    matches!(item, ImplItem::Fn(f)
        if matches!(&f.sig.output, syn::ReturnType::Type(_, t) if matches!(**t, syn::Type::Never(_))))
}

/// A generated associated item as a trait item: a required method (no
/// body, no `#[inline]`) for a declared method, a provided one otherwise.
fn trait_item(item: ImplItem, declared: bool) -> syn::TraitItem {
    // (A stand-in is provided, whatever the method.)
    let declared = declared && !stand_in(&item);
    match item {
        ImplItem::Fn(mut f) => {
            // A trait's `impl FnOnce` return captures `Self`, its implicit
            // type parameter (an impl may capture less: `use<>`).
            if let syn::ReturnType::Type(_, ty) = &mut f.sig.output {
                capture_self(ty);
            }
            let mut attrs = f.attrs;
            if declared {
                attrs.retain(|a| !a.path().is_ident("inline"));
            }
            syn::TraitItem::Fn(syn::TraitItemFn {
                attrs,
                sig: f.sig,
                default: (!declared).then_some(f.block),
                semi_token: declared.then(Default::default),
            })
        }
        other => syn::TraitItem::Verbatim(quote!(#other)),
    }
}

/// Adds `Self` to every `use<..>` bound in `ty`.
fn capture_self(ty: &mut syn::Type) {
    use syn::visit_mut::VisitMut;
    struct Captures;
    impl VisitMut for Captures {
        fn visit_precise_capture_mut(&mut self, pc: &mut syn::PreciseCapture) {
            pc.params.push(syn::parse_quote!(Self));
        }
    }
    Captures.visit_type_mut(ty);
}
