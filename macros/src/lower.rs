//! Lowering of statements and control flow: the user's body (syn) to the
//! regions of ir.rs, and the fence of what is accepted.
//!
//! - `let` binds a version; assignment (`x = e`, `x += e`, `x[i] = e`,
//!   `s.f = e`) defines a new version of the variable.
//! - `if`/`else` and `match` become a [`Branch`]: each arm is lowered from
//!   the same scope, and every variable an arm changes is merged into a new
//!   version after the branch (a φ).
//! - `for` and `while` become a [`Loop`] carrying the variables the body
//!   changes.
//! - An early `return` (in a branch, not in a loop) assigns a hidden result
//!   and a hidden "done" flag; the statements after a statement that may
//!   return run under `if !done`. The result is the merged hidden result.
//!
//! Anything outside the supported subset is reported at its own span with
//! what is supported instead; lowering carries on, so every problem is
//! reported in one compile.

use crate::errors::Errors;
use crate::fence::{SUPPORTED, construct, is_compound_assign};
use crate::ir::{Body, Choice, Node, Op, Operand, Origin, Place, Proj, Region, Stmt, Var, VarId};
use crate::naming::Names;
use crate::sig::{Shape, Sig, shape_of};
use proc_macro2::{Span, TokenStream};
use quote::{ToTokens, quote};
use std::collections::{HashMap, HashSet};
use syn::spanned::Spanned;
use syn::visit::Visit;
use syn::{Expr, Ident, Pat};

/// A lowered expression.
#[derive(Clone)]
pub(crate) enum Val {
    /// A differentiable value (maybe a constant).
    Diff(Operand, Shape),
    /// An integer or bool value, as tokens.
    Inact(TokenStream, Shape),
}

/// The keys of the hidden result and "done" flag in the scope (not valid
/// identifiers, so no user name can reach them).
pub(crate) const RET: &str = "#ret";
pub(crate) const DONE: &str = "#done";

/// The lowering of one arm of a branch, returning the arm's value.
pub(crate) type Arm<'s, 'a> = dyn Fn(&mut Lowerer<'a>) -> Option<Val> + 's;

/// How a block's tail expression is used.
#[derive(Clone, Copy, PartialEq)]
pub(crate) enum Mode {
    /// The function body: the tail is the result.
    Root,
    /// A block whose value is used (an arm of an `if` expression).
    Value,
    /// A block in statement position: its value is `()`.
    Stmt,
}

pub struct Lowerer<'a> {
    pub(crate) names: &'a mut Names,
    pub(crate) errs: &'a mut Errors,
    pub(crate) vars: Vec<Var>,
    pub(crate) temps: HashSet<VarId>,
    /// Names in scope: each name resolves to a binding (a `let`), whose
    /// current version is `bindings[b]`. Assignments change a binding's
    /// version; a shadowing `let` adds a binding. Merges (branches, loops)
    /// work on bindings, so shadowing inside an arm or a loop body cannot
    /// hide an outer variable's new version.
    pub(crate) scope: HashMap<String, usize>,
    pub(crate) bindings: Vec<VarId>,
    pub(crate) claimed: HashSet<String>,
    pub(crate) consts: HashMap<String, Shape>,
    /// Names whose `let` failed with an error: later uses stay quiet
    /// instead of adding follow-on errors ("not a local variable").
    pub(crate) poisoned: HashSet<String>,
    /// Locals bound to a read-only view (`let w = &wheels[i];`): values in
    /// the companions, handed to a plain helper as the reference they were.
    pub(crate) views: HashSet<VarId>,
    /// Integer locals bound to a literal (`let n = 20;`): a loop bounded by
    /// one has a compile-time trip count.
    pub(crate) int_literals: HashMap<VarId, TokenStream>,
    /// Closures bound by `let`, by binding (whose version is [`CLOSURE`]),
    /// inlined where they are called.
    pub(crate) closures: HashMap<usize, std::rc::Rc<crate::closure::Closure>>,
    pub(crate) items: Vec<syn::Item>,
    /// The nodes of the region being lowered.
    pub(crate) nodes: Vec<Node>,
    /// Whether the function has an early `return` (then the hidden result
    /// and flag are in scope).
    pub(crate) has_return: bool,
    /// Depth of loops around the current statement.
    pub(crate) loops: usize,
    /// Inside a decision (a condition, a scrutinee, an index, a loop
    /// bound): calls are of the plain functions ([`Lowerer::decide`]).
    pub(crate) decision: usize,
    /// The function's const parameters (`N` of `<const N: usize>`).
    pub(crate) const_params: Vec<String>,
    /// The exits of the loops around the current statement (exits.rs).
    pub(crate) frames: Vec<crate::exits::Frame>,
    pub(crate) ret_ty: syn::Type,
    /// The element shape a `let v: Vec<T> = ..` names, for the empty
    /// `Vec` its value starts from (vecs.rs).
    pub(crate) vec_elem: Option<Shape>,
}

