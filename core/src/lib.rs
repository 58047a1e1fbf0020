//! # adrift
//!
//! Compile-time automatic differentiation of plain-`f64` Rust.
//!
//! `#[differentiable]` reads an ordinary numeric function and writes its
//! forward-mode (`f_jvp`) and reverse-mode (`f_vjp`, `f_pullback`)
//! companions as Rust source, on stable Rust: no tape, no tracing, no
//! nightly. `#[derive(Tangent)]` makes a parameter struct differentiable.
//! [`check`] compares any pair of companions with finite differences and
//! with each other.
//!
//! ```
//! use adrift::{differentiable, Tangent};
//!
//! #[derive(Clone, Copy, Debug, Tangent)]
//! pub struct Tyre { pub b: f64, pub c: f64, pub e: f64, pub mu: f64 }
//!
//! /// Lateral force of the simple magic formula.
//! #[differentiable]
//! pub fn pacejka(alpha: f64, fz: f64, t: &Tyre) -> f64 {
//!     let x = t.b * alpha;
//!     -t.mu * fz * (t.c * (x - t.e * (x - x.atan())).atan()).sin()
//! }
//!
//! let tyre = Tyre { b: 8.0, c: 1.3, e: 0.97, mu: 1.0 };
//! let zero = Tyre { b: 0.0, c: 0.0, e: 0.0, mu: 0.0 };
//! // Forward mode: the cornering stiffness is -dF/dalpha at zero slip, B·C·D.
//! let (f, df) = pacejka_jvp(0.0, 4000.0, &tyre, 1.0, 0.0, &zero);
//! assert_eq!(f, pacejka(0.0, 4000.0, &tyre));
//! assert!((-df - 8.0 * 1.3 * 4000.0).abs() < 1e-8);
//! // Reverse mode: all input derivatives from one pass.
//! let (_, (d_alpha, d_fz, d_tyre)) = pacejka_vjp(0.02, 4000.0, &tyre, 1.0);
//! assert!(d_alpha < 0.0 && d_fz < 0.0 && d_tyre.mu < 0.0);
//! ```
//!
//! The [`guide`] documents the generated signatures, the supported forms and
//! the integrator in depth (every example in it is a doc test).
//!
//! Features (all on by default): `ode` (the integrator and its derivative
//! passes, [`ode`]), `fit` (fitting to measured data, [`fit`]; needs `ode`)
//! and `optimise` (constrained design optimisation, [`optimise`]). Without
//! them (`default-features = false`) the crate is the macro, [`Tangent`]
//! and [`check`], on 9 crates in all.

extern crate self as adrift;

#[cfg(any(feature = "fit", feature = "optimise"))]
mod bounds;
pub mod check;
mod error;
#[cfg(feature = "fit")]
pub mod fit;
#[cfg(all(feature = "ode", feature = "fit", feature = "optimise"))]
#[doc = include_str!("../guide.md")]
pub mod guide {}
pub mod linalg;
#[cfg(feature = "ode")]
pub mod ode;
#[cfg(feature = "optimise")]
pub mod optimise;
mod tangent;

pub use error::{Error, num};

/// The nalgebra adrift implements [`Tangent`] for: name vector and matrix
/// types through it (`adrift::nalgebra::Vector3`) to be sure a model's are
/// the same types (see [`linalg`]).
#[cfg(feature = "nalgebra")]
pub use nalgebra;

pub use tangent::{Tangent, flatten, get, names, set, unflatten, unit, zero_like};

