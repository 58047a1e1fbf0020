//! Rendering shared by both transforms: places in the primal, tangent and
//! cotangent programs, the primal expression of each statement, and the
//! application of a local partial to a tangent or cotangent.

use crate::fence::receiver_safe;
use crate::ir::{Body, CallArg, Op, Operand, Place, Proj, VarId};
use crate::naming::Names;
use crate::rules::{Ctx, Partial};
use crate::sig::Shape;
use proc_macro2::{Span, TokenStream};
use quote::{ToTokens, quote, quote_spanned};
use syn::Ident;

/// The names of the tangent and cotangent of every variable.
pub struct Shadow {
    pub dot: Vec<Ident>,
    pub bar: Vec<Ident>,
    pub pb: Vec<Ident>,
    pub ct: Vec<Ident>,
}

impl Shadow {
    pub fn new(body: &Body, names: &mut Names) -> Self {
        let mut s = Shadow {
            dot: vec![],
            bar: vec![],
            pb: vec![],
            ct: vec![],
        };
        for v in &body.vars {
            s.dot.push(names.dot(&v.name));
            s.bar.push(names.bar(&v.name));
            s.pb.push(names.pb(&v.name));
            s.ct.push(names.ct(&v.name));
        }
        s
    }
}

fn projections(p: &Place) -> TokenStream {
    let mut ts = TokenStream::new();
    for pr in &p.proj {
        match pr {
            Proj::Field(m) => ts.extend(quote!(.#m)),
            Proj::Index(i) => ts.extend(quote!([#i])),
        }
    }
    ts
}

pub fn place_with(root: &Ident, p: &Place) -> TokenStream {
    let proj = projections(p);
    quote!(#root #proj)
}

pub fn primal_place(body: &Body, p: &Place) -> TokenStream {
    place_with(&body.vars[p.root].name, p)
}

pub fn primal(body: &Body, o: &Operand) -> TokenStream {
    match o {
        Operand::Place(p) => primal_place(body, p),
        Operand::Const(ts) => ts.clone(),
    }
}

/// Whether the operand is a whole `&T` argument (its value is a reference).
pub fn is_ref(body: &Body, o: &Operand) -> bool {
    matches!(o, Operand::Place(p) if p.proj.is_empty() && body.vars[p.root].by_ref)
}

/// The shape of a place, where the macro knows it.
pub fn place_shape(body: &Body, p: &Place) -> Shape {
    let mut s = body.vars[p.root].shape.clone();
    for pr in &p.proj {
        s = match pr {
            Proj::Field(m) => s.field(m),
            Proj::Index(_) => s.index(),
        };
    }
    s
}

/// The shape of an operand, where known: a float literal is a scalar, any
/// other constant may be anything.
pub fn operand_shape(body: &Body, o: &Operand) -> Shape {
    match o {
        Operand::Place(p) => place_shape(body, p),
        Operand::Const(ts) if syn::parse2::<syn::LitFloat>(ts.clone()).is_ok() => Shape::Scalar,
        Operand::Const(_) => Shape::Opaque,
    }
}

/// A zero tangent of the operand's type.
pub fn zero(body: &Body, o: &Operand) -> TokenStream {
    let scalar = match o {
        Operand::Place(p) => place_shape(body, p) == Shape::Scalar,
        Operand::Const(ts) => syn::parse2::<syn::LitFloat>(ts.clone()).is_ok(),
    };
    if scalar {
        return quote!(0.0);
    }
    let v = primal(body, o);
    if let Operand::Place(p) = o
        && matches!(place_shape(body, p), Shape::Vec(_))
    {
        return quote!(::adrift::__private::vec_zeros_like(&#v));
    }
    if let Operand::Place(p) = o
        && matches!(place_shape(body, p), Shape::Slice(_))
    {
        return if is_ref(body, o) {
            quote!(::adrift::__private::slice_zeros(#v))
        } else {
            quote!(::adrift::__private::slice_zeros(&#v))
        };
    }
    // (At the value's own span: a value that is not a `Tangent`, a `Vec`
    // a call returned bound without its type, is underlined where bound.)
    let span = match o {
        Operand::Place(p) => body.vars[p.root].name.span(),
        Operand::Const(_) => Span::call_site(),
    };
    if is_ref(body, o) {
        quote_spanned!(span=> ::adrift::zero_like(#v))
    } else {
        // (Parenthesised: a constant expression `n + 1` of a passive field.)
        quote_spanned!(span=> ::adrift::zero_like(&(#v)))
    }
}

/// A zero of the type of variable `v`. An argument's zero is built from
/// its declared type, not from the value (`zero_like(&p)`), so a pullback
/// closure that accumulates into `bar_p` captures only the fields of `p`
/// its partials read, not all of `p`.
pub fn zero_var(body: &Body, v: VarId) -> TokenStream {
    let var = &body.vars[v];
    let name = &var.name;
    if var.shape == Shape::Scalar {
        quote!(0.0)
    } else if let Shape::Vec(e) = &var.shape {
        // (A `Vec` local's cotangent starts empty: zeros are implied. Its
        // element type is said as far as the shape tells it, as nothing
        // may be pushed into the cotangent to infer it from.)
        let t = elem_type(e);
        quote!(::std::vec::Vec::<#t>::new())
    } else if matches!(var.shape, Shape::Slice(_)) && var.by_ref {
        quote!(::adrift::__private::slice_zeros(#name))
    } else if matches!(var.shape, Shape::Slice(_)) {
        // (A `Vec` argument, owned.)
        quote!(::adrift::__private::slice_zeros(&#name))
    } else if let Some(ty) = &var.ty {
        quote!(<#ty as ::adrift::Tangent>::zero())
    } else if var.by_ref {
        quote_spanned!(name.span()=> ::adrift::zero_like(#name))
    } else {
        quote_spanned!(name.span()=> ::adrift::zero_like(&#name))
    }
}

/// The type of values of shape `s`, as far as the shape tells it (`_`
/// for the rest: `[f64; _]` for an array).
fn elem_type(s: &Shape) -> TokenStream {
    match s {
        Shape::Scalar => quote!(f64),
        Shape::Array(e) => {
            let e = elem_type(e);
            quote!([#e; _])
        }
        Shape::Tuple(v) => {
            let v = v.iter().map(elem_type);
            quote!((#(#v,)*))
        }
        _ => quote!(_),
    }
}

/// The primal arguments of a call, as the user wrote them.
pub fn call_args(body: &Body, args: &[CallArg], method: bool) -> Vec<TokenStream> {
    args.iter()
        .enumerate()
        .map(|(i, a)| match a {
            CallArg::Diff { value, by_ref } => {
                let v = primal(body, value);
                if method && i == 0 {
                    // A receiver: method calls borrow or copy it themselves.
                    receiver_safe(&v)
                } else if *by_ref {
                    quote!(&#v)
                } else {
                    v
                }
            }
            CallArg::Inactive(ts) => ts.clone(),
        })
        .collect()
}

/// `if broke || done { break; }` at the top of an iteration of a loop with
/// early exits (exits.rs); nothing for other loops.
pub fn exit(body: &Body, l: &crate::ir::Loop) -> TokenStream {
    if l.exit.is_empty() {
        return TokenStream::new();
    }
    let flags = l.exit.iter().map(|&v| &body.vars[v].name);
    quote!(if #(#flags)||* { break; })
}

/// Which function a call goes through.
#[derive(Clone, Copy)]
pub enum Via {
    /// The user's function itself.
    Primal,
    /// The chain-rule companions (all slots).
    JvpFull,
    PullbackFull,
    /// The public JVP (second order differentiates it).
    Jvp,
}

/// `Tyre::fy`, `Self::new`: a path whose second-to-last segment names a
/// type (by Rust's naming convention), so the function is associated.
fn type_path(path: &syn::Path) -> bool {
    let n = path.segments.len();
    n >= 2 && {
        let s = path.segments[n - 2].ident.to_string();
        s == "Self" || s.starts_with(|c: char| c.is_ascii_uppercase())
    }
}

/// A call of `func` (or of the method `func` on `args[0]`) through `via`,
/// spanned at the user's call so that a failed lookup underlines it:
/// `g::jvp_full(..)`, `Tyre::__fy_jvp_full(..)`, `t.__fy_jvp_full(..)`.
pub fn call(
    func: &syn::Path,
    method: bool,
    via: Via,
    args: &[TokenStream],
    span: Span,
) -> TokenStream {
    let name = &func.segments.last().expect("a path has a segment").ident;
    let assoc = method || type_path(func);
    let mut callee = match via {
        Via::Primal => name.clone(),
        Via::Jvp => crate::naming::jvp(name),
        Via::JvpFull if assoc => crate::naming::method_jvp_full(name),
        Via::PullbackFull if assoc => crate::naming::method_pullback_full(name),
        Via::JvpFull => crate::naming::jvp_full(),
        Via::PullbackFull => crate::naming::pullback_full(),
    };
    callee.set_span(span);
    if method {
        let (recv, rest) = args.split_first().expect("a method call has a receiver");
        return quote_spanned!(span=> #recv.#callee(#(#rest),*));
    }
    let mut p = func.clone();
    // `axle::<4>`: the arguments go to the companion (`axle::jvp_full::<4>`).
    let last = p.segments.last_mut().expect("a path has a segment");
    let generics = std::mem::replace(&mut last.arguments, syn::PathArguments::None);
    let generics = match generics {
        syn::PathArguments::AngleBracketed(mut a) => {
            a.colon2_token = Some(Default::default());
            quote!(#a)
        }
        _ => TokenStream::new(),
    };
    match via {
        Via::JvpFull | Via::PullbackFull if !assoc => {
            return quote_spanned!(span=> #p::#callee #generics(#(#args),*));
        }
        _ => {}
    }
    p.segments.last_mut().expect("a path has a segment").ident = callee;
    quote_spanned!(span=> #p #generics(#(#args),*))
}

/// The rule context of a primitive statement.
pub fn ctx(body: &Body, lhs: VarId, args: &[Operand], ints: &[TokenStream]) -> Ctx {
    Ctx {
        x: args
            .iter()
            .map(|a| receiver_safe(&primal(body, a)))
            .collect(),
        n: ints.iter().map(|n| quote!((#n))).collect(),
        y: body.vars[lhs].name.to_token_stream(),
    }
}

/// The primal expression of a statement.
pub fn primal_op(body: &Body, op: &Op, span: Span) -> TokenStream {
    match op {
        Op::Use(o) => primal(body, o),
        Op::Prim {
            rule,
            args,
            int_args,
        } => {
            let mut xs: Vec<TokenStream> = args.iter().map(|a| primal(body, a)).collect();
            if matches!(rule.form, crate::rules::Form::Method) {
                xs[0] = receiver_safe(&xs[0]);
            }
            rule.primal(&xs, int_args)
        }
        Op::Array(v) => {
            let xs = v.iter().map(|a| primal(body, a));
            quote!([#(#xs),*])
        }
        Op::Tuple(v) => {
            let xs = v.iter().map(|a| primal(body, a));
            quote!((#(#xs,)*))
        }
        Op::Struct { path, fields } => struct_expr(path, fields, |o| primal(body, o)),
        Op::Call { func, args, method } => {
            let a = call_args(body, args, *method);
            call(func, *method, Via::Primal, &a, span)
        }
        Op::Update { base, path, value } => update_expr(
            &body.scratch,
            &primal(body, base),
            path,
            &primal(body, value),
        ),
        Op::Inactive(ts) => ts.clone(),
        Op::Seq(q) => seq_expr(&body.scratch, q, |o| primal(body, o)),
    }
}

/// The expression of a `Vec`-building step, over the values `value` gives
/// its operands (the primal's, or their tangents': each step is linear in
/// its operands, so the tangent program is the same step on tangents).
pub fn seq_expr(
    scratch: &Ident,
    q: &crate::ir::SeqOp,
    mut value: impl FnMut(&Operand) -> TokenStream,
) -> TokenStream {
    use crate::ir::SeqOp;
    match q {
        SeqOp::New(ts) => ts.clone(),
        SeqOp::Fill { value: v, len } => {
            let v = value(v);
            quote!(::std::vec![#v; #len])
        }
        SeqOp::Of(v) => {
            let xs = v.iter().map(value);
            quote!(::std::vec![#(#xs),*])
        }
        // (`[..]` takes a slice of a slice reference, an array or a `Vec`.)
        SeqOp::ToVec { x, .. } => {
            let x = value(x);
            quote!(<[_]>::to_vec(&#x[..]))
        }
        SeqOp::Push { base, value: v, .. } => {
            let (b, v) = (value(base), value(v));
            quote!({
                let mut #scratch = #b;
                #scratch.push(#v);
                #scratch
            })
        }
    }
}

/// Whether the place starts with an element of a `Vec` local: its
/// cotangent may be shorter than the `Vec` (a missing tail is zeros), so
/// it is read and written through `__private::vec_at` / `slot`.
fn in_vec(body: &Body, p: &Place) -> bool {
    matches!(body.vars[p.root].shape, Shape::Vec(_)) && !p.proj.is_empty()
}

/// The cotangent place `bar` at `p`, to accumulate into.
pub fn bar_place(body: &Body, bar: &Ident, p: &Place) -> TokenStream {
    if !in_vec(body, p) {
        return place_with(bar, p);
    }
    let (first, rest) = split_first_index(p);
    quote!((*::adrift::__private::slot(&mut #bar, #first)) #rest)
}

/// The value of the cotangent `bar` at `p` (a zero past the end of a
/// `Vec`'s cotangent).
pub fn bar_read(body: &Body, bar: &Ident, p: &Place) -> TokenStream {
    if !in_vec(body, p) {
        return place_with(bar, p);
    }
    let (first, rest) = split_first_index(p);
    quote!(::adrift::__private::vec_at(&#bar, #first) #rest)
}

/// The cotangent `bar` with its part at `path` zeroed (the reverse of an
/// update that replaced that part).
pub fn bar_cleared(
    body: &Body,
    scratch: &Ident,
    bar: &Ident,
    root: VarId,
    path: &[Proj],
    zero: &TokenStream,
) -> TokenStream {
    let p = Place {
        root,
        proj: path.to_vec(),
    };
    if !in_vec(body, &p) {
        return update_expr(scratch, &quote!(#bar), path, zero);
    }
    let (first, rest) = split_first_index(&p);
    quote!({
        let mut #scratch = #bar;
        if let ::core::option::Option::Some(e) = #scratch.get_mut(#first) {
            (*e) #rest = #zero;
        }
        #scratch
    })
}

fn split_first_index(p: &Place) -> (TokenStream, TokenStream) {
    let Some(Proj::Index(i)) = p.proj.first() else {
        unreachable!("a `Vec` is projected by an index first")
    };
    let rest = projections(&Place {
        root: p.root,
        proj: p.proj[1..].to_vec(),
    });
    (i.clone(), rest)
}

/// `{ let mut v = base; v.path = value; v }`: a copy with one part replaced.
pub fn update_expr(
    scratch: &Ident,
    base: &TokenStream,
    path: &[Proj],
    value: &TokenStream,
) -> TokenStream {
    let mut p = TokenStream::new();
    for pr in path {
        match pr {
            Proj::Field(m) => p.extend(quote!(.#m)),
            Proj::Index(i) => p.extend(quote!([#i])),
        }
    }
    quote!({
        let mut #scratch = #base;
        #scratch #p = #value;
        #scratch
    })
}

/// `S { a: .., b: .. }`, or `S(.., ..)` for a tuple struct.
pub fn struct_expr(
    path: &syn::Path,
    fields: &[(syn::Member, Operand)],
    mut value: impl FnMut(&Operand) -> TokenStream,
) -> TokenStream {
    if !fields.is_empty()
        && fields
            .iter()
            .all(|(m, _)| matches!(m, syn::Member::Unnamed(_)))
    {
        let vs = fields.iter().map(|(_, o)| value(o));
        return quote!(#path(#(#vs),*));
    }
    let fs = fields.iter().map(|(m, o)| {
        let v = value(o);
        quote!(#m: #v)
    });
    quote!(#path { #(#fs),* })
}

/// Parenthesises an expression unless it is atomic, for `p * t` and `t / p`.
fn atom(ts: &TokenStream) -> TokenStream {
    match syn::parse2::<syn::Expr>(ts.clone()) {
        Ok(syn::Expr::Path(_))
        | Ok(syn::Expr::Lit(_))
        | Ok(syn::Expr::Paren(_))
        | Ok(syn::Expr::Field(_))
        | Ok(syn::Expr::MethodCall(_))
        | Ok(syn::Expr::Call(_))
        | Ok(syn::Expr::Index(_)) => ts.clone(),
        _ => quote!((#ts)),
    }
}

/// One linear term `∂ · t`: its magnitude and whether it is subtracted.
/// `None` for a zero partial.
pub fn apply(p: &Partial, t: &TokenStream) -> Option<(TokenStream, bool)> {
    Some(match p {
        Partial::Zero => return None,
        Partial::One => (t.clone(), false),
        Partial::MinusOne => (t.clone(), true),
        Partial::Times(e) => {
            let e = atom(e);
            (quote!(#e * #t), false)
        }
        Partial::Over(e) => {
            let e = atom(e);
            (quote!(#t / #e), false)
        }
        Partial::Ratio(n, d) => {
            let (n, d) = (atom(n), atom(d));
            (quote!(#n * (#t / #d)), false)
        }
        Partial::FlatRatio(n, d) => {
            let (n, d) = (atom(n), atom(d));
            (
                quote!(if #n == 0.0 && #t.abs() == f64::INFINITY { 0.0 } else { #n * (#t / #d) }),
                false,
            )
        }
        // 0·∞ = 0: the product unless the tangent is 0 and the partial is
        // not finite (where `e * t` would be NaN).
        Partial::Strong(e) => {
            let e = atom(e);
            (
                quote!(if #t != 0.0 || #e.abs() < f64::INFINITY { #e * #t } else { 0.0 }),
                false,
            )
        }
        Partial::When(c) => (quote!(if #c { #t } else { 0.0 }), false),
        // (The forward direction; the reverse sweep writes `cotangent_like`, vjp.rs.)
        Partial::Cast => (quote!(::adrift::__private::to_f64(#t)), false),
        Partial::Unless(c) => (quote!(if #c { 0.0 } else { #t }), false),
    })
}

/// `Σ ∂ᵢ · tᵢ` as one readable expression. Complementary `When`/`Unless`
/// pairs on the same condition become one `if`, so `min`/`max` read as
/// `if y == a { dot_a } else { dot_b }`.
pub fn combine(terms: &[(Partial, TokenStream)]) -> TokenStream {
    let mut plain: Vec<(TokenStream, bool)> = Vec::new();
    let mut groups: Vec<(String, TokenStream, Vec<TokenStream>, Vec<TokenStream>)> = Vec::new();
    // Terms over one denominator (`Over`, `Ratio`), summed before dividing:
    // (key, denominator, signed numerator terms).
    type Shared = (String, TokenStream, Vec<(TokenStream, bool)>);
    let mut over: Vec<Shared> = Vec::new();
    let shares = |d: &TokenStream| {
        let key = d.to_string();
        terms
            .iter()
            .filter(|(p, _)| match p {
                Partial::Ratio(_, e) | Partial::FlatRatio(_, e) | Partial::Over(e) => {
                    e.to_string() == key
                }
                _ => false,
            })
            .count()
            > 1
    };
    for (p, t) in terms {
        let den = match p {
            Partial::Ratio(_, d) | Partial::FlatRatio(_, d) | Partial::Over(d) if shares(d) => {
                Some(d)
            }
            _ => None,
        };
        if let Some(d) = den {
            let key = d.to_string();
            let idx = match over.iter().position(|g| g.0 == key) {
                Some(i) => i,
                None => {
                    over.push((key, d.clone(), vec![]));
                    over.len() - 1
                }
            };
            let num = match p {
                Partial::Ratio(n, _) => {
                    let n = atom(n);
                    quote!(#n * #t)
                }
                Partial::FlatRatio(n, _) => {
                    let n = atom(n);
                    quote!(if #n == 0.0 && #t.abs() == f64::INFINITY { 0.0 } else { #n * #t })
                }
                _ => t.clone(),
            };
            over[idx].2.push((num, false));
            continue;
        }
        match p {
            Partial::When(c) | Partial::Unless(c) => {
                let key = c.to_string();
                let idx = match groups.iter().position(|g| g.0 == key) {
                    Some(i) => i,
                    None => {
                        groups.push((key, c.clone(), vec![], vec![]));
                        groups.len() - 1
                    }
                };
                if matches!(p, Partial::When(_)) {
                    groups[idx].2.push(t.clone());
                } else {
                    groups[idx].3.push(t.clone());
                }
            }
            p => {
                if let Some(x) = apply(p, t) {
                    plain.push(x);
                }
            }
        }
    }
    for (_, d, nums) in over {
        let d = atom(&d);
        let sum = sum_terms(&nums);
        plain.push((quote!((#sum) / #d), false));
    }
    for (_, c, yes, no) in groups {
        let side = |v: Vec<TokenStream>| {
            if v.is_empty() {
                quote!(0.0)
            } else {
                quote!(#(#v)+*)
            }
        };
        let (y, n) = (side(yes), side(no));
        plain.push((quote!(if #c { #y } else { #n }), false));
    }
    sum_terms(&plain)
}

/// `t₀ ± t₁ ± …` from signed terms.
fn sum_terms(plain: &[(TokenStream, bool)]) -> TokenStream {
    let mut out = TokenStream::new();
    for (i, (t, neg)) in plain.iter().enumerate() {
        let t = if i > 0 || *neg {
            atom_if_if(t)
        } else {
            t.clone()
        };
        match (i, neg) {
            (0, false) => out.extend(t),
            (0, true) => out.extend(quote!(-#t)),
            (_, false) => out.extend(quote!(+ #t)),
            (_, true) => out.extend(quote!(- #t)),
        }
    }
    if out.is_empty() { quote!(0.0) } else { out }
}

/// An `if` expression used as an operand needs parentheses.
fn atom_if_if(t: &TokenStream) -> TokenStream {
    match syn::parse2::<syn::Expr>(t.clone()) {
        Ok(syn::Expr::If(_)) => quote!((#t)),
        _ => t.clone(),
    }
}
