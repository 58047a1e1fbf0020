//! Lowering of `if`/`else` and `match`: each arm is lowered from the same
//! scope into a region, and every variable an arm changes is merged into a
//! new version after the branch (a φ); a branch used as a value yields the
//! arms' values too.

use crate::ir::{Branch, Choice, Node, Operand, Place, Region};
use crate::lower::{Arm, Lowerer, Mode, Val, strip_version};
use crate::sig::Shape;
use proc_macro2::{Span, TokenStream};
use quote::quote;
use syn::{Expr, Pat};

impl<'a> Lowerer<'a> {
    /// Lowers the arms of a branch from the same scope and merges the
    /// variables they change; with `value`, also the arms' values.
    pub(crate) fn branch(
        &mut self,
        choice: Choice,
        arms: &[&Arm<'_, 'a>],
        value: bool,
        span: Span,
    ) -> Option<Val> {
        let scope = self.scope.clone();
        let before = self.bindings.clone();
        let mut regions = Vec::new();
        let mut afters = Vec::new();
        let mut values = Vec::new();
        for arm in arms {
            self.scope = scope.clone();
            self.bindings = before.clone();
            let (nodes, v) = self.in_region(|l| arm(l));
            regions.push(Region {
                nodes,
                yields: vec![],
            });
            afters.push(std::mem::take(&mut self.bindings));
            values.push(v);
        }
        self.scope = scope;
        self.bindings = before.clone();
        // The outer bindings some arm gave a new version.
        let changed: Vec<usize> = (0..before.len())
            .filter(|&b| afters.iter().any(|a| a[b] != before[b]))
            .collect();
        let mut outs = Vec::new();
        for b in changed {
            let old = before[b];
            let base = strip_version(&self.vars[old].name);
            let name = self.names.fresh(&base, span);
            let shape = self.vars[old].shape.clone();
            let v = self.new_var(name, shape);
            outs.push(v);
            for (r, a) in regions.iter_mut().zip(&afters) {
                r.yields.push(Operand::Place(Place {
                    root: a[b],
                    proj: vec![],
                }));
            }
            self.bindings[b] = v;
        }
        let mut result = None;
        if value {
            let mut shape = None;
            let mut ops = Vec::new();
            for v in values {
                let v = v?;
                match v {
                    Val::Diff(o, s) => {
                        shape.get_or_insert(s);
                        ops.push(o);
                    }
                    Val::Inact(ts, s) => {
                        shape.get_or_insert(s);
                        ops.push(Operand::Const(ts));
                    }
                }
            }
            let shape = shape.unwrap_or(Shape::Opaque);
            let name = self.names.temp();
            let v = self.new_var(name, shape.clone());
            self.temps.insert(v);
            outs.push(v);
            for (r, o) in regions.iter_mut().zip(ops) {
                r.yields.push(o);
            }
            result = Some(if shape.is_diff() {
                Val::Diff(
                    Operand::Place(Place {
                        root: v,
                        proj: vec![],
                    }),
                    shape,
                )
            } else {
                let n = &self.vars[v].name;
                Val::Inact(quote!(#n), shape)
            });
        }
        self.nodes.push(Node::Branch(Branch {
            choice,
            arms: regions,
            outs,
            span,
        }));
        result
    }

    pub(crate) fn cond(&mut self, e: &Expr) -> Option<TokenStream> {
        match self.decide(e)? {
            Val::Inact(ts, _) => Some(ts),
            // A field whose type the macro cannot see (`w.steered` of a
            // wheel): a passive flag, read from the primal as a decision.
            Val::Diff(Operand::Place(p), Shape::Opaque) if !p.proj.is_empty() => {
                Some(self.place_tokens(&p))
            }
            // A passive element of a tuple (`t.2`).
            Val::Diff(Operand::Place(p), Shape::Bool) => Some(self.place_tokens(&p)),
            Val::Diff(..) => {
                self.errs
                    .push_spanned(e, "a condition must be a `bool` (a comparison)");
                None
            }
        }
    }

    pub(crate) fn if_expr(&mut self, i: &syn::ExprIf, value: bool) -> Option<Val> {
        if let Expr::Let(l) = &*i.cond {
            // `if let P = s { a } else { b }` is `match s { P => { a } _ => { b } }`.
            let (pat, scrut, then) = (&l.pat, &l.expr, &i.then_branch);
            let other: Expr = match &i.else_branch {
                Some((_, e)) => (**e).clone(),
                None => syn::parse_quote!({}),
            };
            let m: syn::ExprMatch = syn::parse_quote_spanned! {i.if_token.span=>
                match #scrut { #pat => #then, _ => #other }
            };
            return self.match_expr(&m, value);
        }
        if contains_let(&i.cond) {
            self.errs.push_spanned(
                &i.cond,
                "`let` chains (`if let P = s && c`) are not supported: nest an `if` inside \
                 the `if let`",
            );
            return None;
        }
        let cond = self.cond(&i.cond)?;
        if value && i.else_branch.is_none() {
            self.errs.push(
                i.if_token.span,
                "an `if` that produces a value needs an `else`",
            );
            return None;
        }
        let mode = if value { Mode::Value } else { Mode::Stmt };
        let then = &i.then_branch;
        let then_arm =
            move |l: &mut Self| l.stmts(&then.stmts, mode, then.brace_token.span.close());
        let else_arm = move |l: &mut Self| match &i.else_branch {
            None => None,
            Some((_, e)) => match &**e {
                Expr::Block(b) => l.stmts(&b.block.stmts, mode, b.block.brace_token.span.close()),
                Expr::If(inner) => l.if_expr(inner, value),
                other => l.expr(other),
            },
        };
        self.branch(
            Choice::If(cond),
            &[&then_arm, &else_arm],
            value,
            i.if_token.span,
        )
    }

    pub(crate) fn match_expr(&mut self, m: &syn::ExprMatch, value: bool) -> Option<Val> {
        // A call's result is a decision only where no arm takes a value out
        // of it (`Some(v) =>` would hold `v` constant): such a call is
        // differentiated, as any value.
        let payload = m.arms.iter().any(|a| binds_inside(&a.pat));
        let call = matches!(&*m.expr, Expr::Call(_) | Expr::MethodCall(_));
        if payload
            && let Expr::MethodCall(mc) = &*m.expr
            && crate::expr::is_iterator(&mc.receiver)
            && let Some(msg) = crate::expr::option_end(&mc.method.to_string())
        {
            self.errs.push(mc.method.span(), msg);
            return None;
        }
        if payload && call {
            self.errs.push_spanned(
                &m.expr,
                "a `match` that takes a value out of a call's result (`Some(v) =>`, \
                 `(a, b) =>`) is not supported in this form: the value would have no \
                 derivative; for a tuple or struct, bind the result first (`let r = f(..);`); \
                 for an `Option` of an annotated function, match `Some(v)` against `None` (or \
                 `_`) without guards, or use `if let Some(v) = f(..)`",
            );
            return None;
        }
        // `match f(x) { v if v > 0.0 => v, .. }`: the call is a decision, and
        // `v` would be its value with no derivative (an f64's as much as an
        // integer's): its type must be said.
        if call && m.arms.iter().any(|a| binds_whole(&a.pat)) {
            self.errs.push_spanned(
                &m.expr,
                "a `match` on a call whose arms bind its result (`n =>`, `n @ 1..=3 =>`) is \
                 not supported: bind it first with its type (`let n: usize = select_gear(v);`), \
                 or compare a differentiable value with `if`",
            );
            return None;
        }
        let scrut = if payload {
            self.expr(&m.expr)
        } else {
            self.decide(&m.expr)
        };
        let scrut = match scrut? {
            Val::Inact(ts, _) => ts,
            // `match w.side`: a passive field (an enum), a decision.
            Val::Diff(Operand::Place(p), Shape::Opaque) if !p.proj.is_empty() => {
                self.place_tokens(&p)
            }
            Val::Diff(..) => {
                self.errs.push_spanned(
                    &m.expr,
                    "`match` on a differentiable value is not supported: match on integers, \
                     bools or plain enums, or compare with `if` (an integer from a plain \
                     helper: give its type, `let gear: usize = select_gear(v);`, or match on \
                     the call itself)",
                );
                return None;
            }
        };
        // A guard that computes values (`_ if x[k] * 2.0 > 1.0`) runs only
        // when its pattern matches, so it cannot be computed ahead of the
        // `match`: the arm becomes `P => if guard { body } else { match s {
        // later arms } }`.
        if let Some(i) = (0..m.arms.len()).find(|&i| self.guard_computes(&m.arms[i])) {
            return self.match_expr(&split_guard(m, i), value);
        }
        let mut pats = Vec::new();
        let mut binds = Vec::new();
        for arm in &m.arms {
            // Names the pattern binds are passive values: renamed in the
            // pattern so they cannot shadow a generated name, and copied into
            // locals at the top of the arm (the reverse sweep reads those).
            let (p, names) = self.rename_bindings(&arm.pat);
            let mut g = None;
            if let Some((i, e)) = &arm.guard {
                let saved = self.scope.clone();
                self.bind_pattern_names(&names, false);
                let c = self.cond(e);
                self.scope = saved;
                let c = c?;
                g = Some(quote!(#i #c));
            }
            pats.push(quote!(#p #g));
            binds.push(names);
        }
        let mode = if value { Mode::Value } else { Mode::Stmt };
        let arms: Vec<Box<Arm<'_, 'a>>> = m
            .arms
            .iter()
            .zip(binds)
            .map(|(arm, names)| {
                let body = &arm.body;
                Box::new(move |l: &mut Self| {
                    l.bind_pattern_names(&names, true);
                    match &**body {
                        Expr::Block(b) if b.label.is_none() => {
                            l.stmts(&b.block.stmts, mode, b.block.brace_token.span.close())
                        }
                        e if mode == Mode::Stmt => {
                            l.stmt_expr(e);
                            None
                        }
                        e => l.expr(e),
                    }
                }) as Box<Arm<'_, 'a>>
            })
            .collect();
        let refs: Vec<&Arm<'_, 'a>> = arms.iter().map(|b| &**b).collect();
        self.branch(
            Choice::Match { scrut, pats },
            &refs,
            value,
            m.match_token.span,
        )
    }

    /// Whether an arm's guard computes values (then it cannot stay a guard).
    fn guard_computes(&mut self, arm: &syn::Arm) -> bool {
        let Some((_, e)) = &arm.guard else {
            return false;
        };
        // A trial lowering, its errors and names discarded.
        let errs = std::mem::take(&mut *self.errs);
        let saved = self.scope.clone();
        let (_, names) = self.rename_bindings(&arm.pat);
        self.bind_pattern_names(&names, false);
        let (nodes, _) = self.in_region(|l| l.cond(e));
        self.scope = saved;
        *self.errs = errs;
        !nodes.is_empty()
    }

    /// The pattern with each name it binds renamed to a fresh one, and the
    /// (user name, pattern name) pairs.
    fn rename_bindings(&mut self, pat: &Pat) -> (Pat, Vec<(String, syn::Ident)>) {
        use syn::visit_mut::VisitMut;
        struct R<'n> {
            names: &'n mut crate::naming::Names,
            out: Vec<(String, syn::Ident)>,
        }
        impl VisitMut for R<'_> {
            fn visit_pat_ident_mut(&mut self, pi: &mut syn::PatIdent) {
                let s = pi.ident.to_string();
                if !s.starts_with(|c: char| c.is_ascii_uppercase()) {
                    let fresh = self.names.fresh(&s, pi.ident.span());
                    self.out.push((s, fresh.clone()));
                    pi.ident = fresh;
                }
                syn::visit_mut::visit_pat_ident_mut(self, pi);
            }
            fn visit_field_pat_mut(&mut self, f: &mut syn::FieldPat) {
                // `Kind::Linear { c }`: the shorthand binds `c`; spell it out.
                if f.colon_token.is_none() {
                    f.colon_token = Some(Default::default());
                }
                syn::visit_mut::visit_field_pat_mut(self, f);
            }
        }
        let mut p = pat.clone();
        let mut r = R {
            names: self.names,
            out: Vec::new(),
        };
        r.visit_pat_mut(&mut p);
        (p, r.out)
    }

    /// Brings the names a pattern binds into scope as passive values: in a
    /// guard, the pattern's own names; in an arm, copies defined there.
    fn bind_pattern_names(&mut self, names: &[(String, syn::Ident)], copy: bool) {
        for (user, pat_name) in names {
            let v = if copy {
                let id = syn::Ident::new(user, pat_name.span());
                let local = self.names.claim_user(&id, &mut self.claimed);
                let v = self.new_var(local, Shape::Enum);
                self.push(
                    v,
                    crate::ir::Op::Inactive(quote!(#pat_name)),
                    pat_name.span(),
                );
                v
            } else {
                self.new_var(pat_name.clone(), Shape::Enum)
            };
            self.let_bind(user.clone(), v);
        }
    }
}

/// `match s { .., P if g => b, rest.. }` as `match s { .., P => if g { b }
/// else { match s { rest.., _ => b } }, rest.. }`. The inner `_ => b` is
/// never taken (the `match` was exhaustive without the guarded arm); it only
/// makes the inner `match` exhaustive for rustc, with names `b` has.
fn split_guard(m: &syn::ExprMatch, i: usize) -> syn::ExprMatch {
    let mut out = m.clone();
    let mut rest: Vec<syn::Arm> = m.arms[i + 1..].to_vec();
    for a in &mut rest {
        a.comma = Some(Default::default());
    }
    let scrut = &m.expr;
    let arm = &mut out.arms[i];
    let (_, g) = arm.guard.take().expect("a guarded arm");
    let body = &arm.body;
    let inner: Expr = syn::parse_quote!(match #scrut { #(#rest)* _ => #body });
    let new: Expr = syn::parse_quote!({ if #g { #body } else { #inner } });
    *arm.body = new;
    arm.comma = Some(Default::default());
    out
}

/// Whether a condition contains `let` (a let chain).
fn contains_let(e: &Expr) -> bool {
    match e {
        Expr::Let(_) => true,
        Expr::Binary(b) => contains_let(&b.left) || contains_let(&b.right),
        Expr::Paren(p) => contains_let(&p.expr),
        _ => false,
    }
}

/// Whether a pattern binds a name inside a variant, a tuple or a struct
/// (`Some(v)`, `(a, b)`), not only the whole value (`n`, `g @ 1..=3`).
fn binds_inside(p: &syn::Pat) -> bool {
    fn any_ident(p: &syn::Pat) -> bool {
        match p {
            syn::Pat::Ident(_) => true,
            syn::Pat::TupleStruct(t) => t.elems.iter().any(any_ident),
            syn::Pat::Tuple(t) => t.elems.iter().any(any_ident),
            syn::Pat::Struct(s) => s.fields.iter().any(|f| any_ident(&f.pat)),
            syn::Pat::Slice(s) => s.elems.iter().any(any_ident),
            syn::Pat::Or(o) => o.cases.iter().any(any_ident),
            syn::Pat::Reference(r) => any_ident(&r.pat),
            syn::Pat::Paren(p) => any_ident(&p.pat),
            _ => false,
        }
    }
    match p {
        syn::Pat::Ident(i) => i.subpat.as_ref().is_some_and(|(_, s)| binds_inside(s)),
        syn::Pat::Or(o) => o.cases.iter().any(binds_inside),
        syn::Pat::Reference(r) => binds_inside(&r.pat),
        syn::Pat::Paren(p) => binds_inside(&p.pat),
        p => any_ident(p),
    }
}

/// Whether a pattern binds the whole value (`n`, `n @ 1..=3`), also in
/// one of its alternatives.
fn binds_whole(p: &syn::Pat) -> bool {
    match p {
        syn::Pat::Ident(_) => true,
        syn::Pat::Or(o) => o.cases.iter().any(binds_whole),
        syn::Pat::Paren(p) => binds_whole(&p.pat),
        _ => false,
    }
}
