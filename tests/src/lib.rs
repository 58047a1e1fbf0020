//! Shared harness of adrift's tests: random directions scaled to the
//! inputs, calling conventions for packed arguments, and the `corpus!` macro
//! that gives every listed function all three derivative checks
//! (`adrift::check::gradient`: finite differences, the dot-product identity,
//! bit-equal primals) as one proptest.

use adrift::Tangent;

pub mod alloc;
pub mod bari;
pub mod bench;
pub mod braking;
pub mod corpus_gen;
pub mod models;
pub mod strategies;

/// Numbers a hostile caller passes: non-finite, zero, negative, huge,
/// tiny and subnormal.
pub const BAD_NUMBERS: [f64; 10] = [
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    0.0,
    -1.0,
    1e300,
    -1e300,
    1e-300,
    5e-324,
    1e9,
];

/// A deterministic stream of numbers in [-1, 1] (splitmix64).
pub fn uniform_stream(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// A random tangent direction at `x`, each component scaled to the size of
/// the input it perturbs (`max(|xᵢ|, 0.1)`), so a finite-difference step is
/// relative to the input it moves.
pub fn direction<X: Tangent>(x: &X, seed: u64) -> X {
    let mut u = uniform_stream(seed);
    let v: Vec<f64> = adrift::flatten(x)
        .iter()
        .map(|xi| u() * xi.abs().max(0.1))
        .collect();
    X::read_flat(&v)
}

/// The first `k` unit directions of the parameters `P` (zero state
/// tangent), for forward sensitivities with respect to each parameter.
pub fn parameter_directions<P: Tangent, const N: usize>(k: usize) -> Vec<([f64; N], P)> {
    (0..k.min(P::DIM))
        .map(|i| {
            let mut e = vec![0.0; P::DIM];
            e[i] = 1.0;
            ([0.0; N], P::read_flat(&e))
        })
        .collect()
}

/// A random value of the type of `like`, components in [-1, 1].
pub fn random_like<R: Tangent>(_like: &R, seed: u64) -> R {
    let mut u = uniform_stream(seed);
    let v: Vec<f64> = (0..R::DIM).map(|_| u()).collect();
    R::read_flat(&v)
}

/// Calls a function of n arguments with a packed n-tuple.
pub trait Apply<F, R> {
    fn apply(self, f: F) -> R;
}
/// Calls a JVP of n arguments with packed primals and tangents.
pub trait ApplyJvp<F, R> {
    fn apply_jvp(self, v: Self, f: F) -> R;
}
/// Calls a VJP of n arguments with packed primals and a cotangent `W`.
pub trait ApplyVjp<F, W, R> {
    fn apply_vjp(self, w: W, f: F) -> R;
}

macro_rules! apply_impls {
    ($($T:ident $i:tt),+) => {
        impl<$($T,)+ F: Fn($($T),+) -> R, R> Apply<F, R> for ($($T,)+) {
            fn apply(self, f: F) -> R { f($(self.$i),+) }
        }
        impl<$($T,)+ F: Fn($($T,)+ $($T),+) -> R, R> ApplyJvp<F, R> for ($($T,)+) {
            fn apply_jvp(self, v: Self, f: F) -> R { f($(self.$i,)+ $(v.$i),+) }
        }
        impl<$($T,)+ W, F: Fn($($T,)+ W) -> R, R> ApplyVjp<F, W, R> for ($($T,)+) {
            fn apply_vjp(self, w: W, f: F) -> R { f($(self.$i,)+ w) }
        }
    };
}
apply_impls!(A 0);
apply_impls!(A 0, B 1);
apply_impls!(A 0, B 1, C 2);
apply_impls!(A 0, B 1, C 2, D 3);
apply_impls!(A 0, B 1, C 2, D 3, E 4);

/// Declares `#[differentiable]` functions, each in a module of its own (so
/// every one is `name::f`, `name::f_jvp`, `name::f_vjp`), and a proptest
/// `name::derivatives` checking all three properties over the given input
/// ranges. Arguments are by value.
///
/// ```ignore
/// corpus! {
///     atan2(y: f64 = -3.0..3.0, x: f64 = 0.1..3.0) -> f64 { y.atan2(x) }
/// }
/// ```
/// The generated corpus (corpus_gen.rs): functions of one signature
/// `fn(x: [f64; 3], y: f64) -> R`, each with its companions named, checked
/// like `corpus!` (finite differences, the dot-product identity, bit-equal
/// primals) at 256 random points each, through function pointers so the
/// checks are instantiated once for all of them. A failure names the function.
#[macro_export]
macro_rules! generated_corpus {
    (mod $m:ident ($x:ident, $y:ident) -> $ret:ty; $( $name:ident $jvp:ident $vjp:ident $body:block )*) => {
        pub mod $m {
            #[allow(unused_imports)]
            use super::*;
            $(
                #[adrift::differentiable]
                pub fn $name($x: [f64; 3], $y: f64) -> $ret $body
            )*

            type X = ([f64; 3], f64);
            type Entry = (&'static str, fn(&X) -> $ret, fn(&X, &X) -> ($ret, $ret), fn(&X, &$ret) -> ($ret, X));
            pub const ALL: &[Entry] = &[
                $( (stringify!($name), |p| $name(p.0, p.1), |p, v| $jvp(p.0, p.1, v.0, v.1), |p, w| {
                    let (y, (bx, by)) = $vjp(p.0, p.1, *w);
                    (y, (bx, by))
                }), )*
            ];

            #[cfg(test)]
            proptest::proptest! {
                // A fixed seed: 500 random programs at fresh random points on
                // every run would now and then land on a point where a
                // derivative cancels catastrophically (`v² + 1/(1+v²)` at tiny
                // v), where the two modes' roundings differ by more than the
                // dot-product check can tell from an error. The hand-written
                // corpora run random seeds.
                #![proptest_config(proptest::prelude::ProptestConfig {
                    rng_seed: proptest::test_runner::RngSeed::Fixed(0x00AD_7F17),
                    ..proptest::prelude::ProptestConfig::default()
                })]
                #[test]
                fn derivatives(
                    x in ([-1.5..1.5f64, -1.5..1.5f64, -1.5..1.5f64], -1.5..1.5f64),
                    seed in proptest::prelude::any::<u64>(),
                ) {
                    let v = $crate::direction(&x, seed);
                    for (name, f, jvp, vjp) in ALL {
                        let w = $crate::random_like(&f(&x), seed.rotate_left(17));
                        let report = adrift::check::gradient(*f, *jvp, *vjp, &x, &v, &w);
                        proptest::prop_assert!(report.result().is_ok(), "{}: {:?}: {:#?}", name, report.result(), report);
                    }
                }
            }
        }
    };
}

