//! The signature: which arguments are differentiable, which are constant,
//! and the shapes the transforms need.
//!
//! Differentiable types are `f64`, `[T; N]` and tuples of differentiable
//! types, and any other named type (a struct with `#[derive(Tangent)]`).
//! `&T` is a read-only input of type `T`. Integers and `bool` are inactive:
//! they get no tangent or cotangent slot.

use crate::attr::Attr;
use crate::errors::Errors;
use syn::{FnArg, Ident, ItemFn, Pat, ReturnType, Type, Visibility};

/// What the macro knows about the type of a value.
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    Scalar,
    Int,
    Bool,
    Array(Box<Shape>),
    Tuple(Vec<Shape>),
    /// A user struct (or a value whose type the macro cannot see).
    Opaque,
    /// A plain enum that the body matches on: not differentiated.
    Enum,
    /// A fixed-size nalgebra value (vector, matrix, point, rotation):
    /// its operations are `adrift::linalg`'s (linalg.rs).
    Linalg,
    /// A run-time-length sequence argument, `&[T]` or `&Vec<T>`: read by
    /// index and iterated; its tangent is a slice of the same length and
    /// its cotangent a `Vec<T>`.
    Slice(Box<Shape>),
    /// A run-time-length sequence the body owns: a `Vec<T>` local or
    /// result (built by `push`, `vec![..]`, `.to_vec()`, `.collect()`).
    /// Its tangent is a `Vec<T>` of its length; its cotangent a `Vec<T>`
    /// that may be shorter, the missing tail being zeros, so the reverse
    /// sweep can start it empty without reading the primal.
    Vec(Box<Shape>),
}

impl Shape {
    /// Whether values of this shape carry derivatives.
    pub fn is_diff(&self) -> bool {
        match self {
            Shape::Scalar | Shape::Opaque | Shape::Linalg => true,
            Shape::Int | Shape::Bool | Shape::Enum => false,
            Shape::Array(e) | Shape::Slice(e) | Shape::Vec(e) => e.is_diff(),
            // (A tuple with a passive element carries the derivatives of the
            // others; signatures refuse such tuples, `shape_of`.)
            Shape::Tuple(v) => v.iter().any(Shape::is_diff),
        }
    }

    /// The shape of a projection of this shape, where known.
    pub fn field(&self, member: &syn::Member) -> Shape {
        match (self, member) {
            (Shape::Tuple(v), syn::Member::Unnamed(i)) => {
                v.get(i.index as usize).cloned().unwrap_or(Shape::Opaque)
            }
            // A point's coordinates are a vector; `v.x`, `v.y`, .. scalars.
            (Shape::Linalg, syn::Member::Named(n)) if n == "coords" => Shape::Linalg,
            (Shape::Linalg, _) => Shape::Scalar,
            _ => Shape::Opaque,
        }
    }

    pub fn index(&self) -> Shape {
        match self {
            Shape::Array(e) | Shape::Slice(e) | Shape::Vec(e) => (**e).clone(),
            // `v[i]`, `m[(i, j)]`: an element.
            Shape::Linalg => Shape::Scalar,
            _ => Shape::Opaque,
        }
    }
}

pub struct Arg {
    pub name: Ident,
    /// The type without the outer reference.
    pub ty: Type,
    pub by_ref: bool,
    pub shape: Shape,
    /// Marked `#[constant]` or left out of `wrt(..)`: no slot in the public
    /// companions (the `_full` companions still differentiate it).
    pub constant: bool,
    /// Declared `mut x: T`: the body works on a local copy.
    pub mutable: bool,
}

impl Arg {
    pub fn is_diff(&self) -> bool {
        self.shape.is_diff()
    }
}

pub struct Sig {
    pub vis: Visibility,
    pub name: Ident,
    pub args: Vec<Arg>,
    pub ret: Type,
    /// `&self` (`Some(true)`) or `self` (`Some(false)`): argument 0 is the
    /// receiver, under the name the body was rewritten to (`this`).
    pub receiver: Option<bool>,
    /// Const parameters (`<const N: usize>`), repeated on every companion.
    pub generics: syn::Generics,
    /// An associated function (a method, or a function in an annotated
    /// `impl` block): the companions are associated functions too, and the
    /// chain-rule ones are `Type::__f_jvp_full` instead of `f::jvp_full`.
    pub assoc: bool,
}

