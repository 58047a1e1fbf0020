//! Lowering: the user's body (syn) to the IR, and the fence of what is
//! accepted.
//!
//! Nested expressions become temporaries in evaluation order, so the
//! generated primal performs exactly the user's floating-point operations in
//! the user's order (bit-equal results). Anything outside the supported
//! subset is reported at its own span with what is supported instead; the
//! lowering carries on so every problem is reported in one compile.

use crate::errors::Errors;
use crate::ir::{Body, CallArg, Op, Operand, Origin, Place, Proj, Stmt, Var, VarId};
use crate::naming::Names;
use crate::rules::{self, Rule};
use crate::sig::{Shape, Sig, shape_of};
use proc_macro2::{Span, TokenStream};
use quote::{ToTokens, quote};
use std::collections::{HashMap, HashSet};
use syn::spanned::Spanned;
use syn::{BinOp, Expr, Ident, Lit, Pat, UnOp};

/// What the body may contain, for error messages.
pub const SUPPORTED: &str = "supported: `let` bindings (with shadowing, type ascription and \
     tuple/array destructuring), `+ - * /` and unary `-`, f64 intrinsics (`x.sin()`, \
     `f64::atan2(y, x)`, ..), `const` items and constant paths, field access, array indexing \
     with integer indices, calls to other `#[differentiable]` functions, and array, tuple and \
     struct expressions";

/// A lowered expression.
enum Val {
    /// A differentiable value (maybe a constant).
    Diff(Operand, Shape),
    /// An integer or bool value, as tokens.
    Inact(TokenStream, Shape),
}

pub struct Lowerer<'a> {
    names: &'a mut Names,
    errs: &'a mut Errors,
    vars: Vec<Var>,
    temps: HashSet<VarId>,
    scope: HashMap<String, VarId>,
    claimed: HashSet<String>,
    consts: HashMap<String, Shape>,
    items: Vec<syn::Item>,
    stmts: Vec<Stmt>,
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
        stmts: Vec::new(),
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
    let ret = l.block(block);
    let ok = before && l.errs.is_empty();
    let ret = ret?;
    if !ok {
        return None;
    }
    Some(Body {
        vars: l.vars,
        items: l.items,
        stmts: l.stmts,
        ret,
    })
}

