//! The `Tangent` trait: the vector spaces that derivatives live in.
//!
//! A differentiable argument of type `T` has tangents and cotangents of the
//! same type `T` (a struct's tangent is the struct itself). `Tangent` gives
//! the little the generated code needs — zero, `+=` and scaling — plus the
//! flattening to `f64` slices that checks, solvers and reports use.

/// A fixed-size vector space of `f64` values: `f64`, `[T; N]`, tuples of
/// `Tangent` types, and structs with `#[derive(Tangent)]`.
///
/// ```
/// use adrift::Tangent;
///
/// #[derive(Clone, Copy, Debug, PartialEq, Tangent)]
/// struct Tyre { b: f64, c: f64 }
///
/// let mut t = Tyre { b: 8.0, c: 1.3 };
/// t.accumulate(&Tyre { b: 1.0, c: 0.5 });
/// t.scale(2.0);
/// assert_eq!(t, Tyre { b: 18.0, c: 3.6 });
/// assert_eq!(Tyre::DIM, 2);
/// assert_eq!(adrift::names::<Tyre>("front"), ["front.b", "front.c"]);
/// ```
///
/// Passive values — `bool`, the integers, and fieldless enums with
/// `#[derive(Tangent)]` — are part of a parameter struct (a wheel's
/// `steered` flag, an axle's wheel count) but carry no derivative: no slot
/// (`DIM = 0`), not in `flatten` or `names`. In a tangent or cotangent
/// value they hold their zero (`false`, `0`, the enum's first variant):
/// derivative code reads them from the primal only, as decisions, and
/// `accumulate` and `scale` leave them as they are.
///
/// ```
/// use adrift::Tangent;
///
/// #[derive(Clone, Copy, Debug, PartialEq, Tangent)]
/// enum Side { Left, Right }
///
/// #[derive(Clone, Copy, Debug, PartialEq, Tangent)]
/// struct Wheel { steered: bool, side: Side, index: usize, k: f64 }
///
/// assert_eq!(Wheel::DIM, 1);
/// assert_eq!(adrift::names::<Wheel>("w"), ["w.k"]);
/// let w = Wheel { steered: true, side: Side::Right, index: 2, k: 4.0 };
/// assert_eq!(adrift::flatten(&w), [4.0]);
/// assert_eq!(Side::zero(), Side::Left);
/// let mut moved = w;
/// moved.accumulate(&Wheel { k: 1.0, ..Wheel::zero() });
/// assert_eq!(moved, Wheel { k: 5.0, ..w }); // the passive fields are the primal's
/// assert_eq!(Wheel::zero(), Wheel { steered: false, side: Side::Left, index: 0, k: 0.0 });
/// ```
#[diagnostic::on_unimplemented(
    message = "`{Self}` is not a differentiable value (`Tangent`)",
    note = "a struct takes `#[derive(Tangent)]`; a `Vec` that a call returns needs its type written where it is bound (`let ys: Vec<f64> = f(..);`), so that `#[differentiable]` knows it is a `Vec`"
)]
pub trait Tangent: Copy {
    /// The number of `f64` scalars.
    const DIM: usize;
    /// The zero vector.
    fn zero() -> Self;
    /// `self += other`.
    fn accumulate(&mut self, other: &Self);
    /// `self *= s`.
    fn scale(&mut self, s: f64);
    /// The Euclidean inner product.
    fn dot(&self, other: &Self) -> f64;
    /// Writes the `DIM` scalars into `out` (length `DIM`), in declaration order.
    fn write_flat(&self, out: &mut [f64]);
    /// Reads a value from `DIM` scalars written by `write_flat`. Passive
    /// fields (`bool`s, integers, fieldless enums) have no scalar and come
    /// back as their zero: to perturb a value that has them, accumulate a
    /// tangent onto a copy (`q.accumulate(&dir)`) rather than `read_flat`
    /// its perturbed scalars.
    fn read_flat(src: &[f64]) -> Self;
    /// Pushes the `DIM` scalar names, e.g. `prefix.b`, `prefix[0]`.
    fn names(prefix: &str, out: &mut Vec<String>);

