//! Reverse mode: a forward sweep over the locals, then a reverse sweep that
//! accumulates cotangents, packaged as a pullback closure.
//!
//! `f_pullback(x..)` runs the primal statements and returns `(y, pb)`, where
//! `pb(bar_y)` runs the reverse sweep: for each active statement
//! `y = op(x..)`, last to first, `bar_xᵢ += ∂y/∂xᵢ · bar_y` with the partials
//! of the rules table. The closure captures exactly the primal values the
//! partials need (its environment is the "tape": fixed size, on the stack,
//! no heap). A call to another differentiable function `g` stores `g`'s own
//! pullback closure in the forward sweep and calls it in the reverse sweep,
//! so `g`'s primal is not recomputed.
//!
//! A cotangent accumulator is declared at its first contribution (in reverse
//! order) as `let bar_x = ..`, so no `0.0 + ..` is computed, and only for
//! values that are active (activity.rs).

use crate::activity::Activity;
use crate::ir::{Body, CallArg, Op, Operand, Origin, Place, VarId};
use crate::naming;
use crate::render::{self, Shadow};
use crate::sig::Shape;
use proc_macro2::TokenStream;
use quote::{ToTokens, quote, quote_spanned};

/// One step of the reverse sweep.
enum Action {
    /// `bar_place += value` (or `-=`).
    Contrib {
        target: Place,
        value: TokenStream,
        neg: bool,
        /// The target is an f64 (use `+=`), not an aggregate.
        scalar: bool,
    },
    /// A statement emitted as is (calling a stored pullback).
    Raw(TokenStream),
}

fn contrib(
    body: &Body,
    act: &Activity,
    o: &Operand,
    value: TokenStream,
    neg: bool,
    arith: bool,
) -> Option<Action> {
    match o {
        Operand::Place(p) if act.active(p.root) => Some(Action::Contrib {
            scalar: arith || render::place_shape(body, p) == Shape::Scalar,
            target: p.clone(),
            value,
            neg,
        }),
        _ => None,
    }
}

