//! The intermediate representation: a function body as nested *regions*
//! of single-assignment statements over *places*.
//!
//! A place is a variable (argument, user local or temporary) with a path of
//! field / tuple / index projections, e.g. `p.front_tyre.b` or `x[1]`. The
//! macro cannot see the definitions of user structs, so aggregates stay
//! opaque and are reached through projections; scalars are the leaves the
//! derivative rules act on.
//!
//! Mutation is lowered to single assignment: every assignment defines a new
//! version of the variable (`x`, `x_1`, ..). Control flow is structured:
//! - a [`Branch`] (`if`/`else`, `match`) has one region per arm; each arm
//!   *yields* the current versions of the variables the branch changes, and
//!   the branch defines their merged versions (`outs`, a φ);
//! - a [`Loop`] carries the variables its body changes: the version before
//!   the loop (`pre`), at the start of an iteration (`param`), and after the
//!   loop (`post`); the body yields the new value of each.
//!
//! Every statement keeps the user's span, so checks and generated calls
//! point back at the user's code.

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
    /// A `let` binding, a new version, or a temporary.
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
    /// An argument's declared type (`T` for `&T`); `None` for locals.
    pub ty: Option<syn::Type>,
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
    /// integer.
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
    /// A call to another `#[differentiable]` function, or (`method`) of a
    /// `#[differentiable]` method named `func` on the receiver `args[0]`.
    Call {
        func: syn::Path,
        args: Vec<CallArg>,
        method: bool,
    },
    /// `base` with the part at `path` replaced by `value` (`x[i] = v`,
    /// `s.f = v`): the new version of a mutated aggregate.
    Update {
        base: Operand,
        path: Vec<Proj>,
        value: Operand,
    },
    /// An integer or bool computation, kept as written (renamed).
    Inactive(TokenStream),
    /// A step in building a `Vec` local (`Shape::Vec`).
    Seq(SeqOp),
}

/// How a `Vec` local is built. Each is a new version of the `Vec` (single
/// assignment, as `Update` is of an array); the emitted code moves the
/// old version into the new one, so nothing is copied.
#[derive(Clone)]
pub enum SeqOp {
    /// `Vec::new()`, `Vec::with_capacity(n)`, `vec![]`, as written
    /// (renamed): empty, no derivative.
    New(TokenStream),
    /// `vec![value; len]`.
    Fill { value: Operand, len: TokenStream },
    /// `vec![a, b, ..]`.
    Of(Vec<Operand>),
    /// `x.to_vec()` of a slice, an array or another `Vec`; `len` is an
    /// integer local holding a slice's length (its cotangent has it, where
    /// the copy's may be shorter).
    ToVec {
        x: Operand,
        len: Option<TokenStream>,
    },
    /// `base.push(value)`; `at` is an integer local holding `base.len()`
    /// before the push, so the reverse sweep knows which element to pop.
    Push {
        base: Operand,
        value: Operand,
        at: TokenStream,
    },
}

#[derive(Clone)]
pub struct Stmt {
    pub lhs: VarId,
    pub op: Op,
    /// The user's type ascription, if any.
    pub ty: Option<syn::Type>,
    pub span: Span,
}

/// A straight-line list of nodes and the values it yields to its parent.
#[derive(Clone, Default)]
pub struct Region {
    pub nodes: Vec<Node>,
    pub yields: Vec<Operand>,
}

#[derive(Clone)]
pub enum Node {
    Def(Stmt),
    Branch(Branch),
    Loop(Loop),
}

/// How a branch chooses its arm. The tokens are inactive expressions over
/// the primal names, so both sweeps evaluate the same decision.
#[derive(Clone)]
pub enum Choice {
    /// `if cond { arms[0] } else { arms[1] }`.
    If(TokenStream),
    /// `match scrut { pats[i] => arms[i], .. }` (a pattern may carry its guard).
    Match {
        scrut: TokenStream,
        pats: Vec<TokenStream>,
    },
}

#[derive(Clone)]
pub struct Branch {
    pub choice: Choice,
    pub arms: Vec<Region>,
    /// The merged versions defined by the branch; arm i yields their values.
    pub outs: Vec<VarId>,
    pub span: Span,
}

/// A loop-carried variable.
#[derive(Clone)]
pub struct Carry {
    pub pre: Operand,
    pub param: VarId,
    pub post: VarId,
}

/// The number of iterations, as far as it is known at compile time; it
/// decides the storage of the reverse sweep's tape.
#[derive(Clone)]
pub enum Trip {
    /// A constant expression (`N`, `3 - 0`): a fixed-size array on the stack.
    Const(TokenStream),
    /// As many as the elements of this array: a fixed-size array too.
    LikeArray(TokenStream),
    /// Only known at run time: a `Vec`.
    Dynamic,
}

