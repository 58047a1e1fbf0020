//! Early exits from loops: `break`, `continue`, `break value` from `loop`,
//! and `return` inside a loop.
//!
//! Each becomes a passive flag, so the IR keeps its structured loops:
//! - `break` sets the loop's hidden flag, and each iteration starts with
//!   `if flag { break; }` in every sweep (the Loop's `exit`), so the forward
//!   sweep runs exactly the iterations the primal ran and the reverse sweep
//!   replays those, last to first;
//! - `continue` sets a flag that is reset at the top of each iteration;
//! - the statements after one that may exit run under `if !flags { .. }`,
//!   as the statements after an early `return` do (lower.rs);
//! - `break value` also assigns the loop's hidden value, which is the value
//!   of the `loop` expression;
//! - `return v` in a loop sets the function's hidden result and its "done"
//!   flag, which ends every enclosing loop.
//!
//! The derivative is that of the iterations the primal ran: a Newton
//! iteration that stops on `if r.abs() < tol { break; }` is differentiated
//! through its steps, not by the implicit-function theorem.

use crate::ir::{Header, Node, Op, Operand, Place, Region};
use crate::lower::{DONE, Lowerer, Mode, RET, Val, contains_return};
use crate::sig::Shape;
use proc_macro2::{Span, TokenStream};
use quote::quote;
use syn::visit::Visit;
use syn::{Expr, spanned::Spanned};

/// The exits of the loop being lowered, by hidden scope names.
pub(crate) struct Frame {
    pub brk: Option<String>,
    pub skip: Option<String>,
    pub value: Option<String>,
    /// The body contains a `return`: the loop also ends when it has returned.
    pub ret: bool,
    /// The loop's label (`'outer`), without the quote.
    pub label: Option<String>,
    /// Flags of enclosing loops that this body sets (`break 'outer`,
    /// `continue 'outer`): this loop carries them and ends when one is set.
    pub outer: Vec<String>,
}

/// What a loop body uses to leave: `break`, `continue`, `break value`
/// (not those of loops nested in it, nor of closures), and the labelled
/// ones naming a loop in `labels`, at any depth (`break 'outer` from an
/// inner loop).
#[derive(Default)]
pub(crate) struct Uses {
    pub brk: bool,
    pub cont: bool,
    pub value: bool,
    /// The labels in `labels` that a `break` / a `continue` names.
    pub broken: Vec<String>,
    pub continued: Vec<String>,
}

pub(crate) fn uses(stmts: &[syn::Stmt]) -> Uses {
    uses_labelled(stmts, &[])
}

pub(crate) fn uses_labelled(stmts: &[syn::Stmt], labels: &[String]) -> Uses {
    struct F<'l> {
        u: Uses,
        labels: &'l [String],
        depth: usize,
    }
    fn named(l: &Option<syn::Lifetime>) -> Option<String> {
        l.as_ref().map(|l| l.ident.to_string())
    }
    impl<'ast> Visit<'ast> for F<'_> {
        fn visit_expr_break(&mut self, b: &'ast syn::ExprBreak) {
            match named(&b.label) {
                None if self.depth == 0 => {
                    self.u.brk = true;
                    self.u.value |= b.expr.is_some();
                }
                Some(l) if self.labels.contains(&l) => {
                    self.u.value |= b.expr.is_some() && self.depth == 0;
                    if !self.u.broken.contains(&l) {
                        self.u.broken.push(l);
                    }
                }
                _ => {}
            }
            syn::visit::visit_expr_break(self, b);
        }
        fn visit_expr_continue(&mut self, c: &'ast syn::ExprContinue) {
            match named(&c.label) {
                None if self.depth == 0 => self.u.cont = true,
                Some(l) if self.labels.contains(&l) && !self.u.continued.contains(&l) => {
                    self.u.continued.push(l);
                }
                _ => {}
            }
        }
        fn visit_expr_for_loop(&mut self, f: &'ast syn::ExprForLoop) {
            self.visit_expr(&f.expr);
            self.depth += 1;
            self.visit_block(&f.body);
            self.depth -= 1;
        }
        fn visit_expr_while(&mut self, w: &'ast syn::ExprWhile) {
            self.visit_expr(&w.cond);
            self.depth += 1;
            self.visit_block(&w.body);
            self.depth -= 1;
        }
        fn visit_expr_loop(&mut self, l: &'ast syn::ExprLoop) {
            self.depth += 1;
            self.visit_block(&l.body);
            self.depth -= 1;
        }
        fn visit_expr_closure(&mut self, _: &'ast syn::ExprClosure) {}
        fn visit_item(&mut self, _: &'ast syn::Item) {}
    }
    let mut f = F {
        u: Uses::default(),
        labels,
        depth: 0,
    };
    for s in stmts {
        f.visit_stmt(s);
    }
    f.u
}

