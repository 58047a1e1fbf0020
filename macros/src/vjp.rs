//! Reverse mode: a forward sweep over the locals, then a reverse sweep that
//! accumulates cotangents, packaged as a pullback closure.
//!
//! `f_pullback(x..)` runs the primal statements and returns `(y, pb)`, where
//! `pb(bar_y)` runs the reverse sweep: for each active statement
//! `y = op(x..)`, last to first, `bar_xᵢ += ∂y/∂xᵢ · bar_y` with the partials
//! of the rules table. The closure captures the primal values the partials
//! need; straight-line code needs nothing more (no heap, no tape). A call
//! to another differentiable function `g` stores `g`'s own pullback closure
//! in the forward sweep and calls it in the reverse sweep.
//!
//! Control flow replays the forward sweep's decisions:
//! - a branch returns, beside its merged values, which arm ran and that
//!   arm's locals (`Either::Left((a, b))`); the reverse sweep matches on it
//!   and runs the reverse of that arm;
//! - a loop whose body has reverse work records a *tape*: per iteration, the
//!   loop variable, the carried values at its start and the body's locals
//!   (and pullbacks of calls). With a compile-time trip count (a constant
//!   range, an array) the tape is a fixed-size array on the stack; otherwise
//!   (`0..n` with a run-time `n`, `while`) it is a `Vec` of one record per
//!   iteration. The reverse sweep pops the records last to first, carrying
//!   the cotangents of the loop-carried variables backwards.
//!
//! A cotangent accumulator is declared at its first contribution (in reverse
//! order) as `let bar_x = ..`, so no `0.0 + ..` is computed, and only for
//! values that are active (activity.rs); one that a nested region
//! contributes to is declared (zero) before that region.

use crate::activity::Activity;
use crate::ir::{
    Body, Branch, CallArg, Header, Loop, Node, Op, Operand, Origin, Place, Region, Trip, VarId,
};
use crate::jvp::{carry_active, choose};
use crate::naming::Names;
use crate::render::{self, Shadow};
use crate::sig::Shape;
use proc_macro2::{Span, TokenStream};
use quote::{ToTokens, quote, quote_spanned};
use std::cell::RefCell;
use std::collections::{HashMap, HashSet};
use syn::Ident;

/// One step of the reverse sweep.
enum Act<'a> {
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
    Branch(&'a Branch, Vec<Vec<Act<'a>>>),
    Loop(&'a Loop, Vec<Act<'a>>),
    /// A statement's contributions, run only where its (scalar) cotangent
    /// `bar` is not zero: a value used only in some arms of a branch (or in
    /// a loop that may not run) gets a zero cotangent elsewhere, and
    /// `0 · ∂` must stay 0 where the partial is not finite (`a / b` kept
    /// for `b ≠ 0` only, the slope of a degenerate segment).
    Guard(Ident, Vec<Act<'a>>),
}

/// The scalar variables whose cotangent may be zero while their partials
/// are not finite: those used only inside nested regions (an arm, a loop
/// body) of the region that defines them, and, transitively, those whose
/// every use beside them feeds such a variable (through arithmetic, a call
/// or a copy). Their statements' contributions run under [`Act::Guard`].
fn conditional(body: &Body) -> HashSet<VarId> {
    fn walk(body: &Body, r: &Region, out: &mut HashSet<VarId>) {
        // Uses that always pass a cotangent: yields and loop entries.
        let mut firm = HashSet::new();
        for y in &r.yields {
            firm.extend(y.root());
        }
        // Same-level users of each variable (the statements' left sides).
        let mut users: HashMap<VarId, Vec<VarId>> = HashMap::new();
        for n in &r.nodes {
            match n {
                Node::Def(s) => {
                    for o in s.op.operands() {
                        if let Some(v) = o.root() {
                            users.entry(v).or_default().push(s.lhs);
                        }
                    }
                    if matches!(s.op, Op::Update { .. } | Op::Struct { .. } | Op::Tuple(_)) {
                        // (An aggregate's cotangent is not tested for zero.)
                        for o in s.op.operands() {
                            firm.extend(o.root());
                        }
                    }
                }
                Node::Branch(b) => b.arms.iter().for_each(|a| walk(body, a, out)),
                Node::Loop(l) => {
                    for c in &l.carried {
                        firm.extend(c.pre.root());
                    }
                    if let Header::While { cond, .. } = &l.header {
                        walk(body, cond, out);
                    }
                    walk(body, &l.body, out);
                }
            }
        }
        // Users come after what they use: decide from the last statement up.
        for n in r.nodes.iter().rev() {
            let Node::Def(s) = n else { continue };
            if body.vars[s.lhs].shape != Shape::Scalar || firm.contains(&s.lhs) {
                continue;
            }
            let fed = users.get(&s.lhs).map_or(&[][..], |u| &u[..]);
            if fed.iter().all(|u| out.contains(u)) {
                out.insert(s.lhs);
            }
        }
    }
    let mut out = HashSet::new();
    walk(body, &body.root, &mut out);
    out
}

