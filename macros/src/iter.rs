//! Iterator chains over arrays, rewritten into the loops they mean before
//! lowering, so they are differentiated like the loops (and closures) an
//! engineer could have written instead:
//!
//! ```text
//! xs.iter().sum::<f64>()            { let mut acc = -0.0; for v in xs { acc += v; } acc }
//! xs.iter().product::<f64>()        { let mut acc = 1.0; for v in xs { acc *= v; } acc }
//! xs.iter().map(|v| e).sum::<f64>() { let f = |v| e; let mut acc = -0.0; for v in xs { acc += f(v); } acc }
//! xs.iter().map(f64::sin).sum()     (a function path is called by name: f64::sin(v))
//! xs.iter().fold(init, |a, v| e)    { let f = |a, v| e; let mut acc = init; for v in xs { acc = f(acc, v); } acc }
//! xs.map(|v| e)  (an array)         { let f = |v| e; let mut out = zeros; for (i, &v) in xs.iter().enumerate() { out[i] = f(v); } out }
//! ```
//!
//! (The zeros of `xs.map(..)` are `[T::zero(); N]` with `T` inferred from
//! the closure's result, so the element type may change: `wheels.map(|w| w.load)`.)
//!
//! (`into_iter()` and `&xs` likewise; the element type must be `f64` for
//! `sum` and `product`, as `-0.0` and `1.0` start them. A sum starts from
//! `-0.0`, as std's does, so that a sum of nothing or of negative zeros is
//! `-0.0` bit for bit: `atan2` tells the two zeros apart.)
//!
//! Longer chains ([`chain`]) become one index loop: a source (`xs.iter()`,
//! `xs.into_iter()`, a range `(a..b)`, or `xs.windows(k)`,
//! `xs.chunks_exact(k)` or `xs.chunks(k)` with a literal `k`, each item an
//! array of `k`; `chunks` of a length with a remainder, whose last chunk is
//! shorter, panics in the derivative code rather than read past it), zips (`.zip(ys.iter())`, `.zip(&ys)`), then the index adaptors
//! `.rev()`, `.skip(n)`, `.take(n)`, `.step_by(k)`, then any of `.map(f)`,
//! `.filter(p)` (a `continue`), `.enumerate()` (a counter of the items
//! that reach it), `.copied()` and `.cloned()`, and a terminal: `.sum()`,
//! `.product()`, `.fold(init, f)`, `.count()`, `.any(p)` and `.all(p)`
//! (decisions, with a `break`), `.position(p).unwrap_or(d)`,
//! `.find(p).unwrap_or(d)`, and `.max_by(cmp)` / `.min_by(cmp)` with
//! `.unwrap()`, `.expect(..)` or `.unwrap_or(d)`, for the comparators
//! `|a, b| a.total_cmp(b)`, `|a, b| a.partial_cmp(b).unwrap()` (either
//! way round) and `f64::total_cmp`. The items are values: a closure's reference
//! patterns (`|&x|`, `|&&x|`, `|(&a, &b)|`) and reference types are taken
//! off, as derefs (`*x`) are no-ops on them.

use crate::loops::strip;
use proc_macro2::TokenStream;
use quote::quote_spanned;
use syn::spanned::Spanned;
use syn::{Expr, ExprMethodCall};

