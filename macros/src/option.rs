//! `Option` in differentiable code: a function that may have no result (a
//! suspension's instantaneous centre, a slip found by a Newton solve that
//! may not converge). `None` is a decision; the derivative is that of the
//! `Some` value.
//!
//! `fn f(x..) -> Option<R>` is differentiated through its *value function*
//! `__f_some(x..) -> R`: the same body with `Some(e)` read as `e` and
//! `None` as a zero of `R`, wherever the body returns. The companions call
//! `f` itself for the result (so its primal is `f`'s, bit for bit) and the
//! value function's companions for the derivative:
//! - `f_jvp(x.., dot_x..) -> (Option<R>, Option<R>)`, the tangent `None`
//!   where the result is `None`;
//! - `f_vjp(x.., bar: R) -> (Option<R>, (bar_x..))`, zero cotangents where
//!   the result is `None`; `f_pullback` likewise.
//!
//! In the body of any differentiable function, the forms that take a value
//! out of a call's `Option` are rewritten to a decision on the call (`f(x)`
//! evaluated as it is, on the primal values) and a call of its value
//! function, which carries the derivative:
//! - `f(x)?` (in a function returning `Option`);
//! - `f(x).unwrap_or(d)`, `f(x).map(g).unwrap_or(d)`, `f(x).map_or(d, g)`;
//! - `if let Some(v) = f(x) { .. } else { .. }`;
//! - `match f(x) { Some(v) => .., None => .. }` (or `_ =>`);
//! - `let Some(v) = f(x) else { .. };`.
//!
//! A `let` typed as an integer or `bool`, an index, a condition and a
//! `match` scrutinee are decisions, read as written: there a plain helper's
//! `Option<usize>` is left alone (`let i: usize = segment(x).unwrap_or(0);`,
//! `if wet(x).unwrap_or(false) { .. }`).

use proc_macro2::TokenStream;
use quote::{format_ident, quote};
use syn::visit_mut::VisitMut;
use syn::{Expr, Stmt, Type};

/// `R` of a return type `Option<R>`.
pub fn payload(out: &syn::ReturnType) -> Option<&Type> {
    let syn::ReturnType::Type(_, ty) = out else {
        return None;
    };
    let Type::Path(tp) = &**ty else {
        return None;
    };
    let last = tp.path.segments.last()?;
    if last.ident != "Option" {
        return None;
    }
    let syn::PathArguments::AngleBracketed(a) = &last.arguments else {
        return None;
    };
    match a.args.first()? {
        syn::GenericArgument::Type(t) if a.args.len() == 1 => Some(t),
        _ => None,
    }
}

/// The name of `f`'s value function.
pub fn value_name(f: &syn::Ident) -> syn::Ident {
    format_ident!("__{}_some", f, span = f.span())
}