    /// Pushes, for each of the `DIM` scalars, the range a property check
    /// draws it from (`#[tangent(range = lo..hi)]` on a derived struct's
    /// field), or `None` where the type declares none. See
    /// [`crate::check::Property`].
    ///
    /// ```
    /// use adrift::Tangent;
    /// #[derive(Clone, Copy, Tangent)]
    /// struct Tyre {
    ///     #[tangent(range = 4.0..16.0)]
    ///     b: f64,
    ///     c: f64,
    /// }
    /// let mut r = Vec::new();
    /// Tyre::ranges(&mut r);
    /// assert_eq!(r, [Some((4.0, 16.0)), None]);
    /// ```
    fn ranges(out: &mut Vec<Option<(f64, f64)>>) {
        out.extend((0..Self::DIM).map(|_| None));
    }

    /// Overwrites the `DIM` scalars from `src` (as `write_flat` wrote
    /// them), keeping the passive fields (`bool`s, integers, fieldless
    /// enums) as they are — what [`crate::set`] and a solver stepping
    /// through a parameter struct need. The default suits types without
    /// passive fields; the derive and the built-in impls keep them.
    fn assign_flat(&mut self, src: &[f64]) {
        *self = Self::read_flat(src);
    }

    /// The unit directions, one per scalar in `write_flat`'s order (with
    /// passive fields at their zero): the columns of the identity, for
    /// forward-mode sweeps over every parameter.
    ///
    /// ```
    /// use adrift::Tangent;
    /// #[derive(Clone, Copy, Debug, PartialEq, Tangent)]
    /// struct Axle { k: f64, c: [f64; 2] }
    /// let e: Vec<Axle> = Axle::basis().collect();
    /// assert_eq!(e.len(), Axle::DIM);
    /// assert_eq!(e[1], Axle { k: 0.0, c: [1.0, 0.0] });
    /// ```
    fn basis() -> impl Iterator<Item = Self> {
        (0..Self::DIM).map(|k| {
            let mut v = vec![0.0; Self::DIM];
            v[k] = 1.0;
            Self::read_flat(&v)
        })
    }
}

/// The scalar of `x` named `name` (as [`names`] spells it: `front_tyre.b`,
/// `x[1]`), or `None` for a name `T` does not have.
///
/// ```
/// use adrift::Tangent;
/// #[derive(Clone, Copy, Debug, Tangent)]
/// struct Tyre { b: f64, mu: f64 }
/// #[derive(Clone, Copy, Debug, Tangent)]
/// struct Car { front: Tyre, on: bool, mass: f64 }
/// let mut car = Car { front: Tyre { b: 8.0, mu: 1.0 }, on: true, mass: 1500.0 };
/// assert_eq!(adrift::get(&car, "front.b"), Some(8.0));
/// adrift::set(&mut car, "mass", 1600.0).unwrap();
/// assert_eq!((car.mass, car.on), (1600.0, true)); // the flag is kept
/// assert!(adrift::set(&mut car, "front.c", 1.3).is_err()); // says which names there are
/// // A unit direction by name, for one forward-mode derivative:
/// let d: Car = adrift::unit("front.mu").unwrap();
/// assert_eq!((d.front.mu, d.mass), (1.0, 0.0));
/// ```
pub fn get<T: Tangent>(x: &T, name: &str) -> Option<f64> {
    let i = names::<T>("").iter().position(|n| n == name)?;
    Some(flatten(x)[i])
}

/// Sets the scalar of `x` named `name` to `value` exactly, keeping every
/// other scalar and the passive fields; an [`Error::InvalidArgument`](crate::Error::InvalidArgument) naming
/// the valid names for a name `T` does not have.
pub fn set<T: Tangent>(x: &mut T, name: &str, value: f64) -> Result<(), crate::Error> {
    let i = index::<T>(name)?;
    let mut v = flatten(x);
    v[i] = value;
    x.assign_flat(&v);
    Ok(())
}

/// The unit tangent of `T` in the scalar named `name` (1 there, 0
/// elsewhere).
pub fn unit<T: Tangent>(name: &str) -> Result<T, crate::Error> {
    let i = index::<T>(name)?;
    let mut v = vec![0.0; T::DIM];
    v[i] = 1.0;
    Ok(T::read_flat(&v))
}