fn construct(e: &Expr) -> (&'static str, Span) {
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

fn is_path(e: &Expr) -> bool {
    match e {
        Expr::Path(_) => true,
        Expr::Group(g) => is_path(&g.expr),
        Expr::Paren(p) => is_path(&p.expr),
        _ => false,
    }
}

fn is_compound_assign(op: &BinOp) -> bool {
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

impl Lowerer<'_> {
    fn new_var(&mut self, name: Ident, shape: Shape) -> VarId {
        self.vars.push(Var {
            name,
            shape,
            origin: Origin::Local,
            by_ref: false,
        });
        self.vars.len() - 1
    }

    fn push(&mut self, lhs: VarId, op: Op, span: Span) {
        self.stmts.push(Stmt {
            lhs,
            op,
            ty: None,
            span,
        });
    }

    fn temp(&mut self, op: Op, shape: Shape, span: Span) -> Place {
        let name = self.names.temp();
        let v = self.new_var(name, shape);
        self.temps.insert(v);
        self.push(v, op, span);
        Place {
            root: v,
            proj: vec![],
        }
    }

    fn block(&mut self, block: &syn::Block) -> Option<Operand> {
        // Items are visible in the whole block, also above their declaration.
        for stmt in &block.stmts {
            if let syn::Stmt::Item(syn::Item::Const(c)) = stmt {
                let mut scratch = Errors::default();
                self.consts
                    .insert(c.ident.to_string(), shape_of(&c.ty, &mut scratch));
            }
        }
        let n = block.stmts.len();
        let mut ret = None;
        for (i, stmt) in block.stmts.iter().enumerate() {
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
                syn::Stmt::Expr(e, semi) => {
                    let tail = match (e, semi) {
                        (e, None) if last => Some(e),
                        (Expr::Return(r), Some(_)) if last => r.expr.as_deref(),
                        _ => None,
                    };
                    match tail {
                        Some(e) => ret = self.result(e),
                        None => {
                            let (what, span) = construct(e);
                            if let Expr::Binary(b) = e {
                                if is_compound_assign(&b.op) {
                                    self.errs.push_spanned(
                                        b.op,
                                        format!("compound assignment (mutation) is not supported by `#[differentiable]` yet; {SUPPORTED}"),
                                    );
                                    continue;
                                }
                            }
                            let what = if semi.is_some()
                                && matches!(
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
                                format!(
                                    "{what} not supported by `#[differentiable]` yet; {SUPPORTED}"
                                ),
                            );
                        }
                    }
                }
            }
        }
        if ret.is_none() && self.errs.is_empty() {
            self.errs.push(
                block.brace_token.span.close(),
                "a differentiable function must end with the expression of its result",
            );
        }
        ret
    }

    fn result(&mut self, e: &Expr) -> Option<Operand> {
        match self.expr(e)? {
            Val::Diff(o, _) => {
                if let Operand::Place(p) = &o {
                    if self.vars[p.root].by_ref && p.proj.is_empty() {
                        self.errs
                            .push_spanned(e, "returning a reference argument is not supported");
                    }
                }
                Some(o)
            }
            Val::Inact(..) => {
                self.errs.push_spanned(
                    e,
                    "the result must be differentiable (`f64`, an array, a tuple or a struct), \
                     not an integer or `bool`",
                );
                None
            }
        }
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

    fn bind(&mut self, pat: &Pat, val: Val, ty: Option<syn::Type>, span: Span) {
        match pat {
            Pat::Ident(pi) => {
                if let Some(m) = &pi.mutability {
                    self.errs.push(
                        m.span,
                        "`let mut` (mutation) is not supported by `#[differentiable]` yet: bind \
                         each new value to a new `let` (shadowing is fine)",
                    );
                    return;
                }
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
                            && self.stmts.last().is_some_and(|s| s.lhs == p.root) =>
                    {
                        // Name the temporary that computes the value instead of copying it.
                        let v = p.root;
                        self.temps.remove(&v);
                        self.vars[v].name = name;
                        self.vars[v].shape = shape;
                        self.stmts.last_mut().expect("checked").ty = ty;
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
                        self.stmts.push(Stmt {
                            lhs: v,
                            op: Op::Use(o),
                            ty,
                            span,
                        });
                        self.scope.insert(pi.ident.to_string(), v);
                    }
                    Val::Inact(ts, _) => {
                        let v = self.new_var(name, shape);
                        self.stmts.push(Stmt {
                            lhs: v,
                            op: Op::Inactive(ts),
                            ty,
                            span,
                        });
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

    fn prim(
        &mut self,
        rule: &'static Rule,
        args: Vec<Operand>,
        int_args: Vec<TokenStream>,
        span: Span,
    ) -> Val {
        let shape = if rule.outputs == 1 {
            Shape::Scalar
        } else {
            Shape::Tuple(vec![Shape::Scalar; rule.outputs])
        };
        let p = self.temp(
            Op::Prim {
                rule,
                args,
                int_args,
            },
            shape.clone(),
            span,
        );
        Val::Diff(Operand::Place(p), shape)
    }

    fn operand(&mut self, v: Val) -> Operand {
        match v {
            Val::Diff(o, _) => o,
            Val::Inact(ts, _) => Operand::Const(ts),
        }
    }

    fn inactive_only(&mut self, v: Val, what: &str, span: Span) -> Option<TokenStream> {
        match v {
            Val::Inact(ts, _) => Some(ts),
            Val::Diff(Operand::Const(ts), _) => Some(ts),
            Val::Diff(..) => {
                self.errs.push(span, what);
                None
            }
        }
    }

    fn expr(&mut self, e: &Expr) -> Option<Val> {
        let span = e.span();
        match e {
            Expr::Lit(l) => match &l.lit {
                Lit::Float(_) => Some(Val::Diff(
                    Operand::Const(l.to_token_stream()),
                    Shape::Scalar,
                )),
                Lit::Int(_) => Some(Val::Inact(l.to_token_stream(), Shape::Int)),
                Lit::Bool(_) => Some(Val::Inact(l.to_token_stream(), Shape::Bool)),
                _ => {
                    self.errs
                        .push(span, "only numeric and bool literals are supported");
                    None
                }
            },
            Expr::Path(p) if p.qself.is_none() => {
                if let Some(id) = p.path.get_ident() {
                    let s = id.to_string();
                    if let Some(&v) = self.scope.get(&s) {
                        let var = &self.vars[v];
                        let shape = var.shape.clone();
                        if shape.is_diff() {
                            return Some(Val::Diff(
                                Operand::Place(Place {
                                    root: v,
                                    proj: vec![],
                                }),
                                shape,
                            ));
                        }
                        let mut name = var.name.clone();
                        name.set_span(id.span());
                        return Some(Val::Inact(name.into_token_stream(), shape));
                    }
                    if let Some(sh) = self.consts.get(&s) {
                        if !sh.is_diff() {
                            return Some(Val::Inact(id.to_token_stream(), sh.clone()));
                        }
                        return Some(Val::Diff(Operand::Const(id.to_token_stream()), sh.clone()));
                    }
                }
                // A constant or static defined outside the body: its type is
                // not visible here (f64, a struct, or an integer index).
                Some(Val::Diff(
                    Operand::Const(p.to_token_stream()),
                    Shape::Opaque,
                ))
            }
            Expr::Paren(p) => match self.expr(&p.expr)? {
                Val::Inact(ts, s) => Some(Val::Inact(quote!((#ts)), s)),
                d => Some(d),
            },
            Expr::Group(g) => self.expr(&g.expr),
            Expr::Unary(u) => {
                let v = self.expr(&u.expr)?;
                match (&u.op, v) {
                    (UnOp::Neg(_), Val::Inact(ts, s)) => Some(Val::Inact(quote!(-#ts), s)),
                    (UnOp::Neg(_), Val::Diff(o, _)) => {
                        Some(self.prim(&rules::NEG, vec![o], vec![], span))
                    }
                    (UnOp::Not(_), Val::Inact(ts, s)) => Some(Val::Inact(quote!(!#ts), s)),
                    (UnOp::Not(t), Val::Diff(..)) => {
                        self.errs.push(t.span, "`!` is not defined on f64 values");
                        None
                    }
                    (UnOp::Deref(t), _) => {
                        self.errs.push(
                            t.span,
                            "`*` (dereference) is not supported: read fields of `&T` arguments \
                             directly (`p.mass`)",
                        );
                        None
                    }
                    (op, _) => {
                        self.errs.push_spanned(
                            op,
                            format!("this operator is not supported; {SUPPORTED}"),
                        );
                        None
                    }
                }
            }
            Expr::Binary(b) => self.binary(b),
            Expr::MethodCall(m) => self.method(m),
            Expr::Call(c) => self.call(c),
            Expr::Field(f) => {
                let base = self.expr(&f.base)?;
                match base {
                    Val::Diff(Operand::Place(mut p), s) => {
                        let sh = s.field(&f.member);
                        p.proj.push(Proj::Field(f.member.clone()));
                        Some(Val::Diff(Operand::Place(p), sh))
                    }
                    Val::Diff(Operand::Const(ts), _) => {
                        let m = &f.member;
                        Some(Val::Diff(Operand::Const(quote!(#ts.#m)), Shape::Opaque))
                    }
                    Val::Inact(..) => {
                        self.errs
                            .push_spanned(f, "field access on an integer or bool value");
                        None
                    }
                }
            }
            Expr::Index(ix) => {
                let base = self.expr(&ix.expr)?;
                let idx = self.expr(&ix.index)?;
                let idx = match idx {
                    Val::Inact(ts, Shape::Int) => ts,
                    // A constant defined outside the body (`x[N]`): rustc checks its type.
                    Val::Diff(Operand::Const(ts), _) if is_path(&ix.index) => ts,
                    Val::Inact(..) | Val::Diff(..) => {
                        self.errs.push_spanned(
                            &ix.index,
                            "array indices must be integers: a literal, an integer argument or \
                             local, or an integer `const`",
                        );
                        return None;
                    }
                };
                match base {
                    Val::Diff(Operand::Place(mut p), s) => {
                        p.proj.push(Proj::Index(idx));
                        Some(Val::Diff(Operand::Place(p), s.index()))
                    }
                    Val::Diff(Operand::Const(ts), _) => {
                        Some(Val::Diff(Operand::Const(quote!(#ts[#idx])), Shape::Opaque))
                    }
                    Val::Inact(..) => {
                        let (what, span) = construct(e);
                        self.errs.push(
                            span,
                            format!(
                                "{what} not supported: only arrays of f64 values can be indexed"
                            ),
                        );
                        None
                    }
                }
            }
            Expr::Array(a) => {
                let mut ops = Vec::new();
                let mut elem = Shape::Scalar;
                for (i, x) in a.elems.iter().enumerate() {
                    let v = self.expr(x)?;
                    if i == 0 {
                        if let Val::Diff(_, s) = &v {
                            elem = s.clone();
                        }
                    }
                    if let Val::Inact(..) = v {
                        self.errs.push_spanned(
                            x,
                            "arrays of integers or bools are not differentiable values",
                        );
                        return None;
                    }
                    ops.push(self.operand(v));
                }
                let shape = Shape::Array(Box::new(elem));
                let p = self.temp(Op::Array(ops), shape.clone(), span);
                Some(Val::Diff(Operand::Place(p), shape))
            }
            Expr::Tuple(t) => {
                if t.elems.is_empty() {
                    self.errs.push(span, "`()` is not a differentiable value");
                    return None;
                }
                let mut ops = Vec::new();
                let mut shapes = Vec::new();
                for x in &t.elems {
                    match self.expr(x)? {
                        Val::Diff(o, s) => {
                            ops.push(o);
                            shapes.push(s);
                        }
                        Val::Inact(..) => {
                            self.errs.push_spanned(x, "tuples with integer or bool elements are not differentiable values");
                            return None;
                        }
                    }
                }
                let shape = Shape::Tuple(shapes);
                let p = self.temp(Op::Tuple(ops), shape.clone(), span);
                Some(Val::Diff(Operand::Place(p), shape))
            }
            Expr::Struct(s) => {
                if let Some(rest) = &s.rest {
                    self.errs.push_spanned(
                        rest,
                        "`..base` in struct literals is not supported: list every field",
                    );
                    return None;
                }
                if s.qself.is_some() {
                    self.errs
                        .push_spanned(&s.path, "qualified struct paths are not supported");
                    return None;
                }
                let mut fields = Vec::new();
                for f in &s.fields {
                    let v = self.expr(&f.expr)?;
                    if let Val::Inact(..) = v {
                        self.errs.push_spanned(&f.expr, "struct fields must be differentiable values (`#[derive(Tangent)]` structs hold f64 data)");
                        return None;
                    }
                    let o = self.operand(v);
                    fields.push((f.member.clone(), o));
                }
                let p = self.temp(
                    Op::Struct {
                        path: s.path.clone(),
                        fields,
                    },
                    Shape::Opaque,
                    span,
                );
                Some(Val::Diff(Operand::Place(p), Shape::Opaque))
            }
            Expr::Cast(c) => {
                let v = self.expr(&c.expr)?;
                let ty = &c.ty;
                let to_f64 = matches!(&**ty, syn::Type::Path(tp) if tp.path.is_ident("f64"));
                match v {
                    Val::Inact(ts, _) if to_f64 => Some(Val::Diff(
                        Operand::Const(quote!((#ts as f64))),
                        Shape::Scalar,
                    )),
                    Val::Inact(ts, _) => Some(Val::Inact(quote!((#ts as #ty)), Shape::Int)),
                    Val::Diff(Operand::Const(ts), _) => Some(Val::Diff(
                        Operand::Const(quote!((#ts as #ty))),
                        Shape::Opaque,
                    )),
                    Val::Diff(o, s) if to_f64 => Some(Val::Diff(o, s)),
                    Val::Diff(..) => {
                        self.errs.push(
                            c.as_token.span,
                            "casting a differentiable value to an integer is not supported: it \
                             has no derivative",
                        );
                        None
                    }
                }
            }
            _ => {
                let (what, span) = construct(e);
                self.errs.push(
                    span,
                    format!("{what} not supported by `#[differentiable]` yet; {SUPPORTED}"),
                );
                None
            }
        }
    }

    fn binary(&mut self, b: &syn::ExprBinary) -> Option<Val> {
        let span = b.span();
        let rule: &'static Rule = match &b.op {
            BinOp::Add(_) => &rules::ADD,
            BinOp::Sub(_) => &rules::SUB,
            BinOp::Mul(_) => &rules::MUL,
            BinOp::Div(_) => &rules::DIV,
            op if is_compound_assign(op) => {
                self.errs.push_spanned(
                    b.op,
                    format!(
                        "compound assignment (mutation) is not supported by `#[differentiable]` \
                         yet; {SUPPORTED}"
                    ),
                );
                return None;
            }
            BinOp::Eq(_)
            | BinOp::Ne(_)
            | BinOp::Lt(_)
            | BinOp::Le(_)
            | BinOp::Gt(_)
            | BinOp::Ge(_)
            | BinOp::And(_)
            | BinOp::Or(_) => {
                self.errs.push_spanned(
                    b.op,
                    format!(
                        "comparisons and `&&`/`||` are not supported by `#[differentiable]` yet \
                         (they need `if`); {SUPPORTED}"
                    ),
                );
                return None;
            }
            op => {
                let l = self.expr(&b.left)?;
                let r = self.expr(&b.right)?;
                return match (l, r) {
                    (Val::Inact(a, s), Val::Inact(c, _)) => Some(Val::Inact(quote!(#a #op #c), s)),
                    _ => {
                        self.errs.push_spanned(
                            op,
                            "this operator is not supported on f64 values; supported operators: \
                             `+ - * /` and unary `-`",
                        );
                        None
                    }
                };
            }
        };
        let l = self.expr(&b.left);
        let r = self.expr(&b.right);
        let (l, r) = (l?, r?);
        let op = &b.op;
        match (l, r) {
            (Val::Inact(a, s), Val::Inact(c, _)) => Some(Val::Inact(quote!(#a #op #c), s)),
            (l, r) => {
                let (l, r) = (self.operand(l), self.operand(r));
                Some(self.prim(rule, vec![l, r], vec![], span))
            }
        }
    }

    fn intrinsic_args(
        &mut self,
        rule: &'static Rule,
        vals: Vec<(Val, Span)>,
        span: Span,
        shown: &str,
    ) -> Option<Val> {
        let want = rule.arity + rule.int_args;
        if vals.len() != want {
            self.errs.push(
                span,
                format!(
                    "`{shown}` takes {} argument(s) here, found {}",
                    want,
                    vals.len()
                ),
            );
            return None;
        }
        let mut args = Vec::new();
        let mut ints = Vec::new();
        for (i, (v, sp)) in vals.into_iter().enumerate() {
            if i < rule.arity {
                let o = self.operand(v);
                args.push(o);
            } else {
                let msg = format!("the argument of `{}` must be an integer (`i32`)", rule.name);
                ints.push(self.inactive_only(v, &msg, sp)?);
            }
        }
        Some(self.prim(rule, args, ints, span))
    }

    fn method(&mut self, m: &syn::ExprMethodCall) -> Option<Val> {
        let name = m.method.to_string();
        if let Some(t) = &m.turbofish {
            self.errs
                .push_spanned(t, "turbofish on method calls is not supported");
            return None;
        }
        let recv = self.expr(&m.receiver)?;
        if let Val::Inact(r, s) = &recv {
            // Integer arithmetic (`n.pow(2)`, `i.min(j)`) is kept as written.
            let mut args = Vec::new();
            for a in &m.args {
                match self.expr(a)? {
                    Val::Inact(ts, _) => args.push(ts),
                    Val::Diff(..) => {
                        self.errs
                            .push_spanned(a, "a differentiable value passed to an integer method");
                        return None;
                    }
                }
            }
            let meth = &m.method;
            return Some(Val::Inact(quote!(#r.#meth(#(#args),*)), s.clone()));
        }
        let Some(rule) = rules::intrinsic(&name) else {
            self.errs.push(
                m.method.span(),
                format!(
                    "unknown method `.{name}()`: the supported f64 intrinsics are: {}",
                    rules::intrinsic_names()
                ),
            );
            return None;
        };
        let mut vals = vec![(recv, m.receiver.span())];
        for a in &m.args {
            vals.push((self.expr(a)?, a.span()));
        }
        self.intrinsic_args(rule, vals, m.span(), &format!("x.{name}(..)"))
    }

    fn call(&mut self, c: &syn::ExprCall) -> Option<Val> {
        let Expr::Path(fp) = &*c.func else {
            self.errs.push_spanned(
                &c.func,
                "only calls of functions by name or path are supported (not closures or \
                 function values)",
            );
            return None;
        };
        if fp.qself.is_some() {
            self.errs.push_spanned(
                &c.func,
                "qualified paths (`<T as Trait>::f`) are not supported",
            );
            return None;
        }
        let segs: Vec<&syn::PathSegment> = fp.path.segments.iter().collect();
        if segs.len() == 2 && segs[0].ident == "f64" && segs[1].ident == "from" && c.args.len() == 1
        {
            // `f64::from(n)` of an integer is a constant; of an f64, the value itself.
            return match self.expr(&c.args[0])? {
                Val::Inact(ts, _) => Some(Val::Diff(
                    Operand::Const(quote!(f64::from(#ts))),
                    Shape::Scalar,
                )),
                Val::Diff(Operand::Const(ts), _) => Some(Val::Diff(
                    Operand::Const(quote!(f64::from(#ts))),
                    Shape::Scalar,
                )),
                d => Some(d),
            };
        }
        if segs.len() == 2 && segs[0].ident == "f64" {
            let name = segs[1].ident.to_string();
            let Some(rule) = rules::intrinsic(&name) else {
                self.errs.push(
                    segs[1].ident.span(),
                    format!(
                        "unknown intrinsic `f64::{name}`: the supported f64 intrinsics are: {}",
                        rules::intrinsic_names()
                    ),
                );
                return None;
            };
            let mut vals = Vec::new();
            for a in &c.args {
                vals.push((self.expr(a)?, a.span()));
            }
            return self.intrinsic_args(rule, vals, c.span(), &format!("f64::{name}"));
        }
        for s in &segs {
            if !matches!(s.arguments, syn::PathArguments::None) {
                self.errs
                    .push_spanned(&s.arguments, "generic arguments on calls are not supported");
                return None;
            }
        }
        let last = &segs[segs.len() - 1].ident;
        if last
            .to_string()
            .starts_with(|ch: char| ch.is_ascii_uppercase())
        {
            // `V2(a, b)`: a tuple-struct constructor (by Rust's naming convention).
            let mut fields = Vec::new();
            for (i, a) in c.args.iter().enumerate() {
                let v = self.expr(a)?;
                if let Val::Inact(..) = v {
                    self.errs.push_spanned(a, "struct fields must be differentiable values (`#[derive(Tangent)]` structs hold f64 data)");
                    return None;
                }
                let o = self.operand(v);
                fields.push((
                    syn::Member::Unnamed(syn::Index {
                        index: i as u32,
                        span: a.span(),
                    }),
                    o,
                ));
            }
            let p = self.temp(
                Op::Struct {
                    path: fp.path.clone(),
                    fields,
                },
                Shape::Opaque,
                c.span(),
            );
            return Some(Val::Diff(Operand::Place(p), Shape::Opaque));
        }
        let mut args = Vec::new();
        for a in &c.args {
            match a {
                Expr::Reference(r) => {
                    if let Some(m) = &r.mutability {
                        self.errs.push(m.span, "`&mut` arguments are not supported");
                        return None;
                    }
                    match self.expr(&r.expr)? {
                        Val::Diff(o, _) => args.push(CallArg::Diff {
                            value: o,
                            by_ref: true,
                        }),
                        Val::Inact(ts, _) => args.push(CallArg::Inactive(quote!(&#ts))),
                    }
                }
                a => match self.expr(a)? {
                    Val::Diff(o, _) => args.push(CallArg::Diff {
                        value: o,
                        by_ref: false,
                    }),
                    Val::Inact(ts, _) => args.push(CallArg::Inactive(ts)),
                },
            }
        }
        let p = self.temp(
            Op::Call {
                func: fp.path.clone(),
                args,
            },
            Shape::Opaque,
            c.span(),
        );
        Some(Val::Diff(Operand::Place(p), Shape::Opaque))
    }
}