/// Generates the forward- and reverse-mode companions of a plain-`f64`
/// function.
///
/// For `#[differentiable] pub fn f(a: f64, x: [f64; 2], p: &P, n: usize) -> R`
/// it emits, with `f`'s visibility and `f` itself unchanged:
///
/// ```text
/// pub fn f_jvp(a: f64, x: [f64; 2], p: &P, n: usize,
///              dot_a: f64, dot_x: [f64; 2], dot_p: &P) -> (R, R)
/// pub fn f_vjp(a: f64, x: [f64; 2], p: &P, n: usize, bar_out: R) -> (R, (f64, [f64; 2], P))
/// pub fn f_pullback(a: f64, x: [f64; 2], p: &P, n: usize)
///     -> (R, impl FnOnce(R) -> (f64, [f64; 2], P))
/// ```
///
/// `#[differentiable(wrt(a, p))]`, or `#[constant]` on a parameter, removes
/// the slots of the other differentiable arguments.
///
/// ```
/// use adrift::differentiable;
///
/// #[differentiable]
/// fn f(a: f64, x: [f64; 2], n: usize) -> f64 {
///     a * x[n].sin()
/// }
///
/// #[differentiable(wrt(x))]
/// fn g(a: f64, x: [f64; 2]) -> [f64; 2] {
///     [a * x[0], x[0] * x[1]]
/// }
///
/// let (y, dy): (f64, f64) = f_jvp(2.0, [0.5, 1.0], 1, 1.0, [0.0, 0.0]);
/// assert_eq!(y, f(2.0, [0.5, 1.0], 1));
/// assert_eq!(dy, 1.0_f64.sin());
/// let (_, (bar_a, bar_x)): (f64, (f64, [f64; 2])) = f_vjp(2.0, [0.5, 1.0], 1, 1.0);
/// assert_eq!((bar_a, bar_x[0]), (1.0_f64.sin(), 0.0));
/// let (_, (bar_x,)): ([f64; 2], ([f64; 2],)) = g_vjp(3.0, [1.0, 2.0], [1.0, 1.0]);
/// assert_eq!(bar_x, [3.0 + 2.0, 1.0]);
/// ```
pub use adrift_macros::differentiable;

/// Implements [`Tangent`] for a struct whose fields all implement it.
pub use adrift_macros::Tangent;

#[doc(hidden)]
pub mod __private {
    /// nalgebra's methods under the names of a differentiable method's
    /// companions, which every companion body brings into scope (linalg.rs).
    pub mod linalg_methods {
        #[cfg(feature = "nalgebra")]
        pub use crate::linalg::methods::*;
    }

    /// Which arm of a branch ran, with that arm's values for the reverse
    /// sweep (arm i of n is `Right` i times, then `Left`, the last `Right`s
    /// only).
    pub enum Either<L, R> {
        Left(L),
        Right(R),
    }

    /// The zero cotangent of a slice argument: one zero per element.
    #[inline]
    pub fn slice_zeros<T: crate::Tangent>(x: &[T]) -> Vec<T> {
        vec![T::zero(); x.len()]
    }

    /// `acc += ct` of a slice's cotangent (a callee's pullback gives one of
    /// the slice's length; a `Vec` local copied from the slice, one that
    /// may be shorter, its missing tail being zeros).
    #[inline]
    pub fn accumulate_slice<T: crate::Tangent>(acc: &mut [T], ct: &[T]) {
        debug_assert!(ct.len() <= acc.len());
        for (a, c) in acc.iter_mut().zip(ct) {
            a.accumulate(c);
        }
    }

    // A `Vec` local's cotangent starts empty and grows as elements receive
    // cotangents: elements past its end are zeros. So the reverse sweep
    // never reads the primal `Vec` (its length), which therefore need not
    // be kept for it.

    /// A `Vec`'s length, by a function so that its element type may still be
    /// open (`Vec::new()` before the push that says it).
    #[inline]
    pub fn vec_len<T>(v: &[T]) -> usize {
        v.len()
    }

    /// A `Vec` of zeros as long as `x`: the tangent of a `Vec` that does not
    /// depend on the inputs.
    #[inline]
    pub fn vec_zeros_like<T: crate::Tangent>(x: &[T]) -> Vec<T> {
        vec![T::zero(); x.len()]
    }

    /// Element `i` of a `Vec` local's cotangent, to accumulate into
    /// (grown with zeros up to it).
    #[inline]
    pub fn slot<T: crate::Tangent>(bar: &mut Vec<T>, i: usize) -> &mut T {
        if i >= bar.len() {
            bar.resize(i + 1, T::zero());
        }
        &mut bar[i]
    }

    /// Element `i` of a `Vec` local's cotangent (zero past its end).
    #[inline]
    pub fn vec_at<T: crate::Tangent>(bar: &[T], i: usize) -> T {
        bar.get(i).copied().unwrap_or_else(T::zero)
    }