/// The "version" of a binding that holds a closure, not a variable.
pub(crate) const CLOSURE: VarId = VarId::MAX;

/// Refuses a slice chosen by a branch or carried by a loop: the companions
/// read every slice as the argument it is.
fn slices_are_arguments(vars: &[Var], r: &Region, errs: &mut Errors) {
    let slice = |v: VarId| matches!(vars[v].shape, Shape::Slice(_));
    const WHY: &str = "a slice chosen by a branch or changed in a loop is not supported: \
                       index the slice inside each arm (`if c { a[i] } else { b[i] }`), or \
                       pass the slices to a function that takes both";
    for n in &r.nodes {
        match n {
            Node::Def(s) if slice(s.lhs) && vars[s.lhs].origin == Origin::Local => {
                errs.push(s.span, WHY);
            }
            Node::Def(_) => {}
            Node::Branch(b) => {
                if b.outs.iter().any(|&o| slice(o)) {
                    errs.push(b.span, WHY);
                }
                b.arms
                    .iter()
                    .for_each(|a| slices_are_arguments(vars, a, errs));
            }
            Node::Loop(l) => {
                if l.carried.iter().any(|c| slice(c.param)) {
                    errs.push(l.span, WHY);
                }
                slices_are_arguments(vars, &l.body, errs);
            }
        }
    }
}