#[derive(Clone)]
pub enum Header {
    /// `for var in range { .. }`; `range` as written (renamed).
    For {
        var: VarId,
        range: TokenStream,
        trip: Trip,
    },
    /// `while test { .. }`, where `cond` computes what `test` reads.
    While { cond: Region, test: TokenStream },
}

#[derive(Clone)]
pub struct Loop {
    pub header: Header,
    pub carried: Vec<Carry>,
    /// Yields the new value of each carried variable.
    pub body: Region,
    /// Passive flags (versions after the loop) that end it when set: each
    /// iteration starts with `if a || b { break; }` (exits.rs).
    pub exit: Vec<VarId>,
    pub span: Span,
}

#[derive(Clone)]
pub struct Body {
    pub vars: Vec<Var>,
    /// Items (`const`, `use`) declared in the body, emitted verbatim.
    pub items: Vec<syn::Item>,
    /// Yields the function's result.
    pub root: Region,
    /// The local name an element update uses (`{ let mut u = x; u[i] = v; u }`),
    /// chosen to collide with no user name.
    pub scratch: Ident,
}

impl Body {
    pub fn ret(&self) -> &Operand {
        &self.root.yields[0]
    }

    /// The body with the chosen `&T` arguments replaced by owned copies
    /// (`let t = *t;`). The pullback owns all of them, so that its closure
    /// borrows nothing and a caller may pass references to its own locals;
    /// the JVP owns `&f64` ones, so that comparisons in rules see an `f64`.
    /// Passing the whole argument on to a call then takes `&t`.
    /// Whether variable `v` is used whole (`let w = *t;`, `S { a, ..*t }`),
    /// not only through fields or elements.
    pub fn used_whole(&self, v: VarId) -> bool {
        let mut found = false;
        self.root.for_each_stmt(&mut |s| {
            if let Op::Use(Operand::Place(p))
            | Op::Update {
                base: Operand::Place(p),
                ..
            } = &s.op
                && p.root == v
                && p.proj.is_empty()
            {
                found = true;
            }
        });
        found
    }

    pub fn with_owned_refs(&self, which: impl Fn(VarId, &Var) -> bool) -> (Body, Vec<VarId>) {
        let mut b = self.clone();
        let mut owned = Vec::new();
        let was_ref: Vec<bool> = (b.vars.iter().enumerate())
            .map(|(i, v)| v.by_ref && which(i, v))
            .collect();
        for (i, v) in b.vars.iter_mut().enumerate() {
            if was_ref[i] {
                v.by_ref = false;
                owned.push(i);
            }
        }
        b.root.for_each_stmt_mut(&mut |s| {
            if let Op::Call { args, .. } = &mut s.op {
                for a in args {
                    if let CallArg::Diff {
                        value: Operand::Place(p),
                        by_ref,
                    } = a
                        && p.proj.is_empty()
                        && was_ref[p.root]
                    {
                        *by_ref = true;
                    }
                }
            }
        });
        (b, owned)
    }
}

impl Region {
    pub fn for_each_stmt(&self, f: &mut impl FnMut(&Stmt)) {
        for n in &self.nodes {
            match n {
                Node::Def(s) => f(s),
                Node::Branch(b) => b.arms.iter().for_each(|a| a.for_each_stmt(f)),
                Node::Loop(l) => {
                    if let Header::While { cond, .. } = &l.header {
                        cond.for_each_stmt(f);
                    }
                    l.body.for_each_stmt(f);
                }
            }
        }
    }

    pub fn for_each_stmt_mut(&mut self, f: &mut impl FnMut(&mut Stmt)) {
        for n in &mut self.nodes {
            match n {
                Node::Def(s) => f(s),
                Node::Branch(b) => b.arms.iter_mut().for_each(|a| a.for_each_stmt_mut(f)),
                Node::Loop(l) => {
                    if let Header::While { cond, .. } = &mut l.header {
                        cond.for_each_stmt_mut(f);
                    }
                    l.body.for_each_stmt_mut(f);
                }
            }
        }
    }
}

impl Op {
    /// The differentiable operands that can carry a derivative into the
    /// result.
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
            Op::Update { base, value, .. } => vec![base, value],
            Op::Inactive(_) => vec![],
            Op::Seq(q) => match q {
                SeqOp::New(_) => vec![],
                SeqOp::Fill { value, .. } => vec![value],
                SeqOp::Of(v) => v.iter().collect(),
                SeqOp::ToVec { x, .. } => vec![x],
                SeqOp::Push { base, value, .. } => vec![base, value],
            },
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
