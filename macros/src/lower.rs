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
use crate::ir::{
    Body, Branch, Carry, Choice, Header, Loop, Node, Op, Operand, Origin, Place, Proj, Region,
    Stmt, Trip, Var, VarId,
};
use crate::naming::Names;
use crate::rules;
use crate::sig::{Shape, Sig, shape_of};
use proc_macro2::{Span, TokenStream};
use quote::{ToTokens, quote};
use std::collections::{BTreeSet, HashMap, HashSet};
use syn::spanned::Spanned;
use syn::visit::Visit;
use syn::{BinOp, Expr, Ident, Pat};

/// What the body may contain, for error messages.
pub const SUPPORTED: &str = "supported: `let` and `let mut` bindings (shadowing, type \
     ascription, tuple/array destructuring), assignment and `+= -= *= /=` to locals, array \
     elements and fields, `+ - * /` and unary `-`, comparisons and `&& || !`, `if`/`else` and \
     `match` (also as values), early `return` in branches, `for` loops over ranges and arrays, \
     `while` loops, f64 intrinsics (`x.sin()`, `f64::atan2(y, x)`, ..), `const` items and \
     constant paths, field access, array indexing with integer indices, calls to other \
     `#[differentiable]` functions, and array, tuple and struct expressions";

/// A lowered expression.
pub(crate) enum Val {
    /// A differentiable value (maybe a constant).
    Diff(Operand, Shape),
    /// An integer or bool value, as tokens.
    Inact(TokenStream, Shape),
}

/// The keys of the hidden result and "done" flag in the scope (not valid
/// identifiers, so no user name can reach them).
const RET: &str = "#ret";
const DONE: &str = "#done";