/// Lowers `block` of a function with signature `sig`. Returns `None` if an
/// error was recorded.
pub fn lower(sig: &Sig, block: &syn::Block, names: &mut Names, errs: &mut Errors) -> Option<Body> {
    let mut l = Lowerer {
        names,
        errs,
        vars: Vec::new(),
        temps: HashSet::new(),
        scope: HashMap::new(),
        claimed: HashSet::new(),
        poisoned: HashSet::new(),
        views: HashSet::new(),
        closures: HashMap::new(),
        int_literals: HashMap::new(),
        consts: HashMap::new(),
        items: Vec::new(),
        nodes: Vec::new(),
        has_return: contains_return(block),
        loops: 0,
        decision: 0,
        frames: Vec::new(),
        const_params: sig
            .generics
            .const_params()
            .map(|c| c.ident.to_string())
            .collect(),
        ret_ty: sig.ret.clone(),
        vec_elem: None,
        bindings: Vec::new(),
    };
    for (i, a) in sig.args.iter().enumerate() {
        l.claimed.insert(a.name.to_string());
        l.let_bind(a.name.to_string(), i);
        l.vars.push(Var {
            name: a.name.clone(),
            shape: a.shape.clone(),
            origin: Origin::Arg(i),
            by_ref: a.by_ref,
            ty: Some(a.ty.clone()),
        });
    }
    // `mut x: T`: the body works on a local copy, which assignments and
    // loops version like any `let mut` (the argument itself stays the input).
    for (i, a) in sig.args.iter().enumerate() {
        if !a.mutable || a.by_ref {
            continue;
        }
        let span = a.name.span();
        let fresh = l.names.fresh(&a.name.to_string(), span);
        let v = l.new_var(fresh, a.shape.clone());
        let op = if a.is_diff() {
            Op::Use(Operand::Place(Place {
                root: i,
                proj: vec![],
            }))
        } else {
            let n = &a.name;
            Op::Inactive(quote!(#n))
        };
        l.push(v, op, span);
        l.let_bind(a.name.to_string(), v);
    }
    let before = l.errs.is_empty();
    if l.has_return && crate::sig::slice_elem(&l.ret_ty).is_some() {
        l.errs.push_spanned(
            &l.ret_ty,
            "an early `return` from a function that returns a `Vec` is not supported: let the \
             `Vec` be the body's last expression (skip the rest with `if`)",
        );
        return None;
    }
    if l.has_return {
        let r = &l.ret_ty;
        let zero = quote!(<#r as ::adrift::Tangent>::zero());
        let ret = l.names.fresh("result", Span::call_site());
        let done = l.names.fresh("done", Span::call_site());
        let rv = l.new_var(ret, Shape::Opaque);
        l.push(rv, Op::Use(Operand::Const(zero)), Span::call_site());
        let dv = l.new_var(done, Shape::Bool);
        l.push(dv, Op::Inactive(quote!(false)), Span::call_site());
        l.let_bind(RET.into(), rv);
        l.let_bind(DONE.into(), dv);
    }
    let tail = l.stmts(&block.stmts, Mode::Root, block.brace_token.span.close());
    let ret = if l.has_return {
        Some(Operand::Place(Place {
            root: l.lookup(RET).expect("the hidden result is in scope"),
            proj: vec![],
        }))
    } else {
        tail.and_then(|v| l.result(v, block))
    };
    slices_are_arguments(
        &l.vars,
        &Region {
            nodes: l.nodes.clone(),
            yields: vec![],
        },
        l.errs,
    );
    let ok = before && l.errs.is_empty();
    let ret = ret?;
    if !ok {
        return None;
    }
    let scratch = l.names.fresh("updated", Span::call_site());
    Some(Body {
        scratch,
        vars: l.vars,
        items: l.items,
        root: Region {
            nodes: l.nodes,
            yields: vec![ret],
        },
    })
}

/// Whether a `return` appears anywhere (not inside a closure or item).
pub(crate) fn contains_return(b: &syn::Block) -> bool {
    struct Finder(bool);
    impl<'ast> Visit<'ast> for Finder {
        fn visit_expr_return(&mut self, _: &'ast syn::ExprReturn) {
            self.0 = true;
        }
        fn visit_expr_closure(&mut self, _: &'ast syn::ExprClosure) {}
        fn visit_item(&mut self, _: &'ast syn::Item) {}
    }
    let mut f = Finder(false);
    f.visit_block(b);
    f.0
}

pub(crate) fn expr_contains_return(e: &Expr) -> bool {
    let b = syn::Block {
        brace_token: Default::default(),
        stmts: vec![syn::Stmt::Expr(e.clone(), None)],
    };
    contains_return(&b)
}

impl<'a> Lowerer<'a> {
    pub(crate) fn new_var(&mut self, name: Ident, shape: Shape) -> VarId {
        self.vars.push(Var {
            name,
            shape,
            origin: Origin::Local,
            by_ref: false,
            ty: None,
        });
        self.vars.len() - 1
    }

    pub(crate) fn push(&mut self, lhs: VarId, op: Op, span: Span) {
        self.nodes.push(Node::Def(Stmt {
            lhs,
            op,
            ty: None,
            span,
        }));
    }

    pub(crate) fn temp(&mut self, op: Op, shape: Shape, span: Span) -> Place {
        let name = self.names.temp();
        let v = self.new_var(name, shape);
        self.temps.insert(v);
        self.push(v, op, span);
        Place {
            root: v,
            proj: vec![],
        }
    }

    /// Runs `f` with a fresh node list and returns the nodes it pushed.
    pub(crate) fn in_region<T>(&mut self, f: impl FnOnce(&mut Self) -> T) -> (Vec<Node>, T) {
        let saved = std::mem::take(&mut self.nodes);
        let out = f(self);
        let nodes = std::mem::replace(&mut self.nodes, saved);
        (nodes, out)
    }

    /// Lowers a list of statements into the current region and returns the
    /// value of its tail expression (`None` for no value or after an error).
    pub(crate) fn stmts(&mut self, stmts: &[syn::Stmt], mode: Mode, close: Span) -> Option<Val> {
        // `let y;` assigned in every arm of the next `if`/`match`: the
        // binding it means (deferred.rs).
        if let Some(merged) = crate::deferred::merge(stmts) {
            return self.stmts(&merged, mode, close);
        }
        // `xs.iter().for_each(|x| ..);`: the `for` loop it means (iter.rs).
        if let Some(loops) = crate::iter::for_each_loops(stmts) {
            return self.stmts(&loops, mode, close);
        }
        // Items are visible in the whole block, also above their declaration.
        for stmt in stmts {
            if let syn::Stmt::Item(syn::Item::Const(c)) = stmt {
                let mut scratch = Errors::default();
                self.consts
                    .insert(c.ident.to_string(), shape_of(&c.ty, &mut scratch));
            }
        }
        let n = stmts.len();
        for (i, stmt) in stmts.iter().enumerate() {
            let last = i + 1 == n;
            match stmt {
                syn::Stmt::Local(local) => {
                    self.local(local);
                    // `let v = loop { .. return s; .. };`: the rest runs only
                    // if nothing returned.
                    let returns = local
                        .init
                        .as_ref()
                        .is_some_and(|i| self.has_return && expr_contains_return(&i.expr));
                    if returns && i + 1 < n {
                        self.guarded_rest(&stmts[i + 1..], mode, close);
                        return None;
                    }
                }
                syn::Stmt::Item(syn::Item::Const(c)) => {
                    self.items.push(syn::Item::Const(c.clone()))
                }
                syn::Stmt::Item(syn::Item::Use(u)) => self.items.push(syn::Item::Use(u.clone())),
                syn::Stmt::Item(item) => self.errs.push_spanned(
                    item,
                    "items other than `const` and `use` are not supported inside a \
                     differentiable function: define them outside it",
                ),
                // Checks read values and never produce one: the plain
                // function keeps them as written; the companions, which
                // compute the same values, skip them.
                syn::Stmt::Macro(m) if is_assertion(&m.mac.path) || is_print(&m.mac.path) => {}
                // An error the first expansion already reported (a generated
                // JVP differentiated again under `order = 2`).
                syn::Stmt::Macro(m)
                    if m.mac
                        .path
                        .segments
                        .last()
                        .is_some_and(|s| s.ident == "compile_error") => {}
                syn::Stmt::Macro(m) => self.errs.push(
                    m.mac.path.span(),
                    format!(
                        "macro calls are not supported by `#[differentiable]` (only `assert!`, \
                         `debug_assert!` and their `_eq`/`_ne` forms, and `println!`, `print!`, \
                         `eprintln!`, `eprint!` and `dbg!`, as statements); {SUPPORTED}"
                    ),
                ),
                syn::Stmt::Expr(Expr::Return(r), _) => {
                    self.ret_stmt(r, mode);
                    return None;
                }
                // The rest of the block is unreachable.
                syn::Stmt::Expr(Expr::Break(b), _) => {
                    self.break_stmt(b, mode);
                    return None;
                }
                syn::Stmt::Expr(Expr::Continue(c), _) => {
                    self.continue_stmt(c, mode);
                    return None;
                }
                syn::Stmt::Expr(e, None) if last && mode != Mode::Stmt => {
                    let v = self.expr(e);
                    if mode == Mode::Root && self.has_return {
                        let v = v?;
                        if expr_contains_return(e) {
                            // A tail that may itself return (`loop { .. return s; .. }`):
                            // its value is the result only if it did not.
                            let span = e.span();
                            let cond = self.still_running();
                            let set = move |l: &mut Self| {
                                l.set_result(v.clone(), span);
                                None
                            };
                            let arms: [&Arm<'_, 'a>; 2] = [&set, &|_: &mut Self| None];
                            self.branch(Choice::If(cond), &arms, false, span);
                        } else {
                            self.set_result(v, e.span());
                        }
                        return None;
                    }
                    return v;
                }
                syn::Stmt::Expr(e, _) => {
                    self.stmt_expr(e);
                    if self.may_exit(e) && i + 1 < n {
                        // The rest runs only if nothing returned or left the loop.
                        self.guarded_rest(&stmts[i + 1..], mode, close);
                        return None;
                    }
                }
            }
        }
        if mode == Mode::Root && !self.has_return {
            self.errs.push(
                close,
                "a differentiable function must end with the expression of its result",
            );
        }
        None
    }

    /// `if !done { rest }`, for the statements after one that may return.
    pub(crate) fn guarded_rest(&mut self, rest: &[syn::Stmt], mode: Mode, close: Span) {
        if mode == Mode::Value {
            self.errs.push(
                close,
                "an early `return` inside a block that produces a value is not supported; \
                 return from statement-position `if`/`match` arms",
            );
            return;
        }
        let cond = self.still_running();
        let arms: [&Arm<'_, 'a>; 2] = [
            &|l: &mut Self| {
                l.stmts(rest, mode, close);
                None
            },
            &|_: &mut Self| None,
        ];
        self.branch(Choice::If(cond), &arms, false, close);
    }

    pub(crate) fn ret_stmt(&mut self, r: &syn::ExprReturn, mode: Mode) {
        if mode == Mode::Value {
            self.errs.push(
                r.return_token.span,
                "an early `return` (or a `?`, which returns `None`) inside an `if` or `match` \
                 that produces a value is not supported; return from statement-position \
                 branches (take an `Option`'s value with `?` in a statement before the `if`)",
            );
            return;
        }
        let Some(e) = &r.expr else {
            self.errs
                .push(r.return_token.span, "`return` needs the result value here");
            return;
        };
        if let Some(v) = self.expr(e) {
            self.set_result(v, e.span());
        }
    }

    /// Assigns the hidden result and sets the "done" flag.
    pub(crate) fn set_result(&mut self, v: Val, span: Span) {
        let Some(o) = self.result(v, &span) else {
            return;
        };
        let name = self.names.fresh("result", span);
        let rv = self.new_var(name, Shape::Opaque);
        self.push(rv, Op::Use(o), span);
        self.set_version(RET, rv);
        let name = self.names.fresh("done", span);
        let dv = self.new_var(name, Shape::Bool);
        self.push(dv, Op::Inactive(quote!(true)), span);
        self.set_version(DONE, dv);
    }

    pub(crate) fn result(&mut self, v: Val, at: &dyn Spanned) -> Option<Operand> {
        match v {
            Val::Diff(o, _) => {
                if let Operand::Place(p) = &o
                    && self.vars[p.root].by_ref
                    && p.proj.is_empty()
                {
                    self.errs
                        .push(at.span(), "returning a reference argument is not supported");
                }
                Some(o)
            }
            Val::Inact(..) => {
                self.errs.push(
                    at.span(),
                    "the result must be differentiable (`f64`, an array, a tuple or a struct), \
                     not an integer or `bool`",
                );
                None
            }
        }
    }

    /// An expression in statement position.
    pub(crate) fn stmt_expr(&mut self, e: &Expr) {
        match e {
            Expr::Return(r) => self.ret_stmt(r, Mode::Stmt),
            Expr::Assign(a) => {
                if let Some(v) = self.expr(&a.right) {
                    self.assign(&a.left, v, a.span());
                }
            }
            Expr::Binary(b) if is_compound_assign(&b.op) => self.compound_assign(b),
            Expr::If(i) => {
                self.if_expr(i, false);
            }
            Expr::Match(m) => {
                self.match_expr(m, false);
            }
            Expr::ForLoop(f) => {
                self.with_exits(&f.body, f.label.as_ref(), false, f.for_token.span, |l| {
                    l.for_loop(f)
                });
            }
            Expr::While(w) => {
                self.with_exits(&w.body, w.label.as_ref(), false, w.while_token.span, |l| {
                    l.while_loop(w)
                });
            }
            Expr::Loop(lp) => {
                self.loop_expr(lp, false);
            }
            Expr::Break(b) => self.break_stmt(b, Mode::Stmt),
            Expr::Continue(c) => self.continue_stmt(c, Mode::Stmt),
            Expr::Block(b) if b.label.is_none() => {
                let saved = self.scope.clone();
                self.stmts(&b.block.stmts, Mode::Stmt, b.block.brace_token.span.close());
                self.merge_block_scope(saved);
            }
            Expr::Group(g) => self.stmt_expr(&g.expr),
            Expr::Paren(p) => self.stmt_expr(&p.expr),
            Expr::MethodCall(m) if m.method == "push" && m.args.len() == 1 => self.vec_push(m),
            // `v.sort_by(..)`, `v.clear()` of a `Vec` local: what is supported instead.
            Expr::MethodCall(m) if self.vec_method_stmt(m) => {}
            // A call of a closure whose definition was refused: said there.
            Expr::Call(c)
                if matches!(&*c.func, Expr::Path(p)
                    if p.path.get_ident().is_some_and(|i| self.poisoned.contains(&i.to_string()))) =>
                {}
            e => {
                let (what, span) = construct(e);
                let what = if matches!(
                    e,
                    Expr::Call(_)
                        | Expr::MethodCall(_)
                        | Expr::Binary(_)
                        | Expr::Path(_)
                        | Expr::Lit(_)
                ) {
                    "an expression statement (its value is discarded) is"
                } else {
                    what
                };
                self.errs.push(
                    span,
                    format!("{what} not supported by `#[differentiable]` yet; {SUPPORTED}"),
                );
            }
        }
    }

    /// After a nested block: its own bindings go out of scope; the new
    /// versions of outer bindings it assigned stay.
    pub(crate) fn merge_block_scope(&mut self, saved: HashMap<String, usize>) {
        self.scope = saved;
    }

    /// The variable `name` resolves to (not a closure).
    pub(crate) fn lookup(&self, name: &str) -> Option<VarId> {
        self.scope
            .get(name)
            .map(|&b| self.bindings[b])
            .filter(|&v| v != CLOSURE)
    }

    /// The closure `name` resolves to: closures are bindings like values,
    /// so blocks, arms and shadowing scope them as Rust does.
    pub(crate) fn closure_named(&self, name: &str) -> Option<std::rc::Rc<crate::closure::Closure>> {
        let &b = self.scope.get(name)?;
        if self.bindings[b] != CLOSURE {
            return None;
        }
        self.closures.get(&b).cloned()
    }

    /// A new binding of `name` (a `let`).
    pub(crate) fn let_bind(&mut self, name: String, v: VarId) {
        self.bindings.push(v);
        self.scope.insert(name, self.bindings.len() - 1);
    }

    /// `let name = |..| ..`: a binding whose value is the closure.
    pub(crate) fn let_bind_closure(
        &mut self,
        name: String,
        c: std::rc::Rc<crate::closure::Closure>,
    ) {
        self.bindings.push(CLOSURE);
        let b = self.bindings.len() - 1;
        self.scope.insert(name, b);
        self.closures.insert(b, c);
    }

    /// A new version of the binding `name` resolves to (an assignment).
    pub(crate) fn set_version(&mut self, name: &str, v: VarId) {
        if let Some(&b) = self.scope.get(name) {
            self.bindings[b] = v;
        }
    }

    /// A block in value position (`{ ..; e }`).
    pub(crate) fn block_expr(&mut self, b: &syn::Block) -> Option<Val> {
        if contains_return(b) {
            self.errs.push(
                b.brace_token.span.open(),
                "an early `return` inside a block that produces a value is not supported",
            );
            return None;
        }
        let saved = self.scope.clone();
        let v = self.stmts(&b.stmts, Mode::Value, b.brace_token.span.close());
        self.merge_block_scope(saved);
        v
    }

    pub(crate) fn local(&mut self, local: &syn::Local) {
        let Some(init) = &local.init else {
            self.errs.push_spanned(
                local,
                "`let` without a value is supported when the next statement is an `if` or a `match` \
                 that assigns it last in every arm; otherwise bind the value where it is \
                 computed (`let y = if c { a } else { b };`)",
            );
            return;
        };
        if let Some((else_tok, _)) = &init.diverge {
            self.errs
                .push(else_tok.span, "`let .. else` is not supported");
            return;
        }
        let (pat, ty) = match &local.pat {
            Pat::Type(pt) => (&*pt.pat, Some((*pt.ty).clone())),
            p => (p, None),
        };
        if let (Some(c), Pat::Ident(pi)) = (crate::closure::as_closure(&init.expr), pat) {
            self.define_closure(&pi.ident, c);
            return;
        }
        // `let w = &car.wheels[i];`: a read-only view of a value, which the
        // companions hold as the value itself.
        let value = match &*init.expr {
            Expr::Reference(r) if r.mutability.is_none() => &*r.expr,
            e => e,
        };
        let ty = match ty {
            Some(syn::Type::Reference(r)) => Some((*r.elem).clone()),
            // `let mut a = 0.25;`: plain Rust infers `f64` from a later
            // `f64::sin(a)`; the companions, which write `a.sin()`, need it
            // said.
            None if is_float_literal(value) => Some(syn::parse_quote!(f64)),
            t => t,
        };
        let before = self.errs.len();
        // `let gear: usize = select_gear(v);`: an integer or a bool is a
        // decision, so a plain helper computes it.
        let decision = ty.as_ref().is_some_and(|t| {
            crate::expr::is_integer_type(t)
                || matches!(t, syn::Type::Path(tp) if tp.path.is_ident("bool"))
        });
        // `let v: Vec<[f64; 2]> = ..`: the element type of the empty `Vec`
        // the value starts from (also inside a block, `.collect()`'s loop).
        let own = (ty.as_ref().and_then(crate::sig::slice_elem))
            .map(|e| shape_of(e, &mut Errors::default()));
        let outer = own
            .is_some()
            .then(|| std::mem::replace(&mut self.vec_elem, own));
        let val = if decision {
            self.decide(value)
        } else {
            self.expr(value)
        };
        if let Some(o) = outer {
            self.vec_elem = o;
        }
        // `let w = t;` of a `&T` argument (no `*`): another name for the
        // reference, as in plain Rust (passed on as `&T`).
        if let (Some(Val::Diff(Operand::Place(p), _)), Pat::Ident(pi), Expr::Path(_)) =
            (&val, pat, crate::loops::strip(value))
            && p.proj.is_empty()
            && self.vars[p.root].by_ref
            && pi.mutability.is_none()
            && pi.by_ref.is_none()
            && pi.subpat.is_none()
            && ty.is_none()
        {
            let root = p.root;
            self.let_bind(pi.ident.to_string(), root);
            return;
        }
        if let Some(val) = val {
            self.bind(pat, val, ty, init.expr.span());
            let view = matches!(&*init.expr, Expr::Reference(r) if r.mutability.is_none());
            if let (true, Pat::Ident(pi)) = (view, pat)
                && let Some(&b) = self.scope.get(&pi.ident.to_string())
            {
                let id = self.bindings[b];
                self.views.insert(id);
            }
        }
        if self.errs.len() > before {
            let mut names = Vec::new();
            pat_names(pat, &mut names);
            self.poisoned.extend(names);
        }
    }

    pub(crate) fn bind(&mut self, pat: &Pat, val: Val, ty: Option<syn::Type>, span: Span) {
        match pat {
            Pat::Ident(pi) => {
                // `let mut x`: later assignments define new versions of `x`.
                if pi.by_ref.is_some() || pi.subpat.is_some() {
                    self.errs
                        .push_spanned(pi, "`ref` bindings and `@` patterns are not supported");
                    return;
                }
                let mut shape = match &val {
                    Val::Diff(_, s) | Val::Inact(_, s) => s.clone(),
                };
                if let Some(t) = &ty {
                    let mut scratch = Errors::default();
                    let declared = shape_of(t, &mut scratch);
                    if declared != Shape::Opaque || shape == Shape::Opaque {
                        shape = declared;
                    }
                }
                let name = self.names.claim_user(&pi.ident, &mut self.claimed);
                match val {
                    Val::Diff(Operand::Place(p), _)
                        if p.proj.is_empty()
                            && self.temps.contains(&p.root)
                            && matches!(self.nodes.last(), Some(Node::Def(s)) if s.lhs == p.root) =>
                    {
                        // Name the temporary that computes the value instead of copying it.
                        let v = p.root;
                        self.temps.remove(&v);
                        self.vars[v].name = name;
                        self.vars[v].shape = shape;
                        if let Some(Node::Def(s)) = self.nodes.last_mut() {
                            s.ty = ty;
                        }
                        self.let_bind(pi.ident.to_string(), v);
                    }
                    // `let w = v;` of a `Vec` (also the `let` an iterator chain
                    // over `v` starts with): another name for it, as the move
                    // leaves no other (so nothing is copied or moved, and a
                    // chain's `v` stays readable after it).
                    Val::Diff(Operand::Place(p), Shape::Vec(_))
                        if p.proj.is_empty() && ty.is_none() =>
                    {
                        self.let_bind(pi.ident.to_string(), p.root);
                    }
                    Val::Diff(Operand::Place(p), Shape::Slice(_)) if p.proj.is_empty() => {
                        // `let xs = path;`: another name for the slice.
                        if pi.mutability.is_some() {
                            self.errs.push_spanned(
                                pi,
                                "a slice is read as it is: bind it without `mut` (or copy the \
                                 elements you change into a fixed-size array)",
                            );
                        }
                        self.let_bind(pi.ident.to_string(), p.root);
                    }
                    Val::Diff(o, _) => {
                        // `let w = *t;` of a `&T` argument: a copy (the
                        // companions own such arguments as values).
                        let v = self.new_var(name, shape);
                        self.nodes.push(Node::Def(Stmt {
                            lhs: v,
                            op: Op::Use(o),
                            ty,
                            span,
                        }));
                        self.let_bind(pi.ident.to_string(), v);
                    }
                    Val::Inact(ts, _) => {
                        let literal = syn::parse2::<syn::LitInt>(ts.clone()).is_ok();
                        let v = self.new_var(name, shape);
                        if literal && pi.mutability.is_none() {
                            self.int_literals.insert(v, ts.clone());
                        }
                        self.nodes.push(Node::Def(Stmt {
                            lhs: v,
                            op: Op::Inactive(ts),
                            ty,
                            span,
                        }));
                        self.let_bind(pi.ident.to_string(), v);
                    }
                }
            }
            Pat::Wild(_) => {}
            Pat::Paren(p) => self.bind(&p.pat, val, ty, span),
            Pat::Tuple(pt) => {
                let Some((place, shape)) = self.materialize(val, pat) else {
                    return;
                };
                for (i, elem) in pt.elems.iter().enumerate() {
                    if let Pat::Rest(r) = elem {
                        self.errs.push_spanned(
                            r,
                            "`..` in patterns is not supported: name every element",
                        );
                        return;
                    }
                    let m = syn::Member::Unnamed(syn::Index {
                        index: i as u32,
                        span: elem.span(),
                    });
                    let s = shape.field(&m);
                    let mut p = place.clone();
                    p.proj.push(Proj::Field(m));
                    self.bind(elem, Val::Diff(Operand::Place(p), s), None, elem.span());
                }
            }
            Pat::Slice(ps) => {
                let Some((place, shape)) = self.materialize(val, pat) else {
                    return;
                };
                for (i, elem) in ps.elems.iter().enumerate() {
                    if let Pat::Rest(r) = elem {
                        self.errs.push_spanned(
                            r,
                            "`..` in patterns is not supported: name every element",
                        );
                        return;
                    }
                    let idx = syn::LitInt::new(&format!("{i}"), elem.span());
                    let mut p = place.clone();
                    p.proj.push(Proj::Index(idx.into_token_stream()));
                    self.bind(
                        elem,
                        Val::Diff(Operand::Place(p), shape.index()),
                        None,
                        elem.span(),
                    );
                }
            }
            // `let Tyre { b, c: shape, .. } = *t;`: each named field.
            Pat::Struct(ps) if ps.qself.is_none() => {
                let Some((place, shape)) = self.materialize(val, pat) else {
                    return;
                };
                for fp in &ps.fields {
                    let s = shape.field(&fp.member);
                    let mut p = place.clone();
                    p.proj.push(Proj::Field(fp.member.clone()));
                    self.bind(&fp.pat, Val::Diff(Operand::Place(p), s), None, fp.span());
                }
            }
            other => self.errs.push_spanned(
                other,
                "this pattern is not supported in `let`; supported: names, `_`, tuples `(a, b)`, \
                 arrays `[a, b]` and structs `S { a, b: c, .. }`",
            ),
        }
    }

    /// A value as a place (a constant gets a temporary), for destructuring.
    pub(crate) fn materialize(&mut self, val: Val, pat: &Pat) -> Option<(Place, Shape)> {
        match val {
            Val::Diff(Operand::Place(p), s) => Some((p, s)),
            Val::Diff(c @ Operand::Const(_), s) => {
                let p = self.temp(Op::Use(c), s.clone(), pat.span());
                Some((p, s))
            }
            // A tuple of passive values (the flags a generated branch
            // returns, when `order = 2` differentiates a JVP).
            Val::Inact(ts, s @ Shape::Tuple(_)) => {
                let p = self.temp(Op::Inactive(ts), s.clone(), pat.span());
                Some((p, s))
            }
            Val::Inact(..) => {
                self.errs
                    .push_spanned(pat, "destructuring integer or bool values is not supported");
                None
            }
        }
    }
}

/// The base of a generated version name (`x_2` → `x`), for readable versions.
pub(crate) fn strip_version(id: &Ident) -> String {
    let s = id.to_string();
    match s.rsplit_once('_') {
        Some((base, n))
            if !base.is_empty() && !n.is_empty() && n.chars().all(|c| c.is_ascii_digit()) =>
        {
            base.to_string()
        }
        _ => s,
    }
}

/// `print!`, `println!`, `eprint!`, `eprintln!` and `dbg!` as statements:
/// output of the plain function, which keeps them as written; the
/// companions, computing the same values, do not print them again.
fn is_print(path: &syn::Path) -> bool {
    let Some(last) = path.segments.last() else {
        return false;
    };
    ["print", "println", "eprint", "eprintln", "dbg"]
        .iter()
        .any(|n| last.ident == n)
}

/// `assert!`, `debug_assert!` and their `_eq`/`_ne` forms.
fn is_assertion(path: &syn::Path) -> bool {
    const CHECKS: [&str; 6] = [
        "assert",
        "assert_eq",
        "assert_ne",
        "debug_assert",
        "debug_assert_eq",
        "debug_assert_ne",
    ];
    path.get_ident()
        .is_some_and(|i| CHECKS.iter().any(|c| i == c))
}

/// The names a pattern binds.
pub(crate) fn pat_names(pat: &Pat, out: &mut Vec<String>) {
    match pat {
        Pat::Ident(pi) => out.push(pi.ident.to_string()),
        Pat::Tuple(t) => t.elems.iter().for_each(|p| pat_names(p, out)),
        Pat::Slice(s) => s.elems.iter().for_each(|p| pat_names(p, out)),
        Pat::Paren(p) => pat_names(&p.pat, out),
        Pat::Reference(r) => pat_names(&r.pat, out),
        Pat::Type(t) => pat_names(&t.pat, out),
        Pat::Struct(s) => s.fields.iter().for_each(|f| pat_names(&f.pat, out)),
        Pat::TupleStruct(s) => s.elems.iter().for_each(|p| pat_names(p, out)),
        _ => {}
    }
}

/// An unsuffixed float literal, also negated (`0.25`, `-1.0`).
fn is_float_literal(e: &Expr) -> bool {
    match e {
        Expr::Lit(l) => matches!(&l.lit, syn::Lit::Float(f) if f.suffix().is_empty()),
        Expr::Unary(u) if matches!(u.op, syn::UnOp::Neg(_)) => is_float_literal(&u.expr),
        Expr::Paren(p) => is_float_literal(&p.expr),
        _ => false,
    }
}
