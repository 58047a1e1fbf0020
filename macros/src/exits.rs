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
}

/// What a loop body uses to leave: `break`, `continue`, `break value`
/// (not those of loops nested in it, nor of closures).
#[derive(Default)]
pub(crate) struct Uses {
    pub brk: bool,
    pub cont: bool,
    pub value: bool,
}

pub(crate) fn uses(stmts: &[syn::Stmt]) -> Uses {
    struct F(Uses);
    impl<'ast> Visit<'ast> for F {
        fn visit_expr_break(&mut self, b: &'ast syn::ExprBreak) {
            self.0.brk = true;
            self.0.value |= b.expr.is_some();
            syn::visit::visit_expr_break(self, b);
        }
        fn visit_expr_continue(&mut self, _: &'ast syn::ExprContinue) {
            self.0.cont = true;
        }
        fn visit_expr_for_loop(&mut self, f: &'ast syn::ExprForLoop) {
            self.visit_expr(&f.expr);
        }
        fn visit_expr_while(&mut self, w: &'ast syn::ExprWhile) {
            self.visit_expr(&w.cond);
        }
        fn visit_expr_loop(&mut self, _: &'ast syn::ExprLoop) {}
        fn visit_expr_closure(&mut self, _: &'ast syn::ExprClosure) {}
        fn visit_item(&mut self, _: &'ast syn::Item) {}
    }
    let mut f = F(Uses::default());
    for s in stmts {
        f.visit_stmt(s);
    }
    f.0
}

impl<'a> Lowerer<'a> {
    /// Lowers a loop (`lower` pushes one `Node::Loop`) with the exits its
    /// body uses; `value` for a `loop` whose value is used.
    pub(crate) fn with_exits(
        &mut self,
        body: &syn::Block,
        value: bool,
        span: Span,
        lower: impl FnOnce(&mut Self),
    ) -> Option<Val> {
        let u = uses(&body.stmts);
        let depth = self.frames.len();
        let mut frame = Frame {
            brk: None,
            skip: None,
            value: None,
            ret: self.has_return && contains_return(body),
        };
        if u.brk || value {
            let name = format!("#brk{depth}");
            let fresh = self.names.fresh("broke", span);
            let v = self.new_var(fresh, Shape::Bool);
            self.push(v, Op::Inactive(quote!(false)), span);
            self.let_bind(name.clone(), v);
            frame.brk = Some(name);
        }
        if u.cont {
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
        let u = uses(&stmt);
        (!self.frames.is_empty() && (u.brk || u.cont))
            || (self.has_return && crate::lower::expr_contains_return(e))
    }

    /// `!broke && !skip && !done`: the rest of a block runs only if nothing
    /// before it left.
    pub(crate) fn still_running(&self) -> TokenStream {
        let mut names: Vec<&str> = Vec::new();
        if let Some(f) = self.frames.last() {
            names.extend(f.brk.as_deref());
            names.extend(f.skip.as_deref());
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
        if let Some(l) = &b.label {
            self.errs.push_spanned(l, "loop labels are not supported");
            return;
        }
        let Some(f) = self.frames.last() else {
            self.errs.push(span, "`break` outside a loop");
            return;
        };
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
        if let Some(l) = &c.label {
            self.errs.push_spanned(l, "loop labels are not supported");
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
        if let Some(l) = &lp.label {
            self.errs.push_spanned(l, "loop labels are not supported");
            return None;
        }
        let span = lp.loop_token.span;
        let u = uses(&lp.body.stmts);
        if !(u.brk || self.has_return && contains_return(&lp.body)) {
            self.errs.push(
                span,
                "a `loop` without `break` or `return` never ends: add the exit \
                 (`if done { break; }`), or use `for _ in 0..max_iterations`",
            );
            return None;
        }
        self.with_exits(&lp.body, value, span, |l| {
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