/// The loop form of `m`, if it is one of the chains above.
pub(crate) fn desugar(m: &ExprMethodCall) -> Option<Expr> {
    if let Some(e) = chain(m) {
        return Some(e);
    }
    let span = m.method.span();
    let name = m.method.to_string();
    let (arr, map) = match name.as_str() {
        "sum" | "product" if m.args.is_empty() => match &*m.receiver {
            Expr::MethodCall(inner) if inner.method == "map" && inner.args.len() == 1 => {
                (array_of(&inner.receiver)?, Some(&inner.args[0]))
            }
            r => (array_of(r)?, None),
        },
        "fold" if m.args.len() == 2 => {
            let (init, f) = (&m.args[0], &m.args[1]);
            let arr = array_of(&m.receiver)?;
            let (def, call) = callee(f);
            return Some(syn::parse_quote_spanned! {span=> {
                let __adrift_arr = #arr;
                #def
                let mut __adrift_acc = #init;
                for __adrift_v in __adrift_arr {
                    __adrift_acc = #call(__adrift_acc, __adrift_v);
                }
                __adrift_acc
            }});
        }
        "map" if m.args.len() == 1 && array_of(&m.receiver).is_none() => {
            let arr = &m.receiver;
            let (def, call) = callee(&m.args[0]);
            return Some(syn::parse_quote_spanned! {span=> {
                let __adrift_arr = #arr;
                #def
                let mut __adrift_out = ::adrift::__private::zero_array_like(&__adrift_arr);
                for (__adrift_i, &__adrift_v) in __adrift_arr.iter().enumerate() {
                    __adrift_out[__adrift_i] = #call(__adrift_v);
                }
                __adrift_out
            }});
        }
        _ => return None,
    };
    let (start, op) = if name == "sum" {
        (quote_spanned!(span=> -0.0), quote_spanned!(span=> +=))
    } else {
        (quote_spanned!(span=> 1.0), quote_spanned!(span=> *=))
    };
    let (def, elem) = match map {
        Some(f) => {
            let (def, call) = callee(f);
            (def, quote_spanned!(span=> #call(__adrift_v)))
        }
        None => (quote_spanned!(span=>), quote_spanned!(span=> __adrift_v)),
    };
    Some(syn::parse_quote_spanned! {span=> {
        let __adrift_arr = #arr;
        #def
        let mut __adrift_acc = #start;
        for __adrift_v in __adrift_arr {
            __adrift_acc #op #elem;
        }
        __adrift_acc
    }})
}

/// How the chain calls `f`: a closure is bound first (and inlined at the
/// call); a function path (`f64::sin`, a `#[differentiable]` helper) is
/// called by name.
fn callee(f: &Expr) -> (proc_macro2::TokenStream, proc_macro2::TokenStream) {
    match f {
        Expr::Path(p) => (quote_spanned!(f.span()=>), quote_spanned!(f.span()=> #p)),
        f => (
            quote_spanned!(f.span()=> let __adrift_f = #f;),
            quote_spanned!(f.span()=> __adrift_f),
        ),
    }
}

/// `xs` of `xs.iter()`, `xs.into_iter()`.
fn array_of(e: &Expr) -> Option<&Expr> {
    match e {
        Expr::MethodCall(m)
            if (m.method == "iter" || m.method == "into_iter") && m.args.is_empty() =>
        {
            Some(&m.receiver)
        }
        _ => None,
    }
}

/// An iterator chain's terminal: what the loop accumulates.
enum Terminal<'a> {
    Sum,
    Product,
    Fold(&'a Expr, &'a Expr),
    Count,
    /// `.collect()` into a `Vec` (of the type its turbofish names, if any).
    Collect(Option<&'a syn::Type>),
    Any(&'a Expr),
    All(&'a Expr),
    /// `.position(p).unwrap_or(d)`, `.find(p).unwrap_or(d)`.
    PositionOr(&'a Expr, &'a Expr),
    FindOr(&'a Expr, &'a Expr),
    /// `.max_by(cmp)` / `.min_by(cmp)` (`max` true for `max_by`), then
    /// `.unwrap()` / `.expect(..)` (`None`) or `.unwrap_or(d)`; `cmp` as
    /// its two operands' comparison, `(first, second, call)`.
    Extreme {
        max: bool,
        cmp: Comparator,
        or: Option<&'a Expr>,
    },
}

/// A comparator `|a, b| a.total_cmp(b)` (or `partial_cmp(..).unwrap()`,
/// either way round, or `f64::total_cmp`): the method, and whether it
/// compares `b` with `a`.
pub(crate) struct Comparator {
    call: TokenStream,
    reversed: bool,
}

/// `e` without an `Option`'s `.copied()` / `.cloned()` (`xs.iter().max_by(..).copied()`:
/// the items are values here already).
pub(crate) fn option_copied(e: &Expr) -> &Expr {
    match strip(e) {
        Expr::MethodCall(c)
            if c.args.is_empty() && (c.method == "copied" || c.method == "cloned") =>
        {
            strip(&c.receiver)
        }
        e => e,
    }
}

/// The comparator of `max_by(f)` when it is one of the forms above.
pub(crate) fn comparator(f: &Expr) -> Option<Comparator> {
    let f = strip(f);
    if let Expr::Path(p) = f {
        let segs: Vec<String> = p
            .path
            .segments
            .iter()
            .map(|s| s.ident.to_string())
            .collect();
        return (segs == ["f64", "total_cmp"]).then(|| Comparator {
            call: quote::quote!(total_cmp),
            reversed: false,
        });
    }
    let Expr::Closure(c) = f else { return None };
    if c.inputs.len() != 2 {
        return None;
    }
    fn name(p: &syn::Pat) -> Option<String> {
        match p {
            syn::Pat::Ident(i) => Some(i.ident.to_string()),
            syn::Pat::Reference(r) => name(&r.pat),
            syn::Pat::Type(t) => name(&t.pat),
            _ => None,
        }
    }
    fn operand(e: &Expr) -> Option<String> {
        match strip(e) {
            Expr::Path(p) => p.path.get_ident().map(|i| i.to_string()),
            Expr::Unary(u) if matches!(u.op, syn::UnOp::Deref(_)) => operand(&u.expr),
            Expr::Reference(r) => operand(&r.expr),
            _ => None,
        }
    }
    let (a, b) = (name(&c.inputs[0])?, name(&c.inputs[1])?);
    let mut body = strip(&c.body);
    if let Expr::Block(bl) = body
        && bl.block.stmts.len() == 1
        && let syn::Stmt::Expr(e, None) = &bl.block.stmts[0]
    {
        body = strip(e);
    }
    let Expr::MethodCall(m) = body else {
        return None;
    };
    let (m, call) = match m.method.to_string().as_str() {
        "total_cmp" => (m, quote::quote!(total_cmp)),
        "unwrap" | "expect" => match strip(&m.receiver) {
            Expr::MethodCall(inner) if inner.method == "partial_cmp" => {
                (inner, quote::quote!(partial_cmp))
            }
            _ => return None,
        },
        _ => return None,
    };
    if m.args.len() != 1 {
        return None;
    }
    let (x, y) = (operand(&m.receiver)?, operand(&m.args[0])?);
    let reversed = if (x.as_str(), y.as_str()) == (a.as_str(), b.as_str()) {
        false
    } else if (x.as_str(), y.as_str()) == (b.as_str(), a.as_str()) {
        true
    } else {
        return None;
    };
    Some(Comparator { call, reversed })
}

/// A stage after the source and its index adaptors.
enum Stage<'a> {
    Map(&'a Expr),
    Filter(&'a Expr),
    Enumerate,
}

/// Where the items come from.
enum Source<'a> {
    /// Arrays read at the loop's index (zipped: several, as nested pairs).
    Arrays(Vec<&'a Expr>),
    /// `xs.windows(k)`: `k` elements from the index on, as an array; with
    /// `Chunks`, every `k`-th such window (`chunks_exact(k)`, and `chunks(k)`
    /// of a length that is a multiple of `k`).
    Windows(&'a Expr, usize, Chunks, Vec<&'a Expr>),
    /// The integers of a range.
    Range(&'a Expr),
}

/// How a window source steps.
#[derive(Clone, Copy, PartialEq)]
enum Chunks {
    /// `windows(k)`: every index.
    No,
    /// `chunks_exact(k)`: every `k`-th, the remainder left out as std does.
    Exact,
    /// `chunks(k)`: the same, where a remainder (a shorter last chunk,
    /// which no array can stand for) is refused at run time.
    Whole,
}

/// The loop form of a longer chain (module docs), or `None` for a chain
/// the simple forms above take (or none at all).
fn chain(m: &ExprMethodCall) -> Option<Expr> {
    let span = m.method.span();
    let name = m.method.to_string();
    // The terminal.
    let (terminal, mut rest): (Terminal, &Expr) = match name.as_str() {
        "sum" if m.args.is_empty() => (Terminal::Sum, &m.receiver),
        "product" if m.args.is_empty() => (Terminal::Product, &m.receiver),
        "fold" if m.args.len() == 2 => (Terminal::Fold(&m.args[0], &m.args[1]), &m.receiver),
        "count" if m.args.is_empty() => (Terminal::Count, &m.receiver),
        "collect" if m.args.is_empty() => {
            let ty = match &m.turbofish {
                Some(t) if t.args.len() == 1 => match &t.args[0] {
                    syn::GenericArgument::Type(ty) => Some(ty),
                    _ => None,
                },
                _ => None,
            };
            (Terminal::Collect(ty), &m.receiver)
        }
        "any" if m.args.len() == 1 => (Terminal::Any(&m.args[0]), &m.receiver),
        "all" if m.args.len() == 1 => (Terminal::All(&m.args[0]), &m.receiver),
        "unwrap" | "expect" | "unwrap_or"
            if matches!(option_copied(&m.receiver), Expr::MethodCall(inner)
                if inner.args.len() == 1
                    && (inner.method == "max_by" || inner.method == "min_by")) =>
        {
            let Expr::MethodCall(inner) = option_copied(&m.receiver) else {
                unreachable!("matched above")
            };
            let or = (name == "unwrap_or").then(|| &m.args[0]);
            if name == "unwrap_or" && m.args.len() != 1 {
                return None;
            }
            let cmp = comparator(&inner.args[0])?;
            (
                Terminal::Extreme {
                    max: inner.method == "max_by",
                    cmp,
                    or,
                },
                &inner.receiver,
            )
        }
        "unwrap_or" if m.args.len() == 1 => match strip(&m.receiver) {
            Expr::MethodCall(inner) if inner.args.len() == 1 && inner.method == "position" => (
                Terminal::PositionOr(&inner.args[0], &m.args[0]),
                &inner.receiver,
            ),
            Expr::MethodCall(inner) if inner.args.len() == 1 && inner.method == "find" => (
                Terminal::FindOr(&inner.args[0], &m.args[0]),
                &inner.receiver,
            ),
            _ => return None,
        },
        _ => return None,
    };
    // The stages, outermost first, down to the index adaptors.
    let mut stages = Vec::new();
    let mut copied = false;
    while let Expr::MethodCall(c) = strip(rest) {
        let stage = match (c.method.to_string().as_str(), c.args.len()) {
            ("map", 1) => Stage::Map(&c.args[0]),
            ("filter", 1) => Stage::Filter(&c.args[0]),
            ("enumerate", 0) => Stage::Enumerate,
            ("copied" | "cloned", 0) => {
                copied = true;
                rest = &c.receiver;
                continue;
            }
            _ => break,
        };
        stages.push(stage);
        rest = &c.receiver;
    }
    stages.reverse();
    let (index, inner) = index_adaptors(rest);
    rest = inner;
    // `.enumerate()` before the index adaptors counts from the array's
    // start: the item's own index.
    let mut indexed = false;
    if let Expr::MethodCall(c) = strip(rest)
        && c.method == "enumerate"
        && c.args.is_empty()
    {
        indexed = true;
        rest = &c.receiver;
    }
    // (A range's items are not its positions.)
    if indexed && matches!(strip(rest), Expr::Range(_)) {
        return None;
    }
    // The zips and the source.
    let mut zipped = Vec::new();
    while let Expr::MethodCall(c) = strip(rest) {
        if c.method != "zip" || c.args.len() != 1 {
            break;
        }
        zipped.push(array_arg(&c.args[0])?);
        rest = &c.receiver;
    }
    zipped.reverse();
    let source = match strip(rest) {
        Expr::Range(_) if zipped.is_empty() => Source::Range(rest),
        Expr::MethodCall(c)
            if ["windows", "chunks", "chunks_exact"].contains(&c.method.to_string().as_str())
                && c.args.len() == 1 =>
        {
            let Expr::Lit(syn::ExprLit {
                lit: syn::Lit::Int(k),
                ..
            }) = strip(&c.args[0])
            else {
                return None;
            };
            let chunks = match c.method.to_string().as_str() {
                "windows" => Chunks::No,
                "chunks_exact" => Chunks::Exact,
                _ => Chunks::Whole,
            };
            let k: usize = k.base10_parse().ok()?;
            if k == 0 {
                return None;
            }
            Source::Windows(&c.receiver, k, chunks, std::mem::take(&mut zipped))
        }
        e => {
            let first = array_of(e)?;
            let mut all = vec![first];
            all.extend(zipped);
            Source::Arrays(all)
        }
    };
    // The simple chains keep their own forms (and their loops' storage).
    let simple = stages.len() <= 1
        && !copied
        && index.is_empty()
        && matches!(&source, Source::Arrays(a) if a.len() == 1)
        && matches!(
            terminal,
            Terminal::Sum | Terminal::Product | Terminal::Fold(..)
        )
        && stages.iter().all(|s| matches!(s, Stage::Map(_)))
        && (stages.is_empty() || !matches!(terminal, Terminal::Fold(..)));
    if simple {
        return None;
    }
    // The loop's range and its item at each index.
    let mut binds = TokenStream::new();
    let (range, item) = match &source {
        Source::Range(r) => (quote_spanned!(span=> #r), quote_spanned!(span=> __adrift_k)),
        Source::Arrays(arrays) => {
            let names: Vec<syn::Ident> = (0..arrays.len())
                .map(|i| quote::format_ident!("__adrift_a{}", i, span = span))
                .collect();
            for (n, a) in names.iter().zip(arrays) {
                binds.extend(quote_spanned!(span=> let #n = #a;));
            }
            let first = &names[0];
            let mut len = quote_spanned!(span=> #first.len());
            for n in &names[1..] {
                len = quote_spanned!(span=> #len.min(#n.len()));
            }
            // `a.zip(b).zip(c)` yields `((a, b), c)`.
            let mut item = quote_spanned!(span=> #first[__adrift_k]);
            for n in &names[1..] {
                item = quote_spanned!(span=> (#item, #n[__adrift_k]));
            }
            (quote_spanned!(span=> (0..#len)), item)
        }
        Source::Windows(a, k, chunks, zipped) => {
            binds.extend(quote_spanned!(span=> let __adrift_a0 = #a;));
            let (elems, mut n): (Vec<TokenStream>, TokenStream) = match chunks {
                Chunks::No => (
                    (0..*k)
                        .map(|j| quote_spanned!(span=> __adrift_a0[__adrift_k + #j]))
                        .collect(),
                    quote_spanned!(span=> (__adrift_a0.len() + 1).saturating_sub(#k)),
                ),
                _ => (
                    (0..*k)
                        .map(|j| quote_spanned!(span=> __adrift_a0[__adrift_k * #k + #j]))
                        .collect(),
                    if *chunks == Chunks::Whole {
                        // (A plain call in a loop bound runs in every companion.)
                        quote_spanned!(span=> ::adrift::__private::whole_chunks(__adrift_a0.len(), #k))
                    } else {
                        quote_spanned!(span=> __adrift_a0.len() / #k)
                    },
                ),
            };
            // Zipped arrays after the windows: `((w, b), c)`, as std nests them.
            let mut item = quote_spanned!(span=> [#(#elems),*]);
            for (i, z) in zipped.iter().enumerate() {
                let name = quote::format_ident!("__adrift_a{}", i + 1, span = span);
                binds.extend(quote_spanned!(span=> let #name = #z;));
                n = quote_spanned!(span=> (#n).min(#name.len()));
                item = quote_spanned!(span=> (#item, #name[__adrift_k]));
            }
            (quote_spanned!(span=> (0..#n)), item)
        }
    };
    let mut range = range;
    for c in &index {
        let (meth, args) = (&c.method, &c.args);
        range = quote_spanned!(span=> (#range).#meth(#args));
    }
    // The closures, bound once before the loop.
    let mut count = 0usize;
    let mut bind = |f: &Expr, binds: &mut TokenStream| -> TokenStream {
        let f = value_params(f);
        match f {
            Expr::Path(p) => quote_spanned!(span=> #p),
            f => {
                let n = quote::format_ident!("__adrift_f{}", count, span = span);
                count += 1;
                binds.extend(quote_spanned!(f.span()=> let #n = #f;));
                quote_spanned!(span=> #n)
            }
        }
    };
    let item = if indexed {
        quote_spanned!(span=> (__adrift_k, #item))
    } else {
        item
    };
    let mut body = quote_spanned!(span=> let __adrift_v = #item;);
    let mut counter = false;
    for st in &stages {
        body.extend(match st {
            Stage::Map(f) => {
                let f = bind(f, &mut binds);
                quote_spanned!(span=> let __adrift_v = #f(__adrift_v);)
            }
            Stage::Filter(p) => {
                let p = bind(p, &mut binds);
                quote_spanned!(span=> if !(#p(__adrift_v)) { continue; })
            }
            Stage::Enumerate => {
                counter = true;
                quote_spanned!(span=> let __adrift_v = (__adrift_n, __adrift_v); __adrift_n += 1;)
            }
        });
    }
    let (init, step) = match &terminal {
        Terminal::Sum => (
            quote_spanned!(span=> -0.0),
            quote_spanned!(span=> __adrift_acc += __adrift_v;),
        ),
        Terminal::Product => (
            quote_spanned!(span=> 1.0),
            quote_spanned!(span=> __adrift_acc *= __adrift_v;),
        ),
        Terminal::Fold(init, f) => {
            let f = bind(f, &mut binds);
            (
                (quote_spanned!(span=> #init)),
                quote_spanned!(span=> __adrift_acc = #f(__adrift_acc, __adrift_v);),
            )
        }
        Terminal::Count => (
            quote_spanned!(span=> 0usize),
            quote_spanned!(span=> __adrift_acc += 1;),
        ),
        Terminal::Collect(_) => (
            quote_spanned!(span=> ::std::vec::Vec::new()),
            quote_spanned!(span=> __adrift_acc.push(__adrift_v);),
        ),
        Terminal::Any(p) => {
            let p = bind(p, &mut binds);
            (
                quote_spanned!(span=> false),
                quote_spanned!(span=> if #p(__adrift_v) { __adrift_acc = true; break; }),
            )
        }
        Terminal::All(p) => {
            let p = bind(p, &mut binds);
            (
                quote_spanned!(span=> true),
                quote_spanned!(span=> if !(#p(__adrift_v)) { __adrift_acc = false; break; }),
            )
        }
        Terminal::PositionOr(p, d) => {
            let p = bind(p, &mut binds);
            binds.extend(quote_spanned!(span=> let mut __adrift_m = 0usize;));
            (
                quote_spanned!(span=> #d),
                quote_spanned!(span=> if #p(__adrift_v) { __adrift_acc = __adrift_m; break; } __adrift_m += 1;),
            )
        }
        Terminal::FindOr(p, d) => {
            let p = bind(p, &mut binds);
            (
                quote_spanned!(span=> #d),
                quote_spanned!(span=> if #p(__adrift_v) { __adrift_acc = __adrift_v; break; }),
            )
        }
        // std's own choice among equals: `max_by` keeps the last maximum
        // (it takes the item unless the best so far compares greater),
        // `min_by` the first minimum (only an item the best compares
        // greater than replaces it).
        Terminal::Extreme { max, cmp, or } => {
            let call = &cmp.call;
            let (x, y) = if cmp.reversed {
                (
                    quote_spanned!(span=> __adrift_v),
                    quote_spanned!(span=> __adrift_acc),
                )
            } else {
                (
                    quote_spanned!(span=> __adrift_acc),
                    quote_spanned!(span=> __adrift_v),
                )
            };
            let ord = if call.to_string() == "partial_cmp" {
                quote_spanned!(span=> #x.partial_cmp(&#y).unwrap())
            } else {
                quote_spanned!(span=> #x.#call(&#y))
            };
            let greater = quote_spanned!(span=> #ord == ::core::cmp::Ordering::Greater);
            let take = if *max {
                quote_spanned!(span=> !(#greater))
            } else {
                quote_spanned!(span=> #greater)
            };
            binds.extend(quote_spanned!(span=> let mut __adrift_none = true;));
            let init = match or {
                Some(d) => quote_spanned!(span=> #d),
                None => quote_spanned!(span=> 0.0),
            };
            (
                init,
                quote_spanned!(span=> if __adrift_none || #take { __adrift_acc = __adrift_v; } __adrift_none = false;),
            )
        }
    };
    let after = match &terminal {
        Terminal::Extreme { or: None, max, .. } => {
            // (A plain call in a typed `let` runs in every companion, where
            // an `assert!` would be the primal's alone.)
            quote_spanned!(span=> let __adrift_some: usize = ::adrift::__private::nonempty(__adrift_none, #max);)
        }
        _ => TokenStream::new(),
    };
    if counter {
        binds.extend(quote_spanned!(span=> let mut __adrift_n = 0usize;));
    }
    body.extend(step);
    // (`collect::<Vec<[f64; 2]>>()` names the element type of the `Vec`;
    // a `_` leaves it to the `let`, or `f64`.)
    let acc_ty = match &terminal {
        Terminal::Collect(Some(t))
            if !quote::ToTokens::to_token_stream(t)
                .to_string()
                .contains('_') =>
        {
            quote_spanned!(span=> : #t)
        }
        _ => TokenStream::new(),
    };
    let ts = quote_spanned! {span=> {
        #binds
        let mut __adrift_acc #acc_ty = #init;
        for __adrift_k in #range {
            #body
        }
        #after
        __adrift_acc
    }};
    syn::parse2(ts).ok()
}

/// `ys` of `.zip(ys.iter())`, `.zip(&ys)`, `.zip(ys)`.
fn array_arg(e: &Expr) -> Option<&Expr> {
    match strip(e) {
        Expr::Reference(r) => Some(&r.expr),
        e => array_of(e).or(Some(e)),
    }
}

/// `.rev()`, `.skip(n)`, `.take(n)` or `.step_by(k)`: picks indices.
pub(crate) fn is_index_adaptor(m: &ExprMethodCall) -> bool {
    let n = m.method.to_string();
    n == "rev" && m.args.is_empty()
        || matches!(n.as_str(), "skip" | "take" | "step_by") && m.args.len() == 1
}

/// The index adaptors at the outside of `e`, innermost first, and what
/// they adapt.
pub(crate) fn index_adaptors(e: &Expr) -> (Vec<&ExprMethodCall>, &Expr) {
    let mut found = Vec::new();
    let mut rest = e;
    while let Expr::MethodCall(m) = strip(rest) {
        if !is_index_adaptor(m) {
            break;
        }
        found.push(m);
        rest = &m.receiver;
    }
    found.reverse();
    (found, strip(rest))
}

/// A closure taking its items by value: reference patterns (`&x`, `&&x`,
/// `(&a, &b)`) and reference types (`&f64`) taken off its parameters.
fn value_params(f: &Expr) -> Expr {
    let Expr::Closure(c) = strip(f) else {
        return f.clone();
    };
    let mut c = c.clone();
    for p in c.inputs.iter_mut() {
        *p = by_value(p.clone());
    }
    Expr::Closure(c)
}

fn by_value(p: syn::Pat) -> syn::Pat {
    match p {
        syn::Pat::Reference(r) => by_value(*r.pat),
        syn::Pat::Tuple(mut t) => {
            t.elems = t.elems.into_iter().map(by_value).collect();
            syn::Pat::Tuple(t)
        }
        syn::Pat::Type(mut t) => {
            t.pat = Box::new(by_value(*t.pat));
            let mut ty = (*t.ty).clone();
            while let syn::Type::Reference(r) = ty {
                ty = *r.elem;
            }
            t.ty = Box::new(ty);
            syn::Pat::Type(t)
        }
        p => p,
    }
}

/// `CHAIN.for_each(|p| body);` as the loop it means, `for p in CHAIN { body }`
/// (the closure's reference patterns taken off, as for the other
/// closures); `None` when no statement has that form. A body with a
/// `return` (the closure's, a `continue` of the loop) is left as it is.
pub(crate) fn for_each_loops(stmts: &[syn::Stmt]) -> Option<Vec<syn::Stmt>> {
    let mut changed = false;
    let out = stmts
        .iter()
        .map(|s| match s {
            syn::Stmt::Expr(Expr::MethodCall(m), Some(semi))
                if m.method == "for_each" && m.args.len() == 1 =>
            {
                match for_each_loop(m) {
                    Some(l) => {
                        changed = true;
                        syn::Stmt::Expr(l, Some(*semi))
                    }
                    None => s.clone(),
                }
            }
            _ => s.clone(),
        })
        .collect();
    changed.then_some(out)
}

fn for_each_loop(m: &ExprMethodCall) -> Option<Expr> {
    let Expr::Closure(c) = strip(&m.args[0]) else {
        return None;
    };
    if c.inputs.len() != 1 || crate::lower::expr_contains_return(&c.body) {
        return None;
    }
    let pat = by_value(c.inputs[0].clone());
    let source = &m.receiver;
    let body = match &*c.body {
        Expr::Block(b) => b.block.clone(),
        e => syn::parse_quote!({ #e; }),
    };
    Some(syn::parse_quote_spanned!(m.method.span()=> for #pat in #source #body))
}
