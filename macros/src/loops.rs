//! Lowering of `for` and `while`: the variables the body assigns are
//! carried (pre-loop value, value at the start of an iteration, value after
//! the loop), and the trip count is classified for the reverse sweep's tape.

use crate::fence::is_compound_assign;
use crate::ir::{Carry, Header, Loop, Node, Op, Operand, Origin, Place, Proj, Region, Trip};
use crate::lower::{Lowerer, Val, strip_version};
use crate::sig::Shape;
use proc_macro2::Span;
use quote::{ToTokens, quote};
use std::collections::{BTreeSet, HashMap};
use syn::visit::Visit;
use syn::{Expr, Pat};

/// The names a block assigns (`x = ..`, `x += ..`, `x[i] = ..`, `x.f = ..`),
/// for the variables a loop carries.
pub(crate) fn assigned_names(b: &syn::Block) -> BTreeSet<String> {
    struct Finder(BTreeSet<String>);
    fn root(e: &Expr) -> Option<String> {
        match e {
            Expr::Path(p) => p.path.get_ident().map(|i| i.to_string()),
            Expr::Field(f) => root(&f.base),
            Expr::Index(i) => root(&i.expr),
            Expr::Paren(p) => root(&p.expr),
            _ => None,
        }
    }
    impl<'ast> Visit<'ast> for Finder {
        fn visit_expr_assign(&mut self, a: &'ast syn::ExprAssign) {
            if let Some(r) = root(&a.left) {
                self.0.insert(r);
            }
            syn::visit::visit_expr_assign(self, a);
        }
        fn visit_expr_binary(&mut self, b: &'ast syn::ExprBinary) {
            if is_compound_assign(&b.op)
                && let Some(r) = root(&b.left)
            {
                self.0.insert(r);
            }
            syn::visit::visit_expr_binary(self, b);
        }
        // `v.push(x)` changes `v`.
        fn visit_expr_method_call(&mut self, m: &'ast syn::ExprMethodCall) {
            if m.method == "push"
                && let Some(r) = root(&m.receiver)
            {
                self.0.insert(r);
            }
            syn::visit::visit_expr_method_call(self, m);
        }
        fn visit_expr_closure(&mut self, _: &'ast syn::ExprClosure) {}
        fn visit_item(&mut self, _: &'ast syn::Item) {}
    }
    let mut f = Finder(BTreeSet::new());
    f.visit_block(b);
    f.0
}

impl<'a> Lowerer<'a> {
    /// Sets up the carried variables of a loop whose body is `body`: the
    /// outer bindings the body assigns.
    pub(crate) fn carry(&mut self, body: &syn::Block, span: Span) -> Vec<(usize, Carry)> {
        let mut out: Vec<(usize, Carry)> = Vec::new();
        for name in assigned_names(body)
            .into_iter()
            .chain(self.hidden_carried())
        {
            let Some(&b) = self.scope.get(&name) else {
                continue;
            };
            let pre = self.bindings[b];
            if pre == crate::lower::CLOSURE
                || matches!(self.vars[pre].origin, Origin::Arg(_))
                || out.iter().any(|(x, _)| *x == b)
            {
                continue;
            }
            let shape = self.vars[pre].shape.clone();
            let base = strip_version(&self.vars[pre].name);
            let pname = self.names.fresh(&base, span);
            let param = self.new_var(pname, shape.clone());
            let qname = self.names.fresh(&base, span);
            let post = self.new_var(qname, shape);
            self.bindings[b] = param;
            out.push((
                b,
                Carry {
                    pre: Operand::Place(Place {
                        root: pre,
                        proj: vec![],
                    }),
                    param,
                    post,
                },
            ));
        }
        out
    }

    /// After a loop body: its yields, and the scope with the post versions.
    pub(crate) fn finish_loop(
        &mut self,
        scope: HashMap<String, usize>,
        carried: &[(usize, Carry)],
    ) -> Vec<Operand> {
        let yields = carried
            .iter()
            .map(|(b, _)| {
                Operand::Place(Place {
                    root: self.bindings[*b],
                    proj: vec![],
                })
            })
            .collect();
        self.scope = scope;
        for (b, c) in carried {
            self.bindings[*b] = c.post;
        }
        yields
    }

    pub(crate) fn for_loop(&mut self, f: &syn::ExprForLoop) {
        if self.linalg_iter_refused(&f.expr) {
            return;
        }
        if let Some(indexed) = iter_mut_loop(f) {
            match indexed {
                Ok(g) => self.for_loop(&g),
                Err((span, msg)) => self.errs.push(span, msg.to_string()),
            }
            return;
        }
        if let Some(g) = windows_loop(f) {
            self.for_loop(&g);
            return;
        }
        // `for (i, v) in xs.iter().skip(1).enumerate()`: `i` counts the items
        // from 0, not their index: a counter, bumped before the body (so a
        // `continue` keeps it right).
        if let (Expr::MethodCall(m), Pat::Tuple(t)) = (strip(&f.expr), &*f.pat)
            && m.method == "enumerate"
            && m.args.is_empty()
            && t.elems.len() == 2
            && matches!(strip(&m.receiver), Expr::MethodCall(a)
                if matches!(a.method.to_string().as_str(), "rev" | "skip" | "take" | "step_by"))
        {
            let (i, v, inner, body) = (&t.elems[0], &t.elems[1], &m.receiver, &f.body);
            let span = f.for_token.span;
            let counter: syn::Stmt =
                syn::parse_quote_spanned! {span=> let mut __adrift_c = 0usize; };
            let syn::Stmt::Local(counter) = counter else {
                return;
            };
            let stmts = &body.stmts;
            let g: syn::ExprForLoop = syn::parse_quote_spanned! {span=>
                for #v in #inner {
                    let #i = __adrift_c;
                    __adrift_c += 1;
                    #(#stmts)*
                }
            };
            self.local(&counter);
            self.for_loop(&g);
            return;
        }
        let span = f.for_token.span;
        let before = self.scope.clone();
        // The iteration: a range of integers, or the elements of an array;
        // a range may go through `.rev()`, `.step_by(k)`, `.skip(n)` and
        // `.take(n)` (integers: decisions, kept as written).
        let mut adaptors: Vec<(syn::Ident, Option<proc_macro2::TokenStream>)> = Vec::new();
        let (found, iter) = crate::iter::index_adaptors(&f.expr);
        for m in found {
            let name = m.method.to_string();
            let arg = match m.args.first() {
                Some(a) => match self.decide(a) {
                    Some(Val::Inact(t, _)) | Some(Val::Diff(Operand::Const(t), _)) => Some(t),
                    Some(Val::Diff(Operand::Place(p), Shape::Opaque)) => {
                        Some(self.place_tokens(&p))
                    }
                    _ => {
                        self.errs.push_spanned(
                            a,
                            format!("the argument of `.{name}(..)` must be an integer"),
                        );
                        return;
                    }
                },
                None => None,
            };
            adaptors.push((m.method.clone(), arg));
        }
        // (Over an array they apply to its indices, so `.enumerate()` before
        // them counts from the array's start, as the iterator does.)
        let rev = adaptors.len() == 1 && adaptors[0].0 == "rev";
        let carried;
        let header_var;
        let mut elem = None;
        let mut enumerate = false;
        let mut zipped: Option<Place> = None;
        let (range, trip) = match iter {
            Expr::Range(r) => {
                let (Some(start), Some(end)) = (&r.start, &r.end) else {
                    self.errs
                        .push_spanned(r, "a `for` range needs both bounds (`a..b`)");
                    return;
                };
                // A bound is known at compile time if it names no local, or
                // names an immutable local bound to a literal (`let n = 20;`).
                let (cs, ce) = (self.const_bound(start), self.const_bound(end));
                let dynamic = cs.is_none() || ce.is_none();
                // (An integer field, `0..w.n`, has a type the macro cannot
                // see: its tokens, and rustc checks the type.)
                let int = |l: &Self, v: Option<Val>| match v {
                    Some(Val::Inact(t, _)) | Some(Val::Diff(Operand::Const(t), _)) => Some(t),
                    Some(Val::Diff(Operand::Place(p), Shape::Opaque)) => Some(l.place_tokens(&p)),
                    _ => None,
                };
                let (sv, ev) = (self.decide(start), self.decide(end));
                let (Some(s), Some(e)) = (int(self, sv), int(self, ev)) else {
                    self.errs
                        .push_spanned(r, "the bounds of a `for` range must be integers");
                    return;
                };
                let inclusive = matches!(r.limits, syn::RangeLimits::Closed(_));
                let range = if inclusive {
                    quote!(#s..=#e)
                } else {
                    quote!(#s..#e)
                };
                let mut range = range;
                for (name, arg) in &adaptors {
                    range = match arg {
                        Some(a) => quote!((#range).#name(#a)),
                        None => quote!((#range).#name()),
                    };
                }
                // In i128, so negative bounds count right; never below zero.
                let one = if inclusive { quote!(+ 1) } else { quote!() };
                let generic = |e: &Expr| {
                    let ts = e.to_token_stream().to_string();
                    self.const_params
                        .iter()
                        .any(|c| ts.split_whitespace().any(|w| w == c))
                };
                let from_zero = matches!(strip(start), Expr::Lit(l) if l.lit.to_token_stream().to_string() == "0");
                let trip = match (cs, ce) {
                    // Stepped, skipped or cut short: counted at run time.
                    _ if !adaptors.is_empty() && !rev => Trip::Dynamic,
                    // `0..N` of a const parameter: `[_; N]` (arithmetic on
                    // `N` is not allowed in an array length on stable Rust).
                    (Some(_), Some(e))
                        if from_zero
                            && !inclusive
                            && generic(end)
                            && matches!(strip(end), Expr::Path(_)) =>
                    {
                        Trip::Const(e)
                    }
                    _ if generic(start) || generic(end) => Trip::Dynamic,
                    // A long literal range keeps its tape on the heap: a
                    // fixed-size tape lives on the stack, and nested loops
                    // multiply it (a 200-step scan around a 50-step solve
                    // overflowed a test thread's 2 MB).
                    (Some(s), Some(e))
                        if literal_trip(&s, &e, inclusive).is_some_and(|n| n > MAX_STACK_TRIP) =>
                    {
                        Trip::Dynamic
                    }
                    (Some(s), Some(e)) if !dynamic => Trip::Const(quote!({
                        let n = (#e) as i128 - (#s) as i128 #one;
                        if n > 0 { n as usize } else { 0 }
                    })),
                    _ => Trip::Dynamic,
                };
                (range, trip)
            }
            e => {
                // `for x in arr`, `&arr`, `arr.iter()`, `arr.iter().enumerate()`:
                // an index loop over the array (the index is the position).
                let e = match e {
                    Expr::MethodCall(m) if m.method == "enumerate" && m.args.is_empty() => {
                        enumerate = true;
                        strip(&m.receiver)
                    }
                    e => e,
                };
                // `a.iter().zip(&b)`: both arrays, index by index.
                let (e, other) = match e {
                    Expr::MethodCall(m) if m.method == "zip" && m.args.len() == 1 => {
                        (strip(&m.receiver), Some(&m.args[0]))
                    }
                    e => (e, None),
                };
                let place_like = |x: &Expr| {
                    matches!(
                        strip(x),
                        Expr::Path(_) | Expr::Field(_) | Expr::Index(_) | Expr::Array(_)
                    )
                };
                let mut passive = false;
                let mut array = |x: &Expr| -> Option<Place> {
                    let x = array_operand(x);
                    if !place_like(x) {
                        return None;
                    }
                    match self.expr(x) {
                        Some(Val::Diff(Operand::Place(p), _)) => Some(p),
                        // `for v in SPEEDS` of a `const` table: a local copy.
                        Some(Val::Diff(o @ Operand::Const(_), s)) => {
                            Some(self.temp(Op::Use(o), s, syn::spanned::Spanned::span(x)))
                        }
                        Some(Val::Inact(..)) => {
                            passive = true;
                            None
                        }
                        _ => None,
                    }
                };
                let (arr, arr2) = match other {
                    None => (array(e), None),
                    Some(o) => (array(e), Some(array(o))),
                };
                let (Some(arr), None | Some(Some(_))) = (arr, &arr2) else {
                    if passive {
                        self.errs.push_spanned(
                            e,
                            "a loop over integers or `bool`s is written over their indices: \
                             `for i in 0..gears.len() { let g = gears[i]; .. }`",
                        );
                        return;
                    }
                    self.errs.push_spanned(
                        e,
                        "`for` loops are supported over integer ranges (`0..n`, `a..=b`) and \
                         arrays of differentiable values (`for x in arr`, `&arr`, `arr.iter()`, \
                         `arr.iter().enumerate()`, `a.iter().zip(&b)`, `arr.iter_mut()`, `xs.windows(k)` and \
                         `xs.chunks_exact(k)` with a literal `k`), then \
                         `.rev()`, `.skip(n)`, `.take(n)` and `.step_by(k)` (after an \
                         `.enumerate()`, which then counts from the array's start); for \
                         `.filter(..)` or `.map(..)`, test or compute inside the loop",
                    );
                    return;
                };
                zipped = arr2.flatten();
                let a = self.place_tokens(&arr);
                let len = match &zipped {
                    // As `zip` does, the shorter of the two.
                    Some(b) => {
                        let b = self.place_tokens(b);
                        quote!(#a.len().min(#b.len()))
                    }
                    None => quote!(#a.len()),
                };
                // (A slice's length is known only at run time.)
                let slice = arr.proj.is_empty()
                    && matches!(self.vars[arr.root].shape, Shape::Slice(_) | Shape::Vec(_));
                elem = Some(arr);
                let mut range = quote!(0..#len);
                for (name, arg) in &adaptors {
                    range = match arg {
                        Some(a) => quote!((#range).#name(#a)),
                        None => quote!((#range).#name()),
                    };
                }
                // Stepped, skipped or cut short: counted at run time.
                let trip = if (adaptors.is_empty() || rev) && !slice {
                    Trip::LikeArray(a)
                } else {
                    Trip::Dynamic
                };
                (range, trip)
            }
        };
        carried = self.carry(&f.body, span);
        // The loop variable, fresh each iteration.
        match (&*f.pat, &elem) {
            (Pat::Ident(pi), None) => {
                let name = self.names.claim_user(&pi.ident, &mut self.claimed);
                header_var = self.new_var(name, Shape::Int);
                self.let_bind(pi.ident.to_string(), header_var);
            }
            (Pat::Wild(_), None) => {
                let name = self.names.fresh("i", span);
                header_var = self.new_var(name, Shape::Int);
            }
            (pat, Some(arr)) => {
                let name = self.names.fresh("k", span);
                header_var = self.new_var(name.clone(), Shape::Int);
                // `(i, x)` of `.enumerate()`: `i` is the loop's own index.
                let pat = match (enumerate, pat) {
                    (true, Pat::Tuple(t)) if t.elems.len() == 2 => {
                        match &t.elems[0] {
                            Pat::Ident(pi) if pi.by_ref.is_none() && pi.subpat.is_none() => {
                                self.let_bind(pi.ident.to_string(), header_var);
                            }
                            Pat::Wild(_) => {}
                            other => {
                                self.errs.push_spanned(
                                    other,
                                    "the index of `.enumerate()` must be bound to a name or `_`",
                                );
                                return;
                            }
                        }
                        &t.elems[1]
                    }
                    (true, other) => {
                        self.errs.push_spanned(
                            other,
                            "`.enumerate()` yields pairs: write `for (i, x) in arr.iter().enumerate()`",
                        );
                        return;
                    }
                    (false, pat) => pat,
                };
                // `for &x in arr.iter()`: the element itself.
                let pat = deref_pat(pat);
                // `(a, b)` of `.zip(..)`: the second array's element too.
                let (pat, second) = match (&zipped, pat) {
                    (Some(b), Pat::Tuple(t)) if t.elems.len() == 2 => (
                        deref_pat(&t.elems[0]),
                        Some((deref_pat(&t.elems[1]), b.clone())),
                    ),
                    (Some(_), other) => {
                        self.errs.push_spanned(
                            other,
                            "`.zip(..)` yields pairs: write `for (a, b) in x.iter().zip(&y)`",
                        );
                        return;
                    }
                    (None, pat) => (pat, None),
                };
                let mut p = arr.clone();
                p.proj.push(Proj::Index(name.to_token_stream()));
                let sh = shape_through(&self.vars[arr.root].shape, &p.proj);
                let elem_val = Val::Diff(Operand::Place(p), sh);
                // Bind inside the body region (below).
                self.loops += 1;
                let second = second.map(|(pat, b)| {
                    let mut p = b.clone();
                    p.proj.push(Proj::Index(name.to_token_stream()));
                    let sh = shape_through(&self.vars[b.root].shape, &p.proj);
                    (pat, Val::Diff(Operand::Place(p), sh))
                });
                let (mut nodes, ()) = self.in_region(|l| {
                    l.bind(pat, elem_val, None, span);
                    if let Some((pat, v)) = second {
                        l.bind(pat, v, None, span);
                    }
                });
                let (body_nodes, ()) = self.in_region(|l| {
                    l.loop_body(&f.body);
                });
                self.loops -= 1;
                nodes.extend(body_nodes);
                let yields = self.finish_loop(before, &carried);
                self.push_loop(
                    Header::For {
                        var: header_var,
                        range,
                        trip,
                    },
                    carried,
                    nodes,
                    yields,
                    span,
                );
                return;
            }
            (other, None) => {
                self.errs
                    .push_spanned(other, "the `for` pattern must be a name or `_`");
                return;
            }
        }
        self.loops += 1;
        let (nodes, _) = self.in_region(|l| l.loop_body(&f.body));
        self.loops -= 1;
        let yields = self.finish_loop(before, &carried);
        self.push_loop(
            Header::For {
                var: header_var,
                range,
                trip,
            },
            carried,
            nodes,
            yields,
            span,
        );
    }

    pub(crate) fn while_loop(&mut self, w: &syn::ExprWhile) {
        if let Expr::Let(l) = &*w.cond {
            self.errs
                .push(l.let_token.span, "`while let` is not supported");
            return;
        }
        let span = w.while_token.span;
        let before = self.scope.clone();
        let carried = self.carry(&w.body, span);
        self.loops += 1;
        let (cond_nodes, test) = self.in_region(|l| l.cond(&w.cond));
        let (nodes, _) = self.in_region(|l| l.loop_body(&w.body));
        self.loops -= 1;
        let Some(test) = test else {
            self.scope = before;
            return;
        };
        let yields = self.finish_loop(before, &carried);
        let cond = Region {
            nodes: cond_nodes,
            yields: vec![],
        };
        self.push_loop(Header::While { cond, test }, carried, nodes, yields, span);
    }

    pub(crate) fn push_loop(
        &mut self,
        header: Header,
        carried: Vec<(usize, Carry)>,
        nodes: Vec<Node>,
        yields: Vec<Operand>,
        span: Span,
    ) {
        self.nodes.push(Node::Loop(Loop {
            header,
            carried: carried.into_iter().map(|(_, c)| c).collect(),
            body: Region { nodes, yields },
            exit: Vec::new(),
            span,
        }));
    }

    /// Whether an expression reads a local variable or argument (then a
    /// loop bound is only known at run time).
    /// The tokens of a loop bound known at compile time, if it is.
    fn const_bound(&self, e: &Expr) -> Option<proc_macro2::TokenStream> {
        if let Expr::Path(p) = strip(e)
            && let Some(id) = p.path.get_ident()
            && let Some(v) = self.lookup(&id.to_string())
        {
            return self.int_literals.get(&v).cloned();
        }
        // No local: literals, consts and their arithmetic, as written.
        (!self.mentions_locals(e)).then(|| e.to_token_stream())
    }

    pub(crate) fn mentions_locals(&self, e: &Expr) -> bool {
        struct Finder<'s>(&'s HashMap<String, usize>, bool);
        impl<'ast> Visit<'ast> for Finder<'_> {
            fn visit_path(&mut self, p: &'ast syn::Path) {
                if let Some(i) = p.get_ident()
                    && self.0.contains_key(&i.to_string())
                {
                    self.1 = true;
                }
            }
        }
        let mut f = Finder(&self.scope, false);
        f.visit_expr(e);
        f.1
    }
}

/// `x` of `&x` (a pattern over `.iter()` elements): the element itself.
fn deref_pat(p: &Pat) -> &Pat {
    match p {
        Pat::Reference(r) if r.mutability.is_none() => &r.pat,
        p => p,
    }
}

/// The array of `arr`, `&arr`, `arr.iter()`, `arr.into_iter()`.
fn array_operand(e: &Expr) -> &Expr {
    match strip(e) {
        Expr::MethodCall(m)
            if (m.method == "iter" || m.method == "into_iter") && m.args.is_empty() =>
        {
            &m.receiver
        }
        Expr::Reference(r) if r.mutability.is_none() => &r.expr,
        e => e,
    }
}

/// `e` without parentheses and invisible groups.
/// `for x in xs.iter_mut() { .. *x = .. }` (or `for (i, x) in
/// xs.iter_mut().enumerate()`) as the index loop it means: `x` a copy of
/// `xs[i]`, written back at the end of each pass (`*x` is `x`). A `break`
/// or `continue` of this loop would skip the write-back, so it is refused.
fn iter_mut_loop(
    f: &syn::ExprForLoop,
) -> Option<Result<syn::ExprForLoop, (proc_macro2::Span, &'static str)>> {
    // `.rev()`, `.skip(n)`, `.take(n)`, `.step_by(k)` after it pick the
    // indices (an `.enumerate()` before them counts from the start).
    let (adaptors, outer) = crate::iter::index_adaptors(&f.expr);
    let (inner, enumerate) = match outer {
        Expr::MethodCall(m) if m.method == "enumerate" && m.args.is_empty() => {
            (strip(&m.receiver), true)
        }
        e => (e, false),
    };
    // `xs.iter_mut().zip(ys.iter())`: a read array beside the written one.
    let (inner, zipped) = match inner {
        Expr::MethodCall(m) if m.method == "zip" && m.args.len() == 1 => {
            (strip(&m.receiver), Some(read_array(&m.args[0])))
        }
        e => (e, None),
    };
    // `for x in &mut xs` is `xs.iter_mut()`.
    let arr = match inner {
        Expr::Reference(r)
            if r.mutability.is_some() && !enumerate && adaptors.is_empty() && zipped.is_none() =>
        {
            &r.expr
        }
        Expr::MethodCall(m) if m.method == "iter_mut" && m.args.is_empty() => &m.receiver,
        _ => return None,
    };
    // The item's pattern: `x`, or `(x, y)` when zipped; `(i, ..)` with
    // `.enumerate()`.
    let item = match (&*f.pat, enumerate) {
        (p, false) => p,
        (Pat::Tuple(t), true) if t.elems.len() == 2 => &t.elems[1],
        _ => return Some(Err((syn::spanned::Spanned::span(&*f.pat), ITER_MUT))),
    };
    let index = match (&*f.pat, enumerate) {
        (Pat::Tuple(t), true) => Some(t.elems[0].clone()),
        _ => None,
    };
    let (var, read) = match (item, zipped) {
        (Pat::Ident(x), None) => (x.ident.clone(), None),
        (Pat::Tuple(t), Some(ys)) if t.elems.len() == 2 => match &t.elems[0] {
            Pat::Ident(x) => (x.ident.clone(), Some((values(&t.elems[1]), ys))),
            _ => return Some(Err((syn::spanned::Spanned::span(&*f.pat), ITER_MUT))),
        },
        _ => return Some(Err((syn::spanned::Spanned::span(&*f.pat), ITER_MUT))),
    };
    use syn::visit_mut::VisitMut;
    struct Deref<'a> {
        var: &'a syn::Ident,
        depth: usize,
        exit: Option<proc_macro2::Span>,
    }
    impl VisitMut for Deref<'_> {
        fn visit_expr_mut(&mut self, e: &mut Expr) {
            if let Expr::Unary(u) = e
                && matches!(u.op, syn::UnOp::Deref(_))
                && matches!(&*u.expr, Expr::Path(p) if p.path.is_ident(self.var))
            {
                *e = (*u.expr).clone();
                return;
            }
            match e {
                Expr::ForLoop(_) | Expr::While(_) | Expr::Loop(_) | Expr::Closure(_) => {
                    self.depth += 1;
                    syn::visit_mut::visit_expr_mut(self, e);
                    self.depth -= 1;
                }
                Expr::Break(b) if self.depth == 0 => {
                    self.exit.get_or_insert(b.break_token.span);
                }
                Expr::Continue(c) if self.depth == 0 => {
                    self.exit.get_or_insert(c.continue_token.span);
                }
                e => syn::visit_mut::visit_expr_mut(self, e),
            }
        }
    }
    let mut body = f.body.clone();
    let mut v = Deref {
        var: &var,
        depth: 0,
        exit: None,
    };
    v.visit_block_mut(&mut body);
    if let Some(span) = v.exit {
        return Some(Err((
            span,
            "`break` and `continue` are not supported in a loop over `.iter_mut()`: loop over \
             the indices (`for i in 0..xs.len() { .. xs[i] = .. }`)",
        )));
    }
    let stmts = &body.stmts;
    let span = f.for_token.span;
    let bind_index = index.map(|i| quote::quote_spanned!(span=> let #i = __adrift_i;));
    let (bind_read, len) = match &read {
        Some((p, ys)) => (
            Some(quote::quote_spanned!(span=> let #p = #ys[__adrift_i];)),
            quote::quote_spanned!(span=> #arr.len().min(#ys.len())),
        ),
        None => (None, quote::quote_spanned!(span=> #arr.len())),
    };
    let mut range = quote::quote_spanned!(span=> 0..#len);
    for m in &adaptors {
        let (meth, args) = (&m.method, &m.args);
        range = quote::quote_spanned!(span=> (#range).#meth(#args));
    }
    Some(Ok(syn::parse_quote_spanned! {span=>
        for __adrift_i in #range {
            #bind_index
            #bind_read
            let mut #var = #arr[__adrift_i];
            { #(#stmts)* }
            #arr[__adrift_i] = #var;
        }
    }))
}

/// The longest literal range whose tape stays a fixed-size array on the
/// stack (longer ones, and nests, use the heap: one allocation each).
const MAX_STACK_TRIP: i128 = 64;

/// The trip count of a range whose bounds are integer literals.
fn literal_trip(
    s: &proc_macro2::TokenStream,
    e: &proc_macro2::TokenStream,
    inclusive: bool,
) -> Option<i128> {
    let lit = |t: &proc_macro2::TokenStream| {
        syn::parse2::<syn::LitInt>(t.clone())
            .ok()?
            .base10_parse::<i128>()
            .ok()
    };
    Some(lit(e)? - lit(s)? + i128::from(inclusive))
}

const ITER_MUT: &str = "a loop over `.iter_mut()` binds a name (`for x in xs.iter_mut()`, \
                        `for (i, x) in xs.iter_mut().enumerate()`, or `for (x, y) in \
                        xs.iter_mut().zip(ys.iter())`)";

/// The array a zip reads: `ys.iter()`, `&ys`, `ys`.
fn read_array(e: &Expr) -> &Expr {
    match strip(e) {
        Expr::MethodCall(m) if m.method == "iter" && m.args.is_empty() => &m.receiver,
        Expr::Reference(r) if r.mutability.is_none() => &r.expr,
        e => e,
    }
}

/// A pattern of a read item with its reference patterns taken off (`&y` is `y`).
fn values(p: &Pat) -> Pat {
    match p {
        Pat::Reference(r) => values(&r.pat),
        Pat::Tuple(t) => {
            let mut t = t.clone();
            t.elems = t.elems.iter().map(values).collect();
            Pat::Tuple(t)
        }
        p => p.clone(),
    }
}

/// `for w in xs.windows(k)` and `for c in xs.chunks_exact(k)` (also
/// through `.enumerate()`), with a literal `k`, as the index loop they mean:
/// `for i in 0..n { let w = [xs[i], .., xs[i + k - 1]]; .. }`, each window
/// an array (as in the iterator chains, iter.rs).
fn windows_loop(f: &syn::ExprForLoop) -> Option<syn::ExprForLoop> {
    let (src, enumerate) = match strip(&f.expr) {
        Expr::MethodCall(m) if m.method == "enumerate" && m.args.is_empty() => {
            (strip(&m.receiver), true)
        }
        e => (e, false),
    };
    let Expr::MethodCall(m) = src else {
        return None;
    };
    let exact = match m.method.to_string().as_str() {
        "windows" => false,
        "chunks_exact" => true,
        _ => return None,
    };
    let xs = strip(&m.receiver);
    if m.args.len() != 1 || !matches!(xs, Expr::Path(_) | Expr::Field(_) | Expr::Index(_)) {
        return None;
    }
    let Expr::Lit(syn::ExprLit {
        lit: syn::Lit::Int(k),
        ..
    }) = strip(&m.args[0])
    else {
        return None;
    };
    let k: usize = k.base10_parse().ok().filter(|&k| k > 0)?;
    let (index, pat) = match (&*f.pat, enumerate) {
        (Pat::Tuple(t), true) if t.elems.len() == 2 => (Some(&t.elems[0]), &t.elems[1]),
        (_, true) => return None,
        (p, false) => (None, p),
    };
    let span = f.for_token.span;
    let i = syn::Ident::new("__adrift_w", span);
    let (range, first): (Expr, Expr) = if exact {
        (
            syn::parse_quote!(0..#xs.len() / #k),
            syn::parse_quote!(#i * #k),
        )
    } else {
        (
            syn::parse_quote!(0..(#xs.len() + 1).saturating_sub(#k)),
            syn::parse_quote!(#i),
        )
    };
    let elems = (0..k).map(|j| quote!(#xs[(#first) + #j]));
    let bind_index = index.map(|p| quote!(let #p = #i;));
    let stmts = &f.body.stmts;
    let label = &f.label;
    Some(syn::parse_quote_spanned! {span=>
        #label for #i in #range {
            #bind_index
            let #pat = [#(#elems),*];
            #(#stmts)*
        }
    })
}

pub(crate) fn strip(e: &Expr) -> &Expr {
    match e {
        Expr::Paren(p) => strip(&p.expr),
        Expr::Group(g) => strip(&g.expr),
        e => e,
    }
}

/// The shape of a projection path from a root shape.
fn shape_through(s: &Shape, proj: &[Proj]) -> Shape {
    let mut s = s.clone();
    for p in proj {
        s = match p {
            Proj::Field(m) => s.field(m),
            Proj::Index(_) => s.index(),
        };
    }
    s
}
