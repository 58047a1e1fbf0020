//! Lowering of assignment: `x = e`, `x += e`, `x[i] = e`, `s.f = e` define
//! a new version of the variable (an update of an aggregate is a copy with
//! one part replaced).

use crate::ir::{Node, Op, Operand, Origin, Place, Proj};
use crate::lower::{Lowerer, Val, strip_version};
use crate::rules;
use crate::sig::Shape;
use proc_macro2::{Span, TokenStream};
use quote::{ToTokens, quote};
use syn::spanned::Spanned;
use syn::{BinOp, Expr};

impl<'a> Lowerer<'a> {
    /// `target = value`: a new version of the target's variable.
    pub(crate) fn assign(&mut self, target: &Expr, value: Val, span: Span) {
        let Some((name, path)) = self.target(target) else {
            return;
        };
        let Some(old) = self.lookup(&name) else {
            if !self.poisoned.contains(&name) {
                self.errs
                    .push_spanned(target, "assignment to a name that is not a local variable");
            }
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
            // `s.steps += 1`, `s.done = true` on a field of a local struct:
            // a passive field (rustc checks its type), no derivative.
            (false, Val::Inact(ts, _)) if matches!(path.last(), Some(Proj::Field(_))) => {
                Op::Update {
                    base: Operand::Place(Place {
                        root: old,
                        proj: vec![],
                    }),
                    path,
                    value: Operand::Const(ts),
                }
            }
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
                self.set_version(&name, t);
                return;
            }
        }
        let v = self.new_var(fresh, shape);
        self.push(v, op, span);
        self.set_version(&name, v);
    }

    pub(crate) fn compound_assign(&mut self, b: &syn::ExprBinary) {
        let rule = match b.op {
            BinOp::AddAssign(_) => &rules::ADD,
            BinOp::SubAssign(_) => &rules::SUB,
            BinOp::MulAssign(_) => &rules::MUL,
            BinOp::DivAssign(_) => &rules::DIV,
            BinOp::RemAssign(_) => &rules::REM,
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
                        "this operator is not supported on f64 values; supported: `+= -= *= /= %=`",
                    ),
                }
                return;
            }
        };
        // Rust evaluates the right side of `x op= e` first (for primitives).
        let r = self.expr(&b.right);
        let cur = self.expr(&b.left);
        let (Some(cur), Some(r)) = (cur, r) else {
            return;
        };
        // `s.steps += 1` of a field whose type the macro cannot see: an
        // integer literal says it is an integer (an `f64` would not take one).
        let int_lit =
            matches!(&r, Val::Inact(ts, _) if syn::parse2::<syn::LitInt>(ts.clone()).is_ok());
        let cur = match cur {
            Val::Diff(Operand::Place(p), Shape::Opaque) if int_lit => {
                Val::Inact(self.place_tokens(&p), Shape::Int)
            }
            c => c,
        };
        let v = match (cur, r) {
            (Val::Inact(lt, s), Val::Inact(rt, _)) => {
                let op: TokenStream = match b.op {
                    BinOp::AddAssign(_) => quote!(+),
                    BinOp::SubAssign(_) => quote!(-),
                    BinOp::MulAssign(_) => quote!(*),
                    BinOp::RemAssign(_) => quote!(%),
                    _ => quote!(/),
                };
                Val::Inact(quote!(#lt #op #rt), s)
            }
            (l, r) => {
                let op = match b.op {
                    BinOp::AddAssign(_) => BinOp::Add(Default::default()),
                    BinOp::SubAssign(_) => BinOp::Sub(Default::default()),
                    BinOp::MulAssign(_) => BinOp::Mul(Default::default()),
                    BinOp::DivAssign(_) => BinOp::Div(Default::default()),
                    _ => BinOp::Rem(Default::default()),
                };
                match self.linalg_binary(&op, &l, &r, b.span()) {
                    Some(Some(v)) => v,
                    Some(None) => return,
                    None => {
                        let (l, r) = (self.operand(l), self.operand(r));
                        self.prim(rule, vec![l, r], vec![], b.span())
                    }
                }
            }
        };
        self.assign(&b.left, v, b.span());
    }

    /// An assignment target: the variable's user name and the projection.
    pub(crate) fn target(&mut self, e: &Expr) -> Option<(String, Vec<Proj>)> {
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
                if let Expr::Tuple(t) = &*ix.index {
                    // `m[(i, j)] = v` of a nalgebra matrix.
                    let ts = self.index_pair(t)?;
                    path.push(Proj::Index(ts));
                    return Some((n, path));
                }
                // (The first index of a `Vec` local as an integer local: vecs.rs.)
                let vec = path.is_empty()
                    && (self.lookup(&n))
                        .is_some_and(|v| matches!(self.vars[v].shape, Shape::Vec(_)));
                let index = |l: &mut Self, ts| if vec { l.vec_index(ts, ix.span()) } else { ts };
                match self.expr(&ix.index)? {
                    Val::Inact(ts, Shape::Int | Shape::Enum) => {
                        let ts = index(self, ts);
                        path.push(Proj::Index(ts));
                    }
                    Val::Diff(Operand::Const(ts), _) => {
                        let ts = index(self, ts);
                        path.push(Proj::Index(ts));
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
}