pub(crate) fn index<T: Tangent>(name: &str) -> Result<usize, crate::Error> {
    let all = names::<T>("");
    all.iter().position(|n| n == name).ok_or_else(|| {
        // A bare scalar's one name is empty: say so rather than list nothing.
        if all.len() == 1 && all[0].is_empty() {
            return crate::Error::InvalidArgument(format!(
                "no parameter named `{name}`: the parameters are one bare scalar, whose name \
                 is the empty string \"\""
            ));
        }
        let shown: Vec<&str> = all.iter().take(40).map(String::as_str).collect();
        let more = if all.len() > 40 {
            format!(", … ({} in all)", all.len())
        } else {
            String::new()
        };
        crate::Error::InvalidArgument(format!(
            "no parameter named `{name}`; the names are {}{more}",
            shown.join(", ")
        ))
    })
}

/// The zero of the type of `x` (the generated code uses it where it cannot
/// name a type).
///
/// ```
/// assert_eq!(adrift::zero_like(&[3.0, 4.0]), [0.0, 0.0]);
/// ```
#[inline]
pub fn zero_like<T: Tangent>(_x: &T) -> T {
    T::zero()
}

/// The scalars of `x` as a vector.
///
/// ```
/// assert_eq!(adrift::flatten(&([1.0, 2.0], 3.0)), vec![1.0, 2.0, 3.0]);
/// ```
pub fn flatten<T: Tangent>(x: &T) -> Vec<f64> {
    let mut v = vec![0.0; T::DIM];
    x.write_flat(&mut v);
    v
}

/// A value from its scalars; `None` if `src` has the wrong length.
///
/// ```
/// let x: ([f64; 2], f64) = adrift::unflatten(&[1.0, 2.0, 3.0]).unwrap();
/// assert_eq!(x, ([1.0, 2.0], 3.0));
/// assert!(adrift::unflatten::<f64>(&[1.0, 2.0]).is_none());
/// ```
pub fn unflatten<T: Tangent>(src: &[f64]) -> Option<T> {
    (src.len() == T::DIM).then(|| T::read_flat(src))
}

/// The names of the scalars of `T`, under `prefix` (may be empty).
///
/// ```
/// assert_eq!(adrift::names::<[f64; 2]>("x"), ["x[0]", "x[1]"]);
/// ```
pub fn names<T: Tangent>(prefix: &str) -> Vec<String> {
    let mut v = Vec::with_capacity(T::DIM);
    T::names(prefix, &mut v);
    v
}

impl Tangent for f64 {
    const DIM: usize = 1;
    #[inline]
    fn zero() -> Self {
        0.0
    }
    #[inline]
    fn accumulate(&mut self, other: &Self) {
        *self += *other;
    }
    #[inline]
    fn scale(&mut self, s: f64) {
        *self *= s;
    }
    #[inline]
    fn dot(&self, other: &Self) -> f64 {
        self * other
    }
    fn write_flat(&self, out: &mut [f64]) {
        out[0] = *self;
    }
    fn read_flat(src: &[f64]) -> Self {
        src[0]
    }
    fn names(prefix: &str, out: &mut Vec<String>) {
        out.push(prefix.to_string());
    }
}

// The passive impls: see the trait's documentation.
/// The passive `Tangent` impl (`DIM = 0`, `$zero` as the zero), for the
/// primitives here and for `#[derive(Tangent)]` on fieldless enums.
#[doc(hidden)]
#[macro_export]
macro_rules! __passive_tangent {
    ($($t:ty = $zero:expr),* $(,)?) => {$(
        #[automatically_derived]
        impl $crate::Tangent for $t {
            const DIM: usize = 0;
            #[inline]
            fn zero() -> Self {
                $zero
            }
            #[inline]
            fn accumulate(&mut self, _: &Self) {}
            #[inline]
            fn scale(&mut self, _: f64) {}
            #[inline]
            fn dot(&self, _: &Self) -> f64 {
                0.0
            }
            fn write_flat(&self, _: &mut [f64]) {}
            fn read_flat(_: &[f64]) -> Self {
                $zero
            }
            fn names(_: &str, _: &mut ::std::vec::Vec<::std::string::String>) {}
            fn assign_flat(&mut self, _: &[f64]) {}
        }
    )*};
}
crate::__passive_tangent!(
    bool = false,
    u8 = 0,
    u16 = 0,
    u32 = 0,
    u64 = 0,
    u128 = 0,
    usize = 0,
    i8 = 0,
    i16 = 0,
    i32 = 0,
    i64 = 0,
    i128 = 0,
    isize = 0,
);