impl<'a> Lowerer<'a> {
    /// Lowers a loop (`lower` pushes one `Node::Loop`) with the exits its
    /// body uses; `value` for a `loop` whose value is used.
    pub(crate) fn with_exits(
        &mut self,
        body: &syn::Block,
        label: Option<&syn::Label>,
        value: bool,
        span: Span,
        lower: impl FnOnce(&mut Self),
    ) -> Option<Val> {
        let label = label.map(|l| l.name.ident.to_string());
        if let Some(l) = &label
            && self.frames.iter().any(|f| f.label.as_ref() == Some(l))
        {
            self.errs.push(
                span,
                format!("the label `'{l}` is already in use by an enclosing loop"),
            );
            return None;
        }
        let mut labels: Vec<String> = label.iter().cloned().collect();
        labels.extend(self.frames.iter().filter_map(|f| f.label.clone()));
        let u = uses_labelled(&body.stmts, &labels);
        let own = |ls: &[String]| label.as_ref().is_some_and(|l| ls.contains(l));
        let depth = self.frames.len();
        // The flags of enclosing loops this body sets, by their hidden names.
        let mut outer = Vec::new();
        for f in &self.frames {
            let Some(l) = &f.label else { continue };
            if u.broken.contains(l) {
                outer.extend(f.brk.clone());
            }
            if u.continued.contains(l) {
                outer.extend(f.skip.clone());
            }
        }
        let mut frame = Frame {
            brk: None,
            skip: None,
            value: None,
            ret: self.has_return && contains_return(body),
            label: label.clone(),
            outer: outer.clone(),
        };
        if u.brk || value || own(&u.broken) {
            let name = format!("#brk{depth}");
            let fresh = self.names.fresh("broke", span);
            let v = self.new_var(fresh, Shape::Bool);
            self.push(v, Op::Inactive(quote!(false)), span);
            self.let_bind(name.clone(), v);
            frame.brk = Some(name);
        }
        if u.cont || own(&u.continued) {
            // Defined at the top of each iteration (`loop_body`).
            frame.skip = Some(format!("#skip{depth}"));
        }
        if value {
            let name = format!("#value{depth}");
            let fresh = self.names.fresh("value", span);
            let v = self.new_var(fresh, Shape::Opaque);
            // Its type is inferred from the `break value`s.
            self.push(
                v,
                Op::Use(Operand::Const(quote!(::adrift::Tangent::zero()))),
                span,
            );
            self.let_bind(name.clone(), v);
            frame.value = Some(name);
        }
        let ends: Vec<String> = frame
            .brk
            .iter()
            .cloned()
            .chain(frame.ret.then(|| DONE.to_string()))
            .chain(outer)
            .collect();
        let value_name = frame.value.clone();
        self.frames.push(frame);
        let n = self.nodes.len();
        lower(self);
        self.frames.pop();
        if self.nodes.len() == n {
            return None; // refused: its error is recorded
        }
        let exit: Vec<_> = ends.iter().filter_map(|e| self.lookup(e)).collect();
        if let Some(Node::Loop(l)) = self.nodes.last_mut() {
            l.exit = exit;
        }
        let v = self.lookup(value_name.as_deref()?)?;
        Some(Val::Diff(
            Operand::Place(Place {
                root: v,
                proj: vec![],
            }),
            Shape::Opaque,
        ))
    }

