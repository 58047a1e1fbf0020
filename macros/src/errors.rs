//! Error collection: every problem in one compile (as serde_derive's `Ctxt`).
//!
//! Lowering does not stop at the first unsupported construct; it records a
//! `syn::Error` at the offending span and carries on, so a user sees every
//! problem of a function at once.

use proc_macro2::Span;
use std::fmt::Display;

#[derive(Default)]
pub struct Errors {
    errs: Vec<syn::Error>,
}

impl Errors {
    pub fn push(&mut self, span: Span, msg: impl Display) {
        self.errs.push(syn::Error::new(span, msg));
    }

    pub fn push_spanned(&mut self, tokens: impl quote::ToTokens, msg: impl Display) {
        self.errs.push(syn::Error::new_spanned(tokens, msg));
    }

    pub fn extend(&mut self, err: syn::Error) {
        self.errs.push(err);
    }

    pub fn is_empty(&self) -> bool {
        self.errs.is_empty()
    }

    /// How many errors so far (to tell whether a step added one).
    pub fn len(&self) -> usize {
        self.errs.len()
    }

    /// All collected errors as one `syn::Error` (whose `to_compile_error`
    /// emits one `compile_error!` per entry), or `None`.
    pub fn combined(self) -> Option<syn::Error> {
        let mut iter = self.errs.into_iter();
        let mut first = iter.next()?;
        for e in iter {
            first.combine(e);
        }
        Some(first)
    }
}
