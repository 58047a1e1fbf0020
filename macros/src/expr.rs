//! Lowering of expressions: nested expressions become temporaries in
//! evaluation order, so the generated primal performs exactly the user's
//! floating-point operations in the user's order (bit-equal results).
//! Comparisons and boolean logic become inactive *decisions* over the primal
//! values.

use crate::fence::{SUPPORTED, construct, is_compound_assign};
use crate::ir::{CallArg, Op, Operand, Place, Proj, Region};
use crate::lower::{Lowerer, Val};
use crate::rules::{self, Rule};
use crate::sig::Shape;
use proc_macro2::{Span, TokenStream};
use quote::{ToTokens, quote};
use syn::spanned::Spanned;
use syn::{BinOp, Expr, Lit, UnOp};

impl Lowerer<'_> {
    pub(crate) fn prim(
        &mut self,
        rule: &'static Rule,
        args: Vec<Operand>,
        int_args: Vec<TokenStream>,
        span: Span,
    ) -> Val {
        let shape = if rule.outputs > 1 {
            Shape::Tuple(vec![Shape::Scalar; rule.outputs])
        } else if rules::LINEAR.iter().any(|r| std::ptr::eq(*r, rule))
            && args.iter().any(|a| self.operand_shape(a) != Shape::Scalar)
        {
            // `t.b * alpha`, `self.top - self.bottom`: of unseen type, as
            // its operand is (a vector field makes a vector); intrinsics
            // give scalars.
            Shape::Opaque
        } else {
            Shape::Scalar
        };
        self.prim_as(rule, args, int_args, shape, span)
    }

    /// The shape of an operand, where known (a float literal is a scalar;
    /// other constants may be anything).
    pub(crate) fn operand_shape(&self, o: &Operand) -> Shape {
        match o {
            Operand::Place(p) => {
                let mut s = self.vars[p.root].shape.clone();
                for pr in &p.proj {
                    s = match pr {
                        Proj::Field(m) => s.field(m),
                        Proj::Index(_) => s.index(),
                    };
                }
                s
            }
            Operand::Const(ts) if syn::parse2::<syn::LitFloat>(ts.clone()).is_ok() => Shape::Scalar,
            Operand::Const(_) => Shape::Opaque,
        }
    }

    /// A primitive of the rules table whose result is not a scalar: `a + b`
    /// and `-a` of nalgebra vectors (linalg.rs).
    pub(crate) fn prim_shaped(
        &mut self,
        rule: &'static Rule,
        args: Vec<Operand>,
        shape: Shape,
        span: Span,
    ) -> Val {
        self.prim_as(rule, args, vec![], shape, span)
    }

    fn prim_as(
        &mut self,
        rule: &'static Rule,
        args: Vec<Operand>,
        int_args: Vec<TokenStream>,
        shape: Shape,
        span: Span,
    ) -> Val {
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

    pub(crate) fn operand(&mut self, v: Val) -> Operand {
        match v {
            Val::Diff(o, _) => o,
            Val::Inact(ts, _) => Operand::Const(ts),
        }
    }

    pub(crate) fn inactive_only(&mut self, v: Val, what: &str, span: Span) -> Option<TokenStream> {
        match v {
            Val::Inact(ts, _) => Some(ts),
            Val::Diff(Operand::Const(ts), _) => Some(ts),
            Val::Diff(..) => {
                self.errs.push(span, what);
                None
            }
        }
    }

    pub(crate) fn expr(&mut self, e: &Expr) -> Option<Val> {
        // A block, a branch, a loop or a closure inside a decision computes
        // values of its own: calls there are differentiated again.
        if self.decision > 0
            && matches!(
                e,
                Expr::Block(_)
                    | Expr::If(_)
                    | Expr::Match(_)
                    | Expr::Loop(_)
                    | Expr::ForLoop(_)
                    | Expr::While(_)
                    | Expr::Closure(_)
            )
        {
            let saved = std::mem::replace(&mut self.decision, 0);
            let v = self.expr_at(e);
            self.decision = saved;
            return v;
        }
        self.expr_at(e)
    }

    /// The index `(i, j)` of a nalgebra matrix element: integer decisions.
    pub(crate) fn index_pair(&mut self, t: &syn::ExprTuple) -> Option<TokenStream> {
        let mut parts = Vec::new();
        for e in &t.elems {
            let v = self.decide(e)?;
            parts.push(self.decision_tokens(v));
        }
        Some(quote!((#(#parts),*)))
    }

    /// `e` lowered as a decision (a condition, a `match` scrutinee, an
    /// index, a loop bound): a call there is a call of the plain function
    /// on the primal values (`if is_sliding(&tyre, slip)`, `match
    /// select_gear(v)`), whatever it returns, with no derivative.
    pub(crate) fn decide(&mut self, e: &Expr) -> Option<Val> {
        self.decision += 1;
        let v = self.expr(e);
        self.decision -= 1;
        v
    }

    /// A call of a plain function (or method, on `recv`) on the primal
    /// values: a decision.
    fn plain_call(
        &mut self,
        func: TokenStream,
        recv: Option<Val>,
        args: &syn::punctuated::Punctuated<Expr, syn::Token![,]>,
    ) -> Option<Val> {
        let mut ts = Vec::new();
        for a in args {
            ts.push(match a {
                Expr::Reference(r) => {
                    let v = self.expr(&r.expr)?;
                    let t = self.decision_tokens(v);
                    quote!(&#t)
                }
                a => {
                    // An argument taken by reference (`p: &P`) is a value in
                    // the companions: passed on as the reference it was.
                    let v = self.expr(a)?;
                    let by_ref = matches!(&v, Val::Diff(Operand::Place(p), _)
                        if p.proj.is_empty()
                            && (self.vars[p.root].by_ref || self.views.contains(&p.root)));
                    let t = self.decision_tokens(v);
                    if by_ref { quote!(&#t) } else { t }
                }
            });
        }
        let call = match recv {
            Some(r) => {
                let r = self.decision_tokens(r);
                quote!(#r.#func(#(#ts),*))
            }
            None => quote!(#func(#(#ts),*)),
        };
        Some(Val::Inact(call, Shape::Int))
    }

    fn expr_at(&mut self, e: &Expr) -> Option<Val> {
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
                    if let Some(v) = self.lookup(&s) {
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
                    if self.closure_named(&s).is_some() {
                        self.errs.push(
                            id.span(),
                            "a closure can only be called where it is defined (`f(x)`): it is \
                             inlined at each call, so it cannot be stored, returned or passed",
                        );
                        return None;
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
                    (UnOp::Neg(_), Val::Diff(o, Shape::Linalg)) => {
                        Some(self.prim_shaped(&rules::NEG, vec![o], Shape::Linalg, span))
                    }
                    (UnOp::Neg(_), Val::Diff(o, _)) => {
                        Some(self.prim(&rules::NEG, vec![o], vec![], span))
                    }
                    (UnOp::Not(_), Val::Inact(ts, s)) => Some(Val::Inact(quote!(!#ts), s)),
                    // `!w.on` of a passive field (a value of a type the macro
                    // cannot see, or a tuple's bool): a decision; rustc
                    // checks that it is a `bool`.
                    (UnOp::Not(_), Val::Diff(Operand::Place(p), Shape::Opaque | Shape::Bool)) => {
                        let ts = self.place_tokens(&p);
                        Some(Val::Inact(quote!(!#ts), Shape::Bool))
                    }
                    (UnOp::Not(t), Val::Diff(..)) => {
                        self.errs.push(t.span, "`!` is not defined on f64 values");
                        None
                    }
                    // `*x` of an `&f64` argument or an `.iter()` element: the
                    // companions hold these as values.
                    (UnOp::Deref(_), d @ Val::Diff(..)) => Some(d),
                    (UnOp::Deref(_), Val::Inact(ts, s)) => Some(Val::Inact(quote!(*#ts), s)),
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
                    // A field of a passive value of unknown type (a name bound
                    // by a pattern on an enum's payload): passive too.
                    Val::Inact(ts, Shape::Enum) => {
                        let m = &f.member;
                        Some(Val::Inact(quote!(#ts.#m), Shape::Enum))
                    }
                    Val::Inact(..) => {
                        self.errs
                            .push_spanned(f, "field access on an integer or bool value");
                        None
                    }
                }
            }
            Expr::Index(ix) => {
                if matches!(&*ix.index, Expr::Range(_)) {
                    self.errs.push_spanned(
                        &ix.index,
                        "sub-slices (`&xs[1..]`) are not supported: loop over the indices \
                         (`for i in 1..xs.len()`) and read `xs[i]`, or pass the whole slice and \
                         the start index to the function that needs the part",
                    );
                    return None;
                }
                let base = self.expr(&ix.expr)?;
                let idx = if let Expr::Tuple(t) = &*ix.index
                    && matches!(&base, Val::Diff(_, Shape::Linalg | Shape::Opaque))
                {
                    Val::Inact(self.index_pair(t)?, Shape::Int)
                } else {
                    self.decide(&ix.index)?
                };
                let idx = match idx {
                    // (A pattern's binding has a type the macro cannot see: rustc checks it.)
                    Val::Inact(ts, Shape::Int | Shape::Enum) => ts,
                    // An integer field (`TABLE[w.n]`, `let k = w.n; TABLE[k]`):
                    // a value of a type the macro cannot see; rustc checks it.
                    Val::Diff(Operand::Place(p), Shape::Opaque) => self.place_tokens(&p),
                    // A constant defined outside the body (`x[N]`): rustc checks its type.
                    Val::Diff(Operand::Const(ts), _) => ts,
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
                    // An element of a `Vec` local: copied out (vecs.rs).
                    Val::Diff(Operand::Place(mut p), s @ Shape::Vec(_)) if p.proj.is_empty() => {
                        let idx = self.vec_index(idx, span);
                        p.proj.push(Proj::Index(idx));
                        Some(self.vec_element(p, s.index(), span))
                    }
                    Val::Diff(Operand::Place(mut p), s) => {
                        p.proj.push(Proj::Index(idx));
                        Some(Val::Diff(Operand::Place(p), s.index()))
                    }
                    Val::Diff(Operand::Const(ts), _) => {
                        Some(Val::Diff(Operand::Const(quote!(#ts[#idx])), Shape::Opaque))
                    }
                    // An element of a passive array or slice (`gears[i]`): passive.
                    Val::Inact(ts, Shape::Array(e) | Shape::Slice(e)) => {
                        Some(Val::Inact(quote!(#ts[#idx]), *e))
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
                    if i == 0
                        && let Val::Diff(_, s) = &v
                    {
                        elem = s.clone();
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
            // `[0.0; N]`: a constant array (zeros to fill in a loop, say).
            // Only a float literal element, so the repeat is a constant with
            // no tangent; an active array has to be written out element by
            // element (the error says so).
            Expr::Repeat(r) => {
                // A float literal repeated, also nested (`[[0.0; 3]; 3]`, a
                // matrix to fill in): a constant of that shape.
                fn shape_of(e: &Expr) -> Option<Shape> {
                    let float =
                        |e: &Expr| matches!(e, Expr::Lit(l) if matches!(l.lit, Lit::Float(_)));
                    match e {
                        Expr::Unary(u) if matches!(u.op, syn::UnOp::Neg(_)) && float(&u.expr) => {
                            Some(Shape::Scalar)
                        }
                        Expr::Repeat(r) => Some(Shape::Array(Box::new(shape_of(&r.expr)?))),
                        Expr::Paren(p) => shape_of(&p.expr),
                        e if float(e) => Some(Shape::Scalar),
                        _ => None,
                    }
                }
                let Some(shape) = shape_of(e) else {
                    self.errs.push_spanned(
                        &r.expr,
                        "an array repeat `[x; N]` is supported with a float literal element \
                         (`[0.0; N]`, also nested: `[[0.0; 3]; 3]`); for an active value, \
                         write the elements out (`[x, x, x]`) or fill a `[0.0; N]` in a loop",
                    );
                    return None;
                };
                Some(Val::Diff(Operand::Const(r.to_token_stream()), shape))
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
                        // A passive element (the flag beside the values a
                        // generated branch returns, when `order = 2`
                        // differentiates a JVP): its tangent is itself.
                        Val::Inact(ts, s) => {
                            ops.push(Operand::Const(ts));
                            shapes.push(s);
                        }
                    }
                }
                let shape = Shape::Tuple(shapes);
                let p = self.temp(Op::Tuple(ops), shape.clone(), span);
                Some(Val::Diff(Operand::Place(p), shape))
            }
            Expr::Struct(s) => {
                if s.qself.is_some() {
                    self.errs
                        .push_spanned(&s.path, "qualified struct paths are not supported");
                    return None;
                }
                let fields = self.struct_fields(s)?;
                // `Tyre { mu: 0.9, ..*t }`: a copy of the base with the
                // listed fields replaced, one update each.
                if let Some(rest) = &s.rest {
                    let base = self.expr(rest)?;
                    let mut cur = self.operand(base);
                    for (m, value) in fields {
                        let p = self.temp(
                            Op::Update {
                                base: cur,
                                path: vec![Proj::Field(m)],
                                value,
                            },
                            Shape::Opaque,
                            span,
                        );
                        cur = Operand::Place(p);
                    }
                    return Some(Val::Diff(cur, Shape::Opaque));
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
                    // `w.n as f64` of a field whose type the macro cannot see:
                    // its derivative is decided by the type (0 for an integer).
                    Val::Diff(o @ Operand::Place(_), Shape::Opaque) if to_f64 => {
                        Some(self.prim(&rules::CAST_F64, vec![o], vec![], span))
                    }
                    Val::Diff(o, s) if to_f64 => Some(Val::Diff(o, s)),
                    // `(x / dx).floor() as usize`: a decision (a table
                    // index), computed from the primal like a comparison,
                    // the same in both sweeps; the derivative flows through
                    // the values it selects and the weights beside it.
                    v @ Val::Diff(..) if is_integer_type(ty) => {
                        let ts = self.decision_tokens(v);
                        Some(Val::Inact(quote!((#ts as #ty)), Shape::Int))
                    }
                    Val::Diff(..) => {
                        self.errs.push(
                            c.as_token.span,
                            "a differentiable value can be cast to `f64` (itself) or to an \
                             integer type (a decision, e.g. a table index); other types such as \
                             `f32` are not supported",
                        );
                        None
                    }
                }
            }
            Expr::If(i) => self.if_expr(i, true),
            Expr::Match(mt) => self.match_expr(mt, true),
            Expr::Block(b) if b.label.is_none() => self.block_expr(&b.block),
            Expr::Loop(lp) => self.loop_expr(lp, true),
            // `dbg!(e)` as a value is `e` (the plain function prints it).
            Expr::Macro(m) if m.mac.path.segments.last().is_some_and(|s| s.ident == "dbg") => {
                match m.mac.parse_body::<Expr>() {
                    Ok(inner) => self.expr(&inner),
                    Err(_) => {
                        self.errs.push_spanned(
                            &m.mac,
                            "`dbg!` as a value takes one expression: `let y = dbg!(x * 2.0);`",
                        );
                        None
                    }
                }
            }
            Expr::Macro(m) if m.mac.path.segments.last().is_some_and(|s| s.ident == "vec") => {
                self.vec_macro(m)
            }
            Expr::Macro(m) => {
                self.errs.push(
                    m.mac.path.span(),
                    "macro calls as values are not supported by `#[differentiable]`: `dbg!(e)` \
                     and `vec![..]` are, and `assert!`, `debug_assert!`, `println!`, `print!`, `eprintln!` and \
                     `eprint!` as statements; compute the value in the body",
                );
                None
            }
            // (`f(x)?` of a differentiable `f` returning `Option` was
            // rewritten before lowering, option.rs.)
            Expr::Try(t) => {
                self.errs.push(
                    t.question_token.span,
                    "`?` is supported on a call of a `#[differentiable]` function returning \
                     `Option`, in a function returning `Option`; of an iterator's \
                     `.position(p)` or `.find(p)`, take a default and test it \
                     (`let i = xs.iter().position(p).unwrap_or(n); if i == n { return None; }`)",
                );
                None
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

    /// The fields of a struct literal, in order: differentiable values, or
    /// passive ones (`steered: true`, a count, an enum variant) as constants.
    fn struct_fields(&mut self, s: &syn::ExprStruct) -> Option<Vec<(syn::Member, Operand)>> {
        let mut fields = Vec::new();
        for f in &s.fields {
            let o = match self.expr(&f.expr)? {
                Val::Inact(ts, _) => Operand::Const(ts),
                v => self.operand(v),
            };
            fields.push((f.member.clone(), o));
        }
        Some(fields)
    }

    fn binary(&mut self, b: &syn::ExprBinary) -> Option<Val> {
        let span = b.span();
        let rule: &'static Rule = match &b.op {
            BinOp::Add(_) => &rules::ADD,
            BinOp::Sub(_) => &rules::SUB,
            BinOp::Mul(_) => &rules::MUL,
            BinOp::Div(_) => &rules::DIV,
            BinOp::Rem(_) => &rules::REM,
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
            BinOp::And(_) | BinOp::Or(_) => return self.short_circuit(b),
            BinOp::Eq(_)
            | BinOp::Ne(_)
            | BinOp::Lt(_)
            | BinOp::Le(_)
            | BinOp::Gt(_)
            | BinOp::Ge(_) => {
                // A decision, not a value: evaluated on the primals, the
                // same in the primal and in both sweeps.
                let l = self.expr(&b.left);
                let r = self.expr(&b.right);
                let (l, r) = (self.decision_tokens(l?), self.decision_tokens(r?));
                let op = &b.op;
                return Some(Val::Inact(quote!(#l #op #r), Shape::Bool));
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
                             `+ - * / %` and unary `-`",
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
        // An integer literal with a value the macro cannot type (`a.n - 1`
        // of an integer field): integer arithmetic, since an `f64` would not
        // take an integer literal.
        let int_lit = |v: &Val| matches!(v, Val::Inact(ts, _) if syn::parse2::<syn::LitInt>(ts.clone()).is_ok());
        let opaque = |v: &Val| matches!(v, Val::Diff(Operand::Place(_), Shape::Opaque));
        if (int_lit(&l) && opaque(&r)) || (opaque(&l) && int_lit(&r)) {
            let (l, r) = (self.decision_tokens(l), self.decision_tokens(r));
            return Some(Val::Inact(quote!(#l #op #r), Shape::Int));
        }
        match (l, r) {
            (Val::Inact(a, s), Val::Inact(c, _)) => Some(Val::Inact(quote!(#a #op #c), s)),
            // Constants only (`N - 1`, `2.0 * PI`): a constant expression.
            (l, r) if !is_place(&l) && !is_place(&r) => {
                let (l, r) = (self.decision_tokens(l), self.decision_tokens(r));
                Some(Val::Diff(
                    Operand::Const(quote!((#l #op #r))),
                    Shape::Opaque,
                ))
            }
            (l, r) => match self.linalg_binary(op, &l, &r, span) {
                Some(v) => v,
                None => {
                    let (l, r) = (self.operand(l), self.operand(r));
                    Some(self.prim(rule, vec![l, r], vec![], span))
                }
            },
        }
    }

    /// `a && b`, `a || b`: `b` is evaluated only when it decides, as in
    /// Rust; if it computes values, that is a branch.
    fn short_circuit(&mut self, b: &syn::ExprBinary) -> Option<Val> {
        let l = self.expr(&b.left)?;
        let l = self.decision_tokens(l);
        let (nodes, r) = self.in_region(|me| me.expr(&b.right));
        let r = self.decision_tokens(r?);
        let op = &b.op;
        if nodes.is_empty() {
            return Some(Val::Inact(quote!(#l #op #r), Shape::Bool));
        }
        let name = self.names.temp();
        let out = self.new_var(name.clone(), Shape::Bool);
        let computed = Region {
            nodes,
            yields: vec![Operand::Const(r)],
        };
        let fixed = |v: bool| Region {
            nodes: vec![],
            yields: vec![Operand::Const(quote!(#v))],
        };
        let arms = match b.op {
            BinOp::And(_) => vec![computed, fixed(false)],
            _ => vec![fixed(true), computed],
        };
        self.nodes.push(crate::ir::Node::Branch(crate::ir::Branch {
            choice: crate::ir::Choice::If(l),
            arms,
            outs: vec![out],
            span: b.span(),
        }));
        Some(Val::Inact(quote!(#name), Shape::Bool))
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
        if let Some(v) = self.linalg_unwrapped(m) {
            return v;
        }
        let is_sequence = |name: &str| match self.lookup(name) {
            Some(v) => matches!(
                self.vars[v].shape,
                Shape::Array(_) | Shape::Slice(_) | Shape::Vec(_)
            ),
            // (A constant table.)
            None => true,
        };
        if let Some(e) = crate::sequence::desugar(m, is_sequence) {
            return self.expr(&e);
        }
        // `.min_by(cmp).unwrap()` whose comparator is not one of the items'
        // own (`a.1.total_cmp(&b.1)` of `(index, distance)` pairs).
        if matches!(name.as_str(), "unwrap" | "expect" | "unwrap_or")
            && let Expr::MethodCall(inner) = crate::iter::option_copied(&m.receiver)
            && (inner.method == "max_by" || inner.method == "min_by")
            && inner.args.len() == 1
            && crate::iter::comparator(&inner.args[0]).is_none()
        {
            self.errs.push_spanned(
                &inner.args[0],
                format!(
                    "the comparator of `.{}(..)` must compare the items themselves: \
                     `|a, b| a.total_cmp(b)` (or `a.partial_cmp(b).unwrap()`, either way round, \
                     or `f64::total_cmp`), over `f64` items; for the index of the nearest point, \
                     loop: `for (i, q) in path.iter().enumerate() {{ let d = ..; if d < best {{ \
                     best = d; k = i; }} }}`",
                    inner.method
                ),
            );
            return None;
        }
        if let Some(e) = crate::iter::desugar(m) {
            if self.linalg_iter_refused(&m.receiver) {
                return None;
            }
            return self.expr(&e);
        }
        // `.position(p)` / `.find(p)` / `.max_by(..)` of an iterator, as an
        // `Option` (matched, or `if let`): supported with a default.
        if is_iterator(&m.receiver)
            && let Some(msg) = option_end(&name)
        {
            self.errs.push(m.method.span(), msg);
            return None;
        }
        if matches!(
            name.as_str(),
            "sum" | "product" | "fold" | "map" | "zip" | "filter"
        ) {
            self.errs.push(
                m.method.span(),
                "this iterator chain is not supported; supported: a source (`xs.iter()`, \
                 `xs.into_iter()`, a range `(a..b)`, or `xs.windows(2)`, `xs.chunks(2)`, \
                 `xs.chunks_exact(2)` with a literal width), then `.zip(ys.iter())` (arrays: \
                 a window or chunk source comes first), \
                 then `.rev()`, `.skip(n)`, `.take(n)`, `.step_by(k)`, then `.map(f)`, \
                 `.filter(p)`, `.enumerate()`, `.copied()`, and an end: `.sum()`, `.product()`, \
                 `.fold(init, f)`, `.count()`, `.any(p)`, `.all(p)`, `.position(p).unwrap_or(d)`, \
                 `.find(p).unwrap_or(d)`, `.max_by(|a, b| a.total_cmp(b)).unwrap()` (also \
                 `min_by`, `partial_cmp`, `.expect(..)`, `.unwrap_or(d)`); `xs.map(f)` of an \
                 array; write other chains as a `for` loop",
            );
            return None;
        }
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
            // (The length of a passive sequence is an integer.)
            let s = if name == "len" { Shape::Int } else { s.clone() };
            return Some(Val::Inact(quote!(#r.#meth(#(#args),*)), s));
        }
        if let Some(v) = self.linalg_method(m, &recv) {
            return v;
        }
        if let Some(v) = self.copied_vec(m, &recv) {
            return Some(v);
        }
        if self.vec_method_refused(m, &recv) {
            return None;
        }
        if name == "len" && m.args.is_empty() {
            // (A `Vec`'s length as an integer local: read later, say by the
            // reverse sweep's `bar / n`, it must not read the `Vec`, which
            // moves on to its next version.)
            if let Val::Diff(_, Shape::Vec(_)) = &recv {
                let r = self.decision_tokens(recv);
                let ts = quote!(::adrift::__private::vec_len(&#r));
                let t = self.temp(Op::Inactive(ts), Shape::Int, m.span());
                let name = self.vars[t.root].name.to_token_stream();
                return Some(Val::Inact(name, Shape::Int));
            }
            let r = self.decision_tokens(recv);
            return Some(Val::Inact(quote!(#r.len()), Shape::Int));
        }
        // A method other than an intrinsic, in a decision: called as it is
        // (`if tyre.is_sliding(slip)`).
        if self.decision > 0
            && rules::intrinsic(&name).is_none()
            && !rules::PREDICATES.contains(&name.as_str())
        {
            let meth = &m.method;
            return self.plain_call(quote!(#meth), Some(recv), &m.args);
        }
        // A test of a number (`x.is_finite()`) is a decision: no derivative,
        // read from the primal.
        if rules::PREDICATES.contains(&name.as_str())
            && m.args.is_empty()
            && matches!(&recv, Val::Diff(_, Shape::Scalar))
        {
            let r = self.decision_tokens(recv);
            let meth = &m.method;
            return Some(Val::Inact(quote!(#r.#meth()), Shape::Bool));
        }
        // A method of a struct (`t.fy(a)`): a `#[differentiable]` method,
        // called through its companions (`t.__fy_jvp_full(..)`). A name of an
        // f64 intrinsic is the intrinsic, unless the receiver is `self` or an
        // argument passed by reference (`t.max(fz)` of `t: &Tyre`): a by-value
        // argument of a named type may be an alias of `f64` (`x: Real`).
        let struct_arg = matches!(&recv, Val::Diff(Operand::Place(p), _)
            if p.proj.is_empty()
                && self.vars[p.root].by_ref
                && matches!(&self.vars[p.root].ty, Some(t) if !is_f64_type(t)));
        // Arrays, slices and tuples have no differentiable methods of their own.
        if rules::intrinsic(&name).is_none()
            && matches!(
                &recv,
                Val::Diff(_, Shape::Array(_) | Shape::Slice(_) | Shape::Tuple(_))
            )
        {
            self.errs.push(
                m.method.span(),
                format!(
                    "`.{name}(..)` on an array, slice or tuple is not supported here; a `.zip(..)` \
                     takes `ys.iter()` or `&ys` (for `ys.iter().rev()`, index from the end: \
                     `ys[n - 1 - k]`); supported: `.len()`, \
                     `.map(|v| ..)`, and iterator chains (from `.iter()`, or `.windows(2)`, \
                     `.chunks(2)`, `.chunks_exact(2)` with a literal width, first in the chain) \
                     ending in `.sum()`, `.product()`, \
                     `.fold(..)`, `.count()`, `.any(..)`, `.all(..)`, `.position(..).unwrap_or(..)`, \
                     `.find(..).unwrap_or(..)` or `.max_by(|a, b| a.total_cmp(b)).unwrap()` (also \
                     `min_by`, `partial_cmp`; for a peak, `.fold(f64::MIN, f64::max)` too) or \
                     `.collect()`; for others (`scan`, `map_or`, ..), a `for` loop"
                ),
            );
            return None;
        }
        if (rules::intrinsic(&name).is_none() || struct_arg)
            && matches!(&recv, Val::Diff(_, s) if !matches!(s, Shape::Scalar))
        {
            let mut args = vec![CallArg::Diff {
                value: self.operand(recv),
                by_ref: false,
            }];
            args.extend(self.call_args(m.args.iter())?);
            let p = self.temp(
                Op::Call {
                    func: syn::Path::from(m.method.clone()),
                    args,
                    method: true,
                },
                Shape::Opaque,
                m.span(),
            );
            return Some(Val::Diff(Operand::Place(p), Shape::Opaque));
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
        // `<R as ::adrift::Tangent>::zero()`: a constant the macro itself
        // writes (the hidden result of an early return), met again when
        // `order = 2` differentiates a generated JVP.
        if fp.qself.is_some()
            && c.args.is_empty()
            && fp.path.segments.last().is_some_and(|s| s.ident == "zero")
            && fp.path.segments.iter().any(|s| s.ident == "Tangent")
        {
            return Some(Val::Diff(
                Operand::Const(c.to_token_stream()),
                Shape::Opaque,
            ));
        }
        if fp.qself.is_some() {
            self.errs.push_spanned(
                &c.func,
                "qualified paths (`<T as Trait>::f`) are not supported",
            );
            return None;
        }
        if let Some(v) = self.vec_constructor(c) {
            return v;
        }
        // In a decision, a function other than an intrinsic is called as it
        // is (closures are inlined as ever).
        let intrinsic = fp.path.segments.len() == 2 && fp.path.segments[0].ident == "f64";
        let closure =
            (fp.path.get_ident()).is_some_and(|id| self.closure_named(&id.to_string()).is_some());
        if self.decision > 0 && !intrinsic && !closure {
            let path = &fp.path;
            return self.plain_call(quote!(#path), None, &c.args);
        }
        if let Some(id) = fp.path.get_ident() {
            if let Some(cl) = self.closure_named(&id.to_string()) {
                return self.call_closure(cl, c);
            }
            if self.poisoned.contains(&id.to_string()) {
                return None; // its definition's error says it all
            }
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
                // `f64::from(g.n)` of a field whose type the macro cannot
                // see: as `g.n as f64`, its derivative decided by the type
                // (0 for an integer or a bool).
                Val::Diff(o @ Operand::Place(_), Shape::Opaque) => {
                    Some(self.prim(&rules::CAST_F64, vec![o], vec![], c.span()))
                }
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
        // `axle::<4>(..)`: const arguments of the called function (on its
        // last segment; render.rs moves them to the companion).
        for (i, s) in segs.iter().enumerate() {
            if !matches!(s.arguments, syn::PathArguments::None) && i + 1 != segs.len() {
                self.errs.push_spanned(
                    &s.arguments,
                    "generic arguments are supported on the called function (`axle::<4>(..)`), \
                     not on the path before it",
                );
                return None;
            }
        }
        if let Some(v) = self.linalg_constructor(c, &fp.path) {
            return v;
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
        const INTS: &[&str] = &[
            "usize", "isize", "u8", "u16", "u32", "u64", "u128", "i8", "i16", "i32", "i64", "i128",
        ];
        if segs.len() == 2 && INTS.iter().any(|t| segs[0].ident == t) {
            // `i32::wrapping_sub(k, 1)`: integer arithmetic, kept as written.
            let mut args = Vec::new();
            for a in &c.args {
                match self.expr(a)? {
                    Val::Inact(ts, _) => args.push(ts),
                    Val::Diff(..) => {
                        self.errs.push_spanned(
                            a,
                            "a differentiable value passed to an integer function",
                        );
                        return None;
                    }
                }
            }
            let f = &fp.path;
            return Some(Val::Inact(quote!(#f(#(#args),*)), Shape::Int));
        }
        if segs.last().is_some_and(|s| s.ident == "zero_array_like")
            && segs.iter().any(|s| s.ident == "adrift")
            && c.args.len() == 1
            && let Expr::Reference(r) = &c.args[0]
        {
            // The zeros `xs.map(..)` fills (iter.rs): a constant of the
            // array's length, its element type inferred.
            let arr = match self.expr(&r.expr)? {
                Val::Diff(Operand::Place(p), _) => self.place_tokens(&p),
                v => self.decision_tokens(v),
            };
            let f = &fp.path;
            return Some(Val::Diff(Operand::Const(quote!(#f(&#arr))), Shape::Opaque));
        }
        if segs.last().is_some_and(|s| s.ident == "zero_like")
            && segs.iter().any(|s| s.ident == "adrift")
        {
            // A zero tangent in generated code: a constant.
            let ts = c.to_token_stream();
            return Some(Val::Diff(Operand::Const(ts), Shape::Opaque));
        }
        let args = self.call_args(c.args.iter())?;
        let p = self.temp(
            Op::Call {
                func: fp.path.clone(),
                args,
                method: false,
            },
            Shape::Opaque,
            c.span(),
        );
        Some(Val::Diff(Operand::Place(p), Shape::Opaque))
    }
    /// The arguments of a call of a differentiable function or method.
    fn call_args<'e>(&mut self, given: impl Iterator<Item = &'e Expr>) -> Option<Vec<CallArg>> {
        let mut args = Vec::new();
        for a in given {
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
                // `g(*t, ..)` of a `&T` argument: a copy of the value (the
                // callee takes `T`, not the reference).
                Expr::Unary(u) if matches!(u.op, UnOp::Deref(_)) => match self.expr(&u.expr)? {
                    Val::Diff(Operand::Place(p), s)
                        if p.proj.is_empty() && self.vars[p.root].by_ref =>
                    {
                        let copy = self.temp(Op::Use(Operand::Place(p)), s, u.span());
                        args.push(CallArg::Diff {
                            value: Operand::Place(copy),
                            by_ref: false,
                        });
                    }
                    Val::Diff(o, _) => args.push(CallArg::Diff {
                        value: o,
                        by_ref: false,
                    }),
                    Val::Inact(ts, _) => args.push(CallArg::Inactive(quote!(*#ts))),
                },
                a => match self.expr(a)? {
                    Val::Diff(o, _) => args.push(CallArg::Diff {
                        value: o,
                        by_ref: false,
                    }),
                    Val::Inact(ts, _) => args.push(CallArg::Inactive(ts)),
                },
            }
        }
        Some(args)
    }

    /// The tokens of a value as a decision operand (`x < 1.0`): the primal
    /// name of a place, or the constant.
    pub(crate) fn decision_tokens(&mut self, v: Val) -> TokenStream {
        match v {
            Val::Inact(ts, _) => ts,
            Val::Diff(Operand::Const(ts), _) => ts,
            Val::Diff(Operand::Place(p), _) => self.place_tokens(&p),
        }
    }

    pub(crate) fn place_tokens(&self, p: &Place) -> TokenStream {
        let root = &self.vars[p.root].name;
        let mut ts = quote!(#root);
        for pr in &p.proj {
            match pr {
                Proj::Field(m) => ts.extend(quote!(.#m)),
                Proj::Index(i) => ts.extend(quote!([#i])),
            }
        }
        ts
    }
}

/// `f64` (also parenthesised).
fn is_f64_type(ty: &syn::Type) -> bool {
    match ty {
        syn::Type::Path(tp) => tp.path.is_ident("f64"),
        syn::Type::Paren(p) => is_f64_type(&p.elem),
        syn::Type::Group(g) => is_f64_type(&g.elem),
        _ => false,
    }
}

/// `usize`, `i32`, …: a cast to one of these is a decision.
pub(crate) fn is_integer_type(ty: &syn::Type) -> bool {
    const INTEGERS: [&str; 12] = [
        "usize", "isize", "u8", "u16", "u32", "u64", "u128", "i8", "i16", "i32", "i64", "i128",
    ];
    matches!(ty, syn::Type::Path(tp) if INTEGERS.iter().any(|i| tp.path.is_ident(i)))
}

fn is_place(v: &Val) -> bool {
    matches!(v, Val::Diff(Operand::Place(_), _))
}

/// The message for `.position(p)`, `.find(p)`, `.max_by(..)` or
/// `.min_by(..)` of an iterator taken as an `Option` (matched, or left
/// without a default); `None` for other methods.
pub(crate) fn option_end(name: &str) -> Option<String> {
    let (with, then) = match name {
        "position" => (
            "`.position(p).unwrap_or(n)`",
            "`let i = xs.iter().position(|&x| x > t).unwrap_or(N); if i < N { .. }`",
        ),
        "find" => (
            "`.find(p).unwrap_or(d)`",
            "with a default `d` the caller can test",
        ),
        "max_by" | "min_by" => (
            "`.unwrap()`, `.expect(..)` or `.unwrap_or(d)` after it",
            "`let peak = xs.iter().copied().max_by(|a, b| a.total_cmp(b)).unwrap();`",
        ),
        _ => return None,
    };
    Some(format!(
        "`.{name}(..)` of an iterator is supported with {with}, not as an `Option` to match on: \
         take the value first ({then})"
    ))
}

/// Whether `e` ends in an iterator adaptor or source (`xs.iter()`,
/// `.map(f)`, ..): what `.position(..)` and its kin are called on.
pub(crate) fn is_iterator(e: &Expr) -> bool {
    matches!(e, Expr::MethodCall(r) if matches!(
        r.method.to_string().as_str(),
        "iter" | "into_iter" | "map" | "filter" | "enumerate" | "copied" | "cloned" | "zip"
            | "rev" | "skip" | "take" | "step_by" | "windows" | "chunks" | "chunks_exact"
    ))
}
