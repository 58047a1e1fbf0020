//! Forward mode: the tangent program, interleaved with the primal.
//!
//! After each primal statement `y = op(x..)` whose result is active, the JVP
//! emits `dot_y = Σᵢ ∂y/∂xᵢ · dot_xᵢ` from the rules table; aggregates are
//! built from the tangents of their parts; a call to another differentiable
//! function `g` goes through `g_jvp_full`. No heap, no tape.

use crate::activity::Activity;
use crate::ir::{Body, CallArg, Op, Operand};
use crate::naming;
use crate::render::{self, Shadow};
use crate::sig::Shape;
use proc_macro2::TokenStream;
use quote::{quote, quote_spanned};

/// The tangent of an operand: its `dot_` place, or a zero if it is inactive.
fn dot_or_zero(body: &Body, act: &Activity, sh: &Shadow, o: &Operand) -> TokenStream {
    match o {
        Operand::Place(p) if act.varied[p.root] => render::place_with(&sh.dot[p.root], p),
        _ => render::zero(body, o),
    }
}

/// The statements of the JVP body and its result `(y, dot_y)`.
pub fn body(body: &Body, act: &Activity, sh: &Shadow) -> TokenStream {
    let (owned_body, owned) = body.with_owned_refs(|v| v.shape == Shape::Scalar);
    let body = &owned_body;
    let mut out = TokenStream::new();
    for &v in &owned {
        let (t, d) = (&body.vars[v].name, &sh.dot[v]);
        out.extend(quote!(let #t = *#t;));
        if act.varied[v] {
            out.extend(quote!(let #d = *#d;));
        }
    }
    for item in &body.items {
        out.extend(quote!(#item));
    }
    for s in &body.stmts {
        let y = &body.vars[s.lhs].name;
        let ty = s.ty.as_ref().map(|t| quote!(: #t));
        let active = act.active(s.lhs);
        let dy = &sh.dot[s.lhs];
        if let (Op::Call { func, args }, true) = (&s.op, active) {
            let f = render::companion(func, naming::jvp_full(), s.span);
            let prim = render::call_args(body, args);
            let tans = args.iter().filter_map(|a| match a {
                CallArg::Diff { value, by_ref } => {
                    let t = dot_or_zero(body, act, sh, value);
                    // A whole `&T` argument's tangent is already a reference.
                    let t = if *by_ref || (render::is_ref(body, value) && !act.varied_op(value)) {
                        quote!(&#t)
                    } else {
                        t
                    };
                    Some(t)
                }
                CallArg::Inactive(_) => None,
            });
            let ty2 = s.ty.as_ref().map(|t| quote!(: (#t, #t)));
            out.extend(quote_spanned!(s.span=> let (#y, #dy) #ty2 = #f(#(#prim,)* #(#tans),*);));
            continue;
        }
        let p = render::primal_op(body, &s.op, s.span);
        out.extend(quote!(let #y #ty = #p;));
        if !active {
            continue;
        }
        let t = match &s.op {
            Op::Use(o) => dot_or_zero(body, act, sh, o),
            Op::Prim {
                rule,
                args,
                int_args,
            } => {
                let c = render::ctx(body, s.lhs, args, int_args);
                let parts = (rule.partials)(&c);
                let rows: Vec<TokenStream> = parts
                    .iter()
                    .map(|row| {
                        let terms: Vec<_> = row
                            .iter()
                            .zip(args)
                            .filter(|(_, a)| act.varied_op(a))
                            .map(|(p, a)| (p.clone(), dot_or_zero(body, act, sh, a)))
                            .collect();
                        render::combine(&terms)
                    })
                    .collect();
                if rule.outputs == 1 {
                    rows[0].clone()
                } else {
                    quote!((#(#rows),*))
                }
            }
            Op::Array(v) => {
                let d = v.iter().map(|o| dot_or_zero(body, act, sh, o));
                quote!([#(#d),*])
            }
            Op::Tuple(v) => {
                let d = v.iter().map(|o| dot_or_zero(body, act, sh, o));
                quote!((#(#d,)*))
            }
            Op::Struct { path, fields } => {
                render::struct_expr(path, fields, |o| dot_or_zero(body, act, sh, o))
            }
            Op::Call { .. } | Op::Inactive(_) => unreachable!("handled above / never active"),
        };
        out.extend(quote!(let #dy #ty = #t;));
    }
    let y = render::primal(body, &body.ret);
    let dy = dot_or_zero(body, act, sh, &body.ret);
    out.extend(quote!((#y, #dy)));
    out
}
