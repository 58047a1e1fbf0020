//! Assembly of the generated functions.
//!
//! For `fn f(a: f64, p: &P, n: usize) -> R` the macro emits, next to `f`:
//! - `f_jvp(a, p, n, dot_a, dot_p) -> (R, R)`: forward mode;
//! - `f_pullback(a, p, n) -> (R, impl FnOnce(R) -> (f64, P))`: the forward
//!   sweep and a closure running the reverse sweep (it owns copies of the
//!   `&T` arguments it needs and borrows nothing);
//! - `f_vjp(a, p, n, bar_out) -> (R, (f64, P))`: reverse mode;
//! - hidden `f::jvp_full`, `f::pullback_full` (associated functions of a
//!   hidden struct `f`, see naming.rs): the same with a slot for *every*
//!   differentiable argument, also those marked constant. Other
//!   differentiable functions call these, so a `#[constant]` mark (an
//!   interface choice) never drops a derivative that a caller needs.
//!
//! A method (or any function in an annotated `impl`) gets the same
//! companions as associated functions beside it, each starting with
//! `let this = self;` (the body reads the receiver under that name), and
//! hidden `Type::__f_jvp_full` / `Type::__f_pullback_full` in place of the
//! struct (no struct can stand in an `impl`). Const parameters are repeated
//! on every companion.

use crate::activity;
use crate::ir::{Body, Origin};
use crate::naming::{self, Names};
use crate::render::Shadow;
use crate::sig::Sig;
use crate::{jvp, vjp};
use proc_macro2::{Span, TokenStream};
use quote::quote;
use syn::Ident;

const LINTS: &str = "#[allow(unused_variables, unused_mut, unused_parens, unused_assignments, non_snake_case, \
    unreachable_patterns, clippy::all, clippy::pedantic, clippy::nursery)]";

fn lints() -> TokenStream {
    LINTS.parse().expect("valid attribute")
}

/// Attributes of `f` that the companions must share (`cfg`).
fn shared_attrs(item: &syn::ItemFn) -> Vec<&syn::Attribute> {
    item.attrs
        .iter()
        .filter(|a| a.path().is_ident("cfg") || a.path().is_ident("cfg_attr"))
        .collect()
}

