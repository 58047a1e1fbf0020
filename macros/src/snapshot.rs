//! Expansions checked in under `macros/snapshots/`, so that a reader can see
//! what the macro writes and a change to it shows up in review: the Pacejka
//! tyre function (straight-line code), a function with a branch and a
//! loop, and the property test `check(..)` writes. Re-bless with `ADRIFT_BLESS=1 cargo test -p adrift-macros`.

use proc_macro2::TokenStream;
use quote::quote;

#[test]
fn pacejka_expansion() {
    snapshot(
        "pacejka",
        quote! {
            /// Lateral force of the simple magic formula.
            pub fn pacejka(alpha: f64, fz: f64, t: &Tyre) -> f64 {
                let x = t.b * alpha;
                -t.mu * fz * (t.c * (x - t.e * (x - x.atan())).atan()).sin()
            }
        },
    );
}

#[test]
fn control_flow_expansion() {
    snapshot(
        "control_flow",
        quote! {
            /// A clamped, damped sum over the elements.
            pub fn damped_sum(x: [f64; 3], k: f64) -> f64 {
                let mut s = 0.0;
                for v in x {
                    if v > 0.0 {
                        s = s * k + v.sin();
                    } else {
                        s -= v;
                    }
                }
                s
            }
        },
    );
}

#[test]
fn check_expansion() {
    snapshot_with(
        "check",
        quote!(check(v = 1.0..60.0, car = Car::SEDAN, gear = 3)),
        quote! {
            /// Drag and rolling resistance in a gear.
            pub fn resistance(v: f64, car: &Car, gear: usize) -> f64 {
                car.cd * v * v + car.crr * gear as f64
            }
        },
    );
}

fn snapshot(name: &str, item: TokenStream) {
    snapshot_with(name, quote!(), item);
}

fn snapshot_with(name: &str, attr: TokenStream, item: TokenStream) {
    let out = crate::expand(attr, item);
    let file: syn::File = syn::parse2(out).expect("the expansion parses as a file");
    let pretty = prettyplease::unparse(&file);
    let path = format!(
        "{}/snapshots/{name}.expanded.rs",
        env!("CARGO_MANIFEST_DIR")
    );
    if std::env::var_os("ADRIFT_BLESS").is_some() {
        std::fs::write(&path, &pretty).expect("write snapshot");
        return;
    }
    let want = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        want == pretty,
        "the expansion changed; review it and re-bless with ADRIFT_BLESS=1.\n--- new expansion ---\n{pretty}"
    );
}