/// A zero of `R`, written from its type (`f64`, arrays and tuples of them).
fn zero(ty: &Type) -> Option<Expr> {
    match ty {
        Type::Path(p) if p.path.is_ident("f64") => Some(syn::parse_quote!(0.0)),
        Type::Array(a) => {
            let z = zero(&a.elem)?;
            let n = &a.len;
            Some(syn::parse_quote!([#z; #n]))
        }
        Type::Tuple(t) if !t.elems.is_empty() => {
            let zs: Option<Vec<Expr>> = t.elems.iter().map(zero).collect();
            let zs = zs?;
            Some(syn::parse_quote!((#(#zs,)*)))
        }
        Type::Paren(p) => zero(&p.elem),
        _ => None,
    }
}

/// The expansion of `fn f(..) -> Option<R>`.
pub fn expand(attr: TokenStream, item: syn::ItemFn, r: &Type, in_impl: bool) -> TokenStream {
    let f = &item.sig.ident;
    let refuse = |tokens: &dyn quote::ToTokens, msg: &str| {
        let e = syn::Error::new_spanned(tokens, msg).to_compile_error();
        let mut plain = item.clone();
        strip_constant(&mut plain);
        quote!(#plain #e)
    };
    if in_impl || item.sig.receiver().is_some() {
        return refuse(
            &item.sig.output,
            "a method returning `Option` is not supported yet: write it as a free function \
             taking the struct (`fn peak_slip(t: &Tyre) -> Option<f64>`)",
        );
    }
    if !item.sig.generics.params.is_empty() {
        return refuse(
            &item.sig.generics,
            "a generic function returning `Option` is not supported yet: write it for concrete \
             types",
        );
    }
    if let Ok(a) = crate::attr::parse(attr.clone()) {
        if a.order2 {
            return refuse(
                &item.sig.output,
                "`order = 2` on a function returning `Option` is not supported yet: put it on a \
                 function returning the value",
            );
        }
        if let Some(c) = &a.custom {
            return refuse(
                &c.jvp,
                "`custom(..)` on a function returning `Option` is not supported: give the rules \
                 to a function returning the value, and return `Option` from a caller",
            );
        }
    }
    let Some(zero) = zero(r) else {
        return refuse(
            r,
            "`Option<R>` is supported for `R` an `f64`, an array or a tuple of them: return a \
             struct's fields as an array, or its value and a separate validity test",
        );
    };
    // The value function: the body with `Some(e)` as `e`, `None` as zero.
    let mut value = item.clone();
    value.attrs.retain(|a| {
        a.path().is_ident("cfg") || a.path().is_ident("cfg_attr") || a.path().is_ident("allow")
    });
    value.attrs.push(syn::parse_quote!(#[doc(hidden)]));
    value.sig.ident = value_name(f);
    value.sig.output = syn::parse_quote!(-> #r);
    let mut body = (*item.block).clone();
    rewrite_calls(&mut body);
    Tails { zero: &zero }.visit_block_mut(&mut body);
    tail_block(&mut body, &zero);
    value.block = Box::new(body);
    // `check(..)` tests the value function where `f` has a result (it is
    // zero elsewhere): written here, with that guard.
    let (attr_rest, check) = split_check(&attr);
    // The value function's signature says which arguments have slots (the
    // wrappers' tangents and cotangents must be its own).
    let parsed = crate::attr::parse(attr_rest.clone()).unwrap_or_default();
    let cx = crate::sig::Context {
        in_impl: false,
        this: format_ident!("this"),
    };
    let mut sig_errs = crate::errors::Errors::default();
    let Some(sig) = crate::sig::analyse(&value, &parsed, &cx, &mut sig_errs) else {
        // (The value function's own expansion reports why.)
        let mut plain = item.clone();
        strip_constant(&mut plain);
        let value_expansion = crate::expand_fn(attr_rest, value, false, false);
        return quote!(#plain #value_expansion);
    };
    let mut check_test = TokenStream::new();
    if let Some(c) = &check {
        let mut errs = crate::errors::Errors::default();
        check_test = crate::check::emit_guarded(&value, &sig, c, Some(f), &mut errs);
        if let Some(e) = errs.combined() {
            check_test.extend(e.to_compile_error());
        }
    }
    let value_expansion = crate::expand_fn(attr_rest, value, false, false);

    // The companions of `f`, through the value function's.
    let mut primal = item.clone();
    strip_constant(&mut primal);
    let vis = &item.vis;
    let mut params = Vec::new();
    let mut names = Vec::new();
    let mut tangents = Vec::new();
    let mut tangent_names = Vec::new();
    let mut cotangents = Vec::new();
    for input in &item.sig.inputs {
        let syn::FnArg::Typed(pt) = input else {
            continue;
        };
        let syn::Pat::Ident(pi) = &*pt.pat else {
            return refuse(
                &pt.pat,
                "a function returning `Option` takes plain argument names (`x: f64`)",
            );
        };
        let name = &pi.ident;
        let ty = &pt.ty;
        params.push(quote!(#name: #ty));
        names.push(quote!(#name));
    }
    // A slice's cotangent is a `Vec` of its length: its zero is built from
    // the length, taken before the pullback (which borrows nothing).
    let mut zero_vals = Vec::new();
    let mut lengths = Vec::new();
    for a in sig.args.iter().filter(|a| a.is_diff() && !a.constant) {
        let (name, inner) = (&a.name, &a.ty);
        let dot = format_ident!("dot_{}", name);
        tangent_names.push(quote!(#dot));
        match crate::sig::slice_elem(inner) {
            Some(e) if matches!(a.shape, crate::sig::Shape::Slice(_)) => {
                tangents.push(if a.by_ref {
                    quote!(#dot: &[#e])
                } else {
                    quote!(#dot: #inner)
                });
                cotangents.push(syn::parse_quote!(::std::vec::Vec<#e>));
                let n = format_ident!("__adrift_len_{}", name);
                lengths.push(quote!(let #n = #name.len();));
                zero_vals.push(quote!(::std::vec![<#e as ::adrift::Tangent>::zero(); #n]));
            }
            _ => {
                tangents.push(if a.by_ref {
                    quote!(#dot: &#inner)
                } else {
                    quote!(#dot: #inner)
                });
                cotangents.push(inner.clone());
                zero_vals.push(quote!(<#inner as ::adrift::Tangent>::zero()));
            }
        }
    }
    let (jvp, vjp, pullback) = (
        crate::naming::jvp(f),
        crate::naming::vjp(f),
        crate::naming::pullback(f),
    );
    let v = value_name(f);
    let (vj, vv, vp) = (
        crate::naming::jvp(&v),
        crate::naming::vjp(&v),
        crate::naming::pullback(&v),
    );
    let zeros = quote!((#(#zero_vals,)*));
    let cfgs: Vec<&syn::Attribute> = item
        .attrs
        .iter()
        .filter(|a| a.path().is_ident("cfg") || a.path().is_ident("cfg_attr"))
        .collect();
    let lints = quote!(#[allow(unused_variables, clippy::all)]);
    let doc_jvp = format!(
        " Forward mode of `{f}`: `({f}(..), tangent)`, the tangent `None` where the result is `None`. \
         Generated by `#[differentiable]`."
    );
    let doc_vjp = format!(
        " Reverse mode of `{f}`: `({f}(..), cotangents)`, zero where the result is `None`. \
         Generated by `#[differentiable]`."
    );
    let doc_pb = format!(
        " The forward sweep of `{f}`'s reverse mode and its pullback (zero cotangents where the \
         result is `None`). Generated by `#[differentiable]`."
    );
    // `f::some`, the value function as callers reach it: a module named
    // like `f` (the value namespace holds `f` itself), so `use m::f;`
    // brings it too.
    let reexport = match vis {
        syn::Visibility::Inherited => quote!(pub(super)),
        v => quote!(#v),
    };
    quote! {
        #primal
        #value_expansion
        #check_test
        #(#cfgs)*
        #[doc(hidden)]
        #[allow(non_snake_case)]
        #vis mod #f {
            #reexport use super::#v as some;
        }
        #(#cfgs)* #[doc = #doc_jvp] #lints
        #vis fn #jvp(#(#params,)* #(#tangents),*) -> (::core::option::Option<#r>, ::core::option::Option<#r>) {
            let __adrift_y = #f(#(#names),*);
            match __adrift_y {
                ::core::option::Option::Some(_) => {
                    let (_, __adrift_d) = #vj(#(#names,)* #(#tangent_names),*);
                    (__adrift_y, ::core::option::Option::Some(__adrift_d))
                }
                ::core::option::Option::None => (__adrift_y, ::core::option::Option::None),
            }
        }
        #(#cfgs)* #[doc = #doc_vjp] #lints
        #vis fn #vjp(#(#params,)* __adrift_bar: #r) -> (::core::option::Option<#r>, (#(#cotangents,)*)) {
            let __adrift_y = #f(#(#names),*);
            match __adrift_y {
                ::core::option::Option::Some(_) => (__adrift_y, #vv(#(#names,)* __adrift_bar).1),
                ::core::option::Option::None => {
                    #(#lengths)*
                    (__adrift_y, #zeros)
                }
            }
        }
        #(#cfgs)* #[doc = #doc_pb] #lints
        #vis fn #pullback(#(#params),*)
            -> (::core::option::Option<#r>, impl ::core::ops::FnOnce(#r) -> (#(#cotangents,)*) + use<>)
        {
            let __adrift_y = #f(#(#names),*);
            let (_, __adrift_pb) = #vp(#(#names),*);
            let __adrift_live = __adrift_y.is_some();
            #(#lengths)*
            (__adrift_y, move |__adrift_bar: #r| if __adrift_live { __adrift_pb(__adrift_bar) } else { #zeros })
        }
    }
}

/// The attribute's options without `check(..)`, and its `check(..)`.
fn split_check(attr: &TokenStream) -> (TokenStream, Option<crate::attr::Check>) {
    use syn::parse::Parser;
    let Ok(metas) = syn::punctuated::Punctuated::<syn::Meta, syn::Token![,]>::parse_terminated
        .parse2(attr.clone())
    else {
        return (attr.clone(), None);
    };
    let (checks, rest): (Vec<syn::Meta>, Vec<syn::Meta>) =
        metas.into_iter().partition(|m| m.path().is_ident("check"));
    let check = checks
        .first()
        .and_then(|m| crate::attr::parse(quote!(#m)).ok())
        .and_then(|a| a.check);
    (quote!(#(#rest),*), check)
}

fn strip_constant(item: &mut syn::ItemFn) {
    for input in item.sig.inputs.iter_mut() {
        if let syn::FnArg::Typed(pt) = input {
            pt.attrs.retain(|a| !a.path().is_ident("constant"));
        }
    }
}

/// `return Some(e)` as `return e`, `return None` as `return zero`.
struct Tails<'a> {
    zero: &'a Expr,
}

impl VisitMut for Tails<'_> {
    fn visit_expr_mut(&mut self, e: &mut Expr) {
        if let Expr::Return(r) = e
            && let Some(v) = &mut r.expr
        {
            tail(v, self.zero);
        }
        // (A closure's `return` is its own.)
        if !matches!(e, Expr::Closure(_)) {
            syn::visit_mut::visit_expr_mut(self, e);
        }
    }
}

fn tail_block(b: &mut syn::Block, zero: &Expr) {
    if let Some(Stmt::Expr(e, None)) = b.stmts.last_mut() {
        tail(e, zero);
    }
}

/// A result in tail position as the value function's.
fn tail(e: &mut Expr, zero: &Expr) {
    match e {
        Expr::Call(c) if is_path(&c.func, "Some") && c.args.len() == 1 => {
            *e = c.args[0].clone();
        }
        Expr::Path(p) if p.path.is_ident("None") => *e = zero.clone(),
        Expr::If(i) => {
            tail_block(&mut i.then_branch, zero);
            if let Some((_, els)) = &mut i.else_branch {
                tail(els, zero);
            }
        }
        Expr::Match(m) => {
            for arm in &mut m.arms {
                tail(&mut arm.body, zero);
            }
        }
        Expr::Block(b) => tail_block(&mut b.block, zero),
        Expr::Paren(p) => tail(&mut p.expr, zero),
        // Another function's `Option`, passed on.
        Expr::Call(c) if option_call(c).is_some() => {
            let (is_some, value) = option_call(c).expect("checked");
            *e = syn::parse_quote!(if #is_some { #value } else { #zero });
        }
        _ => {}
    }
}

fn is_path(e: &Expr, name: &str) -> bool {
    matches!(e, Expr::Path(p) if p.path.is_ident(name))
}

/// For a call `g(args)` of a free function (not `Some`): the decision
/// `g(args).is_some()` and the call of its value function.
fn option_call(c: &syn::ExprCall) -> Option<(Expr, Expr)> {
    let Expr::Path(p) = &*c.func else {
        return None;
    };
    let last = p.path.segments.last()?;
    if p.path.is_ident("Some") || last.ident == "Some" || p.qself.is_some() {
        return None;
    }
    let is_some: Expr = syn::parse_quote!(::core::option::Option::is_some(&#c));
    // `g::some`, through the module named like `g` (see `expand`).
    let mut vp = p.clone();
    let span = last.ident.span();
    vp.path
        .segments
        .push(syn::PathSegment::from(syn::Ident::new("some", span)));
    let mut value = c.clone();
    value.func = Box::new(Expr::Path(vp));
    Some((is_some, Expr::Call(value)))
}

/// The test and the value of an `Option` the body takes a value out of:
/// a call of a differentiable function returning `Option`, or nalgebra's
/// `m.try_inverse()` (tested by `adrift::linalg::invertible`, read by
/// `.unwrap()`, which the linalg lowering differentiates).
fn option_value(e: &Expr) -> Option<(Expr, Expr)> {
    if let Expr::MethodCall(m) = crate::loops::strip(e)
        && m.method == "try_inverse"
        && m.args.is_empty()
    {
        let a = &m.receiver;
        return Some((
            syn::parse_quote!(::adrift::linalg::invertible(#a)),
            syn::parse_quote!(#a.try_inverse().unwrap()),
        ));
    }
    call_of(e).and_then(option_call)
}

fn call_of(e: &Expr) -> Option<&syn::ExprCall> {
    match e {
        Expr::Call(c) => Some(c),
        Expr::Paren(p) => call_of(&p.expr),
        _ => None,
    }
}

/// `Some(p)` as `p`.
fn some_pattern(p: &syn::Pat) -> Option<&syn::Pat> {
    match p {
        syn::Pat::TupleStruct(ts) if ts.path.is_ident("Some") && ts.elems.len() == 1 => {
            ts.elems.first()
        }
        _ => None,
    }
}

fn none_pattern(p: &syn::Pat) -> bool {
    match p {
        syn::Pat::Ident(pi) => pi.ident == "None" && pi.subpat.is_none(),
        syn::Pat::Path(pp) => pp.path.is_ident("None"),
        syn::Pat::Wild(_) => true,
        _ => false,
    }
}

/// Rewrites the forms that take a value out of a call's `Option` (module
/// docs), everywhere in `b`.
pub fn rewrite_calls(b: &mut syn::Block) {
    Calls.visit_block_mut(b);
}

struct Calls;

/// A `let` typed as an integer or `bool`: its value is a decision, read
/// as written (a plain helper's `Option<usize>` included).
fn decision_let(l: &syn::Local) -> bool {
    const PASSIVE: &[&str] = &[
        "bool", "usize", "isize", "u8", "u16", "u32", "u64", "u128", "i8", "i16", "i32", "i64",
        "i128",
    ];
    matches!(&l.pat, syn::Pat::Type(pt)
        if matches!(&*pt.ty, Type::Path(p)
            if p.path.get_ident().is_some_and(|i| PASSIVE.contains(&i.to_string().as_str()))))
}

impl VisitMut for Calls {
    fn visit_local_mut(&mut self, l: &mut syn::Local) {
        if !decision_let(l) {
            syn::visit_mut::visit_local_mut(self, l);
        }
    }

    fn visit_expr_index_mut(&mut self, i: &mut syn::ExprIndex) {
        // (An index is a decision: read as written.)
        self.visit_expr_mut(&mut i.expr);
    }

    fn visit_block_mut(&mut self, b: &mut syn::Block) {
        // `let Some(v) = g(x) else { .. };` as a decision and a binding.
        let mut out = Vec::with_capacity(b.stmts.len());
        for mut s in std::mem::take(&mut b.stmts) {
            // `g(x)?`: the test and the value before the statement.
            let mut hoist = Hoist {
                found: Vec::new(),
                next: out.len(),
            };
            hoist.visit_stmt_mut(&mut s);
            for (name, is_some, value) in hoist.found {
                // (`None`, as written: a value function reads it as zero.)
                out.push(syn::parse_quote!(if !#is_some { return None; }));
                out.push(syn::parse_quote!(let #name = #value;));
            }
            if let Stmt::Local(l) = &s
                && let Some(init) = &l.init
                && let Some((_, els)) = &init.diverge
                && let Some(p) = some_pattern(&l.pat)
                && let Some((is_some, value)) = option_value(&init.expr)
            {
                let els = els.clone();
                out.push(syn::parse_quote!(if !#is_some #els));
                out.push(syn::parse_quote!(let #p = #value;));
                continue;
            }
            out.push(s);
        }
        b.stmts = out;
        syn::visit_mut::visit_block_mut(self, b);
    }

    fn visit_expr_mut(&mut self, e: &mut Expr) {
        let rewritten: Option<Expr> = match &*e {
            // `g(x).unwrap_or(d)`, and `g(x).map(f).unwrap_or(d)`
            Expr::MethodCall(m) if m.method == "unwrap_or" && m.args.len() == 1 => {
                let d = &m.args[0];
                match &*m.receiver {
                    Expr::MethodCall(inner) if inner.method == "map" && inner.args.len() == 1 => {
                        let f = &inner.args[0];
                        option_value(&inner.receiver)
                                .map(|(is_some, value)| {
                                    syn::parse_quote!(if #is_some { { let __adrift_map = #f; __adrift_map(#value) } } else { #d })
                                })
                    }
                    r => option_value(r).map(
                        |(is_some, value)| syn::parse_quote!(if #is_some { #value } else { #d }),
                    ),
                }
            }
            // `g(x).map_or(d, f)`
            Expr::MethodCall(m) if m.method == "map_or" && m.args.len() == 2 => {
                let (d, f) = (&m.args[0], &m.args[1]);
                option_value(&m.receiver)
                        .map(|(is_some, value)| {
                            syn::parse_quote!(if #is_some { { let __adrift_map = #f; __adrift_map(#value) } } else { #d })
                        })
            }
            // `if let Some(v) = g(x) { A } else { B }`
            Expr::If(i) => {
                match &*i.cond {
                    Expr::Let(l) => some_pattern(&l.pat).zip(option_value(&l.expr)).map(
                        |(p, (is_some, value))| {
                            let mut then = i.then_branch.clone();
                            then.stmts.insert(0, syn::parse_quote!(let #p = #value;));
                            let mut out = i.clone();
                            out.cond = Box::new(is_some);
                            out.then_branch = then;
                            Expr::If(out)
                        },
                    ),
                    _ => None,
                }
            }
            // `match g(x) { Some(v) => A, None => B }`
            Expr::Match(m) if m.arms.len() == 2 && m.arms.iter().all(|a| a.guard.is_none()) => {
                let (some, none) = if some_pattern(&m.arms[0].pat).is_some() {
                    (&m.arms[0], &m.arms[1])
                } else {
                    (&m.arms[1], &m.arms[0])
                };
                match (some_pattern(&some.pat), none_pattern(&none.pat)) {
                    (Some(p), true) => option_value(&m.expr).map(|(is_some, value)| {
                        let (a, b) = (&some.body, &none.body);
                        syn::parse_quote!(if #is_some { let #p = #value; #a } else { #b })
                    }),
                    _ => None,
                }
            }
            _ => None,
        };
        if let Some(r) = rewritten {
            *e = r;
        }
        // A condition and a scrutinee are decisions, read as written (a
        // plain helper's `Option<bool>` there included); their bodies are
        // values.
        match e {
            Expr::If(i) if !matches!(&*i.cond, Expr::Let(_)) => {
                self.visit_block_mut(&mut i.then_branch);
                if let Some((_, els)) = &mut i.else_branch {
                    self.visit_expr_mut(els);
                }
            }
            Expr::While(w) => self.visit_block_mut(&mut w.body),
            Expr::Match(m) => {
                for arm in &mut m.arms {
                    self.visit_expr_mut(&mut arm.body);
                }
            }
            e => syn::visit_mut::visit_expr_mut(self, e),
        }
    }
}

/// The `g(x)?` of one statement that run whenever it does (not inside a
/// nested block, branch, loop, closure or the right of `&&`/`||`), each
/// replaced by a fresh local bound before the statement.
struct Hoist {
    found: Vec<(syn::Ident, Expr, Expr)>,
    next: usize,
}

impl VisitMut for Hoist {
    fn visit_expr_mut(&mut self, e: &mut Expr) {
        match e {
            Expr::Block(_)
            | Expr::If(_)
            | Expr::Match(_)
            | Expr::Closure(_)
            | Expr::Loop(_)
            | Expr::While(_)
            | Expr::ForLoop(_) => {}
            Expr::Binary(b) if matches!(b.op, syn::BinOp::And(_) | syn::BinOp::Or(_)) => {
                self.visit_expr_mut(&mut b.left);
            }
            Expr::Try(t) => {
                if let Some((is_some, value)) = option_value(&t.expr) {
                    let name = format_ident!("__adrift_some{}_{}", self.next, self.found.len());
                    self.found.push((name.clone(), is_some, value));
                    *e = syn::parse_quote!(#name);
                } else {
                    syn::visit_mut::visit_expr_mut(self, e);
                }
            }
            _ => syn::visit_mut::visit_expr_mut(self, e),
        }
    }
}
