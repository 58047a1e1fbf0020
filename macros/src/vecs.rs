//! Lowering of `Vec` locals and results: the constructors (`Vec::new()`,
//! `Vec::with_capacity(n)`, `Vec::from(..)`, `vec![..]`, `.to_vec()`), `push`, and element
//! reads. Each step is a new version of the `Vec` (`Op::Seq`); an element
//! read is copied into a temporary at once, so the derivative code reads
//! elements, never the `Vec` itself, and the reverse sweep keeps no copy of
//! it. (`.collect()` is the loop of pushes it means: iter.rs.)

use crate::ir::{Op, Operand, Place, SeqOp};
use crate::lower::{Lowerer, Val};
use crate::sig::{Shape, shape_of};
use quote::{ToTokens, quote};
use syn::parse::{Parse, ParseStream};
use syn::spanned::Spanned;
use syn::{Expr, Token};

/// What the methods of a `Vec` local may be, for the refusal of others.
const VEC_METHODS: &str = "supported on a `Vec` local: `push(x)`, indexing (`v[i]`, `v[i] = x`), \
     `len()`, `first()` / `last()` / `get(i)` taken at once, `to_vec()`, `clone()`, `for x in &v`, \
     `for x in v.iter_mut()`, iterator chains from `v.iter()`, and passing `&v` to a function that \
     takes a slice; for other changes build a new `Vec` in a loop";

/// The body of `vec![..]`.
enum VecBody {
    List(Vec<Expr>),
    Repeat(Box<Expr>, Box<Expr>),
}

impl Parse for VecBody {
    fn parse(input: ParseStream) -> syn::Result<Self> {
        if input.is_empty() {
            return Ok(VecBody::List(vec![]));
        }
        let first: Expr = input.parse()?;
        if input.peek(Token![;]) {
            input.parse::<Token![;]>()?;
            let n: Expr = input.parse()?;
            return Ok(VecBody::Repeat(Box::new(first), Box::new(n)));
        }
        let mut v = vec![first];
        while !input.is_empty() {
            input.parse::<Token![,]>()?;
            if input.is_empty() {
                break;
            }
            v.push(input.parse()?);
        }
        Ok(VecBody::List(v))
    }
}

impl<'a> Lowerer<'a> {
    /// The element shape of an empty `Vec` being built: the one its `let`
    /// names (`let v: Vec<[f64; 2]> = ..`), else `f64`.
    fn empty_elem(&mut self) -> Shape {
        self.vec_elem.take().unwrap_or(Shape::Scalar)
    }

    fn new_vec(&mut self, op: SeqOp, elem: Shape, span: proc_macro2::Span) -> Val {
        let shape = Shape::Vec(Box::new(elem));
        let p = self.temp(Op::Seq(op), shape.clone(), span);
        Val::Diff(Operand::Place(p), shape)
    }