/// Where the function stands and what its receiver is called in the body.
pub struct Context {
    /// Inside an `impl` block annotated as a whole.
    pub in_impl: bool,
    /// The name `self` is rewritten to in the body (`this`, or a fresh one).
    pub this: Ident,
}

const INT_TYPES: &[&str] = &[
    "usize", "isize", "u8", "u16", "u32", "u64", "u128", "i8", "i16", "i32", "i64", "i128",
];

/// Whether generic arguments are all const (`Table<N>`, `Table<4>`): a
/// literal, a block, or an all-capital name (a const parameter by Rust's
/// naming convention).
fn const_arguments(a: &syn::PathArguments) -> bool {
    let syn::PathArguments::AngleBracketed(ab) = a else {
        return false;
    };
    ab.args.iter().all(|g| match g {
        syn::GenericArgument::Const(_) => true,
        syn::GenericArgument::Type(Type::Path(tp)) => tp.path.get_ident().is_some_and(|i| {
            let s = i.to_string();
            s.chars()
                .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_')
        }),
        _ => false,
    })
}

const SUPPORTED_TYPES: &str = "supported argument types: `f64`, `[T; N]` and tuples of them, \
     structs with `#[derive(Tangent)]`, `&T` of those, slices `&[T]` and `Vec<T>` of them, and \
     integers or `bool` (not differentiated)";

/// The shape of a type, or an error saying what is supported.
pub fn shape_of(ty: &Type, errs: &mut Errors) -> Shape {
    match ty {
        Type::Path(tp) if tp.qself.is_none() => {
            if let Some(id) = tp.path.get_ident() {
                let s = id.to_string();
                if s == "f64" {
                    return Shape::Scalar;
                }
                if s == "bool" {
                    return Shape::Bool;
                }
                if INT_TYPES.contains(&s.as_str()) {
                    return Shape::Int;
                }
                if s == "f32" {
                    errs.push_spanned(
                        ty,
                        "`f32` is not supported: adrift differentiates `f64` code",
                    );
                    return Shape::Opaque;
                }
            }
            if let Some(last) = tp.path.segments.last()
                && !matches!(last.arguments, syn::PathArguments::None)
                && !const_arguments(&last.arguments)
            {
                let name = last.ident.to_string();
                let why = match name.as_str() {
                    "Option" | "Result" => {
                        "`Option` and `Result` arguments are not supported: pass the value (and a \
                         `bool` if it may be missing); a function may return `Option<R>`, and \
                         callers take its value with `?`, `unwrap_or`, `if let` or `match`"
                    }
                    "Vec" => match slice_elem(ty) {
                        Some(e) => return Shape::Vec(Box::new(flat(shape_of(e, errs), e, errs))),
                        None => "write the element type: `Vec<f64>`",
                    },
                    "Box" | "Rc" | "Arc" => {
                        "heap containers are not supported: use a fixed-size array `[f64; N]` (with \
                         a const parameter `<const N: usize>` for any length)"
                    }
                    _ if crate::linalg::is_type(&name) => return Shape::Linalg,
                    _ if crate::linalg::is_dynamic(&name) => crate::linalg::DYNAMIC,
                    _ if crate::linalg::UNSUPPORTED.contains(&name.as_str()) => {
                        "nalgebra's quaternions, isometries and translations are not supported \
                         yet: pass a `Rotation3<f64>` (or Euler angles) and vectors"
                    }
                    // A struct with type parameters (`Car<MagicTyre>`, `Car<T>`):
                    // its `#[derive(Tangent)]` carries them.
                    _ => return Shape::Opaque,
                };
                errs.push_spanned(ty, why);
                return Shape::Opaque;
            }
            Shape::Opaque
        }
        Type::Array(a) => {
            let e = flat(shape_of(&a.elem, errs), &a.elem, errs);
            Shape::Array(Box::new(e))
        }
        Type::Tuple(t) => {
            if t.elems.is_empty() {
                errs.push_spanned(ty, format!("`()` is not differentiable; {SUPPORTED_TYPES}"));
                return Shape::Opaque;
            }
            let v: Vec<Shape> = (t.elems.iter())
                .map(|e| flat(shape_of(e, errs), e, errs))
                .collect();
            let diff = v.iter().filter(|s| s.is_diff()).count();
            if diff != 0 && diff != v.len() {
                errs.push_spanned(
                    ty,
                    "tuples that mix differentiable and integer or `bool` elements are not \
                     supported; pass (or return) the passive values separately, or hold them in a \
                     `#[derive(Tangent)]` struct, whose passive fields carry no derivative",
                );
            }
            Shape::Tuple(v)
        }
        Type::Paren(p) => shape_of(&p.elem, errs),
        // A type passed through a `macro_rules!` `$t:ty` arrives wrapped.
        Type::Group(g) => shape_of(&g.elem, errs),
        Type::Slice(_) => {
            errs.push_spanned(
                ty,
                "slices are supported as arguments only (`x: &[f64]`, `path: &[[f64; 2]]`): \
                 return or hold a `Vec<f64>` or a fixed-size array `[f64; N]`",
            );
            Shape::Opaque
        }
        _ => {
            errs.push_spanned(ty, format!("this type is not supported; {SUPPORTED_TYPES}"));
            Shape::Opaque
        }
    }
}

