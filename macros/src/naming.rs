//! Every generated name, in one place (as Tangent's `naming.py`).
//!
//! Companions: `f_jvp`, `f_vjp`, `f_pullback`, and the hidden `f::jvp_full`,
//! `f::pullback_full` that other differentiable functions call. Locals:
//! tangents `dot_x`, cotangents `bar_x`, temporaries `t1`, pullbacks `pb_t1`.
//! A generated local never takes a name that appears anywhere in the user's
//! function, so the expansion cannot capture or shadow the user's values.

use proc_macro2::Span;
use std::collections::HashSet;
use syn::visit::Visit;
use syn::{Ident, ItemFn};

pub fn jvp(f: &Ident) -> Ident {
    suffixed(f, "jvp")
}
pub fn vjp(f: &Ident) -> Ident {
    suffixed(f, "vjp")
}
pub fn pullback(f: &Ident) -> Ident {
    suffixed(f, "pullback")
}
/// The chain-rule companions live as associated functions of a hidden
/// braced struct named like the function (`pacejka::jvp_full`): a braced
/// struct occupies only the type namespace, so it sits beside `fn pacejka`,
/// and `use tyre::pacejka;` imports both, so calls from other modules and
/// crates find the companions without importing them by name.
pub fn jvp_full() -> Ident {
    Ident::new("jvp_full", Span::call_site())
}
pub fn pullback_full() -> Ident {
    Ident::new("pullback_full", Span::call_site())
}

/// In an `impl` (no struct can sit there), the chain-rule companions are
/// hidden associated functions beside the method: `Tyre::__fy_jvp_full`.
pub fn method_jvp_full(f: &Ident) -> Ident {
    hidden(f, "jvp_full")
}
pub fn method_pullback_full(f: &Ident) -> Ident {
    hidden(f, "pullback_full")
}

fn hidden(f: &Ident, s: &str) -> Ident {
    let base = f.to_string();
    let base = base.strip_prefix("r#").unwrap_or(&base);
    Ident::new(&format!("__{base}_{s}"), Span::call_site())
}

pub fn suffixed_pub(f: &Ident, s: &str) -> Ident {
    suffixed(f, s)
}

fn suffixed(f: &Ident, s: &str) -> Ident {
    let base = f.to_string();
    let base = base.strip_prefix("r#").unwrap_or(&base);
    Ident::new(&format!("{base}_{s}"), f.span())
}

/// Allocates local names that collide with nothing the user wrote.
pub struct Names {
    taken: HashSet<String>,
    temps: usize,
}

struct Collect<'a>(&'a mut HashSet<String>);

impl<'ast> Visit<'ast> for Collect<'_> {
    fn visit_ident(&mut self, i: &'ast Ident) {
        self.0.insert(i.to_string());
    }
}

impl Names {
    pub fn new(item: &ItemFn) -> Self {
        let mut taken = HashSet::new();
        Collect(&mut taken).visit_item_fn(item);
        Names { taken, temps: 0 }
    }

    /// `base` if no user or generated name has it, else `base_1`, `base_2`, ...
    pub fn fresh(&mut self, base: &str, span: Span) -> Ident {
        let base = base.replace("r#", "");
        let base = base.as_str();
        let mut cand = base.to_string();
        let mut k = 1;
        // A keyword (`in` from `r#in`) is not a name: take a suffixed one.
        while self.taken.contains(&cand) || syn::parse_str::<Ident>(&cand).is_err() {
            cand = format!("{base}_{k}");
            k += 1;
        }
        self.taken.insert(cand.clone());
        Ident::new(&cand, span)
    }

    /// Claims a user's name for its first binding; a later binding of the
    /// same name (shadowing) gets a fresh version.
    pub fn claim_user(&mut self, user: &Ident, claimed: &mut HashSet<String>) -> Ident {
        let s = user.to_string();
        if claimed.insert(s.clone()) {
            // (A name the body did not spell, from a desugaring, must be
            // taken too, or a later `fresh` would hand it out again.)
            self.taken.insert(s);
            user.clone()
        } else {
            let id = self.fresh(&s, user.span());
            claimed.insert(id.to_string());
            id
        }
    }

    pub fn temp(&mut self) -> Ident {
        self.temps += 1;
        let base = format!("t{}", self.temps);
        self.fresh(&base, Span::call_site())
    }

    pub fn dot(&mut self, primal: &Ident) -> Ident {
        self.fresh(&format!("dot_{primal}"), primal.span())
    }

    pub fn bar(&mut self, primal: &Ident) -> Ident {
        self.fresh(&format!("bar_{primal}"), primal.span())
    }

    pub fn pb(&mut self, primal: &Ident) -> Ident {
        self.fresh(&format!("pb_{primal}"), primal.span())
    }

    pub fn ct(&mut self, primal: &Ident) -> Ident {
        self.fresh(&format!("ct_{primal}"), primal.span())
    }
}
