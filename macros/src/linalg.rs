//! nalgebra values in bodies: which types are nalgebra's fixed-size ones,
//! and the lowering of their operations to calls of `adrift::linalg`.
//!
//! The macro cannot read nalgebra, so each operation it accepts is a call
//! (`Op::Call`) of the function of that name in `adrift::linalg`, whose
//! companions are written by hand: `m * v` is `linalg::mul(m, v)`,
//! `a.cross(&b)` is `linalg::cross(a, b)`, `Vector3::new(x, y, z)` is
//! `linalg::vector3(x, y, z)`. Rust's types then pick the rule (a matrix
//! product's transpose, a scalar's dot product), so the macro need not know
//! which kind of product it has, only that it may not be one of scalars.
//!
//! Values the macro cannot see the type of (struct fields, call results,
//! and what `+ - *` make of them) may be vectors too. A product of two of
//! them goes through `linalg::mul`, which is exact for scalars and matrices
//! alike (`p.inertia * p.rotation` is a matrix product, in order). A product
//! of one with a known `f64` stays the rules table's: its JVP is right for a
//! vector (a scalar commutes), and the reverse mode gives the scalar the dot
//! product of the other factor with the cotangent (vjp.rs), which is `a * ȳ`
//! for an `f64`. A quotient of one goes through `linalg::div`.

use crate::ir::{CallArg, Op, Operand};
use crate::lower::{Lowerer, Val};
use crate::sig::Shape;
use proc_macro2::Span;
use quote::ToTokens;
use syn::spanned::Spanned;
use syn::{BinOp, Expr};

/// The message for nalgebra's dynamically sized types.
pub const DYNAMIC: &str = "nalgebra's dynamically sized types (`DVector`, `DMatrix`) are not \
     supported: use the fixed-size ones (`Vector3<f64>`, `SVector<f64, N>`, `Matrix3<f64>`, \
     `SMatrix<f64, R, C>`)";

/// The fixed-size nalgebra types whose values a body may hold.
pub fn is_type(name: &str) -> bool {
    let fixed = |prefix: &str| {
        name.strip_prefix(prefix).is_some_and(|rest| {
            rest.is_empty()
                || rest
                    .chars()
                    .all(|c| c.is_ascii_digit() || c == 'x' || c == 'X')
        })
    };
    ["Vector", "RowVector", "Matrix", "Point", "Rotation"]
        .iter()
        .any(|p| fixed(p))
        || matches!(name, "SVector" | "SMatrix" | "SRowVector")
}

pub fn is_dynamic(name: &str) -> bool {
    matches!(
        name,
        "DVector" | "DMatrix" | "DRowVector" | "OVector" | "OMatrix"
    )
}

/// The methods lowered to `adrift::linalg`: (name, function, number of
/// arguments besides the receiver, result is a scalar).
const METHODS: &[(&str, &str, usize, bool)] = &[
    ("dot", "dot", 1, true),
    ("cross", "cross", 1, false),
    ("norm", "norm", 0, true),
    ("magnitude", "norm", 0, true),
    ("norm_squared", "norm_squared", 0, true),
    ("magnitude_squared", "norm_squared", 0, true),
    ("normalize", "normalize", 0, false),
    ("transpose", "transpose", 0, false),
    ("inverse", "inverse", 0, false),
    ("determinant", "determinant", 0, true),
    ("component_mul", "component_mul", 1, false),
    ("scale", "mul", 1, false),
];

pub const METHOD_NAMES: &str = "`.dot(&b)`, `.cross(&b)`, `.norm()`, `.norm_squared()`, \
     `.normalize()`, `.transpose()`, `.determinant()` (2×2, 3×3), `.component_mul(&b)`, \
     `.scale(s)`, `.inverse()` (of a rotation), `.try_inverse().unwrap()`, `.x`/`.y`/`.z`/`.w`, \
     `.coords` and indexing";