/// Refuses a `Vec` inside another value: a run-time length is only
/// supported at the top of an argument, a local or a result.
fn flat(s: Shape, ty: &Type, errs: &mut Errors) -> Shape {
    if matches!(s, Shape::Vec(_)) {
        errs.push_spanned(
            ty,
            "a `Vec` inside an array, a tuple or another `Vec` is not supported: return or hold \
             the `Vec`s separately, or one `Vec<[f64; N]>` of fixed-size rows",
        );
        return Shape::Opaque;
    }
    s
}

/// The element type of a run-time-length sequence type, `[T]` or `Vec<T>`.
pub fn slice_elem(ty: &Type) -> Option<&Type> {
    match ty {
        Type::Slice(s) => Some(&s.elem),
        Type::Group(g) => slice_elem(&g.elem),
        Type::Path(tp) if tp.qself.is_none() => {
            let last = tp.path.segments.last()?;
            if last.ident != "Vec" {
                return None;
            }
            match &last.arguments {
                syn::PathArguments::AngleBracketed(ab) if ab.args.len() == 1 => match &ab.args[0] {
                    syn::GenericArgument::Type(t) => Some(t),
                    _ => None,
                },
                _ => None,
            }
        }
        _ => None,
    }
}

/// Reads the signature of `item`, recording every problem in `errs`.
/// Returns `None` only where no usable signature can be built.
pub fn analyse(item: &ItemFn, attr: &Attr, cx: &Context, errs: &mut Errors) -> Option<Sig> {
    let mut local = Errors::default();
    let sig = analyse_into(item, attr, cx, &mut local);
    // A signature with an error gets no companions: stubs of a wrong
    // signature would only add follow-on errors.
    let ok = local.is_empty();
    if let Some(e) = local.combined() {
        errs.extend(e);
    }
    sig.filter(|_| ok)
}