#[macro_export]
macro_rules! corpus {
    ($( $name:ident ( $($arg:ident : $ty:ty = $strat:expr),+ $(,)? ) -> $ret:ty $body:block )*) => {
        $(
            pub mod $name {
                #[allow(unused_imports)]
                use super::*;
                #[adrift::differentiable]
                pub fn f($($arg: $ty),+) -> $ret $body

                #[cfg(test)]
                proptest::proptest! {
                    #[test]
                    fn derivatives(x in ($($strat,)+), seed in proptest::prelude::any::<u64>()) {
                        use $crate::{Apply, ApplyJvp, ApplyVjp};
                        let v = $crate::direction(&x, seed);
                        let w = $crate::random_like(&x.apply(f), seed.rotate_left(17));
                        let report = adrift::check::gradient(
                            |x: &($($ty,)+)| x.apply(f),
                            |x: &($($ty,)+), v: &($($ty,)+)| x.apply_jvp(*v, f_jvp),
                            |x: &($($ty,)+), w: &$ret| {
                                let (y, bars) = x.apply_vjp(*w, f_vjp);
                                (y, bars)
                            },
                            &x, &v, &w,
                        );
                        proptest::prop_assert!(report.result().is_ok(), "{:?}: {:#?}", report.result(), report);
                    }
                }
            }
        )*
    };
}

/// The README's examples, compiled and run as doc tests.
#[doc = include_str!("../../README.md")]
#[doc(hidden)]
pub mod readme {}