struct Vjp<'a> {
    body: &'a Body,
    /// Scalars whose cotangent may be zero where a partial is not finite
    /// (see [`Act::Guard`]).
    conditional: HashSet<VarId>,
    act: &'a Activity,
    sh: &'a Shadow,
    names: &'a mut Names,
    /// Per branch / loop (by address): its residual or tape, and counter.
    res: HashMap<usize, Ident>,
    count: HashMap<usize, Ident>,
    step: HashMap<usize, Ident>,
    /// Names each region binds at its top level (the residual of an arm or
    /// loop body), by region address.
    bound: HashMap<usize, Vec<Ident>>,
    /// Per carried variable (by param): the cotangent carried backwards.
    acc: HashMap<VarId, Ident>,
    /// Per region (by address): the residual names its reverse code reads.
    used: RefCell<HashMap<usize, Vec<Ident>>>,
}

fn collect_idents(ts: TokenStream, out: &mut HashSet<String>) {
    for t in ts {
        match t {
            proc_macro2::TokenTree::Ident(i) => {
                out.insert(i.to_string());
            }
            proc_macro2::TokenTree::Group(g) => collect_idents(g.stream(), out),
            _ => {}
        }
    }
}

fn key<T>(x: &T) -> usize {
    x as *const T as usize
}