    /// The sum of a cotangent's elements: what `vec![x; n]` gives `x`.
    #[inline]
    pub fn vec_sum<T: crate::Tangent>(bar: &[T]) -> T {
        let mut s = T::zero();
        for b in bar {
            s.accumulate(b);
        }
        s
    }

    /// The cotangent of what was pushed at `at` taken off: the cotangent of
    /// the `Vec` before the push.
    #[inline]
    pub fn vec_truncated<T>(mut bar: Vec<T>, at: usize) -> Vec<T> {
        bar.truncate(at);
        bar
    }

    /// `acc += ct` of two `Vec` cotangents of any lengths. An empty `acc`
    /// (the zero an arm or a loop starts from) takes `ct` itself: a `Vec`
    /// pushed to in a loop's branch moves its cotangent through every
    /// iteration instead of copying it.
    #[inline]
    pub fn accumulate_vec<T: crate::Tangent>(acc: &mut Vec<T>, ct: Vec<T>) {
        if acc.is_empty() {
            *acc = ct;
            return;
        }
        if acc.len() < ct.len() {
            acc.resize(ct.len(), T::zero());
        }
        for (a, c) in acc.iter_mut().zip(&ct) {
            a.accumulate(c);
        }
    }

    /// A `Vec` cotangent as the cotangent of the slice of `len` elements
    /// it was copied from (`xs.to_vec()`).
    #[inline]
    pub fn vec_padded<T: crate::Tangent>(mut bar: Vec<T>, len: usize) -> Vec<T> {
        bar.resize(len, T::zero());
        bar
    }

    /// A `Vec` cotangent as the cotangent of the array it was copied from
    /// (`arr.to_vec()`).
    #[inline]
    pub fn vec_to_array<T: crate::Tangent, const N: usize>(bar: Vec<T>) -> [T; N] {
        let mut out = [T::zero(); N];
        for (o, b) in out.iter_mut().zip(bar) {
            *o = b;
        }
        out
    }

    /// The weight `check(..)` gives flat component `k` of a `Vec` result:
    /// all different (a swapped pair of elements shows), all near 1.
    fn weight(k: usize) -> f64 {
        1.0 + ((k as f64 + 1.0) * 0.618_033_988_749_895).fract()
    }

    /// `Σ wₖ yₖ` over the flat components of a `Vec` result: the scalar
    /// `check(..)` differentiates.
    pub fn weigh<T: crate::Tangent>(y: &[T]) -> f64 {
        let mut flat = vec![0.0; T::DIM];
        let mut s = 0.0;
        for (i, e) in y.iter().enumerate() {
            e.write_flat(&mut flat);
            for (j, v) in flat.iter().enumerate() {
                s += weight(i * T::DIM + j) * v;
            }
        }
        s
    }

    /// The cotangent of a `Vec` result that `weigh` gives the scalar
    /// cotangent `w`.
    pub fn weights<T: crate::Tangent>(y: &[T], w: f64) -> Vec<T> {
        let flat: Vec<f64> = (0..y.len() * T::DIM).map(|k| w * weight(k)).collect();
        flat.chunks(T::DIM.max(1)).map(T::read_flat).collect()
    }

    /// `check(..)`'s comparison of a companion's `Vec` primal with the
    /// function's own, bit for bit.
    #[track_caller]
    pub fn same_bits<T: crate::Tangent>(a: &[T], b: &[T]) {
        let bits = |v: &[T]| {
            v.iter()
                .flat_map(crate::flatten)
                .map(f64::to_bits)
                .collect::<Vec<_>>()
        };
        assert!(
            a.len() == b.len() && bits(a) == bits(b),
            "a companion's primal differs from the function's own (in length or in some bit)"
        );
    }

    /// A VJP's check that the cotangent of a `Vec` result has its length.
    #[inline]
    #[track_caller]
    pub fn same_cotangent_length(bar: usize, result: usize) {
        assert!(
            bar == result,
            "the cotangent has {bar} elements for a result of {result}: pass one cotangent \
             element per element of the result"
        );
    }

