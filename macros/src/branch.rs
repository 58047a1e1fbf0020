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
        match self.expr(e)? {
            Val::Inact(ts, _) => Some(ts),
            // A field whose type the macro cannot see (`w.steered` of a
            // wheel): a passive flag, read from the primal as a decision.
            Val::Diff(Operand::Place(p), Shape::Opaque) if !p.proj.is_empty() => {
                Some(self.place_tokens(&p))
            }
            Val::Diff(..) => {
                self.errs
                    .push_spanned(e, "a condition must be a `bool` (a comparison)");
                None
            }
        }
    }

    pub(crate) fn if_expr(&mut self, i: &syn::ExprIf, value: bool) -> Option<Val> {
        if let Expr::Let(l) = &*i.cond {
            self.errs.push(
                l.let_token.span,
                "`if let` is not supported; use `match` or a comparison",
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
        let scrut = match self.expr(&m.expr)? {
            Val::Inact(ts, _) => ts,
            // `match w.side`: a passive field (an enum), a decision.
            Val::Diff(Operand::Place(p), Shape::Opaque) if !p.proj.is_empty() => {
                self.place_tokens(&p)
            }
            Val::Diff(..) => {
                self.errs.push_spanned(
                    &m.expr,
                    "`match` on a differentiable value is not supported: match on integers, \
                     bools or plain enums, or compare with `if`",
                );
                return None;
            }
        };
        let mut pats = Vec::new();
        for arm in &m.arms {
            if binds_names(&arm.pat) {
                self.errs.push_spanned(
                    &arm.pat,
                    "bindings in `match` patterns are not supported: match on literals, ranges, \
                     paths and `_`, and use the scrutinee itself",
                );
                return None;
            }
            let p = &arm.pat;
            let mut g = None;
            if let Some((i, e)) = &arm.guard {
                // A guard is evaluated only when its pattern matches, so it
                // may not compute values ahead of the `match`.
                let (nodes, c) = self.in_region(|l| l.cond(e));
                if !nodes.is_empty() {
                    self.errs.push_spanned(
                        e,
                        "a `match` guard that computes values is not supported: compute it \
                         before the `match`, or use `if` inside the arm",
                    );
                    return None;
                }
                let c = c?;
                g = Some(quote!(#i #c));
            }
            pats.push(quote!(#p #g));
        }
        let mode = if value { Mode::Value } else { Mode::Stmt };
        let arms: Vec<Box<Arm<'_, 'a>>> = m
            .arms
            .iter()
            .map(|arm| {
                let body = &arm.body;
                Box::new(move |l: &mut Self| match &**body {
                    Expr::Block(b) if b.label.is_none() => {
                        l.stmts(&b.block.stmts, mode, b.block.brace_token.span.close())
                    }
                    e if mode == Mode::Stmt => {
                        l.stmt_expr(e);
                        None
                    }
                    e => l.expr(e),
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
}

/// Whether a pattern binds a name (lower-case identifiers; upper-case ones
/// are constants or unit variants).
fn binds_names(p: &Pat) -> bool {
    match p {
        Pat::Ident(pi) => {
            pi.subpat.is_some()
                || !pi
                    .ident
                    .to_string()
                    .starts_with(|c: char| c.is_ascii_uppercase())
        }
        Pat::Or(o) => o.cases.iter().any(binds_names),
        Pat::Paren(pp) => binds_names(&pp.pat),
        Pat::Tuple(t) => t.elems.iter().any(binds_names),
        Pat::TupleStruct(t) => t.elems.iter().any(binds_names),
        Pat::Struct(s) => s.fields.iter().any(|f| binds_names(&f.pat)),
        Pat::Slice(s) => s.elems.iter().any(binds_names),
        Pat::Reference(r) => binds_names(&r.pat),
        Pat::Type(t) => binds_names(&t.pat),
        _ => false,
    }
}
