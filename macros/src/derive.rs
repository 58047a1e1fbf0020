//! `#[derive(Tangent)]`: a struct is a tangent space when every field is.
//!
//! The impl is field-wise: `zero` of every field, `accumulate` and `scale`
//! of every field, `DIM` the sum of the fields' dimensions, and flattening
//! in declaration order with dotted names (`front_tyre.b`).

use proc_macro2::TokenStream;
use quote::quote;
use syn::{Data, DeriveInput, Fields, Index, Member};

pub fn expand(input: &DeriveInput) -> TokenStream {
    let name = &input.ident;
    // Const parameters (`struct Table<const N: usize>`) and type parameters
    // (`struct Car<T> { tyre: T, .. }`, a car generic over its tyre model)
    // are fine: the impl takes them too, each type bounded by `Tangent`.
    // Lifetime parameters are not.
    if input
        .generics
        .params
        .iter()
        .any(|p| matches!(p, syn::GenericParam::Lifetime(_)))
    {
        return syn::Error::new_spanned(
            &input.generics,
            "`#[derive(Tangent)]` supports const and type parameters, not lifetime parameters: \
             a tangent value owns its fields",
        )
        .to_compile_error();
    }
    let mut generics = input.generics.clone();
    for p in generics.params.iter_mut() {
        if let syn::GenericParam::Type(t) = p {
            t.bounds.push(syn::parse_quote!(::adrift::Tangent));
        }
    }
    let (impl_generics, ty_generics, where_clause) = generics.split_for_impl();
    let fields = match &input.data {
        Data::Struct(s) => &s.fields,
        Data::Enum(e) => return passive_enum(name, e),
        Data::Union(u) => {
            return syn::Error::new(u.union_token.span, "`#[derive(Tangent)]` needs a struct")
                .to_compile_error();
        }
    };
    let members: Vec<Member> = match fields {
        Fields::Named(n) => n
            .named
            .iter()
            .map(|f| Member::Named(f.ident.clone().expect("named")))
            .collect(),
        Fields::Unnamed(u) => (0..u.unnamed.len())
            .map(|i| Member::Unnamed(Index::from(i)))
            .collect(),
        Fields::Unit => vec![],
    };
    let tys: Vec<&syn::Type> = fields.iter().map(|f| &f.ty).collect();
    let mut errors = TokenStream::new();
    // A tangent is `Copy`: a heap field cannot be in it. Say what to do
    // instead of rustc's "`Vec<f64>: Tangent` is not satisfied".
    for t in &tys {
        if let syn::Type::Path(tp) = t
            && let Some(last) = tp.path.segments.last()
            && HEAP.contains(&last.ident.to_string().as_str())
        {
            errors.extend(
                syn::Error::new_spanned(
                    t,
                    format!(
                        "a `#[derive(Tangent)]` struct is `Copy`, so a `{}` field cannot be in \
                         it: hold a fixed-size array (`[f64; N]`, with a const parameter for any \
                         length), or pass the values as a slice argument beside the struct \
                         (`table: &[f64]`)",
                        last.ident
                    ),
                )
                .to_compile_error(),
            );
        }
    }
    if !errors.is_empty() {
        // (No impl: rustc's follow-on errors would bury the message.)
        return errors;
    }
    let ranges: Vec<TokenStream> = fields
        .iter()
        .map(|f| match field_range(f) {
            Ok(Some((lo, hi))) => {
                let t = &f.ty;
                quote!(out.extend((0..<#t as ::adrift::Tangent>::DIM).map(|_| ::std::option::Option::Some(((#lo) as f64, (#hi) as f64))));)
            }
            Ok(None) => {
                let t = &f.ty;
                quote!(<#t as ::adrift::Tangent>::ranges(out);)
            }
            Err(e) => {
                errors.extend(e.to_compile_error());
                TokenStream::new()
            }
        })
        .collect();
    let labels: Vec<String> = members
        .iter()
        .map(|m| match m {
            Member::Named(i) => i.to_string(),
            Member::Unnamed(i) => i.index.to_string(),
        })
        .collect();
    let ctor = |vals: Vec<TokenStream>| -> TokenStream {
        match fields {
            Fields::Named(_) => quote!(#name { #(#members: #vals),* }),
            Fields::Unnamed(_) => quote!(#name ( #(#vals),* )),
            Fields::Unit => quote!(#name),
        }
    };
    let zero = ctor(
        tys.iter()
            .map(|t| quote!(<#t as ::adrift::Tangent>::zero()))
            .collect(),
    );
    let read = ctor(
        tys.iter()
            .map(|t| {
                quote!({
                    let v = <#t as ::adrift::Tangent>::read_flat(&src[at..at + <#t as ::adrift::Tangent>::DIM]);
                    at += <#t as ::adrift::Tangent>::DIM;
                    v
                })
            })
            .collect(),
    );
    quote! {
        #[automatically_derived]
        impl #impl_generics ::adrift::Tangent for #name #ty_generics #where_clause {
            const DIM: usize = 0 #(+ <#tys as ::adrift::Tangent>::DIM)*;
            #[inline]
            fn zero() -> Self { #zero }
            #[inline]
            fn accumulate(&mut self, other: &Self) {
                #(::adrift::Tangent::accumulate(&mut self.#members, &other.#members);)*
            }
            #[inline]
            fn scale(&mut self, s: f64) {
                #(::adrift::Tangent::scale(&mut self.#members, s);)*
            }
            #[inline]
            fn dot(&self, other: &Self) -> f64 {
                0.0 #(+ ::adrift::Tangent::dot(&self.#members, &other.#members))*
            }
            fn write_flat(&self, out: &mut [f64]) {
                let mut at = 0usize;
                #(
                    ::adrift::Tangent::write_flat(&self.#members, &mut out[at..at + <#tys as ::adrift::Tangent>::DIM]);
                    at += <#tys as ::adrift::Tangent>::DIM;
                )*
                let _ = at;
            }
            #[allow(unused_assignments, unused_mut, unused_variables)]
            fn read_flat(src: &[f64]) -> Self {
                let mut at = 0usize;
                #read
            }
            fn names(prefix: &str, out: &mut ::std::vec::Vec<::std::string::String>) {
                #(
                    <#tys as ::adrift::Tangent>::names(&::adrift::__private::join(prefix, #labels), out);
                )*
            }
            fn assign_flat(&mut self, src: &[f64]) {
                let mut at = 0usize;
                #(
                    ::adrift::Tangent::assign_flat(&mut self.#members, &src[at..at + <#tys as ::adrift::Tangent>::DIM]);
                    at += <#tys as ::adrift::Tangent>::DIM;
                )*
                let _ = at;
            }
            #[allow(unused_variables)]
            fn ranges(out: &mut ::std::vec::Vec<::std::option::Option<(f64, f64)>>) {
                #(#ranges)*
            }
        }
        #errors
    }
}

/// A field's `#[tangent(range = lo..hi)]`: the range property checks draw
/// every scalar of the field from (`adrift::check::Property`).
fn field_range(f: &syn::Field) -> syn::Result<Option<(syn::Expr, syn::Expr)>> {
    let mut found = None;
    for a in f.attrs.iter().filter(|a| a.path().is_ident("tangent")) {
        a.parse_nested_meta(|m| {
            if !m.path.is_ident("range") {
                return Err(m.error(
                    "unknown option of `#[tangent(..)]`; supported: `range = lo..hi` (the range \
                     property checks draw this field's scalars from)",
                ));
            }
            let e: syn::Expr = m.value()?.parse()?;
            match e {
                syn::Expr::Range(syn::ExprRange {
                    start: Some(lo),
                    limits: syn::RangeLimits::HalfOpen(_),
                    end: Some(hi),
                    ..
                }) => {
                    found = Some((*lo, *hi));
                    Ok(())
                }
                other => Err(syn::Error::new_spanned(
                    other,
                    "`range` takes a half-open range with both ends: `range = 4.0..16.0`",
                )),
            }
        })?;
    }
    Ok(found)
}

/// A fieldless enum (a wheel's side, a tyre model's kind) is passive: no
/// slot, its first variant as the zero (see `adrift::Tangent`).
fn passive_enum(name: &syn::Ident, e: &syn::DataEnum) -> TokenStream {
    let Some(first) = e.variants.first() else {
        return syn::Error::new(
            e.enum_token.span,
            "`#[derive(Tangent)]` needs at least one variant (its first is the zero)",
        )
        .to_compile_error();
    };
    if let Some(v) = e
        .variants
        .iter()
        .find(|v| !matches!(v.fields, Fields::Unit))
    {
        return syn::Error::new_spanned(
            &v.fields,
            "`#[derive(Tangent)]` on an enum needs fieldless variants (a passive choice, no \
             derivative): a tangent of an enum with data would change its slots with its \
             variant, which flattening and `check::gradient` cannot represent. To differentiate \
             the payload, use a struct with a passive `kind` field and each model's parameters; \
             to only choose by it, pass the enum without `derive(Tangent)` and `match` on it \
             (its payloads are then constants)",
        )
        .to_compile_error();
    }
    let first = &first.ident;
    quote!(::adrift::__passive_tangent!(#name = #name::#first);)
}

/// Heap-owning types, which a `Copy` tangent cannot hold.
const HEAP: &[&str] = &[
    "Vec", "VecDeque", "String", "Box", "Rc", "Arc", "HashMap", "BTreeMap", "HashSet", "BTreeSet",
];