fn analyse_into(item: &ItemFn, attr: &Attr, cx: &Context, errs: &mut Errors) -> Option<Sig> {
    let s = &item.sig;
    if let Some(c) = &s.constness {
        errs.push(c.span, "`const fn` is not supported by `#[differentiable]`");
    }
    if let Some(a) = &s.asyncness {
        errs.push(a.span, "`async fn` is not supported by `#[differentiable]`");
    }
    if let Some(u) = &s.unsafety {
        errs.push(
            u.span,
            "`unsafe fn` is not supported by `#[differentiable]`",
        );
    }
    if let Some(abi) = &s.abi {
        errs.push_spanned(
            abi,
            "`extern` functions are not supported by `#[differentiable]`",
        );
    }
    // Const parameters (`fn axle<const N: usize>(w: [Wheel; N])`) and type
    // parameters (`fn axle_fy<T: TyreModel>(t: &T, ..)`, a model generic over
    // a differentiable trait) are fine: every companion takes them too, the
    // type parameters bounded by `Tangent` (their values carry derivatives).
    // Lifetime parameters are not.
    for p in &s.generics.params {
        match p {
            syn::GenericParam::Const(c) if c.default.is_none() => {}
            syn::GenericParam::Const(c) => {
                errs.push_spanned(c, "defaults of const parameters are not supported here")
            }
            syn::GenericParam::Type(t) if t.default.is_none() => {}
            syn::GenericParam::Type(t) => {
                errs.push_spanned(t, "defaults of type parameters are not supported here")
            }
            syn::GenericParam::Lifetime(l) => errs.push_spanned(
                l,
                "lifetime parameters are not supported by `#[differentiable]`: take `&T` \
                 arguments without naming their lifetime",
            ),
        }
    }
    if let Some(w) = &s.generics.where_clause {
        errs.push_spanned(
            w,
            "`where` clauses are not supported by `#[differentiable]`: write the bounds in the \
             parameter list (`fn axle_fy<T: TyreModel>(..)`)",
        );
    }
    if let Some(v) = &s.variadic {
        errs.push_spanned(v, "variadic functions are not supported");
    }

    let mut args = Vec::new();
    let mut ok = true;
    let mut receiver = None;
    for input in &s.inputs {
        match input {
            FnArg::Receiver(r) => {
                let by_ref = r.reference.is_some();
                if r.mutability.is_some() || r.colon_token.is_some() {
                    errs.push_spanned(
                        r,
                        "supported receivers are `&self` and `self` (of a `Copy` type); a method \
                         that changes `self` cannot be differentiated: return the new value",
                    );
                    ok = false;
                    continue;
                }
                if let Some((_, Some(l))) = &r.reference {
                    errs.push_spanned(l, "explicit lifetimes are not supported here");
                }
                receiver = Some(by_ref);
                args.push(Arg {
                    name: cx.this.clone(),
                    ty: syn::parse_quote!(Self),
                    by_ref,
                    shape: Shape::Opaque,
                    constant: r.attrs.iter().any(|a| a.path().is_ident("constant")),
                    mutable: false,
                });
            }
            FnArg::Typed(pt) => {
                let (name, mutable) = match &*pt.pat {
                    Pat::Ident(pi) if pi.by_ref.is_none() && pi.subpat.is_none() => {
                        (pi.ident.clone(), pi.mutability.is_some())
                    }
                    other => {
                        errs.push_spanned(
                            other,
                            "argument patterns are not supported: name the argument \
                             (`x: [f64; 2]`) and destructure it with `let` in the body",
                        );
                        ok = false;
                        continue;
                    }
                };
                let mut ty_in = &*pt.ty;
                while let Type::Group(g) = ty_in {
                    ty_in = &g.elem;
                }
                let (ty, by_ref) = match ty_in {
                    Type::Reference(r) => {
                        if let Some(m) = &r.mutability {
                            errs.push(
                                m.span,
                                "`&mut` arguments are not supported: differentiable functions \
                                 read their inputs and return their outputs",
                            );
                        }
                        if let Some(l) = &r.lifetime {
                            errs.push_spanned(l, "explicit lifetimes are not supported here");
                        }
                        ((*r.elem).clone(), true)
                    }
                    t => (t.clone(), false),
                };
                let shape = match slice_elem(&ty) {
                    // (A slice of integers or `bool`s is passive, as they are;
                    // a `Vec<T>` by value is read as a slice it owns.)
                    Some(elem) => Shape::Slice(Box::new(shape_of(elem, errs))),
                    _ => shape_of(&ty, errs),
                };
                if by_ref && matches!(shape, Shape::Int | Shape::Bool) {
                    errs.push_spanned(
                        &pt.ty,
                        "integer and bool arguments are passed by value: write `n: usize`, not `n: &usize`",
                    );
                }
                let constant = pt.attrs.iter().any(|a| a.path().is_ident("constant"));
                if mutable && by_ref {
                    errs.push_spanned(
                        &pt.pat,
                        "`mut` on a reference argument is not supported: copy what you change \
                         into a `let mut` local",
                    );
                }
                args.push(Arg {
                    name,
                    ty,
                    by_ref,
                    shape,
                    constant,
                    mutable,
                });
            }
        }
    }

    let ret = match &s.output {
        ReturnType::Default => {
            errs.push(
                s.ident.span(),
                "a differentiable function must return a differentiable value \
                 (`f64`, an array, a tuple or a `#[derive(Tangent)]` struct)",
            );
            return None;
        }
        ReturnType::Type(_, t) => {
            if let Type::Reference(r) = &**t {
                errs.push_spanned(
                    r,
                    "returning a reference is not supported: return the value",
                );
                return None;
            }
            let sh = shape_of(t, errs);
            if !sh.is_diff() {
                errs.push_spanned(
                    t,
                    if cx.in_impl {
                        "the return type must be differentiable (`f64`, an array, a tuple or a \
                         `#[derive(Tangent)]` struct), not an integer or `bool`: a method that \
                         returns a decision takes `#[differentiable(skip)]`"
                    } else {
                        "the return type must be differentiable (`f64`, an array, a tuple or a \
                         `#[derive(Tangent)]` struct), not an integer or `bool`"
                    },
                );
            }
            (**t).clone()
        }
    };

    // `wrt(..)`: every differentiable argument not named is constant
    // (`self` names the receiver, which the body calls `this`).
    let wrt: Option<Vec<Ident>> = attr.wrt.as_ref().map(|w| {
        w.iter()
            .map(|i| {
                if i == "self" && receiver.is_some() {
                    Ident::new(&cx.this.to_string(), i.span())
                } else {
                    i.clone()
                }
            })
            .collect()
    });
    if let Some(wrt) = &wrt {
        for w in wrt {
            match args.iter().find(|a| a.name == *w) {
                None => errs.push(
                    w.span(),
                    format!("`wrt` names `{w}`, which is not an argument of this function"),
                ),
                Some(a) if !a.is_diff() => errs.push(
                    w.span(),
                    format!("`{w}` is an integer or bool argument and has no derivative"),
                ),
                Some(a) if a.constant => errs.push(
                    w.span(),
                    format!("`{w}` is marked `#[constant]` and also listed in `wrt`"),
                ),
                Some(_) => {}
            }
        }
        for a in args.iter_mut() {
            if !wrt.contains(&a.name) {
                a.constant = true;
            }
        }
    }
    for input in &s.inputs {
        if let FnArg::Typed(pt) = input {
            for a in pt.attrs.iter().filter(|a| a.path().is_ident("constant")) {
                if let Pat::Ident(pi) = &*pt.pat
                    && let Some(arg) = args.iter().find(|x| x.name == pi.ident)
                    && !arg.is_diff()
                {
                    errs.push_spanned(
                        a,
                        "`#[constant]` on an integer or bool argument: it has no derivative anyway",
                    );
                }
                if !matches!(a.meta, syn::Meta::Path(_)) {
                    errs.push_spanned(a, "`#[constant]` takes no arguments");
                }
            }
        }
    }

    // An argument of a type the macro cannot see that the body `match`es on
    // directly is a plain enum: a decision, not a differentiable value.
    let scrutinees = match_scrutinees(&item.block);
    for a in args.iter_mut() {
        if a.shape == Shape::Opaque && scrutinees.contains(&a.name.to_string()) {
            a.shape = Shape::Enum;
        }
    }
    if !ok {
        return None;
    }
    if receiver == Some(false) && attr.order2 {
        errs.push(
            s.ident.span(),
            "`order = 2` on a method takes `&self`: write `fn f(&self, ..)` (the receiver is \
             copied where it is needed)",
        );
    }
    if receiver.is_some()
        && let Some(c) = &attr.custom
    {
        errs.push(
            c.span,
            "`custom(..)` rules are not supported on methods: put the rule on a free function \
             taking the struct (`fn f(t: &Tyre, ..)`) and call it from the method",
        );
    }
    let assoc = cx.in_impl || receiver.is_some() || mentions_self(item);
    Some(Sig {
        vis: item.vis.clone(),
        name: s.ident.clone(),
        args,
        ret,
        receiver,
        generics: tangent_bounded(&s.generics),
        assoc,
    })
}

