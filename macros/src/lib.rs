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
mod check;
mod closure;
mod deferred;
mod derive;
mod emit;
mod errors;
mod exits;
mod expr;
mod fence;
mod ir;
mod iter;
mod jvp;
mod linalg;
mod loops;
mod lower;
mod methods;
mod module;
mod naming;
mod option;
mod render;
mod rules;
mod sequence;
mod sig;
mod vecs;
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
/// struct whose fields are all `Tangent`. A field may carry
/// `#[tangent(range = lo..hi)]`, the range property checks draw it from.
#[proc_macro_derive(Tangent, attributes(tangent))]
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
    match syn::parse2::<syn::ItemFn>(item.clone()) {
        Ok(f) => expand_fn(attr, f, false, false),
        Err(e) => match syn::parse2::<syn::ItemImpl>(item.clone()) {
            Ok(i) => methods::expand_impl(attr, i),
            Err(_) => match syn::parse2::<syn::ItemTrait>(item.clone()) {
                Ok(t) => methods::expand_trait(attr, t),
                Err(_) if syn::parse2::<syn::ItemMod>(item.clone()).is_ok() => {
                    let m = syn::parse2::<syn::ItemMod>(item).expect("parsed above");
                    module::expand_mod(attr, m)
                }
                Err(_) => {
                    let mut e2 = syn::Error::new(
                        e.span(),
                        "`#[differentiable]` applies to a function `fn f(x: f64, ..) -> R { .. }`, \
                         a method, an `impl` block, a trait or an inline `mod`",
                    );
                    e2.combine(e);
                    e2.to_compile_error()
                }
            },
        },
    }
}

/// The expansion of one function; `in_impl` when it stands in an `impl`
/// block annotated as a whole; `declared` for a trait's required method,
/// whose body is not read (the companions' signatures are what is wanted).
pub(crate) fn expand_fn(
    attr: proc_macro2::TokenStream,
    mut item: syn::ItemFn,
    in_impl: bool,
    declared: bool,
) -> proc_macro2::TokenStream {
    // `-> Option<R>`: through its value function (option.rs).
    if !declared && let Some(r) = option::payload(&item.sig.output) {
        let r = r.clone();
        return option::expand(attr, item, &r, in_impl);
    }
    let mut errs = errors::Errors::default();
    let attr = match attr::parse(attr) {
        Ok(a) => a,
        Err(e) => {
            errs.extend(e);
            attr::Attr::default()
        }
    };
    let mut names = naming::Names::new(&item);
    let cx = sig::Context {
        in_impl,
        this: names.fresh("this", proc_macro2::Span::call_site()),
    };
    let sig = sig::analyse(&item, &attr, &cx, &mut errs);
    // `#[constant]` marks are ours; the emitted `f` must not carry them.
    for input in item.sig.inputs.iter_mut() {
        match input {
            syn::FnArg::Typed(pt) => pt.attrs.retain(|a| !a.path().is_ident("constant")),
            syn::FnArg::Receiver(r) => r.attrs.retain(|a| !a.path().is_ident("constant")),
        }
    }
    if let Some(custom) = &attr.custom {
        // Hand-written derivatives: the body is not read.
        if attr.order2 {
            errs.push(
                custom.span,
                "`order = 2` with `custom(..)` is not supported: hand-written rules are first \
                 order; drop `order = 2`, or `custom(..)` to let the macro differentiate the body \
                 twice",
            );
        }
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
                if let Some(c) = &attr.check {
                    out.extend(check::emit(&item, s, c, &mut errs));
                }
            }
        }
        if let Some(e) = errs.combined() {
            out.extend(e.to_compile_error());
        }
        return out;
    }
    let mut block = match &sig {
        Some(s) if s.receiver.is_some() => sig::rename_self(&item.block, &cx.this),
        _ => (*item.block).clone(),
    };
    // A value taken out of a call's `Option`: a decision and a call of the
    // callee's value function (option.rs).
    option::rewrite_calls(&mut block);
    let mut body = match &sig {
        Some(s) if errs.is_empty() && !declared => lower::lower(s, &block, &mut names, &mut errs),
        _ => None,
    };
    // (The second-order companions differentiate the JVP, whose `Vec`
    // tangents they do not take yet.)
    if let (true, Some(b)) = (attr.order2, &body)
        && let Some(span) = vecs::first_vec(b)
    {
        errs.push(
            span,
            "`Vec` locals and results are first order: drop `order = 2`, or use fixed-size arrays \
             `[f64; N]` in this function",
        );
        body = None;
    }
    let mut out = quote::quote!(#item);
    if let Some(s) = &sig {
        let e = emit::Out {
            item: &item,
            sig: s,
            order2: attr.order2,
        };
        let c = e.companions(body.as_ref(), &mut names);
        // (Not again if the JVP already carries an error: one message.)
        let failed = c.jvp.to_string().contains("compile_error");
        if attr.order2 && (body.is_some() || declared) && !failed {
            // Second order: the JVP is itself a differentiable function.
            match syn::parse2::<syn::ItemFn>(c.jvp.clone()) {
                Ok(j) => {
                    let inner = attr
                        .check
                        .as_ref()
                        .map_or_else(proc_macro2::TokenStream::new, |c| {
                            check::second_order(c, s, &j)
                        });
                    out.extend(expand_fn(inner, j, s.assoc, declared));
                }
                Err(e) => out.extend(e.to_compile_error()),
            }
            out.extend(c.hvp);
        } else {
            out.extend(c.jvp);
        }
        out.extend(c.rest);
        if let Some(c) = &attr.check
            && body.is_some()
        {
            out.extend(check::emit(&item, s, c, &mut errs));
        }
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
