//! The intermediate representation: a function body as a list of
//! single-assignment statements over *places*.
//!
//! A place is a variable (argument, user local or temporary) with a path of
//! field / tuple / index projections, e.g. `p.front_tyre.b` or `x[1]`. The
//! macro cannot see the definitions of user structs, so aggregates stay
//! opaque and are reached through projections; scalars are the leaves the
//! derivative rules act on. Every statement keeps the user's span so that
//! checks and generated calls point back at the user's code.
//!
//! Control flow (the next issue) will add structured nodes around `Stmt`
//! lists; the transforms already treat a body as an ordered list.

use crate::rules::Rule;
use crate::sig::Shape;
use proc_macro2::{Span, TokenStream};
use syn::{Ident, Member};

pub type VarId = usize;

/// Where a variable comes from.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Origin {
    /// The n-th argument of the function.
    Arg(usize),
    /// A `let` binding or a temporary of a nested expression.
    Local,
}

#[derive(Clone)]
pub struct Var {
    /// The emitted (unique) primal name.
    pub name: Ident,
    pub shape: Shape,
    pub origin: Origin,
    /// An argument of type `&T`: its primal and tangent are references.
    pub by_ref: bool,
}

#[derive(Clone)]
pub enum Proj {
    Field(Member),
    /// An index; always an inactive (integer) expression, already renamed.
    Index(TokenStream),
}

#[derive(Clone)]
pub struct Place {
    pub root: VarId,
    pub proj: Vec<Proj>,
}

#[derive(Clone)]
pub enum Operand {
    Place(Place),
    /// A value with no derivative: a literal, a `const`, a cast of an
    /// integer. The tokens are safe to use as a method receiver.
    Const(TokenStream),
}

/// One argument of a call to another differentiable function.
#[derive(Clone)]
pub enum CallArg {
    /// A differentiable value; `by_ref` when the user wrote `&place`.
    Diff { value: Operand, by_ref: bool },
    /// An integer or bool argument: no tangent slot.
    Inactive(TokenStream),
}

#[derive(Clone)]
pub enum Op {
    /// A copy of a value (also a projection of an aggregate).
    Use(Operand),
    /// An arithmetic operator or intrinsic from the rules table.
    Prim {
        rule: &'static Rule,
        args: Vec<Operand>,
        /// Integer arguments (the exponent of `powi`).
        int_args: Vec<TokenStream>,
    },
    Array(Vec<Operand>),
    Tuple(Vec<Operand>),
    Struct {
        path: syn::Path,
        fields: Vec<(Member, Operand)>,
    },
    /// A call to another `#[differentiable]` function.
    Call {
        func: syn::Path,
        args: Vec<CallArg>,
    },
    /// An integer or bool computation, kept as written (renamed).
    Inactive(TokenStream),
}

#[derive(Clone)]
pub struct Stmt {
    pub lhs: VarId,
    pub op: Op,
    /// The user's type ascription, if any.
    pub ty: Option<syn::Type>,
    pub span: Span,
}

#[derive(Clone)]
pub struct Body {
    pub vars: Vec<Var>,
    /// Items (`const`, `use`) declared in the body, emitted verbatim.
    pub items: Vec<syn::Item>,
    pub stmts: Vec<Stmt>,
    pub ret: Operand,
}

impl Body {
    /// The body with the chosen `&T` arguments replaced by owned copies
    /// (`let t = *t;`). The pullback owns all of them, so that its closure
    /// borrows nothing and a caller may pass references to its own locals;
    /// the JVP owns `&f64` ones, so that comparisons in rules see an `f64`.
    /// Passing the whole argument on to a call then takes `&t`.
    pub fn with_owned_refs(&self, which: impl Fn(&Var) -> bool) -> (Body, Vec<VarId>) {
        let mut b = self.clone();
        let mut owned = Vec::new();
        let was_ref: Vec<bool> = b.vars.iter().map(|v| v.by_ref && which(v)).collect();
        for (i, v) in b.vars.iter_mut().enumerate() {
            if was_ref[i] {
                v.by_ref = false;
                owned.push(i);
            }
        }
        for s in &mut b.stmts {
            if let Op::Call { args, .. } = &mut s.op {
                for a in args {
                    if let CallArg::Diff {
                        value: Operand::Place(p),
                        by_ref,
                    } = a
                    {
                        if p.proj.is_empty() && was_ref[p.root] {
                            *by_ref = true;
                        }
                    }
                }
            }
        }
        (b, owned)
    }
}

impl Op {
    /// The differentiable operands that can carry a derivative into the
    /// result, with the index used by the transforms.
    pub fn operands(&self) -> Vec<&Operand> {
        match self {
            Op::Use(o) => vec![o],
            Op::Prim { args, .. } => args.iter().collect(),
            Op::Array(v) | Op::Tuple(v) => v.iter().collect(),
            Op::Struct { fields, .. } => fields.iter().map(|(_, o)| o).collect(),
            Op::Call { args, .. } => args
                .iter()
                .filter_map(|a| match a {
                    CallArg::Diff { value, .. } => Some(value),
                    CallArg::Inactive(_) => None,
                })
                .collect(),
            Op::Inactive(_) => vec![],
        }
    }
}

impl Operand {
    pub fn root(&self) -> Option<VarId> {
        match self {
            Operand::Place(p) => Some(p.root),
            Operand::Const(_) => None,
        }
    }
}