/// The generics with `::adrift::Tangent` added to each type parameter's
/// bounds: the companions differentiate values of those types.
fn tangent_bounded(g: &syn::Generics) -> syn::Generics {
    let mut g = g.clone();
    for p in g.params.iter_mut() {
        if let syn::GenericParam::Type(t) = p {
            if t.colon_token.is_none() {
                t.colon_token = Some(Default::default());
            }
            t.bounds.push(syn::parse_quote!(::adrift::Tangent));
        }
    }
    g
}

/// Whether the function names `Self` (so it stands in an `impl` block).
fn mentions_self(item: &ItemFn) -> bool {
    use syn::visit::Visit;
    struct Finder(bool);
    impl<'ast> Visit<'ast> for Finder {
        fn visit_ident(&mut self, i: &'ast Ident) {
            self.0 |= i == "Self";
        }
        fn visit_macro(&mut self, m: &'ast syn::Macro) {
            self.0 |= m.tokens.to_string().split_whitespace().any(|w| w == "Self");
        }
    }
    let mut f = Finder(false);
    f.visit_item_fn(item);
    f.0
}

/// `self` in the body renamed to `this`, so that the companions can take the
/// receiver as an ordinary argument (`let this = self;` heads each of them).
pub fn rename_self(block: &syn::Block, this: &Ident) -> syn::Block {
    use syn::visit_mut::VisitMut;
    struct R<'a>(&'a Ident);
    impl VisitMut for R<'_> {
        fn visit_ident_mut(&mut self, i: &mut Ident) {
            if i == "self" {
                *i = Ident::new(&self.0.to_string(), i.span());
            }
        }
        fn visit_macro_mut(&mut self, m: &mut syn::Macro) {
            m.tokens = rename_in_tokens(m.tokens.clone(), self.0);
        }
    }
    let mut b = block.clone();
    R(this).visit_block_mut(&mut b);
    b
}