/// Whether a body calls a method named like one of nalgebra's on a value
/// of a type it cannot see: its companions then bring nalgebra's answers to
/// those names into scope.
pub fn calls_named_methods(body: &crate::ir::Body) -> bool {
    let mut found = false;
    body.root.for_each_stmt(&mut |s| {
        if let Op::Call {
            func, method: true, ..
        } = &s.op
            && let Some(last) = func.segments.last()
            && METHODS.iter().any(|(n, ..)| last.ident == n)
        {
            found = true;
        }
    });
    found
}

/// Constructors: (type, associated function, `adrift::linalg` function).
const CONSTRUCTORS: &[(&str, &str, &str)] = &[
    ("Vector2", "new", "vector2"),
    ("Vector3", "new", "vector3"),
    ("Vector4", "new", "vector4"),
    ("Point2", "new", "point2"),
    ("Point3", "new", "point3"),
    ("Matrix2", "new", "matrix2"),
    ("Matrix3", "new", "matrix3"),
    ("Matrix4", "new", "matrix4"),
    ("RowVector2", "new", "row_vector2"),
    ("RowVector3", "new", "row_vector3"),
    ("RowVector4", "new", "row_vector4"),
    ("Rotation2", "new", "rotation2"),
    (
        "Rotation3",
        "from_euler_angles",
        "rotation3_from_euler_angles",
    ),
];

/// nalgebra types a body cannot hold yet.
pub const UNSUPPORTED: &[&str] = &[
    "UnitQuaternion",
    "Quaternion",
    "UnitComplex",
    "Unit",
    "Isometry2",
    "Isometry3",
    "Isometry",
    "Similarity3",
    "Translation3",
    "Translation2",
];

/// Associated functions without arguments that give constants.
const CONSTANTS: &[&str] = &["zeros", "identity", "origin", "x", "y", "z", "w"];

const CONSTRUCTOR_NAMES: &str = "`Vector2/3/4::new`, `RowVector2/3/4::new`, `Point2/3::new`, \
     `Matrix2/3/4::new` (row by row), `Rotation2::new(angle)`, \
     `Rotation3::from_euler_angles(roll, pitch, yaw)`, and the constants `zeros()`, `identity()`, \
     `origin()`, `x()`, `y()`, `z()`";