fn primal_params(sig: &Sig) -> Vec<TokenStream> {
    sig.args
        .iter()
        .enumerate()
        .map(|(i, a)| {
            let (n, t) = (&a.name, &a.ty);
            if i == 0
                && let Some(by_ref) = sig.receiver
            {
                // The body calls it `this` (see `prologue`).
                return if by_ref { quote!(&self) } else { quote!(self) };
            }
            if a.by_ref {
                quote!(#n: &#t)
            } else {
                quote!(#n: #t)
            }
        })
        .collect()
}

/// The arguments that get slots: differentiable, and not constant unless `full`.
fn slots(sig: &Sig, full: bool) -> Vec<usize> {
    (0..sig.args.len())
        .filter(|&i| sig.args[i].is_diff() && (full || !sig.args[i].constant))
        .collect()
}

fn tangent_params(sig: &Sig, slots: &[usize], names: &[Ident], full: bool) -> Vec<TokenStream> {
    slots
        .iter()
        .map(|&i| {
            let a = &sig.args[i];
            let (n, t) = (&names[i], &a.ty);
            if full && i == 0 && sig.receiver.is_some() {
                // A caller of `t.fy(..)` cannot see whether `fy` takes
                // `&self` or `self`: it passes the tangent as it holds it.
                return quote!(#n: impl ::adrift::__private::TangentArg<Self>);
            }
            match (&a.shape, crate::sig::slice_elem(t)) {
                // (A `&Vec<T>`'s tangent is any slice of its length.)
                (crate::sig::Shape::Slice(_), Some(e)) if a.by_ref => quote!(#n: &[#e]),
                _ if a.by_ref => quote!(#n: &#t),
                _ => quote!(#n: #t),
            }
        })
        .collect()
}

/// The cotangent types: an argument's own type, and `Vec<T>` for a slice
/// (the pullback gives a cotangent of the slice's length).
fn cotangent_types(sig: &Sig, slots: &[usize]) -> Vec<TokenStream> {
    slots
        .iter()
        .map(|&i| {
            let ty = &sig.args[i].ty;
            match crate::sig::slice_elem(ty) {
                Some(e) if matches!(sig.args[i].shape, crate::sig::Shape::Slice(_)) => {
                    quote!(::std::vec::Vec<#e>)
                }
                _ => quote!(#ty),
            }
        })
        .collect()
}

/// Generated names shared by the companions.
struct Fresh {
    arg_dots: Vec<Ident>,
    bar_out: Ident,
    y: Ident,
    pullback: Ident,
}

pub struct Out<'a> {
    pub item: &'a syn::ItemFn,
    pub sig: &'a Sig,
    /// `order = 2`: the public JVP calls public JVPs (see jvp.rs).
    pub order2: bool,
}

/// The companions, with the public JVP apart (second order differentiates it).
pub struct Companions {
    pub jvp: TokenStream,
    pub rest: TokenStream,
    /// `f_hvp` (with `order = 2`), which needs the second expansion.
    pub hvp: TokenStream,
}

/// Which companion: the public one (constant arguments have no slots) or
/// the chain-rule one (`full`).
#[derive(Clone, Copy)]
struct Kind {
    full: bool,
}

impl Out<'_> {
    /// `let this = self;` at the head of a method's companion, so the body
    /// reads the receiver as an ordinary argument; in a chain-rule JVP also
    /// the receiver's tangent, taken as the caller holds it.
    fn prologue(&self, full_jvp: bool, n: &Fresh) -> TokenStream {
        let Some(by_ref) = self.sig.receiver else {
            return TokenStream::new();
        };
        let this = &self.sig.args[0].name;
        let mut out = quote!(let #this = self;);
        if full_jvp {
            let d = &n.arg_dots[0];
            out.extend(if by_ref {
                quote!(let #d: &Self = &::adrift::__private::TangentArg::get(#d);)
            } else {
                quote!(let #d: Self = ::adrift::__private::TangentArg::get(#d);)
            });
        }
        out
    }

    /// How a companion names a sibling: `Self::f_jvp` in an `impl`.
    fn sibling(&self, f: &Ident) -> TokenStream {
        // The generic arguments spelled out: a const parameter read only in
        // the body cannot be inferred from the arguments.
        let params: Vec<&Ident> = self
            .sig
            .generics
            .params
            .iter()
            .filter_map(|p| match p {
                syn::GenericParam::Const(c) => Some(&c.ident),
                syn::GenericParam::Type(t) => Some(&t.ident),
                syn::GenericParam::Lifetime(_) => None,
            })
            .collect();
        let turbofish = if params.is_empty() {
            TokenStream::new()
        } else {
            quote!(::<#(#params),*>)
        };
        if self.sig.assoc {
            quote!(Self::#f #turbofish)
        } else {
            quote!(#f #turbofish)
        }
    }

    fn attrs(&self, doc: Option<&str>) -> TokenStream {
        let cfgs = shared_attrs(self.item);
        let lints = lints();
        let doc = match doc {
            Some(d) => quote!(#[doc = #d]),
            None => quote!(#[doc(hidden)]),
        };
        quote!(#(#cfgs)* #doc #[inline] #lints)
    }

    fn vis(&self, k: Kind) -> TokenStream {
        // A free function's chain-rule companions are items of its hidden
        // struct, public there; a method's stand beside it with its own
        // visibility, which is none in a trait's `impl` (where a method may
        // be annotated on its own once the trait is).
        if k.full && !self.sig.assoc {
            quote!(pub)
        } else {
            let v = &self.sig.vis;
            quote!(#v)
        }
    }

    fn jvp_sig(&self, name: &Ident, k: Kind, n: &Fresh) -> TokenStream {
        let sig = self.sig;
        let f = &sig.name;
        let r = &sig.ret;
        let params = primal_params(sig);
        let tans = tangent_params(sig, &slots(sig, k.full), &n.arg_dots, k.full);
        let doc = format!(
            " Forward mode of `{f}`: returns `({f}(..), J·v)` for the tangents `dot_*` of its \
             differentiable arguments. Generated by `#[differentiable]`."
        );
        let attrs = self.attrs((!k.full).then_some(doc.as_str()));
        let vis = self.vis(k);
        let g = &self.sig.generics;
        quote!(#attrs #vis fn #name #g(#(#params,)* #(#tans),*) -> (#r, #r))
    }

    fn pullback_sig(&self, name: &Ident, k: Kind) -> TokenStream {
        let sig = self.sig;
        let f = &sig.name;
        let r = &sig.ret;
        let params = primal_params(sig);
        let cts = cotangent_types(sig, &slots(sig, k.full));
        let doc = format!(
            " The forward sweep of `{f}`'s reverse mode: returns `({f}(..), pullback)`, where \
             `pullback(bar_y)` returns `Jᵀ·bar_y`, the cotangents of the differentiable \
             arguments in order. The closure owns what it needs and borrows nothing. \
             Generated by `#[differentiable]`."
        );
        let attrs = self.attrs((!k.full).then_some(doc.as_str()));
        let vis = self.vis(k);
        let g = &sig.generics;
        // The closure's type depends on the const parameters (a tape `[_; N]`)
        // and holds values of the type parameters; it borrows nothing (a
        // slice it reads, it copies).
        let captured = sig.generics.params.iter().filter_map(|p| match p {
            syn::GenericParam::Const(c) => Some(&c.ident),
            syn::GenericParam::Type(t) => Some(&t.ident),
            syn::GenericParam::Lifetime(_) => None,
        });
        quote! {
            #attrs #vis fn #name #g(#(#params),*)
                -> (#r, impl ::core::ops::FnOnce(#r) -> (#(#cts,)*) + use<#(#captured),*>)
        }
    }

    fn jvp_fn(
        &self,
        name: &Ident,
        k: Kind,
        body: Option<(&Body, &Shadow)>,
        n: &Fresh,
    ) -> TokenStream {
        let head = self.jvp_sig(name, k, n);
        match body {
            Some((b, sh)) => {
                let act = activity::analyse(b, &seeds(b, &slots(self.sig, k.full)));
                let code = jvp::body(b, &act, sh, self.order2 && !k.full);
                let mut pro = self.prologue(k.full, n);
                pro.extend(linalg_scope(b));
                // A slice's tangent has its length. (Not in a JVP that
                // `order = 2` differentiates again: its body stays the
                // supported subset.)
                let lengths = slots(self.sig, k.full).into_iter().filter_map(|i| {
                    let a = &self.sig.args[i];
                    if self.order2 || !matches!(a.shape, crate::sig::Shape::Slice(_)) {
                        return None;
                    }
                    let (x, d, label) = (&a.name, &n.arg_dots[i], a.name.to_string());
                    Some(quote!(::adrift::__private::same_length(#x.len(), #d.len(), #label);))
                });
                quote!(#head { #pro #(#lengths)* #code })
            }
            None => quote!(#head { ::core::unimplemented!() }),
        }
    }

    fn pullback_fn(
        &self,
        name: &Ident,
        k: Kind,
        body: Option<(&Body, &Shadow)>,
        n: &Fresh,
        names: &mut Names,
    ) -> TokenStream {
        let head = self.pullback_sig(name, k);
        let s = slots(self.sig, k.full);
        let r = &self.sig.ret;
        match body {
            Some((b, sh)) => {
                let act = activity::analyse(b, &seeds(b, &s));
                let code = vjp::body(b, &act, sh, names, &s, r, &n.bar_out);
                let mut pro = self.prologue(false, n);
                pro.extend(linalg_scope(b));
                quote!(#head { #pro #code })
            }
            None => {
                let cts = cotangent_types(self.sig, &s);
                quote! {
                    #[allow(unreachable_code)]
                    #head {
                        (::core::unimplemented!(), move |_: #r| -> (#(#cts,)*) { ::core::unimplemented!() })
                    }
                }
            }
        }
    }

    fn vjp_fn(&self, n: &Fresh) -> TokenStream {
        let sig = self.sig;
        let g = &sig.generics;
        let f = &sig.name;
        let r = &sig.ret;
        let params = primal_params(sig);
        let cts = cotangent_types(sig, &slots(sig, false));
        let (name, pb) = (naming::vjp(f), self.sibling(&naming::pullback(f)));
        let args = sig.args.iter().map(|a| &a.name);
        let pro = self.prologue(false, n);
        let doc = format!(
            " Reverse mode of `{f}`: returns `({f}(..), Jᵀ·bar_out)`, the cotangents of its \
             differentiable arguments in order (always a tuple). Generated by `#[differentiable]`."
        );
        let attrs = self.attrs(Some(&doc));
        let vis = &sig.vis;
        let (y, pullback, bar_out) = (&n.y, &n.pullback, &n.bar_out);
        // A `Vec` result takes one cotangent element per element.
        let length = crate::sig::slice_elem(r)
            .map(|_| quote!(::adrift::__private::same_cotangent_length(#bar_out.len(), #y.len());));
        quote! {
            #attrs #vis fn #name #g(#(#params,)* #bar_out: #r) -> (#r, (#(#cts,)*)) {
                #pro
                let (#y, #pullback) = #pb(#(#args),*);
                #length
                (#y, #pullback(#bar_out))
            }
        }
    }

    /// The chain-rule companions, inside `impl f { .. }` of a hidden struct.
    fn chain(&self, body: Option<(&Body, &Shadow)>, n: &Fresh, names: &mut Names) -> TokenStream {
        let sig = self.sig;
        let f = &sig.name;
        let any_const = sig.args.iter().any(|a| a.is_diff() && a.constant);
        let full = Kind { full: true };
        let (jf, pf) = if sig.assoc {
            (naming::method_jvp_full(f), naming::method_pullback_full(f))
        } else {
            (naming::jvp_full(), naming::pullback_full())
        };
        let fns = if any_const {
            let j = self.jvp_fn(&jf, full, body, n);
            let p = self.pullback_fn(&pf, full, body, n, names);
            quote!(#j #p)
        } else {
            // Without constant arguments the public companions are complete.
            let args: Vec<&Ident> = sig.args.iter().map(|a| &a.name).collect();
            let targs = slots(sig, true).into_iter().map(|i| &n.arg_dots[i]);
            let (j, p) = (
                self.sibling(&naming::jvp(f)),
                self.sibling(&naming::pullback(f)),
            );
            let jh = self.jvp_sig(&jf, full, n);
            let ph = self.pullback_sig(&pf, full);
            let (jpro, ppro) = (self.prologue(true, n), self.prologue(false, n));
            quote! {
                #jh { #jpro #j(#(#args,)* #(#targs),*) }
                #ph { #ppro #p(#(#args),*) }
            }
        };
        if sig.assoc {
            // Beside the function in its `impl`: `Tyre::__fy_jvp_full`.
            if self.order2 || sig.args.is_empty() {
                return fns;
            }
            let stand_ins = self.order1_method_stand_ins();
            return quote!(#fns #stand_ins);
        }
        let vis = &sig.vis;
        let cfgs = shared_attrs(self.item);
        // (A function without arguments has nothing to differentiate a JVP by.)
        let second = if self.order2 || sig.args.is_empty() {
            TokenStream::new()
        } else {
            self.order1_stand_in()
        };
        quote! {
            #(#cfgs)*
            #[doc(hidden)]
            #[allow(non_camel_case_types, dead_code)]
            #vis struct #f {}
            #(#cfgs)*
            impl #f { #fns }
            #second
        }
    }

    /// An `order = 2` caller differentiates `f_jvp` again and so calls
    /// `f_jvp::jvp_full`; for an order-1 `f` these stand-ins exist with the
    /// right arity and a bound nothing satisfies, so rustc's error at the call
    /// says to add `order = 2` to `f` (`adrift::__private::NeedsOrder2`).
    fn order1_stand_in(&self) -> TokenStream {
        let sig = self.sig;
        let f = &sig.name;
        let fj = naming::jvp(f);
        // `f_jvp`'s arguments: f's, then the tangents of f's slots; its own
        // tangents: one per differentiable argument of those.
        let n_slots = slots(sig, false).len();
        let n_prim = sig.args.len() + n_slots;
        let n_tan = sig.args.iter().filter(|a| a.is_diff()).count() + n_slots;
        // (Both bounded: an unbounded `!` stand-in would add a "type
        // annotations needed" error at the call.)
        let stub = |name: Ident, n: usize, bound: bool| {
            let tys: Vec<Ident> = (0..n).map(|i| quote::format_ident!("A{}", i)).collect();
            let args: Vec<Ident> = (0..n).map(|i| quote::format_ident!("a{}", i)).collect();
            let Some((t0, rest)) = tys.split_first() else {
                return TokenStream::new();
            };
            let b = bound.then(|| quote!(: ::adrift::__private::NeedsOrder2<#f>));
            quote! {
                pub fn #name<#t0 #b, #(#rest),*>(#(#args: #tys),*) -> ! {
                    loop {}
                }
            }
        };
        let j = stub(naming::jvp_full(), n_prim + n_tan, true);
        let p = stub(naming::pullback_full(), n_prim, true);
        let vis = &sig.vis;
        let cfgs = shared_attrs(self.item);
        quote! {
            #(#cfgs)*
            #[doc(hidden)]
            #[allow(non_camel_case_types, dead_code)]
            #vis struct #fj {}
            #(#cfgs)*
            #[allow(clippy::all, unused_variables)]
            impl #fj { #j #p }
        }
    }

    /// The stand-ins of an order-1 associated function, beside it in its
    /// `impl` or trait: an `order = 2` caller of `t.fy(..)` calls
    /// `t.__fy_jvp_jvp_full(..)`, which these give with a bound nothing
    /// satisfies (`adrift::__private::MethodNeedsOrder2`), so the error at
    /// the call says to add `order = 2`. They return `!`, which is how a
    /// trait's impls know to leave them to the trait (methods.rs).
    fn order1_method_stand_ins(&self) -> TokenStream {
        let sig = self.sig;
        let f = &sig.name;
        let fj = naming::jvp(f);
        let n_slots = slots(sig, false).len();
        let recv = usize::from(sig.receiver.is_some());
        let n_prim = sig.args.len() + n_slots - recv;
        let n_tan = sig.args.iter().filter(|a| a.is_diff()).count() + n_slots;
        let stub = |name: Ident, n: usize| {
            let tys: Vec<Ident> = (0..n).map(|i| quote::format_ident!("A{}", i)).collect();
            let args: Vec<Ident> = (0..n).map(|i| quote::format_ident!("a{}", i)).collect();
            let Some((t0, rest)) = tys.split_first() else {
                return TokenStream::new();
            };
            let this = sig.receiver.map(|_| quote!(&self,));
            quote! {
                #[doc(hidden)]
                #[allow(clippy::all, unused_variables, non_snake_case)]
                fn #name<#t0: ::adrift::__private::MethodNeedsOrder2<Self>, #(#rest),*>(
                    #this #(#args: #tys),*
                ) -> ! {
                    loop {}
                }
            }
        };
        let j = stub(naming::method_jvp_full(&fj), n_prim + n_tan);
        let p = stub(naming::method_pullback_full(&fj), n_prim);
        quote!(#j #p)
    }

    /// The companions of a function with hand-written rules: `f_jvp` and
    /// `f_vjp` forward to them (unless they are those very names), the
    /// pullback calls the reverse rule when the cotangent arrives, and the
    /// chain-rule companions make calls from other differentiable functions
    /// go through the rules.
    pub fn custom_companions(&self, c: &crate::attr::Custom, names: &mut Names) -> TokenStream {
        let sig = self.sig;
        let g = &sig.generics;
        let f = &sig.name;
        let r = &sig.ret;
        let span = Span::call_site();
        let arg_dots: Vec<Ident> = sig.args.iter().map(|a| names.dot(&a.name)).collect();
        let n = Fresh {
            arg_dots,
            bar_out: names.fresh("bar_out", span),
            y: names.fresh("y", span),
            pullback: names.fresh("pullback", span),
        };
        let public = Kind { full: false };
        let full = Kind { full: true };
        let s = slots(sig, true);
        let args: Vec<&Ident> = sig.args.iter().map(|a| &a.name).collect();
        let targs: Vec<&Ident> = s.iter().map(|&i| &n.arg_dots[i]).collect();
        let (jr, vr) = (&c.jvp, &c.vjp);
        let (jn, vn, pn) = (naming::jvp(f), naming::vjp(f), naming::pullback(f));
        let mut out = TokenStream::new();
        if !jr.is_ident(&jn) {
            let h = self.jvp_sig(&jn, public, &n);
            out.extend(quote!(#h { #jr(#(#args,)* #(#targs),*) }));
        }
        let bar_out = &n.bar_out;
        if !vr.is_ident(&vn) {
            let params = primal_params(sig);
            let cts = cotangent_types(sig, &s);
            let doc = format!(" Reverse mode of `{f}` by its hand-written rule.");
            let attrs = self.attrs(Some(&doc));
            let vis = &sig.vis;
            out.extend(quote! {
                #attrs #vis fn #vn #g(#(#params,)* #bar_out: #r) -> (#r, (#(#cts,)*)) {
                    #vr(#(#args,)* #bar_out)
                }
            });
        }
        // The pullback owns copies of the `&T` arguments (a slice's in a
        // `Vec`) and calls the reverse rule when the cotangent arrives.
        let owned = sig.args.iter().filter(|a| a.by_ref).map(|a| {
            let n = &a.name;
            if matches!(a.shape, crate::sig::Shape::Slice(_)) {
                quote!(let #n = <[_]>::to_vec(#n);)
            } else {
                quote!(let #n = *#n;)
            }
        });
        let call_args = sig.args.iter().map(|a| {
            let n = &a.name;
            if a.by_ref { quote!(&#n) } else { quote!(#n) }
        });
        let ph = self.pullback_sig(&pn, public);
        let y = &n.y;
        let prim_args = &args;
        let fp = self.sibling(f);
        out.extend(quote! {
            #ph {
                let #y = #fp(#(#prim_args),*);
                #(#owned)*
                (#y, move |#bar_out: #r| #vr(#(#call_args,)* #bar_out).1)
            }
        });
        let (jf, pf) = if sig.assoc {
            (naming::method_jvp_full(f), naming::method_pullback_full(f))
        } else {
            (naming::jvp_full(), naming::pullback_full())
        };
        let jh = self.jvp_sig(&jf, full, &n);
        let ph = self.pullback_sig(&pf, full);
        let pnp = self.sibling(&pn);
        if sig.assoc {
            out.extend(quote! {
                #jh { #jr(#(#args,)* #(#targs),*) }
                #ph { #pnp(#(#args),*) }
            });
            return out;
        }
        let vis = &sig.vis;
        let cfgs = shared_attrs(self.item);
        out.extend(quote! {
            #(#cfgs)*
            #[doc(hidden)]
            #[allow(non_camel_case_types, dead_code)]
            #vis struct #f {}
            #(#cfgs)*
            impl #f {
                #jh { #jr(#(#args,)* #(#targs),*) }
                #ph { #pn(#(#args),*) }
            }
        });
        out
    }

    /// All companions; `body` is `None` when lowering failed (stubs keep the
    /// signatures, so one error does not cascade into "cannot find f_jvp").
    pub fn companions(&self, body: Option<&Body>, names: &mut Names) -> Companions {
        let f = &self.sig.name;
        // Names are allocated once and shared by all companions, so each
        // reads `dot_x`, not `dot_x_3`.
        let sh = body.map(|b| Shadow::new(b, names));
        let arg_dots = match &sh {
            Some(sh) => sh.dot[..self.sig.args.len()].to_vec(),
            None => self.sig.args.iter().map(|a| names.dot(&a.name)).collect(),
        };
        let span = Span::call_site();
        let n = Fresh {
            arg_dots,
            bar_out: names.fresh("bar_out", span),
            y: names.fresh("y", span),
            pullback: names.fresh("pullback", span),
        };
        let bs = body.zip(sh.as_ref());
        let public = Kind { full: false };
        let jvp = self.jvp_fn(&naming::jvp(f), public, bs, &n);
        let mut out = TokenStream::new();
        out.extend(self.pullback_fn(&naming::pullback(f), public, bs, &n, names));
        out.extend(self.vjp_fn(&n));
        out.extend(self.chain(bs, &n, names));
        let hvp = if self.order2 {
            self.hvp_fn(&n)
        } else {
            TokenStream::new()
        };
        Companions {
            jvp,
            rest: out,
            hvp,
        }
    }

    /// `f_hvp(x.., v.., w) -> (f(x), H_w·v)`: the derivative of `wᵀ J(x) v`
    /// with respect to x (for a scalar `f` and `w = 1`, the Hessian times
    /// `v`), by reverse mode over the forward mode (`f_jvp_vjp`).
    fn hvp_fn(&self, n: &Fresh) -> TokenStream {
        let sig = self.sig;
        let g = &sig.generics;
        let f = &sig.name;
        let r = &sig.ret;
        let s = slots(sig, false);
        let params = primal_params(sig);
        let tans = tangent_params(sig, &s, &n.arg_dots, false);
        let cts = cotangent_types(sig, &s);
        // (A method's receiver is `self` here: no prologue names it.)
        let args = sig.args.iter().enumerate().map(|(i, a)| {
            if i == 0 && sig.receiver.is_some() {
                quote!(self)
            } else {
                let n = &a.name;
                quote!(#n)
            }
        });
        let dots = s.iter().map(|&i| &n.arg_dots[i]);
        let picks = (0..s.len()).map(syn::Index::from);
        let jv = self.sibling(&naming::vjp(&naming::jvp(f)));
        let hvp = naming::suffixed_pub(f, "hvp");
        let w = &n.bar_out;
        let doc = format!(
            " Second order of `{f}`: returns `({f}(..), H_w·v)`, the derivative of `wᵀ·J·v` \
             with respect to each differentiable argument — for a scalar `{f}` and `w = 1.0`, \
             the Hessian-vector product. Generated by `#[differentiable(order = 2)]`."
        );
        let attrs = self.attrs(Some(&doc));
        let vis = &sig.vis;
        quote! {
            #attrs #vis fn #hvp #g(#(#params,)* #(#tans,)* #w: #r) -> (#r, (#(#cts,)*)) {
                let ((y, _), cts) = #jv(#(#args,)* #(#dots,)* (<#r as ::adrift::Tangent>::zero(), #w));
                (y, (#(cts.#picks,)*))
            }
        }
    }
}

/// nalgebra's answers to the companion names of its methods, in scope
/// where a body calls such a method on a value of unseen type.
fn linalg_scope(b: &Body) -> TokenStream {
    if !crate::linalg::calls_named_methods(b) {
        return TokenStream::new();
    }
    quote!(
        #[allow(unused_imports)]
        use ::adrift::__private::linalg_methods::*;
    )
}

fn seeds(b: &Body, slots: &[usize]) -> Vec<bool> {
    b.vars
        .iter()
        .map(|v| matches!(v.origin, Origin::Arg(i) if slots.contains(&i)))
        .collect()
}
