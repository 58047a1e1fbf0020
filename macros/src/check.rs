//! `check(..)`: a property test beside the function.
//!
//! `#[differentiable(check(slip = -0.3..0.3, tyre = Tyre::NOMINAL))]` on
//! `fn fy(slip: f64, tyre: &Tyre, n: usize) -> f64` writes
//!
//! ```text
//! #[cfg(test)] #[test]
//! fn fy_derivatives() {
//!     let mut p = adrift::check::Property::new("fy", 256);
//!     while p.next_case() {
//!         let slip: f64 = p.uniform("slip", -0.3..0.3, true);
//!         let tyre: Tyre = p.around("tyre", Tyre::NOMINAL, true);
//!         let n: usize = ..;                       // given: not differentiated
//!         p.gradient((slip, tyre), |x| fy(x.0, &x.1, n), |x, v| fy_jvp(..), |x, w| fy_vjp(..));
//!     }
//! }
//! ```
//!
//! A value that is a half-open range draws every scalar from it; any other
//! expression is the argument's value, with the scalars whose fields
//! declare `#[tangent(range = ..)]` drawn from those; an argument left out
//! is drawn wholly from its fields' ranges (the runner says which field has
//! none). Arguments that are not differentiated need a value.

use crate::attr::Check;
use crate::errors::Errors;
use crate::naming;
use crate::sig::Sig;
use proc_macro2::TokenStream;
use quote::{format_ident, quote};

/// The most differentiated arguments a check packs (the largest tuple
/// `Tangent` is implemented for).
const MAX_SLOTS: usize = 8;

pub fn emit(item: &syn::ItemFn, sig: &Sig, check: &Check, errs: &mut Errors) -> TokenStream {
    emit_guarded(item, sig, check, None, errs)
}