impl<T: Tangent, const N: usize> Tangent for [T; N] {
    const DIM: usize = N * T::DIM;
    #[inline]
    fn zero() -> Self {
        [T::zero(); N]
    }
    #[inline]
    fn accumulate(&mut self, other: &Self) {
        for (a, b) in self.iter_mut().zip(other) {
            a.accumulate(b);
        }
    }
    #[inline]
    fn scale(&mut self, s: f64) {
        for a in self.iter_mut() {
            a.scale(s);
        }
    }
    #[inline]
    fn dot(&self, other: &Self) -> f64 {
        self.iter().zip(other).map(|(a, b)| a.dot(b)).sum()
    }
    fn write_flat(&self, out: &mut [f64]) {
        for (i, a) in self.iter().enumerate() {
            a.write_flat(&mut out[i * T::DIM..(i + 1) * T::DIM]);
        }
    }
    fn read_flat(src: &[f64]) -> Self {
        std::array::from_fn(|i| T::read_flat(&src[i * T::DIM..(i + 1) * T::DIM]))
    }
    fn assign_flat(&mut self, src: &[f64]) {
        for (i, a) in self.iter_mut().enumerate() {
            a.assign_flat(&src[i * T::DIM..(i + 1) * T::DIM]);
        }
    }
    fn names(prefix: &str, out: &mut Vec<String>) {
        for i in 0..N {
            T::names(&format!("{prefix}[{i}]"), out);
        }
    }
    fn ranges(out: &mut Vec<Option<(f64, f64)>>) {
        for _ in 0..N {
            T::ranges(out);
        }
    }
}

macro_rules! tuple_tangent {
    ($($T:ident $i:tt),+) => {
        impl<$($T: Tangent),+> Tangent for ($($T,)+) {
            const DIM: usize = 0 $(+ $T::DIM)+;
            #[inline]
            fn zero() -> Self {
                ($($T::zero(),)+)
            }
            #[inline]
            fn accumulate(&mut self, other: &Self) {
                $(self.$i.accumulate(&other.$i);)+
            }
            #[inline]
            fn scale(&mut self, s: f64) {
                $(self.$i.scale(s);)+
            }
            #[inline]
            fn dot(&self, other: &Self) -> f64 {
                0.0 $(+ self.$i.dot(&other.$i))+
            }
            fn write_flat(&self, out: &mut [f64]) {
                let mut at = 0;
                $(
                    self.$i.write_flat(&mut out[at..at + $T::DIM]);
                    at += $T::DIM;
                )+
                let _ = at;
            }
            fn read_flat(src: &[f64]) -> Self {
                let mut at = 0;
                let v = ($({
                    let v = $T::read_flat(&src[at..at + $T::DIM]);
                    at += $T::DIM;
                    v
                },)+);
                let _ = at;
                v
            }
            fn names(prefix: &str, out: &mut Vec<String>) {
                $($T::names(&crate::__private::join(prefix, stringify!($i)), out);)+
            }
            fn ranges(out: &mut Vec<Option<(f64, f64)>>) {
                $($T::ranges(out);)+
            }
            fn assign_flat(&mut self, src: &[f64]) {
                let mut at = 0;
                $(
                    self.$i.assign_flat(&src[at..at + $T::DIM]);
                    at += $T::DIM;
                )+
                let _ = at;
            }
        }
    };
}

tuple_tangent!(A 0);
tuple_tangent!(A 0, B 1);
tuple_tangent!(A 0, B 1, C 2);
tuple_tangent!(A 0, B 1, C 2, D 3);
tuple_tangent!(A 0, B 1, C 2, D 3, E 4);
tuple_tangent!(A 0, B 1, C 2, D 3, E 4, F 5);
tuple_tangent!(A 0, B 1, C 2, D 3, E 4, F 5, G 6);
tuple_tangent!(A 0, B 1, C 2, D 3, E 4, F 5, G 6, H 7);