    /// The hidden names a loop carries besides the user's: its own flags
    /// and value, and the function's result and "done" flag if it returns.
    pub(crate) fn hidden_carried(&self) -> Vec<String> {
        let Some(f) = self.frames.last() else {
            return vec![];
        };
        let mut out: Vec<String> = f.brk.iter().chain(&f.value).cloned().collect();
        out.extend(f.outer.iter().cloned());
        if f.ret {
            out.extend([RET.to_string(), DONE.to_string()]);
        }
        out
    }

    /// The statements of a loop body, with the `continue` flag reset first.
    pub(crate) fn loop_body(&mut self, b: &syn::Block) {
        if let Some(skip) = self.frames.last().and_then(|f| f.skip.clone()) {
            let span = b.brace_token.span.open();
            let fresh = self.names.fresh("skip", span);
            let v = self.new_var(fresh, Shape::Bool);
            self.push(v, Op::Inactive(quote!(false)), span);
            self.let_bind(skip, v);
        }
        self.stmts(&b.stmts, Mode::Stmt, b.brace_token.span.close());
    }

    /// Whether statement `e` may leave the rest of its block unrun.
    pub(crate) fn may_exit(&self, e: &Expr) -> bool {
        let stmt = [syn::Stmt::Expr(e.clone(), None)];
        let labels: Vec<String> = self.frames.iter().filter_map(|f| f.label.clone()).collect();
        let u = uses_labelled(&stmt, &labels);
        let labelled = !u.broken.is_empty() || !u.continued.is_empty();
        (!self.frames.is_empty() && (u.brk || u.cont || labelled))
            || (self.has_return && crate::lower::expr_contains_return(e))
    }

