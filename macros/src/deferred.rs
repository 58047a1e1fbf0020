//! A deferred `let`: `let y;` (or `let y: f64;`) followed by an `if` or a
//! `match` that assigns `y` as the last thing in every arm is rewritten to
//! the binding it means,
//!
//! ```text
//! let mu;                              let mu = if wet {
//! if wet {                                 let film = depth / 1e-3;
//!     let film = depth / 1e-3;   ==>       0.9 - 0.3 * film.tanh()
//!     mu = 0.9 - 0.3 * film.tanh();    } else {
//! } else {                                 1.0
//!     mu = 1.0;                        };
//! }
//! ```
//!
//! Every arm must assign it (an `if` used as a value cannot `return` or
//! `break` out of an arm). A `let y;` of any other form stays refused
//! (lower.rs says to bind the value where it is computed).

use syn::{Expr, Stmt};

/// The statements with every deferred `let` merged into its `if`/`match`.
pub fn merge(stmts: &[Stmt]) -> Option<Vec<Stmt>> {
    let mut out = Vec::with_capacity(stmts.len());
    let mut changed = false;
    let mut i = 0;
    while i < stmts.len() {
        if let Stmt::Local(local) = &stmts[i]
            && local.init.is_none()
            && let Some(next) = stmts.get(i + 1)
            && let Some(merged) = merged(local, next)
        {
            out.push(merged);
            changed = true;
            i += 2;
            continue;
        }
        out.push(stmts[i].clone());
        i += 1;
    }
    changed.then_some(out)
}

fn merged(local: &syn::Local, next: &Stmt) -> Option<Stmt> {
    let name = match &local.pat {
        syn::Pat::Ident(pi) => &pi.ident,
        syn::Pat::Type(pt) => match &*pt.pat {
            syn::Pat::Ident(pi) => &pi.ident,
            _ => return None,
        },
        _ => return None,
    };
    let Stmt::Expr(e, _) = next else {
        return None;
    };
    let value = match e {
        Expr::If(i) => Expr::If(if_arms(i, name)?),
        Expr::Match(m) => {
            let mut m = m.clone();
            for arm in &mut m.arms {
                *arm.body = arm_value(&arm.body, name)?;
            }
            Expr::Match(m)
        }
        _ => return None,
    };
    let mut local = local.clone();
    // (`let mut y;` keeps its `mut`: later assignments stay assignments.)
    local.init = Some(syn::LocalInit {
        eq_token: Default::default(),
        expr: Box::new(value),
        diverge: None,
    });
    Some(Stmt::Local(local))
}

/// An `if` whose every branch ends by assigning `name`, as the `if` of
/// those values; `None` for an `if` without `else`.
fn if_arms(i: &syn::ExprIf, name: &syn::Ident) -> Option<syn::ExprIf> {
    let mut i = i.clone();
    i.then_branch = block_value(&i.then_branch, name)?;
    let (_, els) = i.else_branch.as_mut()?;
    **els = match &**els {
        Expr::If(inner) => Expr::If(if_arms(inner, name)?),
        Expr::Block(b) => Expr::Block(syn::ExprBlock {
            block: block_value(&b.block, name)?,
            ..b.clone()
        }),
        _ => return None,
    };
    Some(i)
}

/// A match arm's body as the value it assigns.
fn arm_value(body: &Expr, name: &syn::Ident) -> Option<Expr> {
    match body {
        Expr::Block(b) => Some(Expr::Block(syn::ExprBlock {
            block: block_value(&b.block, name)?,
            ..b.clone()
        })),
        Expr::Assign(a) if is_name(&a.left, name) && !mentions(&a.right, name) => {
            Some((*a.right).clone())
        }
        _ => None,
    }
}

/// A block ending in `name = e;` as the block ending in `e`. `name` may not
/// appear anywhere else in it.
fn block_value(b: &syn::Block, name: &syn::Ident) -> Option<syn::Block> {
    let (last, rest) = b.stmts.split_last()?;
    if rest.iter().any(|s| mentions(s, name)) {
        return None;
    }
    let mut b = b.clone();
    let value = match last {
        Stmt::Expr(Expr::Assign(a), _) if is_name(&a.left, name) && !mentions(&a.right, name) => {
            (*a.right).clone()
        }
        _ => return None,
    };
    let n = b.stmts.len();
    b.stmts[n - 1] = Stmt::Expr(value, None);
    Some(b)
}

fn is_name(e: &Expr, name: &syn::Ident) -> bool {
    matches!(e, Expr::Path(p) if p.path.is_ident(name))
}

/// Whether `name` appears anywhere in the tokens of `t`.
fn mentions(t: &impl quote::ToTokens, name: &syn::Ident) -> bool {
    fn walk(ts: proc_macro2::TokenStream, name: &syn::Ident) -> bool {
        ts.into_iter().any(|tt| match tt {
            proc_macro2::TokenTree::Ident(i) => i == *name,
            proc_macro2::TokenTree::Group(g) => walk(g.stream(), name),
            _ => false,
        })
    }
    walk(t.to_token_stream(), name)
}