    /// A pullback's check that the cotangent of a `Vec` result is not longer
    /// than the result (a shorter one is padded with zeros).
    #[inline]
    #[track_caller]
    pub fn cotangent_fits(bar: usize, result: usize) {
        assert!(
            bar <= result,
            "the cotangent has {bar} elements for a result of {result}: pass one cotangent \
             element per element of the result"
        );
    }

    /// A callee's cotangent in the type of the value the caller passed: a
    /// slice parameter gives a `Vec<T>` where the caller passed `&[T; N]`.
    pub trait CotangentOf<P> {
        fn into_cotangent(self) -> P;
    }
    impl<T: crate::Tangent> CotangentOf<T> for T {
        #[inline]
        fn into_cotangent(self) -> T {
            self
        }
    }
    impl<T: crate::Tangent, const N: usize> CotangentOf<[T; N]> for Vec<T> {
        #[inline]
        fn into_cotangent(self) -> [T; N] {
            // (The callee's cotangent has the length of the slice it was given.)
            let n = self.len();
            self.try_into().unwrap_or_else(|_| {
                panic!("a slice's cotangent has {n} elements for an array of {N}")
            })
        }
    }
    /// A JVP's check that a slice's tangent has the slice's length.
    #[inline]
    #[track_caller]
    pub fn same_length(primal: usize, tangent: usize, name: &str) {
        assert!(
            primal == tangent,
            "the tangent of `{name}` has {tangent} elements for a slice of {primal}: pass one \
             tangent element per element"
        );
    }

    /// A slice given to `check(..)` whole, as the array the check draws.
    pub fn array_from<T: Copy, const N: usize>(s: &[T]) -> [T; N] {
        match s.try_into() {
            Ok(a) => a,
            Err(_) => panic!(
                "check(..): the slices given whole differ in length ({} here, {N} for the first)",
                s.len()
            ),
        }
    }

    /// `c` as the cotangent of `like`'s type.
    #[inline]
    pub fn cotangent_of<P, C: CotangentOf<P>>(_like: &P, c: C) -> P {
        c.into_cotangent()
    }

    /// The tape of a loop over the elements of an array: one record per
    /// element, on the stack.
    #[inline]
    pub fn tape_like<E, T, const N: usize>(_: &[E; N]) -> [Option<T>; N] {
        [const { None }; N]
    }

    /// A differentiable trait's default companions computed `value`; the
    /// method itself gives `method`. They differ (in any bit) when an impl
    /// overrides the method without differentiating it, and the derivative
    /// would be the default's: refused.
    #[track_caller]
    pub fn same_primal<R: crate::Tangent>(value: &R, method: &R, name: &str) {
        let bits = |r: &R| {
            crate::flatten(r)
                .iter()
                .map(|v| v.to_bits())
                .collect::<Vec<_>>()
        };
        assert!(
            bits(value) == bits(method),
            "`{name}` is overridden in an impl that does not differentiate it, so its \
             derivative would be the trait default's: drop `#[differentiable(skip)]` from \
             `{name}` in that impl"
        );
    }

    /// How many chunks `xs.chunks(k)` has, where the derivative code reads
    /// each as an array of `k`: a length with a remainder (a shorter last
    /// chunk) panics, saying what to write instead.
    #[inline]
    #[track_caller]
    pub fn whole_chunks(len: usize, k: usize) -> usize {
        assert!(
            len.is_multiple_of(k),
            "`chunks({k})` of a length that is not a multiple of {k} ({len}): its last chunk is \
             shorter, which the derivative code cannot read as an array; use `chunks_exact({k})` \
             (which leaves the remainder out) or a `for` loop"
        );
        len / k
    }

    /// `max_by(..).unwrap()` of an iterator that gave no item panics in
    /// the companions as in the primal (a typed `let` of this call runs in
    /// every one of them).
    #[track_caller]
    pub fn nonempty(none: bool, max: bool) -> usize {
        let what = if max { "max_by" } else { "min_by" };
        assert!(!none, "`{what}(..).unwrap()` of an empty iterator");
        0
    }