    /// `!broke && !skip && !done`: the rest of a block runs only if nothing
    /// before it left.
    pub(crate) fn still_running(&self) -> TokenStream {
        let mut names: Vec<&str> = Vec::new();
        if let Some(f) = self.frames.last() {
            names.extend(f.brk.as_deref());
            names.extend(f.skip.as_deref());
            names.extend(f.outer.iter().map(String::as_str));
        }
        if self.has_return {
            names.push(DONE);
        }
        let flags = names.into_iter().filter_map(|n| self.lookup(n)).map(|v| {
            let name = &self.vars[v].name;
            quote!(!#name)
        });
        quote!(#(#flags)&&*)
    }

    fn set_flag(&mut self, name: &str, span: Span) {
        // (Out of scope only where the loop's flags are not visible: a
        // closure defined outside the loop, where rustc refuses it too.)
        let Some(v) = self.lookup(name) else {
            self.errs.push(
                span,
                "`break` and `continue` are supported in the loop's own body, not inside a closure",
            );
            return;
        };
        let base = crate::lower::strip_version(&self.vars[v].name);
        let fresh = self.names.fresh(&base, span);
        let v = self.new_var(fresh, Shape::Bool);
        self.push(v, Op::Inactive(quote!(true)), span);
        self.set_version(name, v);
    }

    pub(crate) fn break_stmt(&mut self, b: &syn::ExprBreak, mode: Mode) {
        let span = b.break_token.span;
        let Some(f) = self.frames.last() else {
            self.errs.push(span, "`break` outside a loop");
            return;
        };
        if let Some(l) = &b.label
            && f.label.as_ref() != Some(&l.ident.to_string())
        {
            // `break 'outer` from an inner loop: the outer loop's flag, which
            // every loop between them carries and ends on.
            let Some(target) = self
                .frames
                .iter()
                .find(|f| f.label.as_ref() == Some(&l.ident.to_string()))
            else {
                self.errs.push_spanned(l, format!("no enclosing loop is labelled `{l}` (a labelled block `'a: {{ .. }}` is not supported)"));
                return;
            };
            if b.expr.is_some() {
                self.errs.push_spanned(l, "`break 'label value` to an enclosing loop is not supported: assign the value to a `let mut` declared before the outer loop, then `break 'label;`");
                return;
            }
            if mode == Mode::Value {
                self.errs.push(span, "`break` inside an `if` or `match` that produces a value is not supported: write it as a statement (`if r.abs() < tol { break 'outer; }`)");
                return;
            }
            if let Some(brk) = target.brk.clone() {
                self.set_flag(&brk, span);
            }
            return;
        }
        if mode == Mode::Value {
            self.errs.push(
                span,
                "`break` inside an `if` or `match` that produces a value is not supported: \
                 write it as a statement (`if r.abs() < tol { break; }`)",
            );
            return;
        }
        let (brk, value) = (f.brk.clone(), f.value.clone());
        if let Some(e) = &b.expr {
            let Some(value) = value else {
                self.errs.push_spanned(
                    e,
                    "`break` with a value is supported in `loop { .. }` whose value is used \
                     (`let x = loop { .. break v; };`)",
                );
                return;
            };
            let Some(v) = self.expr(e) else {
                return;
            };
            let Some(o) = self.result(v, &e.span()) else {
                return;
            };
            let Some(cur) = self.lookup(&value) else {
                self.errs.push(
                    span,
                    "`break` with a value is supported in the loop's own body, not inside a closure",
                );
                return;
            };
            let base = crate::lower::strip_version(&self.vars[cur].name);
            let fresh = self.names.fresh(&base, span);
            let nv = self.new_var(fresh, Shape::Opaque);
            self.push(nv, Op::Use(o), span);
            self.set_version(&value, nv);
        }
        if let Some(brk) = brk {
            self.set_flag(&brk, span);
        }
    }

    pub(crate) fn continue_stmt(&mut self, c: &syn::ExprContinue, mode: Mode) {
        let span = c.continue_token.span;
        if let Some(l) = &c.label
            && self.frames.last().and_then(|f| f.label.as_ref()) != Some(&l.ident.to_string())
        {
            let Some(target) = self
                .frames
                .iter()
                .find(|f| f.label.as_ref() == Some(&l.ident.to_string()))
            else {
                self.errs
                    .push_spanned(l, format!("no enclosing loop is labelled `{l}`"));
                return;
            };
            if mode == Mode::Value {
                self.errs.push(span, "`continue` inside an `if` or `match` that produces a value is not supported: write it as a statement (`if skip_it { continue 'outer; }`)");
                return;
            }
            if let Some(skip) = target.skip.clone() {
                self.set_flag(&skip, span);
            }
            return;
        }
        let Some(skip) = self.frames.last().and_then(|f| f.skip.clone()) else {
            self.errs.push(span, "`continue` outside a loop");
            return;
        };
        if mode == Mode::Value {
            self.errs.push(
                span,
                "`continue` inside an `if` or `match` that produces a value is not supported: \
                 write it as a statement (`if skip_it { continue; }`)",
            );
            return;
        }
        self.set_flag(&skip, span);
    }

    /// `loop { .. }`: a `while true` whose exits are its `break`s (and a
    /// `return`).
    pub(crate) fn loop_expr(&mut self, lp: &syn::ExprLoop, value: bool) -> Option<Val> {
        let span = lp.loop_token.span;
        let mut labels: Vec<String> = lp.label.iter().map(|l| l.name.ident.to_string()).collect();
        labels.extend(self.frames.iter().filter_map(|f| f.label.clone()));
        let u = uses_labelled(&lp.body.stmts, &labels);
        if !(u.brk || !u.broken.is_empty() || self.has_return && contains_return(&lp.body)) {
            self.errs.push(
                span,
                "a `loop` without `break` or `return` never ends: add the exit \
                 (`if done { break; }`), or use `for _ in 0..max_iterations`",
            );
            return None;
        }
        self.with_exits(&lp.body, lp.label.as_ref(), value, span, |l| {
            let before = l.scope.clone();
            let carried = l.carry(&lp.body, span);
            l.loops += 1;
            let (nodes, ()) = l.in_region(|l| l.loop_body(&lp.body));
            l.loops -= 1;
            let yields = l.finish_loop(before, &carried);
            let cond = Region::default();
            l.push_loop(
                Header::While {
                    cond,
                    test: quote!(true),
                },
                carried,
                nodes,
                yields,
                span,
            );
        })
    }
}