fn path(func: &str) -> syn::Path {
    let f = syn::Ident::new(func, Span::call_site());
    syn::parse_quote!(::adrift::linalg::#f)
}

fn shape(v: &Val) -> Option<Shape> {
    match v {
        Val::Diff(_, s) => Some(s.clone()),
        Val::Inact(..) => None,
    }
}

impl Lowerer<'_> {
    fn linalg_call(
        &mut self,
        func: &str,
        args: Vec<Operand>,
        out: Shape,
        span: Span,
    ) -> Option<Val> {
        // A whole `&Vector3` argument: the companions take the value (a
        // copy, which also makes the JVP own the argument, `used_whole`).
        let args: Vec<Operand> = args
            .into_iter()
            .map(|o| match o {
                Operand::Place(p) if p.proj.is_empty() && self.vars[p.root].by_ref => {
                    let s = self.vars[p.root].shape.clone();
                    Operand::Place(self.temp(Op::Use(Operand::Place(p)), s, span))
                }
                o => o,
            })
            .collect();
        let p = self.temp(
            Op::Call {
                func: path(func),
                args: args
                    .into_iter()
                    .map(|value| CallArg::Diff {
                        value,
                        by_ref: false,
                    })
                    .collect(),
                method: false,
            },
            out.clone(),
            span,
        );
        Some(Val::Diff(Operand::Place(p), out))
    }

    /// `l op r` where a factor may be a vector or matrix; `None` when the
    /// rules table's scalar operator applies.
    pub(crate) fn linalg_binary(
        &mut self,
        op: &BinOp,
        l: &Val,
        r: &Val,
        span: Span,
    ) -> Option<Option<Val>> {
        let (Some(ls), Some(rs)) = (shape(l), shape(r)) else {
            return None;
        };
        let (ls, rs) = (&ls, &rs);
        let linalg = *ls == Shape::Linalg || *rs == Shape::Linalg;
        let out = if linalg { Shape::Linalg } else { Shape::Opaque };
        match op {
            // Two values that may be matrices: a matrix product, in order
            // (the scalar rule would commute them). A scalar times anything
            // is the rules table's, whose cotangent for the scalar is a dot
            // product (vjp.rs).
            BinOp::Mul(_) if linalg || (*ls != Shape::Scalar && *rs != Shape::Scalar) => {
                let (a, b) = (self.operand(l.clone()), self.operand(r.clone()));
                Some(self.linalg_call("mul", vec![a, b], out, span))
            }
            // `v / s` of a value that may be a vector: the scalar rule's
            // guards compare the quotient with 0.0, which a vector cannot.
            BinOp::Div(_) if *ls != Shape::Scalar => {
                let (a, b) = (self.operand(l.clone()), self.operand(r.clone()));
                Some(self.linalg_call("div", vec![a, b], out, span))
            }
            // `a ± b`: through `linalg`, since a point and a vector differ
            // in type (`p - q` is a vector).
            BinOp::Add(_) | BinOp::Sub(_) if linalg => {
                let func = if matches!(op, BinOp::Add(_)) {
                    "add"
                } else {
                    "sub"
                };
                let (a, b) = (self.operand(l.clone()), self.operand(r.clone()));
                Some(self.linalg_call(func, vec![a, b], Shape::Linalg, span))
            }
            BinOp::Rem(_) if linalg => {
                self.errs
                    .push(span, "`%` is not defined on nalgebra vectors and matrices");
                Some(None)
            }
            _ => None,
        }
    }

    /// `recv.name(args)` where `recv` may be a nalgebra value; `None` when
    /// `name` is not one of nalgebra's methods the macro knows.
    pub(crate) fn linalg_method(
        &mut self,
        m: &syn::ExprMethodCall,
        recv: &Val,
    ) -> Option<Option<Val>> {
        let name = m.method.to_string();
        let recv_shape = shape(recv)?;
        if !matches!(recv_shape, Shape::Linalg | Shape::Opaque) {
            return None;
        }
        // A receiver whose type the macro cannot see (a field, a call's
        // result, an alias) calls the method through its companions' names,
        // which nalgebra's types answer too (`adrift::linalg::methods`): a
        // user's own `#[differentiable] fn dot(&self, ..)` stays theirs.
        if recv_shape == Shape::Opaque {
            return None;
        }
        let recv_shape = &recv_shape;
        let Some(&(_, func, arity, scalar)) = METHODS.iter().find(|(n, ..)| *n == name) else {
            if *recv_shape == Shape::Linalg {
                self.errs.push(
                    m.method.span(),
                    format!(
                        "`.{name}(..)` of a nalgebra value is not supported; supported: \
                         {METHOD_NAMES}; the operators `+ - *`, `/` by a scalar and unary `-`; \
                         for anything else, work on the elements (`v.x`, `m[(i, j)]`, \
                         `for i in 0..3 {{ .. v[i] .. }}`) and rebuild with `Vector3::new(..)`"
                    ),
                );
                return Some(None);
            }
            return None;
        };
        if m.args.len() != arity {
            self.errs.push(
                m.span(),
                format!(
                    "`.{name}(..)` takes {arity} argument(s) here, found {}",
                    m.args.len()
                ),
            );
            return Some(None);
        }
        let mut args = vec![self.operand(recv.clone())];
        for a in &m.args {
            // nalgebra takes its operands by reference (`a.dot(&b)`); the
            // companions take the values (they are `Copy`).
            let a = match a {
                Expr::Reference(r) if r.mutability.is_none() => &*r.expr,
                a => a,
            };
            let v = match self.expr(a) {
                Some(v) => v,
                None => return Some(None),
            };
            args.push(self.operand(v));
        }
        let out = if scalar { Shape::Scalar } else { Shape::Linalg };
        Some(self.linalg_call(func, args, out, m.span()))
    }

    /// Refuses iterating over a nalgebra value (`v.iter()`, `for x in v`),
    /// which the loop lowering would take for an array: `e` is the chain or
    /// the loop's source. Returns whether it refused.
    pub(crate) fn linalg_iter_refused(&mut self, e: &Expr) -> bool {
        let mut src = e;
        while let Expr::MethodCall(m) = src {
            src = &m.receiver;
        }
        if let Expr::Reference(r) = src {
            src = &r.expr;
        }
        let Expr::Path(p) = src else { return false };
        let Some(id) = p.path.get_ident() else {
            return false;
        };
        let Some(v) = self.lookup(&id.to_string()) else {
            return false;
        };
        if self.vars[v].shape != Shape::Linalg {
            return false;
        }
        self.errs.push(
            e.span(),
            "iterating over a nalgebra vector or matrix is not supported: index its elements \
             (`for i in 0..3 { .. v[i] .. }`, `m[(i, j)]`)",
        );
        true
    }

    /// `m.try_inverse().unwrap()` or `.expect(..)`: the inverse, which
    /// panics where the primal's `unwrap` would.
    pub(crate) fn linalg_unwrapped(&mut self, m: &syn::ExprMethodCall) -> Option<Option<Val>> {
        if !matches!(m.method.to_string().as_str(), "unwrap" | "expect") {
            return None;
        }
        let Expr::MethodCall(inner) = &*m.receiver else {
            return None;
        };
        if inner.method != "try_inverse" || !inner.args.is_empty() {
            return None;
        }
        let recv = match self.expr(&inner.receiver) {
            Some(v) => v,
            None => return Some(None),
        };
        if !matches!(shape(&recv), Some(Shape::Linalg | Shape::Opaque)) {
            return None;
        }
        let a = self.operand(recv);
        Some(self.linalg_call("inverse_matrix", vec![a], Shape::Linalg, m.span()))
    }

    /// `Vector3::new(..)`, `Matrix3::identity()`, ..; `None` when the path
    /// does not name a nalgebra type's associated function.
    pub(crate) fn linalg_constructor(
        &mut self,
        c: &syn::ExprCall,
        p: &syn::Path,
    ) -> Option<Option<Val>> {
        let n = p.segments.len();
        if n < 2 {
            return None;
        }
        let ty = p.segments[n - 2].ident.to_string();
        if UNSUPPORTED.contains(&ty.as_str()) {
            self.errs.push(
                c.func.span(),
                format!(
                    "`{ty}` is not supported in a differentiable body yet: use `Rotation3` \
                     (`Rotation3::from_euler_angles(roll, pitch, yaw)`, `r * v`, \
                     `r.transpose()`) and vectors"
                ),
            );
            return Some(None);
        }
        if !is_type(&ty) {
            return None;
        }
        let fun = p.segments[n - 1].ident.to_string();
        if c.args.is_empty() && CONSTANTS.contains(&fun.as_str()) {
            return Some(Some(Val::Diff(
                Operand::Const(c.to_token_stream()),
                Shape::Linalg,
            )));
        }
        let Some(&(_, _, func)) = CONSTRUCTORS.iter().find(|(t, f, _)| *t == ty && *f == fun)
        else {
            self.errs.push(
                c.func.span(),
                format!(
                    "`{ty}::{fun}` is not supported in a differentiable body; supported: \
                     {CONSTRUCTOR_NAMES}; build other values from their elements \
                     (`Matrix3::new(d.x, 0.0, 0.0, 0.0, d.y, ..)` for a diagonal, \
                     `Point3::origin() + v` for a point from a vector)"
                ),
            );
            return Some(None);
        };
        let mut args = Vec::new();
        for a in &c.args {
            let v = match self.expr(a) {
                Some(v) => v,
                None => return Some(None),
            };
            args.push(self.operand(v));
        }
        Some(self.linalg_call(func, args, Shape::Linalg, c.span()))
    }
}

/// Whether `func` is one of `adrift::linalg`'s operations, and so has no
/// second-order companions unless it is a product or quotient.
pub fn call_without_order2(func: &syn::Path) -> Option<String> {
    let segs: Vec<String> = func.segments.iter().map(|s| s.ident.to_string()).collect();
    let n = segs.len();
    (n >= 3
        && segs[n - 3] == "adrift"
        && segs[n - 2] == "linalg"
        && !matches!(segs[n - 1].as_str(), "mul" | "div"))
    .then(|| segs[n - 1].clone())
}