    /// The receiver's tangent in a call `t.fy(..)`: the caller cannot see
    /// whether `fy` takes `&self` or `self`, so it passes the tangent as it
    /// holds it (a value or a reference) and the method's chain-rule JVP
    /// takes either.
    pub trait TangentArg<T> {
        fn get(self) -> T;
    }
    impl<T: crate::Tangent> TangentArg<T> for T {
        #[inline]
        fn get(self) -> T {
            self
        }
    }
    impl<T: crate::Tangent> TangentArg<T> for &T {
        #[inline]
        fn get(self) -> T {
            *self
        }
    }
    impl<T: crate::Tangent> TangentArg<T> for &&T {
        #[inline]
        fn get(self) -> T {
            **self
        }
    }

    /// Implemented for nothing: the bound of the stand-ins an order-1
    /// function leaves for `order = 2` callers (emit.rs), so that such a call
    /// fails with this message at the call.
    #[diagnostic::on_unimplemented(
        message = "`{F}` is differentiated once: add `order = 2` to its `#[differentiable]` to call it from an `order = 2` function",
        label = "this call needs the second derivatives of `{F}`",
        note = "an `order = 2` function differentiates its own JVP, so each differentiable function it calls needs `#[differentiable(order = 2)]` too"
    )]
    pub trait NeedsOrder2<F> {}

    /// The same for a method of `T` (or a function of its `impl`).
    #[diagnostic::on_unimplemented(
        message = "this method of `{T}` is differentiated once: add `#[differentiable(order = 2)]` to it to call it from an `order = 2` function",
        label = "this call needs the method's second derivatives",
        note = "an `order = 2` function differentiates its own JVP, so each differentiable method it calls needs `order = 2` too (on the trait's declaration and on each impl, for a trait method)"
    )]
    pub trait MethodNeedsOrder2<T> {}

    /// `x as f64` of a value whose type the macro cannot see (a field): its
    /// tangent as an `f64` (itself for an `f64`, 0 for an integer, which
    /// is passive), and an `f64` cotangent back in the value's own type.
    pub trait CastF64: Sized {
        fn value_f64(self) -> f64;
        fn tangent_f64(self) -> f64;
        fn cotangent(bar: f64) -> Self;
    }
    impl CastF64 for f64 {
        #[inline]
        fn value_f64(self) -> f64 {
            self
        }
        #[inline]
        fn tangent_f64(self) -> f64 {
            self
        }
        #[inline]
        fn cotangent(bar: f64) -> f64 {
            bar
        }
    }
    macro_rules! passive_cast {
        ($($t:ty)*) => {$(
            impl CastF64 for $t {
                #[inline]
                fn value_f64(self) -> f64 {
                    self as f64
                }
                #[inline]
                fn tangent_f64(self) -> f64 {
                    0.0
                }
                #[inline]
                fn cotangent(_: f64) -> $t {
                    0
                }
            }
        )*};
    }
    passive_cast!(u8 u16 u32 u64 u128 usize i8 i16 i32 i64 i128 isize);
    // (`f64::from(flag)` of a bool field.)
    impl CastF64 for bool {
        #[inline]
        fn value_f64(self) -> f64 {
            f64::from(self)
        }
        #[inline]
        fn tangent_f64(self) -> f64 {
            0.0
        }
        #[inline]
        fn cotangent(_: f64) -> bool {
            false
        }
    }
    #[inline]
    pub fn value_f64<T: CastF64>(t: T) -> f64 {
        t.value_f64()
    }
    #[inline]
    pub fn to_f64<T: CastF64>(t: T) -> f64 {
        t.tangent_f64()
    }
    /// `bar` as the cotangent of `x`'s type.
    #[inline]
    pub fn cotangent_like<T: CastF64>(_x: &T, bar: f64) -> T {
        T::cotangent(bar)
    }

    /// The zeros `xs.map(..)` fills: an array as long as `xs`, of an element
    /// type inferred from what is stored in it.
    #[inline]
    pub fn zero_array_like<E, T: crate::Tangent, const N: usize>(_: &[E; N]) -> [T; N] {
        [T::zero(); N]
    }

    /// `prefix.label`, or `label` for an empty prefix.
    pub fn join(prefix: &str, label: &str) -> String {
        if prefix.is_empty() {
            label.to_string()
        } else {
            format!("{prefix}.{label}")
        }
    }
}