/// The forward sweep and the reverse-sweep closure; `slots` are the
/// arguments whose cotangents the closure returns, `ret_ty` the output type.
pub fn body(
    body: &Body,
    act: &Activity,
    sh: &Shadow,
    slots: &[VarId],
    ret_ty: &syn::Type,
    bar_out: &syn::Ident,
) -> TokenStream {
    let (owned_body, owned) = body.with_owned_refs(|_| true);
    let body = &owned_body;
    let mut fwd = TokenStream::new();
    for &v in &owned {
        let t = &body.vars[v].name;
        fwd.extend(quote!(let #t = *#t;));
    }
    for item in &body.items {
        fwd.extend(quote!(#item));
    }
    for s in &body.stmts {
        let y = &body.vars[s.lhs].name;
        let ty = s.ty.as_ref().map(|t| quote!(: #t));
        if let (Op::Call { func, args }, true) = (&s.op, act.active(s.lhs)) {
            let f = render::companion(func, naming::pullback_full(), s.span);
            let a = render::call_args(body, args);
            let pb = &sh.pb[s.lhs];
            let ty2 = s.ty.as_ref().map(|t| quote!(: (#t, _)));
            fwd.extend(quote_spanned!(s.span=> let (#y, #pb) #ty2 = #f(#(#a),*);));
            continue;
        }
        let p = render::primal_op(body, &s.op, s.span);
        fwd.extend(quote!(let #y #ty = #p;));
    }

    // The reverse sweep, as a list of actions.
    let mut actions = Vec::new();
    let ret_scalar =
        matches!(&body.ret, Operand::Place(p) if render::place_shape(body, p) == Shape::Scalar);
    if let Some(a) = contrib(
        body,
        act,
        &body.ret,
        bar_out.to_token_stream(),
        false,
        ret_scalar,
    ) {
        actions.push(a);
    }
    for s in body.stmts.iter().rev() {
        if !act.active(s.lhs) {
            continue;
        }
        let by = &sh.bar[s.lhs];
        match &s.op {
            Op::Use(o) => actions.extend(contrib(body, act, o, quote!(#by), false, false)),
            Op::Prim {
                rule,
                args,
                int_args,
            } => {
                let c = render::ctx(body, s.lhs, args, int_args);
                let parts = (rule.partials)(&c);
                for (o, row) in parts.iter().enumerate() {
                    let bo = if rule.outputs == 1 {
                        quote!(#by)
                    } else {
                        let i = syn::Index::from(o);
                        quote!(#by.#i)
                    };
                    for (p, a) in row.iter().zip(args) {
                        if let Some((v, neg)) = render::apply(p, &bo) {
                            actions.extend(contrib(body, act, a, v, neg, true));
                        }
                    }
                }
            }
            Op::Array(v) => {
                for (i, o) in v.iter().enumerate() {
                    let i = syn::Index::from(i);
                    actions.extend(contrib(body, act, o, quote!(#by[#i]), false, false));
                }
            }
            Op::Tuple(v) => {
                for (i, o) in v.iter().enumerate() {
                    let i = syn::Index::from(i);
                    actions.extend(contrib(body, act, o, quote!(#by.#i), false, false));
                }
            }
            Op::Struct { fields, .. } => {
                for (m, o) in fields {
                    actions.extend(contrib(body, act, o, quote!(#by.#m), false, false));
                }
            }
            Op::Call { args, .. } => {
                let (pb, ct) = (&sh.pb[s.lhs], &sh.ct[s.lhs]);
                actions.push(Action::Raw(quote!(let #ct = #pb(#by);)));
                let diff = args.iter().filter_map(|a| match a {
                    CallArg::Diff { value, .. } => Some(value),
                    CallArg::Inactive(_) => None,
                });
                for (j, o) in diff.enumerate() {
                    let j = syn::Index::from(j);
                    actions.extend(contrib(body, act, o, quote!(#ct.#j), false, false));
                }
            }
            Op::Inactive(_) => {}
        }
    }

    // Emit, declaring each accumulator at its first contribution.
    let n = body.vars.len();
    let mut count = vec![0usize; n];
    for a in &actions {
        if let Action::Contrib { target, .. } = a {
            count[target.root] += 1;
        }
    }
    let mut declared = vec![false; n];
    let mut rev = TokenStream::new();
    for a in &actions {
        match a {
            Action::Raw(ts) => rev.extend(ts.clone()),
            Action::Contrib {
                target,
                value,
                neg,
                scalar,
            } => {
                let r = target.root;
                let bar = &sh.bar[r];
                if !declared[r] {
                    declared[r] = true;
                    if target.proj.is_empty() {
                        let m = (count[r] > 1).then(|| quote!(mut));
                        let v = if *neg { quote!(-#value) } else { value.clone() };
                        rev.extend(quote!(let #m #bar = #v;));
                        continue;
                    }
                    let z = render::zero_var(body, r);
                    rev.extend(quote!(let mut #bar = #z;));
                }
                let place = render::place_with(bar, target);
                rev.extend(match (scalar, neg) {
                    (true, false) => quote!(#place += #value;),
                    (true, true) => quote!(#place -= #value;),
                    (false, _) => quote!(::adrift::Tangent::accumulate(&mut #place, &#value);),
                });
            }
        }
    }
    let outs = slots.iter().map(|&v| {
        debug_assert!(matches!(body.vars[v].origin, Origin::Arg(_)));
        if declared[v] {
            sh.bar[v].to_token_stream()
        } else {
            render::zero_var(body, v)
        }
    });
    let y = render::primal(body, &body.ret);
    quote! {
        #fwd
        (#y, move |#bar_out: #ret_ty| {
            #rev
            (#(#outs,)*)
        })
    }
}