fn rename_in_tokens(ts: proc_macro2::TokenStream, this: &Ident) -> proc_macro2::TokenStream {
    use proc_macro2::{Group, TokenTree};
    ts.into_iter()
        .map(|t| match t {
            TokenTree::Ident(i) if i == "self" => {
                TokenTree::Ident(Ident::new(&this.to_string(), i.span()))
            }
            TokenTree::Group(g) => {
                let mut n = Group::new(g.delimiter(), rename_in_tokens(g.stream(), this));
                n.set_span(g.span());
                TokenTree::Group(n)
            }
            t => t,
        })
        .collect()
}

/// The names that appear as `match name { .. }` or `if let P = name` scrutinees.
fn match_scrutinees(b: &syn::Block) -> Vec<String> {
    use syn::visit::Visit;
    struct Finder(Vec<String>);
    impl<'ast> Visit<'ast> for Finder {
        fn visit_expr_match(&mut self, m: &'ast syn::ExprMatch) {
            let mut e = &*m.expr;
            while let syn::Expr::Paren(p) = e {
                e = &p.expr;
            }
            if let syn::Expr::Path(p) = e
                && let Some(i) = p.path.get_ident()
            {
                self.0.push(i.to_string());
            }
            syn::visit::visit_expr_match(self, m);
        }
        // `if let P = name { .. }` is a `match` too.
        fn visit_expr_let(&mut self, l: &'ast syn::ExprLet) {
            let mut e = &*l.expr;
            while let syn::Expr::Paren(p) = e {
                e = &p.expr;
            }
            if let syn::Expr::Path(p) = e
                && let Some(i) = p.path.get_ident()
            {
                self.0.push(i.to_string());
            }
            syn::visit::visit_expr_let(self, l);
        }
    }
    let mut f = Finder(Vec::new());
    f.visit_block(b);
    f.0
}