/// The property test of the value function of `option` (option.rs): a
/// point where `option` has no result is skipped, and a test that skipped
/// most of its points fails (it would not have looked at a derivative).
pub fn emit_guarded(
    item: &syn::ItemFn,
    sig: &Sig,
    check: &Check,
    option: Option<&syn::Ident>,
    errs: &mut Errors,
) -> TokenStream {
    let f = &sig.name;
    if sig.assoc {
        errs.push(
            check.span,
            "`check(..)` writes a `#[test]` beside the function, and no test can stand in an \
             `impl`: put it on a free function that calls the method, or drive \
             `adrift::check::Property` from a test of your own",
        );
        return TokenStream::new();
    }
    if !item.sig.generics.params.is_empty() {
        errs.push_spanned(
            &item.sig.generics,
            "`check(..)` needs concrete types, and this function is generic: drive \
             `adrift::check::Property` from a test with the parameters chosen",
        );
        return TokenStream::new();
    }
    for (name, _) in &check.values {
        if !sig.args.iter().any(|a| a.name == *name) {
            errs.push(
                name.span(),
                format!(
                    "`{name}` is not an argument of `{f}`; `check(..)` takes its arguments \
                     (`{}`) and `cases = n`",
                    sig.args
                        .iter()
                        .map(|a| a.name.to_string())
                        .collect::<Vec<_>>()
                        .join("`, `")
                ),
            );
        }
    }
    let p = format_ident!("__adrift_property");
    let mut slices = false;
    let mut fixed_len: Option<TokenStream> = None;
    let mut draws = Vec::new();
    let mut slots = Vec::new();
    for a in &sig.args {
        let (name, ty) = (&a.name, &a.ty);
        let label = name.to_string();
        let given = check.values.iter().find(|(n, _)| n == name).map(|(_, e)| e);
        let slot = a.is_diff() && !a.constant;
        if slot {
            slots.push(a);
        }
        if let crate::sig::Shape::Slice(_) = a.shape {
            // A slice is drawn as an array of each length the test runs.
            let elem = crate::sig::slice_elem(ty).expect("a slice argument has an element type");
            let arr = quote!([#elem; __ADRIFT_LEN]);
            // A slice given whole (`&TABLE`, `[..]`) fixes the length of
            // every drawn slice: the check runs at that length alone.
            if let Some(e) = given
                && let Some(inner) = whole(e)
                && fixed_len.is_none()
            {
                fixed_len = Some(quote!({ (#inner).len() }));
            }
            let value = match given {
                Some(e) if !slot && range(e).is_some() => {
                    errs.push_spanned(
                        e,
                        format!(
                            "`{name}` is constant: give it the slice the check holds \
                             (`{name} = &TABLE`), not a range"
                        ),
                    );
                    continue;
                }
                Some(e) if !slot => {
                    draws.push(if is_vec(a) {
                        quote!(let #name: ::std::vec::Vec<#elem> = (#e)[..].to_vec();)
                    } else {
                        quote!(let #name: &[#elem] = &(#e)[..];)
                    });
                    continue;
                }
                Some(e) => match range(e) {
                    Some((lo, hi)) => {
                        quote!(#p.uniform::<#arr>(#label, (#lo) as f64..(#hi) as f64, true))
                    }
                    // The whole slice: drawn around it.
                    None if whole(e).is_some() => quote!(#p.around::<#arr>(
                        #label,
                        ::adrift::__private::array_from(&(#e)[..]),
                        true
                    )),
                    // An element: each element drawn around it.
                    None => quote!(#p.around::<#arr>(#label, [#e; __ADRIFT_LEN], true)),
                },
                None if !slot => {
                    errs.push(
                        check.span,
                        format!("`check(..)` needs a value for `{name}`, which is constant: `check({name} = &TABLE)`"),
                    );
                    continue;
                }
                None => quote!(#p.declared::<#arr>(#label, true)),
            };
            draws.push(quote!(let #name: #arr = #value;));
            slices = true;
            continue;
        }
        let value = match given {
            _ if !a.is_diff() => match given {
                Some(e) if range(e).is_none() => quote!(#e),
                Some(e) => {
                    let example = if a.shape == crate::sig::Shape::Bool {
                        "true"
                    } else {
                        "3"
                    };
                    errs.push_spanned(
                        e,
                        format!(
                            "`{name}` is not differentiated: give it one value, which the check \
                             holds (`{name} = {example}`)"
                        ),
                    );
                    continue;
                }
                None => {
                    errs.push(
                        check.span,
                        format!(
                            "`check(..)` needs a value for `{name}`, which is not differentiated: \
                             `check({name} = ..)`"
                        ),
                    );
                    continue;
                }
            },
            Some(e @ (syn::Expr::Tuple(_) | syn::Expr::Array(_))) if component_ranges(e) => {
                errs.push_spanned(
                    e,
                    format!(
                        "`check(..)` takes one range for every scalar of `{name}` \
                         (`{name} = 0.3..0.7`); ranges of their own per component go on a \
                         struct's fields, `#[tangent(range = lo..hi)]`"
                    ),
                );
                continue;
            }
            Some(e) => match range(e) {
                Some((lo, hi)) => {
                    quote!(#p.uniform::<#ty>(#label, (#lo) as f64..(#hi) as f64, #slot))
                }
                None => quote!(#p.around::<#ty>(#label, #e, #slot)),
            },
            None => quote!(#p.declared::<#ty>(#label, #slot)),
        };
        draws.push(quote!(let #name: #ty = #value;));
    }
    if slots.is_empty() {
        errs.push(
            check.span,
            format!("`{f}` has no differentiated argument for `check(..)` to check"),
        );
        return TokenStream::new();
    }
    if slots.len() > MAX_SLOTS {
        errs.push(
            check.span,
            format!(
                "`check(..)` packs at most {MAX_SLOTS} differentiated arguments; gather some \
                 into an array or a struct with `#[derive(Tangent)]`"
            ),
        );
        return TokenStream::new();
    }
    if !errs.is_empty() {
        return TokenStream::new();
    }
    let (x, v, w) = (
        format_ident!("__adrift_x"),
        format_ident!("__adrift_v"),
        format_ident!("__adrift_w"),
    );
    let slot_tys: Vec<TokenStream> = slots
        .iter()
        .map(|a| match (&a.shape, crate::sig::slice_elem(&a.ty)) {
            (crate::sig::Shape::Slice(_), Some(e)) => quote!([#e; __ADRIFT_LEN]),
            _ => {
                let t = &a.ty;
                quote!(#t)
            }
        })
        .collect();
    let packed = quote!((#(#slot_tys,)*));
    let slot_names: Vec<&syn::Ident> = slots.iter().map(|a| &a.name).collect();
    // An argument as the closures pass it: a slot out of the packed point
    // (or direction), any other by its name, cloned (a passive value need
    // not be `Copy`).
    let pass = |from: &syn::Ident| -> Vec<TokenStream> {
        sig.args
            .iter()
            .map(|a| {
                let k = slots.iter().position(|s| s.name == a.name);
                let n = &a.name;
                match (k, a.by_ref) {
                    // A `&Vec<T>` drawn as an array: a `Vec` of it.
                    (Some(k), true) if is_vec(a) => {
                        let k = syn::Index::from(k);
                        quote!(&#from.#k.to_vec())
                    }
                    (Some(k), true) => {
                        let k = syn::Index::from(k);
                        quote!(&#from.#k)
                    }
                    (Some(k), false) if is_vec(a) => {
                        let k = syn::Index::from(k);
                        quote!(#from.#k.to_vec())
                    }
                    (Some(k), false) => {
                        let k = syn::Index::from(k);
                        quote!(#from.#k)
                    }
                    (None, true)
                        if matches!(a.shape, crate::sig::Shape::Slice(_)) && !is_vec(a) =>
                    {
                        quote!(#n)
                    }
                    (None, true) => quote!(&#n),
                    (None, false) => quote!(::std::clone::Clone::clone(&#n)),
                }
            })
            .collect()
    };
    let args = pass(&x);
    let tangents: Vec<TokenStream> = slots
        .iter()
        .enumerate()
        .map(|(k, a)| {
            let k = syn::Index::from(k);
            if is_vec(a) && a.by_ref {
                quote!(&#v.#k.to_vec())
            } else if is_vec(a) {
                quote!(#v.#k.to_vec())
            } else if a.by_ref {
                quote!(&#v.#k)
            } else {
                quote!(#v.#k)
            }
        })
        .collect();
    let r = &sig.ret;
    let (jvp, vjp) = (naming::jvp(f), naming::vjp(f));
    let test = naming::suffixed_pub(option.unwrap_or(f), "derivatives");
    let label = option.unwrap_or(f).to_string();
    let plain: Vec<TokenStream> = sig
        .args
        .iter()
        .map(|a| {
            let n = &a.name;
            if a.by_ref {
                quote!(&#n)
            } else {
                quote!(::std::clone::Clone::clone(&#n))
            }
        })
        .collect();
    let guard = option.map(|o| {
        quote! {
            if ::core::option::Option::is_none(&#o(#(#plain),*)) {
                #p.skip();
                continue;
            }
        }
    });
    let cases = match &check.cases {
        Some(n) => quote!(#n),
        None => quote!(::adrift::check::CASES),
    };
    let cfgs = item
        .attrs
        .iter()
        .filter(|a| a.path().is_ident("cfg") || a.path().is_ident("cfg_attr"));
    // The property loop: `cases` points, the companions against `f`; a
    // slice's `Vec` cotangent is read back as the array it was drawn as.
    // A `Vec` result is checked through a fixed weighting of its elements,
    // `Σ wₖ yₖ` (weights that differ per element, so a wrong element or a
    // swapped pair shows), with its primal compared bit for bit whole.
    let vec_result = crate::sig::slice_elem(r).is_some();
    let seed = if vec_result {
        quote!(::adrift::__private::weights(&__adrift_yf, *#w))
    } else {
        quote!(*#w)
    };
    let property = |cases: TokenStream, label: TokenStream| {
        let vjp_call = if slices {
            let cts = (0..slots.len()).map(|k| {
                let k = syn::Index::from(k);
                quote!(::adrift::__private::cotangent_of(&#x.#k, __adrift_ct.#k))
            });
            quote!({
                let (__adrift_y, __adrift_ct) = #vjp(#(#args,)* #seed);
                (__adrift_y, (#(#cts,)*))
            })
        } else {
            quote!(#vjp(#(#args,)* #seed))
        };
        let (f_call, jvp_call, vjp_call, r) = if vec_result {
            (
                quote!(::adrift::__private::weigh(&#f(#(#args),*))),
                quote!({
                    let (__adrift_yj, __adrift_dj) = #jvp(#(#args,)* #(#tangents),*);
                    ::adrift::__private::same_bits(&__adrift_yj, &#f(#(#args),*));
                    (::adrift::__private::weigh(&__adrift_yj), ::adrift::__private::weigh(&__adrift_dj))
                }),
                quote!({
                    let __adrift_yf = #f(#(#args),*);
                    let (__adrift_yv, __adrift_cv) = #vjp_call;
                    ::adrift::__private::same_bits(&__adrift_yv, &__adrift_yf);
                    (::adrift::__private::weigh(&__adrift_yv), __adrift_cv)
                }),
                quote!(f64),
            )
        } else {
            (
                quote!(#f(#(#args),*)),
                quote!(#jvp(#(#args,)* #(#tangents),*)),
                vjp_call,
                quote!(#r),
            )
        };
        quote! {
            let mut #p = ::adrift::check::Property::new(#label, #cases);
            while #p.next_case() {
                #(#draws)*
                #guard
                #p.gradient(
                    (#(#slot_names,)*),
                    |#x: &#packed| #f_call,
                    |#x: &#packed, #v: &#packed| #jvp_call,
                    |#x: &#packed, #w: &#r| #vjp_call,
                );
            }
        }
    };
    if let (false, Some(k)) = (slices, &check.min_len) {
        errs.push(
            k.span(),
            "`min_len` sets the shortest slice drawn, and this function takes no slice: drop it",
        );
    }
    // (Every length moved up so that the shortest is `min_len`.)
    let shift = match &check.min_len {
        Some(k) => k.base10_parse::<usize>().unwrap_or(1) - 1,
        None => 0,
    };
    if !slices {
        let body = property(cases, quote!(#label));
        return quote! {
            #(#cfgs)*
            #[cfg(test)]
            #[test]
            #[allow(non_snake_case, unused_variables, clippy::all)]
            fn #test() { #body }
        };
    }
    // Slices: the same test at several lengths (or the length of a slice
    // given whole), each slice drawn as an array of that length.
    let (lens, per): (Vec<TokenStream>, usize) = match &fixed_len {
        Some(n) => {
            let l = format!("{label} (slices of the given length)");
            (vec![quote!(__adrift_case::<#n>(#l);)], 1)
        }
        None => (
            SLICE_LENGTHS
                .iter()
                .map(|&n| n + shift)
                .map(|n| {
                    let l = format!("{label} (slices of {n})");
                    quote!(__adrift_case::<#n>(#l);)
                })
                .collect(),
            SLICE_LENGTHS.len(),
        ),
    };
    let body = property(quote!((#cases).div_ceil(#per)), quote!(label));
    quote! {
        #(#cfgs)*
        #[cfg(test)]
        #[test]
        #[allow(non_snake_case, unused_variables, clippy::all)]
        fn #test() {
            fn __adrift_case<const __ADRIFT_LEN: usize>(label: &'static str) { #body }
            #(#lens)*
        }
    }
}

/// The lengths a `check(..)` draws slices at: one element, a few, and
/// enough for a loop to run past its start and end cases.
const SLICE_LENGTHS: [usize; 4] = [1, 2, 3, 7];

/// A slice given whole, `&TABLE` or `[a, b, c]`: the expression whose
/// length it has.
fn whole(e: &syn::Expr) -> Option<&syn::Expr> {
    match e {
        syn::Expr::Paren(p) => whole(&p.expr),
        syn::Expr::Reference(r) => Some(&r.expr),
        a @ syn::Expr::Array(_) => Some(a),
        _ => None,
    }
}

/// A `&Vec<T>` argument, which the test draws as an array.
fn is_vec(a: &crate::sig::Arg) -> bool {
    matches!(a.shape, crate::sig::Shape::Slice(_)) && !matches!(a.ty, syn::Type::Slice(_))
}

/// A tuple or array of ranges, `(0.3..0.7, 1.0..2.0)`.
fn component_ranges(e: &syn::Expr) -> bool {
    let elems: Vec<&syn::Expr> = match e {
        syn::Expr::Tuple(t) => t.elems.iter().collect(),
        syn::Expr::Array(a) => a.elems.iter().collect(),
        _ => return false,
    };
    elems.iter().any(|e| range(e).is_some())
}

/// `lo..hi`, the form that draws from a range.
fn range(e: &syn::Expr) -> Option<(&syn::Expr, &syn::Expr)> {
    match e {
        syn::Expr::Range(syn::ExprRange {
            start: Some(lo),
            limits: syn::RangeLimits::HalfOpen(_),
            end: Some(hi),
            ..
        }) => Some((lo, hi)),
        _ => None,
    }
}

/// The `check(..)` of `f_jvp` under `order = 2`, so the second-order
/// companions (`f_jvp_jvp`, `f_jvp_vjp`) get the same property test: the
/// primal arguments as given, each tangent argument of `f_jvp` drawn from
/// `-1..1`.
pub fn second_order(c: &Check, sig: &Sig, jvp: &syn::ItemFn) -> TokenStream {
    let given = c.values.iter().map(|(n, e)| quote!(#n = #e));
    let tangents = jvp.sig.inputs.iter().filter_map(|a| match a {
        syn::FnArg::Typed(pt) => match &*pt.pat {
            syn::Pat::Ident(pi) if !sig.args.iter().any(|a| a.name == pi.ident) => Some(&pi.ident),
            _ => None,
        },
        syn::FnArg::Receiver(_) => None,
    });
    let cases = c.cases.as_ref().map(|n| quote!(cases = #n));
    quote!(check(#(#given,)* #(#tangents = -1.0..1.0,)* #cases))
}