    /// `Vec::new()`, `Vec::with_capacity(n)`, `Vec::<T>::new()`; `None` for
    /// other calls.
    pub(crate) fn vec_constructor(&mut self, c: &syn::ExprCall) -> Option<Option<Val>> {
        let Expr::Path(fp) = &*c.func else {
            return None;
        };
        // (`Vec::new`, also as `std::vec::Vec::new`.)
        let segs: Vec<&syn::PathSegment> = fp.path.segments.iter().collect();
        let [prefix @ .., ty, f] = &segs[..] else {
            return None;
        };
        let std = |p: &[&syn::PathSegment]| match p {
            [] => true,
            [s, v] => s.ident == "std" && v.ident == "vec",
            _ => false,
        };
        if ty.ident != "Vec" || !std(prefix) {
            return None;
        }
        let name = f.ident.to_string();
        // `Vec::from(arr)`: a copy, as `arr.to_vec()`.
        if name == "from" && c.args.len() == 1 {
            self.vec_elem = None;
            return Some(match self.expr(&c.args[0]) {
                Some(Val::Diff(o, s @ (Shape::Array(_) | Shape::Slice(_) | Shape::Vec(_)))) => {
                    Some(self.copy_into_vec(o, &s, c.span()))
                }
                Some(_) => {
                    self.errs.push_spanned(
                        &c.args[0],
                        "`Vec::from` takes an array, a slice or a `Vec` of differentiable values \
                         here",
                    );
                    None
                }
                None => None,
            });
        }
        if !(name == "new" && c.args.is_empty() || name == "with_capacity" && c.args.len() == 1) {
            self.errs.push_spanned(
                &f.ident,
                "of `Vec`'s constructors, `Vec::new()`, `Vec::with_capacity(n)`, `Vec::from(arr)`, \
                 `vec![x; n]`, `vec![a, b, ..]` and `xs.to_vec()` are supported",
            );
            return Some(None);
        }
        let elem = match &ty.arguments {
            syn::PathArguments::AngleBracketed(a) if a.args.len() == 1 => match &a.args[0] {
                syn::GenericArgument::Type(t) => {
                    self.vec_elem = None;
                    shape_of(t, self.errs)
                }
                _ => self.empty_elem(),
            },
            _ => self.empty_elem(),
        };
        // (`f64` elements are said: the companions may read the `Vec` before
        // the push plain Rust infers them from.)
        let typed = if elem == Shape::Scalar {
            quote!(::<f64>)
        } else {
            quote!()
        };
        let ts = if name == "new" {
            quote!(::std::vec::Vec #typed ::new())
        } else {
            let Some(n) = self.inactive_arg(&c.args[0]) else {
                return Some(None);
            };
            quote!(::std::vec::Vec #typed ::with_capacity(#n))
        };
        Some(Some(self.new_vec(SeqOp::New(ts), elem, c.span())))
    }

    /// An integer argument (a length), renamed.
    fn inactive_arg(&mut self, e: &Expr) -> Option<proc_macro2::TokenStream> {
        match self.decide(e)? {
            Val::Inact(ts, _) => Some(ts),
            Val::Diff(Operand::Const(ts), _) => Some(ts),
            Val::Diff(Operand::Place(p), Shape::Opaque) => Some(self.place_tokens(&p)),
            Val::Diff(..) => {
                self.errs.push_spanned(e, "a length must be an integer");
                None
            }
        }
    }

    /// `vec![]`, `vec![x; n]`, `vec![a, b, ..]`.
    pub(crate) fn vec_macro(&mut self, m: &syn::ExprMacro) -> Option<Val> {
        let span = m.span();
        let body = match m.mac.parse_body::<VecBody>() {
            Ok(b) => b,
            Err(e) => {
                self.errs.push(e.span(), format!("`vec![..]`: {e}"));
                return None;
            }
        };
        match body {
            VecBody::List(v) if v.is_empty() => {
                let elem = self.empty_elem();
                let new = if elem == Shape::Scalar {
                    quote!(::std::vec::Vec::<f64>::new())
                } else {
                    quote!(::std::vec::Vec::new())
                };
                Some(self.new_vec(SeqOp::New(new), elem, span))
            }
            VecBody::List(v) => {
                self.vec_elem = None;
                let mut ops = Vec::new();
                let mut elem = Shape::Scalar;
                for (i, x) in v.iter().enumerate() {
                    match self.expr(x)? {
                        Val::Diff(o, s) => {
                            if i == 0 {
                                elem = s;
                            }
                            ops.push(o);
                        }
                        Val::Inact(..) => {
                            self.errs.push_spanned(x, PASSIVE);
                            return None;
                        }
                    }
                }
                Some(self.new_vec(SeqOp::Of(ops), elem, span))
            }
            VecBody::Repeat(x, n) => {
                self.vec_elem = None;
                let len = self.inactive_arg(&n)?;
                match self.expr(&x)? {
                    Val::Diff(value, elem) => {
                        Some(self.new_vec(SeqOp::Fill { value, len }, elem, span))
                    }
                    Val::Inact(..) => {
                        self.errs.push_spanned(&x, PASSIVE);
                        None
                    }
                }
            }
        }
    }

    /// `xs.to_vec()` of a slice, an array or a `Vec`; `v.clone()` of a `Vec`.
    pub(crate) fn copied_vec(&mut self, m: &syn::ExprMethodCall, recv: &Val) -> Option<Val> {
        let name = m.method.to_string();
        let Val::Diff(o, s) = recv else {
            return None;
        };
        let copy = matches!(
            (name.as_str(), s),
            ("to_vec", Shape::Slice(_) | Shape::Array(_) | Shape::Vec(_))
                | ("clone", Shape::Vec(_))
        );
        if !copy || !m.args.is_empty() {
            return None;
        }
        Some(self.copy_into_vec(o.clone(), s, m.span()))
    }

    /// A copy of a slice, an array or a `Vec` into a new `Vec`.
    fn copy_into_vec(&mut self, o: Operand, s: &Shape, span: proc_macro2::Span) -> Val {
        let len = match s {
            Shape::Slice(_) => {
                let x = match &o {
                    Operand::Place(p) => self.place_tokens(p),
                    Operand::Const(ts) => ts.clone(),
                };
                let t = self.temp(Op::Inactive(quote!(#x.len())), Shape::Int, span);
                Some(self.vars[t.root].name.to_token_stream())
            }
            _ => None,
        };
        let elem = s.index();
        self.new_vec(SeqOp::ToVec { x: o, len }, elem, span)
    }

    /// A method of a `Vec` local other than those supported: refused.
    pub(crate) fn vec_method_refused(&mut self, m: &syn::ExprMethodCall, recv: &Val) -> bool {
        if !matches!(recv, Val::Diff(_, Shape::Vec(_))) {
            return false;
        }
        let name = m.method.to_string();
        if matches!(
            name.as_str(),
            "len" | "to_vec" | "clone" | "iter" | "into_iter"
        ) {
            return false;
        }
        self.errs.push(
            m.method.span(),
            format!("`.{name}(..)` on a `Vec` is not supported; {VEC_METHODS}"),
        );
        true
    }

    /// A method call statement on a `Vec` local (other than `push`):
    /// refused, saying what is supported.
    pub(crate) fn vec_method_stmt(&mut self, m: &syn::ExprMethodCall) -> bool {
        let Expr::Path(p) = crate::loops::strip(&m.receiver) else {
            return false;
        };
        let is_vec = (p.path.get_ident())
            .and_then(|i| self.lookup(&i.to_string()))
            .is_some_and(|v| matches!(self.vars[v].shape, Shape::Vec(_)));
        if is_vec {
            let name = m.method.to_string();
            self.errs.push(
                m.method.span(),
                format!("`.{name}(..)` on a `Vec` is not supported; {VEC_METHODS}"),
            );
        }
        is_vec
    }

    /// `v.push(x)` as a statement: a new version of `v`.
    pub(crate) fn vec_push(&mut self, m: &syn::ExprMethodCall) {
        let span = m.span();
        let name = match crate::loops::strip(&m.receiver) {
            Expr::Path(p) if p.path.get_ident().is_some() => {
                p.path.get_ident().expect("checked").to_string()
            }
            other => {
                self.errs.push_spanned(
                    other,
                    "`push` is supported on a `Vec` local by name (`v.push(x)`)",
                );
                return;
            }
        };
        let Some(old) = self.lookup(&name) else {
            if !self.poisoned.contains(&name) {
                self.errs
                    .push_spanned(&m.receiver, "`push` on a name that is not a local `Vec`");
            }
            return;
        };
        let Shape::Vec(elem) = self.vars[old].shape.clone() else {
            self.errs.push_spanned(
                &m.receiver,
                "`push` is supported on a `Vec` local (`let mut v = Vec::new();`)",
            );
            return;
        };
        if m.args.len() != 1 {
            return;
        }
        let value = match self.expr(&m.args[0]) {
            Some(Val::Diff(o, s)) => {
                let scalar = |s: &Shape| *s == Shape::Scalar;
                let array = |s: &Shape| matches!(s, Shape::Array(_) | Shape::Tuple(_));
                // (A struct literal pushed where no element type was said.)
                let literal = match (&o, self.nodes.last()) {
                    (Operand::Place(p), Some(crate::ir::Node::Def(d))) if d.lhs == p.root => {
                        match &d.op {
                            Op::Struct { path, .. } => Some(path.clone()),
                            _ => None,
                        }
                    }
                    _ => None,
                };
                if let (Some(path), true) = (&literal, scalar(&elem)) {
                    let ty = path.to_token_stream().to_string().replace(' ', "");
                    self.errs.push_spanned(
                        &m.args[0],
                        format!(
                            "this value is not of the `Vec`'s element type: write the element \
                             type where the `Vec` is made (`let mut v: Vec<{ty}> = Vec::new();`)"
                        ),
                    );
                    return;
                }
                if scalar(&elem) && array(&s) || array(&elem) && scalar(&s) {
                    self.errs.push_spanned(
                        &m.args[0],
                        "this value is not of the `Vec`'s element type: write the element type \
                         where the `Vec` is made (`let mut v: Vec<[f64; 2]> = Vec::new();`)",
                    );
                    return;
                }
                o
            }
            Some(Val::Inact(..)) => {
                self.errs.push_spanned(&m.args[0], PASSIVE);
                return;
            }
            None => return,
        };
        let vname = self.vars[old].name.clone();
        // (A function, not `.len()`: the element type of `Vec::new()` may be
        // inferred only from the push that follows.)
        let at = self.temp(
            Op::Inactive(quote!(::adrift::__private::vec_len(&#vname))),
            Shape::Int,
            span,
        );
        let at = self.vars[at.root].name.to_token_stream();
        let base = Operand::Place(Place {
            root: old,
            proj: vec![],
        });
        let user = self.vars[old].name.clone();
        let fresh = self
            .names
            .fresh(&crate::lower::strip_version(&user), user.span());
        let v = self.new_var(fresh, Shape::Vec(elem));
        self.push(v, Op::Seq(SeqOp::Push { base, value, at }), span);
        self.set_version(&name, v);
    }

    /// The index of an element of a `Vec`, as an integer local unless it
    /// is a name or a literal: the reverse sweep reads the index, and an
    /// expression of the `Vec` itself (`v[v.len() - 1]`) would have it read
    /// the `Vec` after it moved on to its next version.
    pub(crate) fn vec_index(
        &mut self,
        idx: proc_macro2::TokenStream,
        span: proc_macro2::Span,
    ) -> proc_macro2::TokenStream {
        let simple = syn::parse2::<syn::Ident>(idx.clone()).is_ok()
            || syn::parse2::<syn::LitInt>(idx.clone()).is_ok();
        if simple {
            return idx;
        }
        let t = self.temp(Op::Inactive(idx), Shape::Int, span);
        self.vars[t.root].name.to_token_stream()
    }

    /// `v[i]` of a `Vec` local: copied out at once (module docs).
    pub(crate) fn vec_element(&mut self, p: Place, elem: Shape, span: proc_macro2::Span) -> Val {
        let t = self.temp(Op::Use(Operand::Place(p)), elem.clone(), span);
        Val::Diff(Operand::Place(t), elem)
    }
}

/// The span of the first statement that builds a `Vec`, if any.
pub(crate) fn first_vec(body: &crate::ir::Body) -> Option<proc_macro2::Span> {
    let mut at = None;
    body.root.for_each_stmt(&mut |s| {
        if at.is_none() && matches!(body.vars[s.lhs].shape, Shape::Vec(_)) {
            at = Some(s.span);
        }
    });
    at
}

const PASSIVE: &str = "a `Vec` of integers or `bool`s is not a differentiable value: compute \
     it in a plain helper function and pass it in as a slice";
