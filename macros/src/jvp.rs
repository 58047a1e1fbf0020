//! Forward mode: the tangent program, interleaved with the primal.
//!
//! After each primal statement `y = op(x..)` whose result is active, the JVP
//! emits `dot_y = Σᵢ ∂y/∂xᵢ · dot_xᵢ` from the rules table; aggregates are
//! built from the tangents of their parts; a call to another differentiable
//! function `g` goes through `g::jvp_full`. Control flow is kept as it is:
//! a branch returns its merged values with their tangents, and a loop
//! carries each variable's tangent beside it. No heap, no tape.

use crate::activity::Activity;
use crate::ir::{
    Body, Branch, CallArg, Carry, Choice, Header, Loop, Node, Op, Operand, Region, Stmt,
};
use crate::render::{self, Shadow};
use crate::sig::Shape;
use proc_macro2::TokenStream;
use quote::{quote, quote_spanned};

struct Jvp<'a> {
    body: &'a Body,
    act: &'a Activity,
    sh: &'a Shadow,
    /// Call `g_jvp` rather than `g::jvp_full`, so that the JVP can itself
    /// be differentiated (second order): `g_jvp` is a differentiable
    /// function when `g` has `order = 2`.
    public_calls: bool,
}

/// The statements of the JVP body and its result `(y, dot_y)`.
pub fn body(body: &Body, act: &Activity, sh: &Shadow, public_calls: bool) -> TokenStream {
    // `&f64` arguments, and `&T` ones copied whole into a local (`let mut
    // w = *t;`), are owned as values.
    let (owned_body, owned) = body.with_owned_refs(|i, v| {
        // (A slice stays a reference: its copies are references too.)
        v.shape == Shape::Scalar || (body.used_whole(i) && !matches!(v.shape, Shape::Slice(_)))
    });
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
    let j = Jvp {
        body,
        act,
        sh,
        public_calls,
    };
    out.extend(j.region(&body.root));
    let y = render::primal(body, body.ret());
    let dy = j.dot_or_zero(body.ret());
    out.extend(quote!((#y, #dy)));
    out
}

/// Whether a carried variable needs a tangent.
pub fn carry_active(act: &Activity, c: &Carry) -> bool {
    act.varied[c.param] && (act.useful[c.param] || act.useful[c.post])
}

impl Jvp<'_> {
    /// The tangent of an operand: its `dot_` place, or a zero if inactive.
    fn dot_or_zero(&self, o: &Operand) -> TokenStream {
        match o {
            Operand::Place(p) if self.act.varied[p.root] => {
                render::place_with(&self.sh.dot[p.root], p)
            }
            _ => render::zero(self.body, o),
        }
    }

    fn region(&self, r: &Region) -> TokenStream {
        let mut out = TokenStream::new();
        for n in &r.nodes {
            out.extend(match n {
                Node::Def(s) => self.stmt(s),
                Node::Branch(b) => self.branch(b),
                Node::Loop(l) => self.lp(l),
            });
        }
        out
    }

    fn stmt(&self, s: &Stmt) -> TokenStream {
        let (body, act, sh) = (self.body, self.act, self.sh);
        let y = &body.vars[s.lhs].name;
        let ty = s.ty.as_ref().map(|t| quote!(: #t));
        let active = act.active(s.lhs);
        let dy = &sh.dot[s.lhs];
        if let (Op::Call { func, args, method }, true) = (&s.op, active) {
            if self.public_calls
                && let Some(name) = crate::linalg::call_without_order2(func)
            {
                let msg = format!(
                    "an `order = 2` function cannot use nalgebra's `{name}` yet: of nalgebra's \
                     operations only `*` and `/` have second-order companions; write this \
                     part with `f64` components, or drop `order = 2`"
                );
                let (y, dy) = (&body.vars[s.lhs].name, &self.sh.dot[s.lhs]);
                return quote_spanned!(s.span=> let (#y, #dy) = ::core::compile_error!(#msg););
            }
            let via = if self.public_calls {
                render::Via::Jvp
            } else {
                render::Via::JvpFull
            };
            let prim = render::call_args(body, args, *method);
            // A `Vec` passed by value moves into the call: a zero tangent,
            // which reads its length, is taken before.
            let (mut pre, mut zeros) = (TokenStream::new(), 0usize);
            let mut zero_first = |value: &Operand, t: TokenStream| -> TokenStream {
                let moved = matches!(value, Operand::Place(p) if p.proj.is_empty()
                    && matches!(body.vars[p.root].shape, Shape::Vec(_)))
                    && !act.varied_op(value);
                if !moved {
                    return t;
                }
                let d = quote::format_ident!("__adrift_zero{}", zeros);
                zeros += 1;
                pre.extend(quote!(let #d = #t;));
                quote!(#d)
            };
            let tans: Vec<TokenStream> = args
                .iter()
                .enumerate()
                .filter_map(|(i, a)| match a {
                    // An `order = 2` method takes `&self`, and its public JVP the
                    // receiver's tangent by reference.
                    CallArg::Diff { value, .. } if *method && i == 0 && self.public_calls => {
                        let t = self.dot_or_zero(value);
                        Some(quote!(&#t))
                    }
                    CallArg::Diff { .. } if *method && i == 0 => {
                        // The method takes the receiver's tangent as it is held.
                        let CallArg::Diff { value, .. } = a else {
                            unreachable!()
                        };
                        Some(self.dot_or_zero(value))
                    }
                    CallArg::Diff { value, by_ref } => {
                        let t = self.dot_or_zero(value);
                        // A whole `&T` argument's tangent is already a reference.
                        Some(
                            if *by_ref || (render::is_ref(body, value) && !act.varied_op(value)) {
                                quote!(&#t)
                            } else {
                                zero_first(value, t)
                            },
                        )
                    }
                    CallArg::Inactive(_) => None,
                })
                .collect();
            let ty2 = s.ty.as_ref().map(|t| quote!(: (#t, #t)));
            let all: Vec<TokenStream> = prim.into_iter().chain(tans).collect();
            let c = render::call(func, *method, via, &all, s.span);
            return quote_spanned!(s.span=> #pre let (#y, #dy) #ty2 = #c;);
        }
        let p = render::primal_op(body, &s.op, s.span);
        let mut out = quote!(let #y #ty = #p;);
        if !active {
            return out;
        }
        let t = match &s.op {
            Op::Use(o) => self.dot_or_zero(o),
            Op::Prim {
                rule,
                args,
                int_args,
            } => {
                let c = render::ctx(body, s.lhs, args, int_args);
                let rows: Vec<TokenStream> = (rule.partials)(&c)
                    .iter()
                    .map(|row| {
                        let terms: Vec<_> = row
                            .iter()
                            .zip(args)
                            .filter(|(_, a)| act.varied_op(a))
                            .map(|(p, a)| (p.clone(), self.dot_or_zero(a)))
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
                let d = v.iter().map(|o| self.dot_or_zero(o));
                quote!([#(#d),*])
            }
            Op::Tuple(v) => {
                let d = v.iter().map(|o| self.dot_or_zero(o));
                quote!((#(#d,)*))
            }
            Op::Struct { path, fields } => {
                render::struct_expr(path, fields, |o| self.dot_or_zero(o))
            }
            Op::Update { base, path, value } => {
                let (b, v) = (self.dot_or_zero(base), self.dot_or_zero(value));
                render::update_expr(&body.scratch, &b, path, &v)
            }
            Op::Seq(q) => render::seq_expr(&body.scratch, q, |o| self.dot_or_zero(o)),
            Op::Call { .. } | Op::Inactive(_) => return out,
        };
        let tangent = quote!(let #dy #ty = #t;);
        // A `Vec` is moved into its next version: its tangent (whose zero
        // reads the old version's length) comes first.
        if matches!(body.vars[s.lhs].shape, Shape::Vec(_)) {
            return quote!(#tangent #out);
        }
        out.extend(tangent);
        out
    }

    fn branch(&self, b: &Branch) -> TokenStream {
        let (body, act, sh) = (self.body, self.act, self.sh);
        let outs: Vec<_> = b.outs.iter().map(|&o| &body.vars[o].name).collect();
        let douts: Vec<_> = b
            .outs
            .iter()
            .filter(|&&o| act.active(o))
            .map(|&o| &sh.dot[o])
            .collect();
        let arms: Vec<TokenStream> = b
            .arms
            .iter()
            .map(|a| {
                let code = self.region(a);
                let ys = a.yields.iter().map(|y| render::primal(body, y));
                // (Bound before the tuple: a `Vec`'s zero tangent reads the
                // `Vec` the tuple moves.)
                let vec = (b.outs.iter()).any(|&o| matches!(body.vars[o].shape, Shape::Vec(_)));
                let (mut tans, mut dys) = (TokenStream::new(), Vec::new());
                for (k, (_, y)) in (b.outs.iter().zip(&a.yields))
                    .filter(|(o, _)| act.active(**o))
                    .enumerate()
                {
                    let t = self.dot_or_zero(y);
                    if !vec {
                        dys.push(t);
                        continue;
                    }
                    let d = quote::format_ident!("__adrift_d{}", k);
                    tans.extend(quote!(let #d = #t;));
                    dys.push(quote!(#d));
                }
                if b.outs.is_empty() {
                    quote!({ #code })
                } else {
                    quote!({ #code #tans (#(#ys,)* #(#dys,)*) })
                }
            })
            .collect();
        let choose = choose(&b.choice, &arms);
        if b.outs.is_empty() {
            quote!(#choose;)
        } else {
            quote!(let (#(#outs,)* #(#douts,)*) = #choose;)
        }
    }

    fn lp(&self, l: &Loop) -> TokenStream {
        let (body, act, sh) = (self.body, self.act, self.sh);
        let mut out = TokenStream::new();
        let mut enter = TokenStream::new();
        let mut leave = TokenStream::new();
        let mut restore = TokenStream::new();
        for (k, c) in l.carried.iter().enumerate() {
            let (post, param) = (&body.vars[c.post].name, &body.vars[c.param].name);
            let pre = render::primal(body, &c.pre);
            let y = render::primal(body, &l.body.yields[k]);
            // (Tangents first: a `Vec`'s zero tangent reads the `Vec`
            // that the primal line moves.)
            if carry_active(act, c) {
                let (dpost, dparam) = (&sh.dot[c.post], &sh.dot[c.param]);
                let dpre = self.dot_or_zero(&c.pre);
                let dy = self.dot_or_zero(&l.body.yields[k]);
                out.extend(quote!(let mut #dpost = #dpre;));
                enter.extend(quote!(let #dparam = #dpost;));
                leave.extend(quote!(#dpost = #dy;));
                restore.extend(quote!(#dpost = #dparam;));
            }
            out.extend(quote!(let mut #post = #pre;));
            enter.extend(quote!(let #param = #post;));
            leave.extend(quote!(#post = #y;));
            restore.extend(quote!(#post = #param;));
        }
        let code = self.region(&l.body);
        let exit = render::exit(body, l);
        let (hoist, range) = hoisted_range(body, l);
        out = quote!(#hoist #out);
        out.extend(match &l.header {
            Header::For { var, .. } => {
                let i = &body.vars[*var].name;
                quote!(for #i in #range { #exit #enter #code #leave })
            }
            // (A `while` leaves after its test moved the carried values
            // into the iteration's: they are moved back.)
            Header::While { cond, test } => {
                let c = self.region(cond);
                quote!(loop { #exit #enter #c if !(#test) { #restore break; } #code #leave })
            }
        });
        out
    }
}

/// A `for` loop's range, bound before the loop when it carries a `Vec`,
/// whose first version the carry moves (`for i in 0..v.len()` reads it):
/// the binding, and the range to loop over.
pub fn hoisted_range(body: &Body, l: &Loop) -> (TokenStream, TokenStream) {
    let Header::For { range, .. } = &l.header else {
        return (TokenStream::new(), TokenStream::new());
    };
    let vec = (l.carried.iter()).any(|c| matches!(body.vars[c.param].shape, Shape::Vec(_)));
    if !vec {
        return (TokenStream::new(), range.clone());
    }
    (quote!(let __adrift_range = #range;), quote!(__adrift_range))
}

/// `if c { arm0 } else { arm1 }` or `match s { p0 => arm0, .. }`.
pub fn choose(choice: &Choice, arms: &[TokenStream]) -> TokenStream {
    match choice {
        Choice::If(c) => {
            let (a, b) = (&arms[0], &arms[1]);
            quote!(if #c #a else #b)
        }
        Choice::Match { scrut, pats } => {
            let arms = pats.iter().zip(arms).map(|(p, a)| quote!(#p => #a));
            quote!(match #scrut { #(#arms)* })
        }
    }
}