/// The lowering of one arm of a branch, returning the arm's value.
type Arm<'s, 'a> = dyn Fn(&mut Lowerer<'a>) -> Option<Val> + 's;

/// How a block's tail expression is used.
#[derive(Clone, Copy, PartialEq)]
enum Mode {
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
    pub(crate) scope: HashMap<String, VarId>,
    pub(crate) claimed: HashSet<String>,
    pub(crate) consts: HashMap<String, Shape>,
    pub(crate) items: Vec<syn::Item>,
    /// The nodes of the region being lowered.
    pub(crate) nodes: Vec<Node>,
    /// Whether the function has an early `return` (then the hidden result
    /// and flag are in scope).
    has_return: bool,
    /// Depth of loops around the current statement.
    loops: usize,
    ret_ty: syn::Type,
    /// `version_of[v]`: the variable `v` is a new version of.
    version_of: HashMap<VarId, VarId>,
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
        consts: HashMap::new(),
        items: Vec::new(),
        nodes: Vec::new(),
        has_return: contains_return(block),
        loops: 0,
        ret_ty: sig.ret.clone(),
        version_of: HashMap::new(),
    };
    for (i, a) in sig.args.iter().enumerate() {
        l.claimed.insert(a.name.to_string());
        l.scope.insert(a.name.to_string(), i);
        l.vars.push(Var {
            name: a.name.clone(),
            shape: a.shape.clone(),
            origin: Origin::Arg(i),
            by_ref: a.by_ref,
        });
    }
    let before = l.errs.is_empty();
    if l.has_return {
        let r = &l.ret_ty;
        let zero = quote!(<#r as ::adrift::Tangent>::zero());
        let ret = l.names.fresh("result", Span::call_site());
        let done = l.names.fresh("done", Span::call_site());
        let rv = l.new_var(ret, Shape::Opaque);
        l.push(rv, Op::Use(Operand::Const(zero)), Span::call_site());
        let dv = l.new_var(done, Shape::Bool);
        l.push(dv, Op::Inactive(quote!(false)), Span::call_site());
        l.scope.insert(RET.into(), rv);
        l.scope.insert(DONE.into(), dv);
    }
    let tail = l.stmts(&block.stmts, Mode::Root, block.brace_token.span.close());
    let ret = if l.has_return {
        Some(Operand::Place(Place {
            root: l.scope[RET],
            proj: vec![],
        }))
    } else {
        tail.and_then(|v| l.result(v, block))
    };
    let ok = before && l.errs.is_empty();
    let ret = ret?;
    if !ok {
        return None;
    }
    Some(Body {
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

fn expr_contains_return(e: &Expr) -> bool {
    let b = syn::Block {
        brace_token: Default::default(),
        stmts: vec![syn::Stmt::Expr(e.clone(), None)],
    };
    contains_return(&b)
}

/// The names a block assigns (`x = ..`, `x += ..`, `x[i] = ..`, `x.f = ..`),
/// for the variables a loop carries.
fn assigned_names(b: &syn::Block) -> BTreeSet<String> {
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
            if is_compound_assign(&b.op) {
                if let Some(r) = root(&b.left) {
                    self.0.insert(r);
                }
            }
            syn::visit::visit_expr_binary(self, b);
        }
        fn visit_expr_closure(&mut self, _: &'ast syn::ExprClosure) {}
        fn visit_item(&mut self, _: &'ast syn::Item) {}
    }
    let mut f = Finder(BTreeSet::new());
    f.visit_block(b);
    f.0
}

pub(crate) fn construct(e: &Expr) -> (&'static str, Span) {
    match e {
        Expr::If(x) => ("`if` expressions are", x.if_token.span),
        Expr::Match(x) => ("`match` expressions are", x.match_token.span),
        Expr::ForLoop(x) => ("`for` loops are", x.for_token.span),
        Expr::While(x) => ("`while` loops are", x.while_token.span),
        Expr::Loop(x) => ("`loop` is", x.loop_token.span),
        Expr::Closure(x) => ("closures are", x.or1_token.span),
        Expr::Assign(x) => ("assignment (mutation) is", x.eq_token.span),
        Expr::Macro(x) => ("macro calls are", x.mac.path.span()),
        Expr::Block(x) => ("nested blocks are", x.block.brace_token.span.open()),
        Expr::Unsafe(x) => ("`unsafe` blocks are", x.unsafe_token.span),
        Expr::Return(x) => ("early `return` is", x.return_token.span),
        Expr::Break(x) => ("`break` is", x.break_token.span),
        Expr::Continue(x) => ("`continue` is", x.continue_token.span),
        Expr::Range(x) => ("ranges are", x.span()),
        Expr::Reference(x) => (
            "references (`&x`) outside call arguments are",
            x.and_token.span,
        ),
        Expr::Try(x) => ("the `?` operator is", x.question_token.span),
        Expr::Async(x) => ("`async` blocks are", x.async_token.span),
        Expr::Await(x) => ("`.await` is", x.await_token.span),
        Expr::Let(x) => ("`let` in conditions is", x.let_token.span),
        Expr::Repeat(x) => ("array repeat expressions `[x; N]` are", x.span()),
        Expr::Index(x) => ("this indexing is", x.span()),
        _ => ("this expression is", e.span()),
    }
}

pub(crate) fn is_path(e: &Expr) -> bool {
    match e {
        Expr::Path(_) => true,
        Expr::Group(g) => is_path(&g.expr),
        Expr::Paren(p) => is_path(&p.expr),
        _ => false,
    }
}

pub(crate) fn is_compound_assign(op: &BinOp) -> bool {
    matches!(
        op,
        BinOp::AddAssign(_)
            | BinOp::SubAssign(_)
            | BinOp::MulAssign(_)
            | BinOp::DivAssign(_)
            | BinOp::RemAssign(_)
            | BinOp::BitXorAssign(_)
            | BinOp::BitAndAssign(_)
            | BinOp::BitOrAssign(_)
            | BinOp::ShlAssign(_)
            | BinOp::ShrAssign(_)
    )
}

/// Tokens of a constant that are safe as a method receiver: an unsuffixed
/// float literal gets its `_f64` suffix (`2.0.ln()` would not type-check).
pub fn receiver_safe(ts: &TokenStream) -> TokenStream {
    if let Ok(lit) = syn::parse2::<syn::LitFloat>(ts.clone()) {
        if lit.suffix().is_empty() {
            let mut digits = lit.base10_digits().to_string();
            if digits.ends_with('.') {
                digits.push('0');
            }
            let l = syn::LitFloat::new(&format!("{digits}_f64"), lit.span());
            return l.into_token_stream();
        }
        return ts.clone();
    }
    match syn::parse2::<Expr>(ts.clone()) {
        Ok(Expr::Path(_)) | Ok(Expr::Lit(_)) | Ok(Expr::Paren(_)) | Ok(Expr::Field(_)) => {
            ts.clone()
        }
        _ => quote!((#ts)),
    }
}

impl<'a> Lowerer<'a> {
    pub(crate) fn new_var(&mut self, name: Ident, shape: Shape) -> VarId {
        self.vars.push(Var {
            name,
            shape,
            origin: Origin::Local,
            by_ref: false,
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
    fn in_region<T>(&mut self, f: impl FnOnce(&mut Self) -> T) -> (Vec<Node>, T) {
        let saved = std::mem::take(&mut self.nodes);
        let out = f(self);
        let nodes = std::mem::replace(&mut self.nodes, saved);
        (nodes, out)
    }

    /// Lowers a list of statements into the current region and returns the
    /// value of its tail expression (`None` for no value or after an error).
    fn stmts(&mut self, stmts: &[syn::Stmt], mode: Mode, close: Span) -> Option<Val> {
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
                syn::Stmt::Local(local) => self.local(local),
                syn::Stmt::Item(syn::Item::Const(c)) => {
                    self.items.push(syn::Item::Const(c.clone()))
                }
                syn::Stmt::Item(syn::Item::Use(u)) => self.items.push(syn::Item::Use(u.clone())),
                syn::Stmt::Item(item) => self.errs.push_spanned(
                    item,
                    "items other than `const` and `use` are not supported inside a \
                     differentiable function: define them outside it",
                ),
                syn::Stmt::Macro(m) => self.errs.push(
                    m.mac.path.span(),
                    format!("macro calls are not supported by `#[differentiable]`; {SUPPORTED}"),
                ),
                syn::Stmt::Expr(Expr::Return(r), _) => {
                    self.ret_stmt(r, mode);
                    return None;
                }
                syn::Stmt::Expr(e, None) if last && mode != Mode::Stmt => {
                    let v = self.expr(e);
                    if mode == Mode::Root && self.has_return {
                        if let Some(v) = v {
                            self.set_result(v, e.span());
                        }
                        return None;
                    }
                    return v;
                }
                syn::Stmt::Expr(e, _) => {
                    self.stmt_expr(e);
                    if self.has_return && expr_contains_return(e) && i + 1 < n {
                        // The rest runs only if nothing returned.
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
    fn guarded_rest(&mut self, rest: &[syn::Stmt], mode: Mode, close: Span) {
        if mode == Mode::Value {
            self.errs.push(
                close,
                "an early `return` inside a block that produces a value is not supported; \
                 return from statement-position `if`/`match` arms",
            );
            return;
        }
        let done = self.scope[DONE];
        let d = &self.vars[done].name;
        let cond = quote!(!#d);
        let arms: [&Arm<'_, 'a>; 2] = [
            &|l: &mut Self| {
                l.stmts(rest, mode, close);
                None
            },
            &|_: &mut Self| None,
        ];
        self.branch(Choice::If(cond), &arms, false, close);
    }

    fn ret_stmt(&mut self, r: &syn::ExprReturn, mode: Mode) {
        if self.loops > 0 {
            self.errs.push(
                r.return_token.span,
                "`return` inside a loop is not supported: compute the result after the loop",
            );
            return;
        }
        if mode == Mode::Value {
            self.errs.push(
                r.return_token.span,
                "an early `return` inside an `if` or `match` that produces a value is not \
                 supported; return from statement-position branches",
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
    fn set_result(&mut self, v: Val, span: Span) {
        let Some(o) = self.result(v, &span) else {
            return;
        };
        let name = self.names.fresh("result", span);
        let rv = self.new_var(name, Shape::Opaque);
        self.version_of.insert(rv, self.scope[RET]);
        self.push(rv, Op::Use(o), span);
        self.scope.insert(RET.into(), rv);
        let name = self.names.fresh("done", span);
        let dv = self.new_var(name, Shape::Bool);
        self.version_of.insert(dv, self.scope[DONE]);
        self.push(dv, Op::Inactive(quote!(true)), span);
        self.scope.insert(DONE.into(), dv);
    }

    fn result(&mut self, v: Val, at: &dyn Spanned) -> Option<Operand> {
        match v {
            Val::Diff(o, _) => {
                if let Operand::Place(p) = &o {
                    if self.vars[p.root].by_ref && p.proj.is_empty() {
                        self.errs
                            .push(at.span(), "returning a reference argument is not supported");
                    }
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
    fn stmt_expr(&mut self, e: &Expr) {
        match e {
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
            Expr::ForLoop(f) => self.for_loop(f),
            Expr::While(w) => self.while_loop(w),
            Expr::Block(b) if b.label.is_none() => {
                let saved = self.scope.clone();
                self.stmts(&b.block.stmts, Mode::Stmt, b.block.brace_token.span.close());
                self.merge_block_scope(saved);
            }
            Expr::Group(g) => self.stmt_expr(&g.expr),
            Expr::Paren(p) => self.stmt_expr(&p.expr),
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

    /// After a nested block: its own bindings go out of scope, but the new
    /// versions of outer variables it assigned stay.
    fn merge_block_scope(&mut self, saved: HashMap<String, VarId>) {
        let inner = std::mem::replace(&mut self.scope, saved);
        let keys: Vec<String> = self.scope.keys().cloned().collect();
        for k in keys {
            let outer = self.scope[&k];
            if let Some(&v) = inner.get(&k) {
                // A shadowing `let` inside the block is not an assignment.
                if v != outer && self.is_version_of(v, outer) {
                    self.scope.insert(k, v);
                }
            }
        }
    }

    /// Version links: `versions[v]` is the variable `v` is a new version of.
    fn is_version_of(&self, v: VarId, of: VarId) -> bool {
        self.version_of
            .get(&v)
            .is_some_and(|&p| p == of || self.is_version_of(p, of))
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

    fn local(&mut self, local: &syn::Local) {
        let Some(init) = &local.init else {
            self.errs.push_spanned(
                local,
                "`let` without a value is not supported: bind the value where it is computed",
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
        let Some(val) = self.expr(&init.expr) else {
            return;
        };
        self.bind(pat, val, ty, init.expr.span());
    }

    /// `target = value`: a new version of the target's variable.
    fn assign(&mut self, target: &Expr, value: Val, span: Span) {
        let Some((name, path)) = self.target(target) else {
            return;
        };
        let Some(&old) = self.scope.get(&name) else {
            self.errs
                .push_spanned(target, "assignment to a name that is not a local variable");
            return;
        };
        if matches!(self.vars[old].origin, Origin::Arg(_)) {
            self.errs.push_spanned(
                target,
                "assignment to an argument is not supported: bind a local copy with `let mut`",
            );
            return;
        }
        let shape = self.vars[old].shape.clone();
        let user = self.vars[old].name.clone();
        let fresh = self.names.fresh(&strip_version(&user), user.span());
        let op = match (path.is_empty(), value) {
            (true, Val::Inact(ts, _)) => Op::Inactive(ts),
            (true, Val::Diff(o, _)) => Op::Use(o),
            (false, Val::Diff(o, _)) => Op::Update {
                base: Operand::Place(Place {
                    root: old,
                    proj: vec![],
                }),
                path,
                value: o,
            },
            (false, Val::Inact(..)) => {
                self.errs
                    .push_spanned(target, "assigning an integer into a differentiable value");
                return;
            }
        };
        // `x = a * b`: the temporary computing the value becomes the new
        // version itself, rather than being copied into it.
        if let Op::Use(Operand::Place(p)) = &op {
            let last_defines = matches!(self.nodes.last(), Some(Node::Def(s)) if s.lhs == p.root);
            if p.proj.is_empty() && self.temps.contains(&p.root) && last_defines {
                let t = p.root;
                self.temps.remove(&t);
                self.vars[t].name = fresh;
                self.vars[t].shape = shape;
                self.version_of.insert(t, old);
                self.scope.insert(name, t);
                return;
            }
        }
        let v = self.new_var(fresh, shape);
        self.version_of.insert(v, old);
        self.push(v, op, span);
        self.scope.insert(name, v);
    }

    fn compound_assign(&mut self, b: &syn::ExprBinary) {
        let rule = match b.op {
            BinOp::AddAssign(_) => &rules::ADD,
            BinOp::SubAssign(_) => &rules::SUB,
            BinOp::MulAssign(_) => &rules::MUL,
            BinOp::DivAssign(_) => &rules::DIV,
            _ => {
                // Integer compound assignment (`k %= 3`, `n <<= 1`) is kept as written.
                let (Some(l), Some(r)) = (self.expr(&b.left), self.expr(&b.right)) else {
                    return;
                };
                match (l, r) {
                    (Val::Inact(lt, _), Val::Inact(rt, _)) => {
                        let op: TokenStream =
                            b.op.to_token_stream()
                                .to_string()
                                .trim_end_matches('=')
                                .parse()
                                .unwrap_or_default();
                        self.assign(
                            &b.left,
                            Val::Inact(quote!(#lt #op #rt), Shape::Int),
                            b.span(),
                        );
                    }
                    _ => self.errs.push_spanned(
                        b.op,
                        "this operator is not supported on f64 values; supported: `+= -= *= /=`",
                    ),
                }
                return;
            }
        };
        let (Some(cur), Some(r)) = (self.expr(&b.left), self.expr(&b.right)) else {
            return;
        };
        let v = match (cur, r) {
            (Val::Inact(lt, s), Val::Inact(rt, _)) => {
                let op: TokenStream = match b.op {
                    BinOp::AddAssign(_) => quote!(+),
                    BinOp::SubAssign(_) => quote!(-),
                    BinOp::MulAssign(_) => quote!(*),
                    _ => quote!(/),
                };
                Val::Inact(quote!(#lt #op #rt), s)
            }
            (l, r) => {
                let (l, r) = (self.operand(l), self.operand(r));
                self.prim(rule, vec![l, r], vec![], b.span())
            }
        };
        self.assign(&b.left, v, b.span());
    }

    /// An assignment target: the variable's user name and the projection.
    fn target(&mut self, e: &Expr) -> Option<(String, Vec<Proj>)> {
        match e {
            Expr::Path(p) if p.path.get_ident().is_some() => {
                Some((p.path.get_ident().expect("checked").to_string(), vec![]))
            }
            Expr::Field(f) => {
                let (n, mut path) = self.target(&f.base)?;
                path.push(Proj::Field(f.member.clone()));
                Some((n, path))
            }
            Expr::Index(ix) => {
                let (n, mut path) = self.target(&ix.expr)?;
                match self.expr(&ix.index)? {
                    Val::Inact(ts, Shape::Int) => path.push(Proj::Index(ts)),
                    Val::Diff(Operand::Const(ts), _) if is_path(&ix.index) => {
                        path.push(Proj::Index(ts))
                    }
                    _ => {
                        self.errs
                            .push_spanned(&ix.index, "array indices must be integers");
                        return None;
                    }
                }
                Some((n, path))
            }
            Expr::Paren(p) => self.target(&p.expr),
            Expr::Group(g) => self.target(&g.expr),
            other => {
                self.errs.push_spanned(
                    other,
                    "this assignment target is not supported; supported: a local variable, \
                     its array elements and its fields (`x = ..`, `x[i] = ..`, `s.f = ..`)",
                );
                None
            }
        }
    }

    /// Lowers the arms of a branch from the same scope and merges the
    /// variables they change; with `value`, also the arms' values.
    fn branch(
        &mut self,
        choice: Choice,
        arms: &[&Arm<'_, 'a>],
        value: bool,
        span: Span,
    ) -> Option<Val> {
        let before = self.scope.clone();
        let mut regions = Vec::new();
        let mut scopes = Vec::new();
        let mut values = Vec::new();
        for arm in arms {
            self.scope = before.clone();
            let (nodes, v) = self.in_region(|l| arm(l));
            regions.push(Region {
                nodes,
                yields: vec![],
            });
            scopes.push(std::mem::take(&mut self.scope));
            values.push(v);
        }
        self.scope = before.clone();
        // The variables some arm changed (new versions of outer variables).
        let mut changed: Vec<String> = before
            .keys()
            .filter(|k| {
                scopes.iter().any(|s| {
                    s.get(*k)
                        .is_some_and(|&v| v != before[*k] && self.is_version_of(v, before[*k]))
                })
            })
            .cloned()
            .collect();
        changed.sort();
        let mut outs = Vec::new();
        for k in &changed {
            let old = before[k];
            let base = strip_version(&self.vars[old].name);
            let name = self.names.fresh(&base, span);
            let shape = self.vars[old].shape.clone();
            let v = self.new_var(name, shape);
            self.version_of.insert(v, old);
            outs.push(v);
            for (r, s) in regions.iter_mut().zip(&scopes) {
                let cur = s
                    .get(k)
                    .copied()
                    .filter(|&c| c == old || self.is_version_of(c, old))
                    .unwrap_or(old);
                r.yields.push(Operand::Place(Place {
                    root: cur,
                    proj: vec![],
                }));
            }
            self.scope.insert(k.clone(), v);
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

    fn cond(&mut self, e: &Expr) -> Option<TokenStream> {
        match self.expr(e)? {
            Val::Inact(ts, _) => Some(ts),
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
            let g = arm.guard.as_ref().map(|(i, e)| {
                let e = self.cond(e).unwrap_or_default();
                quote!(#i #e)
            });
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

    /// Sets up the carried variables of a loop whose body is `body`.
    fn carry(&mut self, body: &syn::Block, span: Span) -> Vec<(String, Carry)> {
        let mut out = Vec::new();
        for name in assigned_names(body) {
            let Some(&pre) = self.scope.get(&name) else {
                continue;
            };
            if matches!(self.vars[pre].origin, Origin::Arg(_)) {
                continue;
            }
            let shape = self.vars[pre].shape.clone();
            let base = strip_version(&self.vars[pre].name);
            let pname = self.names.fresh(&base, span);
            let param = self.new_var(pname, shape.clone());
            let qname = self.names.fresh(&base, span);
            let post = self.new_var(qname, shape);
            self.version_of.insert(param, pre);
            self.version_of.insert(post, pre);
            self.scope.insert(name.clone(), param);
            out.push((
                name,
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
    fn finish_loop(
        &mut self,
        before: HashMap<String, VarId>,
        carried: &[(String, Carry)],
    ) -> Vec<Operand> {
        let yields = carried
            .iter()
            .map(|(n, _)| {
                Operand::Place(Place {
                    root: self.scope[n],
                    proj: vec![],
                })
            })
            .collect();
        self.scope = before;
        for (n, c) in carried {
            self.scope.insert(n.clone(), c.post);
        }
        yields
    }

    fn for_loop(&mut self, f: &syn::ExprForLoop) {
        if let Some(l) = &f.label {
            self.errs.push_spanned(l, "loop labels are not supported");
            return;
        }
        let span = f.for_token.span;
        let before = self.scope.clone();
        // The iteration: a range of integers, or the elements of an array.
        let (iter, rev) = match &*f.expr {
            Expr::MethodCall(m) if m.method == "rev" && m.args.is_empty() => {
                (strip(&m.receiver), true)
            }
            e => (strip(e), false),
        };
        let carried;
        let header_var;
        let mut elem = None;
        let (range, trip) = match iter {
            Expr::Range(r) => {
                let (Some(start), Some(end)) = (&r.start, &r.end) else {
                    self.errs
                        .push_spanned(r, "a `for` range needs both bounds (`a..b`)");
                    return;
                };
                let dynamic = self.mentions_locals(start) || self.mentions_locals(end);
                let (Some(Val::Inact(s, _)), Some(Val::Inact(e, _))) =
                    (self.expr(start), self.expr(end))
                else {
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
                let range = if rev { quote!((#range).rev()) } else { range };
                let trip = if dynamic {
                    Trip::Dynamic
                } else if inclusive {
                    Trip::Const(quote!(((#e) as usize + 1).saturating_sub((#s) as usize)))
                } else {
                    Trip::Const(quote!(((#e) as usize).saturating_sub((#s) as usize)))
                };
                (range, trip)
            }
            e => {
                // `for x in arr`, `arr.iter()`: an index loop over the array.
                let arr_expr = match e {
                    Expr::MethodCall(m)
                        if (m.method == "iter" || m.method == "into_iter") && m.args.is_empty() =>
                    {
                        &*m.receiver
                    }
                    e => e,
                };
                let place_like = matches!(
                    strip(arr_expr),
                    Expr::Path(_) | Expr::Field(_) | Expr::Index(_)
                );
                let arr = if place_like {
                    self.expr(arr_expr)
                } else {
                    None
                };
                let Some(Val::Diff(Operand::Place(arr), _)) = arr else {
                    self.errs.push_spanned(
                        e,
                        "`for` loops are supported over integer ranges (`0..n`, `a..=b`, \
                         `(a..b).rev()`) and arrays of differentiable values (`for x in arr`)",
                    );
                    return;
                };
                let a = self.place_tokens(&arr);
                elem = Some(arr);
                (
                    if rev {
                        quote!((0..#a.len()).rev())
                    } else {
                        quote!(0..#a.len())
                    },
                    Trip::LikeArray(a),
                )
            }
        };
        carried = self.carry(&f.body, span);
        // The loop variable, fresh each iteration.
        match (&*f.pat, &elem) {
            (Pat::Ident(pi), None) => {
                let name = self.names.claim_user(&pi.ident, &mut self.claimed);
                header_var = self.new_var(name, Shape::Int);
                self.scope.insert(pi.ident.to_string(), header_var);
            }
            (Pat::Wild(_), None) => {
                let name = self.names.fresh("i", span);
                header_var = self.new_var(name, Shape::Int);
            }
            (pat, Some(arr)) => {
                let name = self.names.fresh("k", span);
                header_var = self.new_var(name.clone(), Shape::Int);
                let mut p = arr.clone();
                p.proj.push(Proj::Index(name.to_token_stream()));
                let sh = shape_through(&self.vars[arr.root].shape, &p.proj);
                let elem_val = Val::Diff(Operand::Place(p), sh);
                // Bind inside the body region (below).
                self.loops += 1;
                let (mut nodes, ()) = self.in_region(|l| l.bind(pat, elem_val, None, span));
                let (body_nodes, ()) = self.in_region(|l| {
                    l.stmts(&f.body.stmts, Mode::Stmt, f.body.brace_token.span.close());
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
        let (nodes, _) =
            self.in_region(|l| l.stmts(&f.body.stmts, Mode::Stmt, f.body.brace_token.span.close()));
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

    fn while_loop(&mut self, w: &syn::ExprWhile) {
        if let Some(l) = &w.label {
            self.errs.push_spanned(l, "loop labels are not supported");
            return;
        }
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
        let (nodes, _) =
            self.in_region(|l| l.stmts(&w.body.stmts, Mode::Stmt, w.body.brace_token.span.close()));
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

    fn push_loop(
        &mut self,
        header: Header,
        carried: Vec<(String, Carry)>,
        nodes: Vec<Node>,
        yields: Vec<Operand>,
        span: Span,
    ) {
        self.nodes.push(Node::Loop(Loop {
            header,
            carried: carried.into_iter().map(|(_, c)| c).collect(),
            body: Region { nodes, yields },
            span,
        }));
    }

    /// Whether an expression reads a local variable or argument (then a
    /// loop bound is only known at run time).
    fn mentions_locals(&self, e: &Expr) -> bool {
        struct Finder<'s>(&'s HashMap<String, VarId>, bool);
        impl<'ast> Visit<'ast> for Finder<'_> {
            fn visit_path(&mut self, p: &'ast syn::Path) {
                if let Some(i) = p.get_ident() {
                    if self.0.contains_key(&i.to_string()) {
                        self.1 = true;
                    }
                }
            }
        }
        let mut f = Finder(&self.scope, false);
        f.visit_expr(e);
        f.1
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
                        self.scope.insert(pi.ident.to_string(), v);
                    }
                    Val::Diff(o, _) => {
                        if let Operand::Place(p) = &o {
                            if self.vars[p.root].by_ref && p.proj.is_empty() {
                                self.errs.push(
                                    span,
                                    "binding a reference argument to a local is not supported: \
                                     use the argument directly",
                                );
                                return;
                            }
                        }
                        let v = self.new_var(name, shape);
                        self.nodes.push(Node::Def(Stmt {
                            lhs: v,
                            op: Op::Use(o),
                            ty,
                            span,
                        }));
                        self.scope.insert(pi.ident.to_string(), v);
                    }
                    Val::Inact(ts, _) => {
                        let v = self.new_var(name, shape);
                        self.nodes.push(Node::Def(Stmt {
                            lhs: v,
                            op: Op::Inactive(ts),
                            ty,
                            span,
                        }));
                        self.scope.insert(pi.ident.to_string(), v);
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
            other => self.errs.push_spanned(
                other,
                "this pattern is not supported in `let`; supported: names, `_`, tuples `(a, b)` \
                 and arrays `[a, b]`",
            ),
        }
    }

    /// A value as a place (a constant gets a temporary), for destructuring.
    fn materialize(&mut self, val: Val, pat: &Pat) -> Option<(Place, Shape)> {
        match val {
            Val::Diff(Operand::Place(p), s) => Some((p, s)),
            Val::Diff(c @ Operand::Const(_), s) => {
                let p = self.temp(Op::Use(c), s.clone(), pat.span());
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
fn strip_version(id: &Ident) -> String {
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

/// `e` without parentheses and invisible groups.
fn strip(e: &Expr) -> &Expr {
    match e {
        Expr::Paren(p) => strip(&p.expr),
        Expr::Group(g) => strip(&g.expr),
        e => e,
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
