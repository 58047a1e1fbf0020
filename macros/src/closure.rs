//! Closures defined in a body and called there, inlined at each call:
//! `let shape = |x: f64| (c * x.atan()).cos(); shape(a) * shape(b)`.
//!
//! A closure sees the values its captured names had where it was defined
//! (a `move` closure copies them; a borrowing one cannot outlive a change
//! to them), so the definition records the version each name in scope had
//! then, and each call lowers the body against those versions with the
//! parameters bound to the call's arguments — exactly the computation Rust
//! runs, differentiated like any other code. Closures that change what
//! they capture, return early, or escape (stored, returned, passed) are
//! refused with a message.

use crate::lower::{Lowerer, Val, pat_names};
use std::rc::Rc;
use syn::spanned::Spanned;
use syn::{Expr, Pat};

/// A closure bound by a `let`: its syntax and the versions of the names in
/// scope at its definition.
#[derive(Clone)]
pub(crate) struct Closure {
    pub(crate) syntax: syn::ExprClosure,
    /// The variables in scope at the definition, at their versions then.
    pub(crate) captured: Vec<(String, crate::ir::VarId)>,
    /// The closures in scope at the definition (a closure may call them),
    /// shared, so a chain of closures does not copy its predecessors.
    pub(crate) closures: Vec<(String, Rc<Closure>)>,
}

impl<'a> Lowerer<'a> {
    /// `let name = |..| body;`: checked and recorded, nothing computed.
    pub(crate) fn define_closure(&mut self, name: &syn::Ident, c: &syn::ExprClosure) {
        let before = self.errs.len();
        self.check_and_record(name, c);
        if self.errs.len() > before {
            // Its calls would only repeat the error.
            self.poisoned.insert(name.to_string());
        }
    }

    fn check_and_record(&mut self, name: &syn::Ident, c: &syn::ExprClosure) {
        if let Some(m) = &c.asyncness {
            self.errs.push(m.span, "async closures are not supported");
            return;
        }
        let mut params = Vec::new();
        for p in &c.inputs {
            pat_names(p, &mut params);
        }
        let body = syn::Block {
            brace_token: Default::default(),
            stmts: vec![syn::Stmt::Expr((*c.body).clone(), None)],
        };
        if crate::lower::contains_return(&body) {
            self.errs.push_spanned(
                &c.body,
                "`return` inside a closure is not supported: let the closure's value be its \
                 last expression",
            );
            return;
        }
        let exits = crate::exits::uses(&body.stmts);
        if exits.brk || exits.cont {
            self.errs.push_spanned(
                &c.body,
                "`break` and `continue` inside a closure are not supported (nor in Rust): exit the \
                 loop in its own body, from a value the closure returns",
            );
            return;
        }
        let changed: Vec<String> = crate::loops::assigned_names(&body)
            .into_iter()
            .filter(|n| !params.contains(n) && self.scope.contains_key(n))
            .collect();
        if let Some(n) = changed.first() {
            self.errs.push_spanned(
                &c.body,
                format!(
                    "a closure that changes a captured variable (`{n}`) is not supported: \
                     compute the new value and assign it outside the closure"
                ),
            );
            return;
        }
        let mut captured = Vec::new();
        let mut closures = Vec::new();
        for n in self.scope.keys() {
            match (self.lookup(n), self.closure_named(n)) {
                (Some(v), _) => captured.push((n.clone(), v)),
                (None, Some(cl)) => closures.push((n.clone(), cl)),
                (None, None) => {}
            }
        }
        self.let_bind_closure(
            name.to_string(),
            Rc::new(Closure {
                syntax: c.clone(),
                captured,
                closures,
            }),
        );
    }

    /// `name(args)` of a recorded closure: the body lowered in place.
    pub(crate) fn call_closure(&mut self, cl: Rc<Closure>, call: &syn::ExprCall) -> Option<Val> {
        let c = &cl.syntax;
        if c.inputs.len() != call.args.len() {
            self.errs.push_spanned(
                call,
                format!(
                    "this closure takes {} argument(s), but {} were given",
                    c.inputs.len(),
                    call.args.len()
                ),
            );
            return None;
        }
        // The arguments first, in the caller's scope, as Rust does.
        let mut args = Vec::new();
        for a in &call.args {
            args.push(self.expr(a)?);
        }
        let saved = self.scope.clone();
        self.scope.clear();
        for (n, v) in &cl.captured {
            self.let_bind(n.clone(), *v);
        }
        for (n, inner) in &cl.closures {
            self.let_bind_closure(n.clone(), inner.clone());
        }
        for (p, v) in c.inputs.iter().zip(args) {
            let (pat, ty) = match p {
                // `|v: &f64|` over `.iter()`: the companions hold the
                // element as a value, so the annotation is dropped.
                Pat::Type(pt) if matches!(&*pt.ty, syn::Type::Reference(_)) => (&*pt.pat, None),
                Pat::Type(pt) => (&*pt.pat, Some((*pt.ty).clone())),
                p => (p, None),
            };
            // `|&v|`: the element itself.
            let pat = match pat {
                Pat::Reference(r) if r.mutability.is_none() => &*r.pat,
                pat => pat,
            };
            self.bind(pat, v, ty, p.span());
        }
        let out = self.expr(&c.body);
        self.scope = saved;
        out
    }
}

/// Whether `e` is a closure (possibly in parentheses).
pub(crate) fn as_closure(e: &Expr) -> Option<&syn::ExprClosure> {
    match e {
        Expr::Closure(c) => Some(c),
        Expr::Paren(p) => as_closure(&p.expr),
        _ => None,
    }
}