/// The forward sweep and the reverse-sweep closure; `slots` are the
/// arguments whose cotangents the closure returns, `ret_ty` the output type.
pub fn body(
    body: &Body,
    act: &Activity,
    sh: &Shadow,
    names: &mut Names,
    slots: &[VarId],
    ret_ty: &syn::Type,
    bar_out: &Ident,
) -> TokenStream {
    // (A slice stays a reference; the closure copies what it reads of it.)
    let (owned_body, owned) =
        body.with_owned_refs(|_, v| !matches!(v.shape, crate::sig::Shape::Slice(_)));
    let body = &owned_body;
    let mut fwd = TokenStream::new();
    for &v in &owned {
        let t = &body.vars[v].name;
        fwd.extend(quote!(let #t = *#t;));
    }
    for item in &body.items {
        fwd.extend(quote!(#item));
    }
    let mut v = Vjp {
        body,
        conditional: conditional(body),
        act,
        sh,
        names,
        res: HashMap::new(),
        count: HashMap::new(),
        step: HashMap::new(),
        bound: HashMap::new(),
        acc: HashMap::new(),
        used: RefCell::new(HashMap::new()),
    };
    // The forward sweep is generated twice: first to name what each region
    // binds, then, once the reverse sweep shows what it reads, with only
    // those values in the residuals and tapes.
    let _ = v.fwd_region(&body.root);

    let ret_scalar =
        matches!(body.ret(), Operand::Place(p) if render::place_shape(body, p) == Shape::Scalar);
    let seeds: Vec<Act> = v
        .contrib(body.ret(), bar_out.to_token_stream(), false, ret_scalar)
        .into_iter()
        .collect();
    let acts = v.rev_acts(&body.root, seeds);
    let mut counts = vec![0usize; body.vars.len()];
    count_contribs(&acts, &mut counts);
    let mut declared = vec![false; body.vars.len()];
    let rev = v.emit(&acts, &mut declared, &counts);
    fwd.extend(v.fwd_region(&body.root));
    let outs = slots.iter().map(|&s| {
        debug_assert!(matches!(body.vars[s].origin, Origin::Arg(_)));
        if declared[s] {
            sh.bar[s].to_token_stream()
        } else {
            render::zero_var(body, s)
        }
    });
    let outs: Vec<TokenStream> = outs.collect();
    // The closure borrows nothing: a slice its code reads is copied, and
    // the copy is read under the slice's name.
    let mut read = HashSet::new();
    collect_idents(quote!(#rev #(#outs)*), &mut read);
    let mut prologue = TokenStream::new();
    for var in &body.vars {
        // (A `Vec` argument is the pullback's own: the closure moves it.)
        let (Shape::Slice(_), Some(ty), true) = (&var.shape, &var.ty, var.by_ref) else {
            continue;
        };
        if !read.contains(&var.name.to_string()) {
            continue;
        }
        let (n, own) = (&var.name, v.names.fresh("own", var.name.span()));
        let elem = crate::sig::slice_elem(ty);
        fwd.extend(quote!(let #own = <[_]>::to_vec(#n);));
        prologue.extend(quote!(let #n: &[#elem] = &#own;));
    }
    let y = render::primal(body, body.ret());
    // A `Vec` result's cotangent may not be longer than the result.
    if let Operand::Place(p) = body.ret()
        && matches!(render::place_shape(body, p), Shape::Vec(_))
    {
        let n = v.names.fresh("len", Span::call_site());
        fwd.extend(quote!(let #n = #y.len();));
        prologue.extend(quote!(::adrift::__private::cotangent_fits(#bar_out.len(), #n);));
    }
    quote! {
        #fwd
        (#y, move |#bar_out: #ret_ty| {
            #prologue
            #rev
            (#(#outs,)*)
        })
    }
}

/// Whether the reverse sweep has work inside a region.
fn region_has_rev(act: &Activity, r: &Region) -> bool {
    r.nodes.iter().any(|n| node_has_rev(act, n))
}

fn node_has_rev(act: &Activity, n: &Node) -> bool {
    match n {
        Node::Def(s) => act.active(s.lhs),
        Node::Branch(b) => {
            b.outs.iter().any(|&o| act.active(o)) || b.arms.iter().any(|a| region_has_rev(act, a))
        }
        Node::Loop(l) => {
            l.carried.iter().any(|c| carry_active(act, c)) || region_has_rev(act, &l.body)
        }
    }
}

/// The constructor (or pattern) of arm `i` of `n` for a residual `x`:
/// `Left(x)`, `Right(Left(x))`, .., `Right(..(Right(x)))`.
fn encode(i: usize, n: usize, x: TokenStream) -> TokenStream {
    let e = quote!(::adrift::__private::Either);
    if n == 1 {
        return x;
    }
    let mut t = if i + 1 == n { x } else { quote!(#e::Left(#x)) };
    for _ in 0..i.min(n - 1) {
        t = quote!(#e::Right(#t));
    }
    t
}

fn count_contribs(acts: &[Act], counts: &mut [usize]) {
    for a in acts {
        match a {
            Act::Contrib { target, .. } => counts[target.root] += 1,
            Act::Raw(_) => {}
            Act::Branch(_, arms) => arms.iter().for_each(|a| count_contribs(a, counts)),
            Act::Loop(_, body) | Act::Guard(_, body) => count_contribs(body, counts),
        }
    }
}

/// The roots receiving contributions anywhere in `acts`.
fn contributed(acts: &[Act], out: &mut HashSet<VarId>) {
    for a in acts {
        match a {
            Act::Contrib { target, .. } => {
                out.insert(target.root);
            }
            Act::Raw(_) => {}
            Act::Branch(_, arms) => arms.iter().for_each(|a| contributed(a, out)),
            Act::Loop(_, body) | Act::Guard(_, body) => contributed(body, out),
        }
    }
}

/// The variables defined inside a region (at any depth).
fn defined(r: &Region, out: &mut HashSet<VarId>) {
    for n in &r.nodes {
        match n {
            Node::Def(s) => {
                out.insert(s.lhs);
            }
            Node::Branch(b) => {
                out.extend(b.outs.iter().copied());
                b.arms.iter().for_each(|a| defined(a, out));
            }
            Node::Loop(l) => {
                for c in &l.carried {
                    out.insert(c.param);
                    out.insert(c.post);
                }
                if let Header::For { var, .. } = &l.header {
                    out.insert(*var);
                }
                if let Header::While { cond, .. } = &l.header {
                    defined(cond, out);
                }
                defined(&l.body, out);
            }
        }
    }
}

impl<'a> Vjp<'a> {
    fn contrib(&self, o: &Operand, value: TokenStream, neg: bool, arith: bool) -> Option<Act<'a>> {
        match o {
            Operand::Place(p) if self.act.active(p.root) => Some(Act::Contrib {
                scalar: arith || render::place_shape(self.body, p) == Shape::Scalar,
                target: p.clone(),
                value,
                neg,
            }),
            _ => None,
        }
    }

    /// The reverse of a `Vec`-building step whose result has the
    /// cotangent `by` (possibly shorter than the `Vec`: zeros implied).
    fn seq_reverse(&self, q: &'a crate::ir::SeqOp, by: &Ident) -> Vec<Act<'a>> {
        use crate::ir::SeqOp;
        let body = self.body;
        let mut acts = Vec::new();
        match q {
            SeqOp::New(_) => {}
            SeqOp::Fill { value, .. } => {
                let v = quote!(::adrift::__private::vec_sum(&#by));
                acts.extend(self.contrib(value, v, false, false));
            }
            SeqOp::Of(v) => {
                for (i, o) in v.iter().enumerate() {
                    let e = quote!(::adrift::__private::vec_at(&#by, #i));
                    acts.extend(self.contrib(o, e, false, false));
                }
            }
            SeqOp::ToVec { x, len } => {
                // An array's cotangent is an array, a slice's as long as the
                // slice (zeros past the end of `by`).
                let v = match (render::operand_shape(body, x), len) {
                    (Shape::Array(_), _) => quote!(::adrift::__private::vec_to_array(#by)),
                    (_, Some(n)) => quote!(::adrift::__private::vec_padded(#by, #n)),
                    _ => quote!(#by),
                };
                acts.extend(self.contrib(x, v, false, false));
            }
            SeqOp::Push { base, value, at } => {
                let e = quote!(::adrift::__private::vec_at(&#by, #at));
                acts.extend(self.contrib(value, e, false, false));
                let rest = quote!(::adrift::__private::vec_truncated(#by, #at));
                acts.extend(self.contrib(base, rest, false, false));
            }
        }
        acts
    }

    /// The residual of a region (arm or loop body): the names its reverse
    /// code reads, once known, else everything it binds.
    fn residual(&self, r: &Region) -> Vec<Ident> {
        match self.used.borrow().get(&key(r)) {
            Some(v) => v.clone(),
            None => self.bound[&key(r)].clone(),
        }
    }

    /// Keeps the names that `code` reads, and records them as the residual
    /// of `r` for the forward sweep.
    fn keep_used(&self, r: &Region, names: &[Ident], code: &TokenStream) -> Vec<Ident> {
        let mut seen = HashSet::new();
        collect_idents(code.clone(), &mut seen);
        let kept: Vec<Ident> = names
            .iter()
            .filter(|n| seen.contains(&n.to_string()))
            .cloned()
            .collect();
        self.used.borrow_mut().insert(key(r), kept.clone());
        kept
    }

    /// A residual pattern; tapes are popped, so they bind `mut`.
    fn pattern(&self, names: &[Ident]) -> TokenStream {
        let tapes: HashSet<String> = self.res.values().map(|i| i.to_string()).collect();
        let pats = names.iter().map(|n| {
            if tapes.contains(&n.to_string()) {
                quote!(mut #n)
            } else {
                quote!(#n)
            }
        });
        quote!((#(#pats,)*))
    }

    // ---- forward sweep ----

    /// The forward code of a region; records the names it binds.
    fn fwd_region(&mut self, r: &'a Region) -> TokenStream {
        let mut out = TokenStream::new();
        let mut bound = Vec::new();
        for n in &r.nodes {
            out.extend(match n {
                Node::Def(s) => {
                    let y = &self.body.vars[s.lhs].name;
                    bound.push(y.clone());
                    let ty = s.ty.as_ref().map(|t| quote!(: #t));
                    if let (Op::Call { func, args, method }, true) = (&s.op, self.act.active(s.lhs))
                    {
                        let a = render::call_args(self.body, args, *method);
                        let c = render::call(func, *method, render::Via::PullbackFull, &a, s.span);
                        let pb = &self.sh.pb[s.lhs];
                        bound.push(pb.clone());
                        let ty2 = s.ty.as_ref().map(|t| quote!(: (#t, _)));
                        quote_spanned!(s.span=> let (#y, #pb) #ty2 = #c;)
                    } else {
                        let p = render::primal_op(self.body, &s.op, s.span);
                        quote!(let #y #ty = #p;)
                    }
                }
                Node::Branch(b) => self.fwd_branch(b, &mut bound),
                Node::Loop(l) => self.fwd_loop(l, &mut bound),
            });
        }
        self.bound.insert(key(r), bound);
        out
    }

    fn fwd_branch(&mut self, b: &'a Branch, bound: &mut Vec<Ident>) -> TokenStream {
        let rev = node_has_rev(self.act, &Node::Branch(b.clone()));
        let outs: Vec<Ident> = b
            .outs
            .iter()
            .map(|&o| self.body.vars[o].name.clone())
            .collect();
        bound.extend(outs.iter().cloned());
        let res = rev.then(|| {
            let r = match self.res.get(&key(b)) {
                Some(r) => r.clone(),
                None => self.names.fresh("branch", b.span),
            };
            self.res.insert(key(b), r.clone());
            bound.push(r.clone());
            r
        });
        let n = b.arms.len();
        let arms: Vec<TokenStream> = b
            .arms
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let code = self.fwd_region(a);
                let ys: Vec<TokenStream> = a
                    .yields
                    .iter()
                    .map(|y| render::primal(self.body, y))
                    .collect();
                let r = res.as_ref().map(|_| {
                    let names = self.residual(a);
                    encode(i, n, quote!((#(#names,)*)))
                });
                if outs.is_empty() && r.is_none() {
                    quote!({ #code })
                } else {
                    quote!({ #code (#(#ys,)* #r) })
                }
            })
            .collect();
        let choose = choose(&b.choice, &arms);
        if outs.is_empty() && res.is_none() {
            quote!(#choose;)
        } else {
            quote!(let (#(#outs,)* #res) = #choose;)
        }
    }

    fn fwd_loop(&mut self, l: &'a Loop, bound: &mut Vec<Ident>) -> TokenStream {
        let body = self.body;
        let rev = node_has_rev(self.act, &Node::Loop(l.clone()));
        let mut out = TokenStream::new();
        let mut enter = TokenStream::new();
        let mut leave = TokenStream::new();
        let mut restore = TokenStream::new();
        let mut params = Vec::new();
        let (hoist, hoisted) = crate::jvp::hoisted_range(body, l);
        out.extend(hoist);
        for (k, c) in l.carried.iter().enumerate() {
            let (post, param) = (&body.vars[c.post].name, &body.vars[c.param].name);
            bound.push(post.clone());
            params.push(param.clone());
            let pre = render::primal(body, &c.pre);
            let y = render::primal(body, &l.body.yields[k]);
            out.extend(quote!(let mut #post = #pre;));
            enter.extend(quote!(let #param = #post;));
            leave.extend(quote!(#post = #y;));
            restore.extend(quote!(#post = #param;));
        }
        let code = self.fwd_region(&l.body);
        let mut record = TokenStream::new();
        if rev {
            let tape = match self.res.get(&key(l)) {
                Some(t) => t.clone(),
                None => self.names.fresh("tape", l.span),
            };
            self.res.insert(key(l), tape.clone());
            bound.push(tape.clone());
            let fields = self.residual(&l.body);
            let rec = quote!((#(#fields,)*));
            let (trip, range) = match &l.header {
                Header::For { trip, .. } => (trip.clone(), Some(&hoisted)),
                Header::While { .. } => (Trip::Dynamic, None),
            };
            match trip {
                Trip::Dynamic => {
                    // A run-time range knows its length up front: one
                    // allocation (a `while` grows as it goes).
                    let alloc = match range {
                        // (Capped: an absurd range must not abort on the
                        // allocation before its first iteration.)
                        Some(r) => quote!(::std::vec::Vec::with_capacity(
                            ::core::cmp::min(::core::iter::Iterator::size_hint(&(#r)).0, 1 << 20)
                        )),
                        None => quote!(::std::vec::Vec::new()),
                    };
                    out.extend(quote!(let mut #tape = #alloc;));
                    record = quote!(#tape.push(#rec););
                }
                fixed => {
                    let count = match self.count.get(&key(l)) {
                        Some(c) => c.clone(),
                        None => self.names.fresh("count", l.span),
                    };
                    self.count.insert(key(l), count.clone());
                    if !self.step.contains_key(&key(l)) {
                        let step = self.names.fresh("step", l.span);
                        self.step.insert(key(l), step);
                    }
                    bound.push(count.clone());
                    out.extend(match fixed {
                        Trip::Const(n) => {
                            quote!(let mut #tape = [const { ::core::option::Option::None }; #n];)
                        }
                        Trip::LikeArray(a) => {
                            quote!(let mut #tape = ::adrift::__private::tape_like(&#a);)
                        }
                        Trip::Dynamic => unreachable!("matched above"),
                    });
                    out.extend(quote!(let mut #count = 0usize;));
                    record = quote! {
                        #tape[#count] = ::core::option::Option::Some(#rec);
                        #count += 1;
                    };
                }
            }
        }
        let exit = render::exit(body, l);
        out.extend(match &l.header {
            Header::For { var, .. } => {
                let i = &body.vars[*var].name;
                quote!(for #i in #hoisted { #exit #enter #code #record #leave })
            }
            Header::While { cond, test } => {
                let c = self.fwd_region(cond);
                quote!(loop { #exit #enter #c if !(#test) { #restore break; } #code #record #leave })
            }
        });
        out
    }

    // ---- reverse sweep ----

    /// The reverse actions of a region, after its `seeds`.
    fn rev_acts(&mut self, r: &'a Region, seeds: Vec<Act<'a>>) -> Vec<Act<'a>> {
        let (body, act, sh) = (self.body, self.act, self.sh);
        let mut acts = seeds;
        for n in r.nodes.iter().rev() {
            match n {
                Node::Def(s) => {
                    if !act.active(s.lhs) {
                        continue;
                    }
                    let by = &sh.bar[s.lhs];
                    match &s.op {
                        Op::Use(o) => acts.extend(self.contrib(o, quote!(#by), false, false)),
                        Op::Prim {
                            rule,
                            args,
                            int_args,
                        } => {
                            let guard = self.conditional.contains(&s.lhs);
                            let before = acts.len();
                            let c = render::ctx(body, s.lhs, args, int_args);
                            // `t.b * alpha` of a field the macro cannot see:
                            // the scalar's cotangent is ⟨t.b, ȳ⟩, which is
                            // `t.b * ȳ` for an `f64` field and the dot
                            // product for a vector or matrix one.
                            let scaled = std::ptr::eq(*rule, &crate::rules::MUL)
                                && args
                                    .iter()
                                    .any(|a| render::operand_shape(body, a) == Shape::Scalar)
                                && args
                                    .iter()
                                    .any(|a| render::operand_shape(body, a) != Shape::Scalar);
                            for (o, row) in (rule.partials)(&c).iter().enumerate() {
                                let bo = if rule.outputs == 1 {
                                    quote!(#by)
                                } else {
                                    let i = syn::Index::from(o);
                                    quote!(#by.#i)
                                };
                                for (p, a) in row.iter().zip(args) {
                                    if scaled
                                        && render::operand_shape(body, a) == Shape::Scalar
                                        && let crate::rules::Partial::Times(other) = p
                                    {
                                        let v = quote!(::adrift::Tangent::dot(&#other, &#bo));
                                        acts.extend(self.contrib(a, v, false, true));
                                    } else if matches!(p, crate::rules::Partial::Cast) {
                                        // Back to the input's own type (`usize`: zero),
                                        // named by the input (a sum of integer fields
                                        // has no other type to infer it from).
                                        let x = render::primal(body, a);
                                        let v =
                                            quote!(::adrift::__private::cotangent_like(&#x, #bo));
                                        acts.extend(self.contrib(a, v, false, false));
                                    } else if let Some((v, neg)) = render::apply(p, &bo) {
                                        acts.extend(self.contrib(a, v, neg, true));
                                    }
                                }
                            }
                            if guard && acts.len() > before {
                                let inner = acts.split_off(before);
                                acts.push(Act::Guard(by.clone(), inner));
                            }
                        }
                        Op::Array(v) => {
                            for (i, o) in v.iter().enumerate() {
                                let i = syn::Index::from(i);
                                acts.extend(self.contrib(o, quote!(#by[#i]), false, false));
                            }
                        }
                        Op::Tuple(v) => {
                            for (i, o) in v.iter().enumerate() {
                                let i = syn::Index::from(i);
                                acts.extend(self.contrib(o, quote!(#by.#i), false, false));
                            }
                        }
                        Op::Struct { fields, .. } => {
                            for (m, o) in fields {
                                acts.extend(self.contrib(o, quote!(#by.#m), false, false));
                            }
                        }
                        Op::Update { base, path, value } => {
                            // The replaced part's cotangent goes to `value`,
                            // the rest to `base`.
                            let mut part = Place {
                                root: s.lhs,
                                proj: vec![],
                            };
                            part.proj.extend(path.iter().cloned());
                            let pv = render::bar_read(body, by, &part);
                            acts.extend(self.contrib(value, pv.clone(), false, false));
                            // The zero takes the updated part's shape when
                            // known (`0.0` for an element of an `[f64; N]`),
                            // so the tape need not keep `value` to name its type.
                            let zero = if render::place_shape(body, &part) == Shape::Scalar {
                                quote!(0.0)
                            } else if matches!(value, Operand::Const(_)) {
                                // A passive value (`s.steps += 1`, `s.done =
                                // true`): the zero of the part's own type.
                                quote!(::adrift::zero_like(&#pv))
                            } else {
                                render::zero(body, value)
                            };
                            let rest =
                                render::bar_cleared(body, &body.scratch, by, s.lhs, path, &zero);
                            acts.extend(self.contrib(base, rest, false, false));
                        }
                        Op::Seq(q) => acts.extend(self.seq_reverse(q, by)),
                        Op::Call { args, .. } => {
                            let guard = self.conditional.contains(&s.lhs);
                            let before = acts.len();
                            let (pb, ct) = (&sh.pb[s.lhs], &sh.ct[s.lhs]);
                            acts.push(Act::Raw(quote!(let #ct = #pb(#by);)));
                            let diff = args.iter().filter_map(|a| match a {
                                CallArg::Diff { value, by_ref } => Some((value, *by_ref)),
                                CallArg::Inactive(_) => None,
                            });
                            for (j, (o, by_ref)) in diff.enumerate() {
                                let j = syn::Index::from(j);
                                let mut ct = quote!(#ct.#j);
                                // `&arr` passed to a slice parameter comes back
                                // as a `Vec`: in the array's own type.
                                if by_ref
                                    && !matches!(
                                        render::operand_shape(body, o),
                                        Shape::Scalar
                                            | Shape::Linalg
                                            | Shape::Slice(_)
                                            | Shape::Vec(_)
                                    )
                                {
                                    let p = render::primal(body, o);
                                    ct = quote!(::adrift::__private::cotangent_of(&#p, #ct));
                                }
                                acts.extend(self.contrib(o, ct, false, false));
                            }
                            if guard {
                                let inner = acts.split_off(before);
                                acts.push(Act::Guard(by.clone(), inner));
                            }
                        }
                        Op::Inactive(_) => {}
                    }
                }
                Node::Branch(b) => {
                    if !self.res.contains_key(&key(b)) {
                        continue;
                    }
                    let arms = b
                        .arms
                        .iter()
                        .map(|a| {
                            let seeds = b
                                .outs
                                .iter()
                                .zip(&a.yields)
                                .filter(|(o, _)| act.active(**o))
                                .filter_map(|(&o, y)| {
                                    let bo = &sh.bar[o];
                                    self.contrib(y, quote!(#bo), false, false)
                                })
                                .collect();
                            self.rev_acts(a, seeds)
                        })
                        .collect();
                    acts.push(Act::Branch(b, arms));
                }
                Node::Loop(l) => {
                    if !self.res.contains_key(&key(l)) {
                        continue;
                    }
                    let mut seeds = Vec::new();
                    for (k, c) in l.carried.iter().enumerate() {
                        if carry_active(act, c) {
                            let acc = self
                                .names
                                .fresh(&format!("bar_{}", body.vars[c.post].name), l.span);
                            self.acc.insert(c.param, acc.clone());
                            seeds.extend(self.contrib(
                                &l.body.yields[k],
                                quote!(#acc),
                                false,
                                false,
                            ));
                        }
                    }
                    let inner = self.rev_acts(&l.body, seeds);
                    acts.push(Act::Loop(l, inner));
                    for c in &l.carried {
                        if let Some(acc) = self.acc.get(&c.param) {
                            let acc = acc.clone();
                            acts.extend(self.contrib(&c.pre, quote!(#acc), false, false));
                        }
                    }
                }
            }
        }
        acts
    }

    /// Declares (zero) the accumulators of outer variables that a nested
    /// region contributes to, before that region.
    fn predeclare(
        &self,
        inner: &[Act],
        defined_inside: &HashSet<VarId>,
        declared: &mut [bool],
    ) -> TokenStream {
        let mut roots = HashSet::new();
        contributed(inner, &mut roots);
        let mut roots: Vec<VarId> = roots
            .into_iter()
            .filter(|r| !defined_inside.contains(r) && !declared[*r])
            .collect();
        roots.sort();
        let mut out = TokenStream::new();
        for r in roots {
            let (bar, z) = (&self.sh.bar[r], render::zero_var(self.body, r));
            out.extend(quote!(let mut #bar = #z;));
            declared[r] = true;
        }
        out
    }

    fn emit(&self, acts: &[Act], declared: &mut [bool], counts: &[usize]) -> TokenStream {
        let body = self.body;
        let mut rev = TokenStream::new();
        for a in acts {
            match a {
                Act::Raw(ts) => rev.extend(ts.clone()),
                Act::Contrib {
                    target,
                    value,
                    neg,
                    scalar,
                } => {
                    let r = target.root;
                    let bar = &self.sh.bar[r];
                    if !declared[r] {
                        declared[r] = true;
                        if target.proj.is_empty() {
                            let m = (counts[r] > 1).then(|| quote!(mut));
                            let v = if *neg { quote!(-#value) } else { value.clone() };
                            rev.extend(quote!(let #m #bar = #v;));
                            continue;
                        }
                        let z = render::zero_var(body, r);
                        rev.extend(quote!(let mut #bar = #z;));
                    }
                    let place = render::bar_place(body, bar, target);
                    let shape = render::place_shape(body, target);
                    rev.extend(match (scalar, neg) {
                        (true, false) => quote!(#place += #value;),
                        (true, true) => quote!(#place -= #value;),
                        (false, _) if matches!(shape, Shape::Slice(_)) => {
                            quote!(::adrift::__private::accumulate_slice(&mut #place, &#value);)
                        }
                        (false, _) if matches!(shape, Shape::Vec(_)) => {
                            quote!(::adrift::__private::accumulate_vec(&mut #place, #value);)
                        }
                        (false, _) => quote!(::adrift::Tangent::accumulate(&mut #place, &#value);),
                    });
                }
                Act::Guard(bar, inner) => {
                    rev.extend(self.predeclare(inner, &HashSet::new(), declared));
                    let mut d = declared.to_vec();
                    let code = self.emit(inner, &mut d, counts);
                    rev.extend(quote!(if #bar != 0.0 { #code }));
                }
                Act::Branch(b, arms) => {
                    let mut inside = HashSet::new();
                    b.arms.iter().for_each(|a| defined(a, &mut inside));
                    for arm in arms {
                        rev.extend(self.predeclare(arm, &inside, declared));
                    }
                    let res = &self.res[&key(*b)];
                    let n = b.arms.len();
                    let cases = b.arms.iter().zip(arms).enumerate().map(|(i, (a, acts))| {
                        let mut d = declared.to_vec();
                        let code = self.emit(acts, &mut d, counts);
                        let names = self.keep_used(a, &self.bound[&key(a)], &code);
                        let pat = encode(i, n, self.pattern(&names));
                        quote!(#pat => { #code })
                    });
                    rev.extend(quote!(match #res { #(#cases)* }));
                }
                Act::Loop(l, inner) => {
                    let mut inside = HashSet::new();
                    defined(&l.body, &mut inside);
                    for c in &l.carried {
                        inside.insert(c.param);
                    }
                    if let Header::For { var, .. } = &l.header {
                        inside.insert(*var);
                    }
                    rev.extend(self.predeclare(inner, &inside, declared));
                    let mut carry_in = TokenStream::new();
                    for c in &l.carried {
                        let Some(acc) = self.acc.get(&c.param) else {
                            continue;
                        };
                        let start = if declared[c.post] {
                            self.sh.bar[c.post].to_token_stream()
                        } else {
                            render::zero_var(body, c.post)
                        };
                        carry_in.extend(quote!(let mut #acc = #start;));
                    }
                    let tape = &self.res[&key(*l)];
                    let mut fields: Vec<Ident> = Vec::new();
                    if let Header::For { var, .. } = &l.header {
                        fields.push(body.vars[*var].name.clone());
                    }
                    fields.extend(l.carried.iter().map(|c| body.vars[c.param].name.clone()));
                    fields.extend(self.bound[&key(&l.body)].iter().cloned());
                    let mut d = declared.to_vec();
                    let code = self.emit(inner, &mut d, counts);
                    let mut back = TokenStream::new();
                    for c in &l.carried {
                        if let Some(acc) = self.acc.get(&c.param) {
                            back.extend(if d[c.param] {
                                let b = &self.sh.bar[c.param];
                                quote!(#acc = #b;)
                            } else {
                                let z = render::zero_var(body, c.param);
                                quote!(#acc = #z;)
                            });
                        }
                    }
                    rev.extend(carry_in);
                    let iteration = quote!({ #code #back });
                    let fields = self.keep_used(&l.body, &fields, &iteration);
                    let pat = self.pattern(&fields);
                    rev.extend(match self.count.get(&key(*l)) {
                        Some(count) => {
                            let k = &self.step[&key(*l)];
                            quote! {
                                for #k in (0..#count).rev() {
                                    if let ::core::option::Option::Some(#pat) = #tape[#k].take() #iteration
                                }
                            }
                        }
                        None => quote! {
                            while let ::core::option::Option::Some(#pat) = #tape.pop() #iteration
                        },
                    });
                }
            }
        }
        rev
    }
}
