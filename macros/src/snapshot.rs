//! The expansion of the Pacejka tyre function, checked in as
//! `macros/snapshots/pacejka.expanded.rs` so that a reader can see what the
//! macro writes and a change to it shows up in review. Re-bless with
//! `ADRIFT_BLESS=1 cargo test -p adrift-macros`.

use quote::quote;

#[test]
fn pacejka_expansion() {
    let item = quote! {
        /// Lateral force of the simple magic formula.
        pub fn pacejka(alpha: f64, fz: f64, t: &Tyre) -> f64 {
            let x = t.b * alpha;
            -t.mu * fz * (t.c * (x - t.e * (x - x.atan())).atan()).sin()
        }
    };
    let out = crate::expand(quote!(), item);
    let file: syn::File = syn::parse2(out).expect("the expansion parses as a file");
    let pretty = prettyplease::unparse(&file);
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/snapshots/pacejka.expanded.rs");
    if std::env::var_os("ADRIFT_BLESS").is_some() {
        std::fs::write(path, &pretty).expect("write snapshot");
        return;
    }
    let want = std::fs::read_to_string(path).unwrap_or_default();
    assert!(
        want == pretty,
        "the expansion changed; review it and re-bless with ADRIFT_BLESS=1.\n--- new expansion ---\n{pretty}"
    );
}
