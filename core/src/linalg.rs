//! Vectors and matrices inside differentiable models: the derivative rules
//! of nalgebra's fixed-size operations, which `#[differentiable]` calls.
//!
//! The macro cannot read nalgebra's bodies, so each operation it accepts —
//! `m * v`, `a.dot(&b)`, `a.cross(&b)`, `v.norm()`, `v.normalize()`,
//! `m.transpose()`, `m.determinant()`, `Vector3::new(..)`,
//! `Rotation3::from_euler_angles(..)` and the rest listed in the guide — is
//! lowered to a call of the function of that name here, whose chain-rule
//! companions (`mul::jvp_full`, `mul::pullback_full`) are written by hand,
//! the same pair a `#[differentiable]` function has. The primal of each is
//! nalgebra's own operation, so companions give the user's values bit for
//! bit.
//!
//! Products go through [`Product`], which knows the transpose of each kind
//! of product (`bar · bᵀ` for a matrix factor, a dot product for a scalar
//! one). A product of two values whose types the macro cannot see (two
//! struct fields) goes through it too, so that a product of two matrix
//! fields is differentiated as a matrix product, not as one of scalars.
//!
//! The nalgebra impls need the `nalgebra` feature (on with `ode`, the
//! default); the scalar ones are always there.

use crate::Tangent;

/// A product `a * b` and its two transposes, which the reverse mode needs.
///
/// ```
/// use adrift::linalg::Product;
/// // The cotangent of a scalar factor of a product with a scalar.
/// assert_eq!(<f64 as Product<f64>>::bar_lhs(3.0, 2.0), 6.0);
/// ```
pub trait Product<B: Tangent>: Tangent {
    /// The type of `a * b`.
    type Output: Tangent;
    /// `a * b`, nalgebra's (or f64's) own product.
    fn product(self, b: B) -> Self::Output;
    /// The cotangent of the left factor, `bar · ∂(a b)/∂a`: `bar bᵀ` for
    /// matrices, `bar · b` for a scalar left factor of a vector.
    fn bar_lhs(b: B, bar: Self::Output) -> Self;
    /// The cotangent of the right factor: `aᵀ bar`.
    fn bar_rhs(self, bar: Self::Output) -> B;
}

impl Product<f64> for f64 {
    type Output = f64;
    #[inline]
    fn product(self, b: f64) -> f64 {
        self * b
    }
    #[inline]
    fn bar_lhs(b: f64, bar: f64) -> f64 {
        b * bar
    }
    #[inline]
    fn bar_rhs(self, bar: f64) -> f64 {
        self * bar
    }
}

/// Products of integers (`g.rows * g.cols` of two fields whose type the
/// macro cannot see): passive, with no cotangent.
macro_rules! passive_product {
    ($($t:ty),*) => {$(
        impl Product<$t> for $t {
            type Output = $t;
            #[inline]
            fn product(self, b: $t) -> $t {
                self * b
            }
            #[inline]
            fn bar_lhs(_: $t, _: $t) -> $t {
                0
            }
            #[inline]
            fn bar_rhs(self, _: $t) -> $t {
                0
            }
        }
    )*};
}
passive_product!(
    usize, isize, u8, u16, u32, u64, u128, i8, i16, i32, i64, i128
);

/// A value divided by a scalar, `a / s`.
pub trait Quotient: Tangent {
    /// `a / s`, nalgebra's (or f64's) own division.
    fn quotient(self, s: f64) -> Self;
}

impl Quotient for f64 {
    #[inline]
    fn quotient(self, s: f64) -> f64 {
        self / s
    }
}

/// The `jvp_full` / `pullback_full` pair of an operation, as the generated
/// code calls them. A unit struct of the function's own name carries them
/// (the function lives in the value namespace, the struct in the type one),
/// as `#[differentiable]` does for users' functions.
macro_rules! companions {
    ($(#[$m:meta])* $name:ident) => {
        $(#[$m])*
        #[doc(hidden)]
        #[allow(non_camel_case_types)]
        pub struct $name {}
    };
}

/// `a * b`: a product of scalars, a scalar and a matrix, two matrices, or a
/// rotation and a vector.
///
/// ```
/// let (y, dy) = adrift::linalg::mul::jvp_full(2.0, 3.0, 1.0, 0.0);
/// assert_eq!((y, dy), (6.0, 3.0));
/// ```
#[inline]
pub fn mul<A: Product<B>, B: Tangent>(a: A, b: B) -> A::Output {
    a.product(b)
}
companions!(mul);
impl mul {
    #[inline]
    pub fn jvp_full<A: Product<B>, B: Tangent>(a: A, b: B, da: A, db: B) -> (A::Output, A::Output) {
        let mut dy = da.product(b);
        dy.accumulate(&a.product(db));
        (a.product(b), dy)
    }
    #[inline]
    pub fn pullback_full<A: Product<B>, B: Tangent>(
        a: A,
        b: B,
    ) -> (A::Output, impl FnOnce(A::Output) -> (A, B)) {
        (a.product(b), move |bar| {
            (A::bar_lhs(b, bar), a.bar_rhs(bar))
        })
    }
}

/// The forward mode of [`mul`], for `order = 2` functions (which
/// differentiate their own JVP).
#[inline]
pub fn mul_jvp<A: Product<B>, B: Tangent>(a: A, b: B, da: A, db: B) -> (A::Output, A::Output) {
    mul::jvp_full(a, b, da, db)
}
companions!(mul_jvp);
impl mul_jvp {
    #[inline]
    #[allow(clippy::type_complexity, clippy::too_many_arguments)]
    pub fn jvp_full<A: Product<B>, B: Tangent>(
        a: A,
        b: B,
        da: A,
        db: B,
        ta: A,
        tb: B,
        tda: A,
        tdb: B,
    ) -> ((A::Output, A::Output), (A::Output, A::Output)) {
        let (y, dy) = mul::jvp_full(a, b, da, db);
        let (_, ty) = mul::jvp_full(a, b, ta, tb);
        // d(da b + a db) = tda b + da tb + ta db + a tdb.
        let mut tdy = tda.product(b);
        tdy.accumulate(&da.product(tb));
        tdy.accumulate(&ta.product(db));
        tdy.accumulate(&a.product(tdb));
        ((y, dy), (ty, tdy))
    }
    #[inline]
    #[allow(clippy::type_complexity)]
    pub fn pullback_full<A: Product<B>, B: Tangent>(
        a: A,
        b: B,
        da: A,
        db: B,
    ) -> (
        (A::Output, A::Output),
        impl FnOnce((A::Output, A::Output)) -> (A, B, A, B),
    ) {
        let y = mul::jvp_full(a, b, da, db);
        (y, move |(bar_y, bar_dy): (A::Output, A::Output)| {
            let mut bar_a = A::bar_lhs(b, bar_y);
            bar_a.accumulate(&A::bar_lhs(db, bar_dy));
            let mut bar_b = a.bar_rhs(bar_y);
            bar_b.accumulate(&da.bar_rhs(bar_dy));
            (bar_a, bar_b, A::bar_lhs(b, bar_dy), a.bar_rhs(bar_dy))
        })
    }
}

/// `a / s`: a vector or matrix (or a scalar) divided by a scalar.
#[inline]
pub fn div<A: Quotient>(a: A, s: f64) -> A {
    a.quotient(s)
}
companions!(div);
impl div {
    #[inline]
    pub fn jvp_full<A: Quotient>(a: A, s: f64, da: A, ds: f64) -> (A, A) {
        let y = a.quotient(s);
        // (da - y ds) / s
        let mut dy = y;
        dy.scale(-ds);
        dy.accumulate(&da);
        (y, dy.quotient(s))
    }
    #[inline]
    pub fn pullback_full<A: Quotient>(a: A, s: f64) -> (A, impl FnOnce(A) -> (A, f64)) {
        let y = a.quotient(s);
        (y, move |bar: A| (bar.quotient(s), -bar.dot(&y) / s))
    }
}

/// The forward mode of [`div`], for `order = 2` functions.
#[inline]
pub fn div_jvp<A: Quotient>(a: A, s: f64, da: A, ds: f64) -> (A, A) {
    div::jvp_full(a, s, da, ds)
}
companions!(div_jvp);
impl div_jvp {
    #[inline]
    #[allow(clippy::too_many_arguments)]
    pub fn jvp_full<A: Quotient>(
        a: A,
        s: f64,
        da: A,
        ds: f64,
        ta: A,
        ts: f64,
        tda: A,
        tds: f64,
    ) -> ((A, A), (A, A)) {
        let (y, dy) = div::jvp_full(a, s, da, ds);
        let (_, ty) = div::jvp_full(a, s, ta, ts);
        // d[(da - y ds)/s] = (tda - ty ds - y tds - dy ts)/s.
        let mut t = tda;
        for (v, k) in [(ty, ds), (y, tds), (dy, ts)] {
            let mut v = v;
            v.scale(-k);
            t.accumulate(&v);
        }
        ((y, dy), (ty, t.quotient(s)))
    }
    #[inline]
    #[allow(clippy::type_complexity)]
    pub fn pullback_full<A: Quotient>(
        a: A,
        s: f64,
        da: A,
        ds: f64,
    ) -> ((A, A), impl FnOnce((A, A)) -> (A, f64, A, f64)) {
        let (y, dy) = div::jvp_full(a, s, da, ds);
        ((y, dy), move |(bar_y, bar_dy): (A, A)| {
            // dy = (da - y ds)/s first, then y = a/s.
            let mut bar_y = bar_y;
            let mut back = bar_dy;
            back.scale(-ds / s);
            bar_y.accumulate(&back);
            let bar_ds = -y.dot(&bar_dy) / s;
            let bar_s = -dy.dot(&bar_dy) / s - y.dot(&bar_y) / s;
            (bar_y.quotient(s), bar_s, bar_dy.quotient(s), bar_ds)
        })
    }
}

#[cfg(feature = "nalgebra")]
pub use with_nalgebra::*;

#[cfg(feature = "nalgebra")]
mod with_nalgebra {
    use super::{Product, Quotient};
    use crate::Tangent;
    use nalgebra::{Matrix2, Matrix3, Point, Rotation, SMatrix, SVector};

    type Vec3 = SVector<f64, 3>;

    /// Matrices, vectors (`R × 1`) and row vectors: a tangent is a matrix of
    /// the same shape, flattened column by column as nalgebra stores it.
    impl<const R: usize, const C: usize> Tangent for SMatrix<f64, R, C> {
        const DIM: usize = R * C;
        #[inline]
        fn zero() -> Self {
            Self::zeros()
        }
        #[inline]
        fn accumulate(&mut self, other: &Self) {
            *self += other;
        }
        #[inline]
        fn scale(&mut self, s: f64) {
            *self *= s;
        }
        #[inline]
        fn dot(&self, other: &Self) -> f64 {
            nalgebra::Matrix::dot(self, other)
        }
        fn write_flat(&self, out: &mut [f64]) {
            out.copy_from_slice(self.as_slice());
        }
        fn read_flat(src: &[f64]) -> Self {
            Self::from_column_slice(src)
        }
        fn names(prefix: &str, out: &mut Vec<String>) {
            for j in 0..C {
                for i in 0..R {
                    out.push(if C == 1 {
                        format!("{prefix}[{i}]")
                    } else {
                        format!("{prefix}[({i}, {j})]")
                    });
                }
            }
        }
    }

    /// Points: a tangent is a point whose coordinates are the displacement.
    impl<const D: usize> Tangent for Point<f64, D> {
        const DIM: usize = D;
        #[inline]
        fn zero() -> Self {
            Self::origin()
        }
        #[inline]
        fn accumulate(&mut self, other: &Self) {
            self.coords += other.coords;
        }
        #[inline]
        fn scale(&mut self, s: f64) {
            self.coords *= s;
        }
        #[inline]
        fn dot(&self, other: &Self) -> f64 {
            self.coords.dot(&other.coords)
        }
        fn write_flat(&self, out: &mut [f64]) {
            out.copy_from_slice(self.coords.as_slice());
        }
        fn read_flat(src: &[f64]) -> Self {
            Self::from(SVector::<f64, D>::from_column_slice(src))
        }
        fn names(prefix: &str, out: &mut Vec<String>) {
            out.extend((0..D).map(|i| format!("{prefix}[{i}]")));
        }
    }

    /// Rotations: a tangent is the derivative of the rotation's matrix, held
    /// in a `Rotation` (not itself orthogonal), so that `dR * v` is the
    /// matrix product.
    impl<const D: usize> Tangent for Rotation<f64, D> {
        const DIM: usize = D * D;
        #[inline]
        fn zero() -> Self {
            Self::from_matrix_unchecked(SMatrix::zeros())
        }
        #[inline]
        fn accumulate(&mut self, other: &Self) {
            *self = Self::from_matrix_unchecked(self.matrix() + other.matrix());
        }
        #[inline]
        fn scale(&mut self, s: f64) {
            *self = Self::from_matrix_unchecked(self.matrix() * s);
        }
        #[inline]
        fn dot(&self, other: &Self) -> f64 {
            self.matrix().dot(other.matrix())
        }
        fn write_flat(&self, out: &mut [f64]) {
            out.copy_from_slice(self.matrix().as_slice());
        }
        fn read_flat(src: &[f64]) -> Self {
            Self::from_matrix_unchecked(SMatrix::from_column_slice(src))
        }
        fn names(prefix: &str, out: &mut Vec<String>) {
            <SMatrix<f64, D, D> as Tangent>::names(prefix, out);
        }
    }

    // --- products -------------------------------------------------------

    impl<const R: usize, const K: usize, const C: usize> Product<SMatrix<f64, K, C>>
        for SMatrix<f64, R, K>
    {
        type Output = SMatrix<f64, R, C>;
        #[inline]
        fn product(self, b: SMatrix<f64, K, C>) -> Self::Output {
            self * b
        }
        #[inline]
        fn bar_lhs(b: SMatrix<f64, K, C>, bar: Self::Output) -> Self {
            bar * b.transpose()
        }
        #[inline]
        fn bar_rhs(self, bar: Self::Output) -> SMatrix<f64, K, C> {
            self.transpose() * bar
        }
    }

    impl<const R: usize, const C: usize> Product<SMatrix<f64, R, C>> for f64 {
        type Output = SMatrix<f64, R, C>;
        #[inline]
        fn product(self, b: SMatrix<f64, R, C>) -> Self::Output {
            self * b
        }
        #[inline]
        fn bar_lhs(b: SMatrix<f64, R, C>, bar: Self::Output) -> f64 {
            bar.dot(&b)
        }
        #[inline]
        fn bar_rhs(self, bar: Self::Output) -> SMatrix<f64, R, C> {
            bar * self
        }
    }

    impl<const R: usize, const C: usize> Product<f64> for SMatrix<f64, R, C> {
        type Output = SMatrix<f64, R, C>;
        #[inline]
        fn product(self, b: f64) -> Self::Output {
            self * b
        }
        #[inline]
        fn bar_lhs(b: f64, bar: Self::Output) -> Self {
            bar * b
        }
        #[inline]
        fn bar_rhs(self, bar: Self::Output) -> f64 {
            self.dot(&bar)
        }
    }

    impl<const D: usize, const C: usize> Product<SMatrix<f64, D, C>> for Rotation<f64, D> {
        type Output = SMatrix<f64, D, C>;
        #[inline]
        fn product(self, b: SMatrix<f64, D, C>) -> Self::Output {
            self * b
        }
        #[inline]
        fn bar_lhs(b: SMatrix<f64, D, C>, bar: Self::Output) -> Self {
            Rotation::from_matrix_unchecked(bar * b.transpose())
        }
        #[inline]
        fn bar_rhs(self, bar: Self::Output) -> SMatrix<f64, D, C> {
            self.matrix().transpose() * bar
        }
    }

    impl<const R: usize, const D: usize> Product<Rotation<f64, D>> for SMatrix<f64, R, D> {
        type Output = SMatrix<f64, R, D>;
        #[inline]
        fn product(self, b: Rotation<f64, D>) -> Self::Output {
            self * b
        }
        #[inline]
        fn bar_lhs(b: Rotation<f64, D>, bar: Self::Output) -> Self {
            bar * b.matrix().transpose()
        }
        #[inline]
        fn bar_rhs(self, bar: Self::Output) -> Rotation<f64, D> {
            Rotation::from_matrix_unchecked(self.transpose() * bar)
        }
    }

    impl<const D: usize> Product<Rotation<f64, D>> for Rotation<f64, D> {
        type Output = Rotation<f64, D>;
        #[inline]
        fn product(self, b: Rotation<f64, D>) -> Self::Output {
            self * b
        }
        #[inline]
        fn bar_lhs(b: Rotation<f64, D>, bar: Self::Output) -> Self {
            Rotation::from_matrix_unchecked(bar.matrix() * b.matrix().transpose())
        }
        #[inline]
        fn bar_rhs(self, bar: Self::Output) -> Rotation<f64, D> {
            Rotation::from_matrix_unchecked(self.matrix().transpose() * bar.matrix())
        }
    }

    impl<const D: usize> Product<Point<f64, D>> for Rotation<f64, D> {
        type Output = Point<f64, D>;
        #[inline]
        fn product(self, b: Point<f64, D>) -> Self::Output {
            self * b
        }
        #[inline]
        fn bar_lhs(b: Point<f64, D>, bar: Self::Output) -> Self {
            Rotation::from_matrix_unchecked(bar.coords * b.coords.transpose())
        }
        #[inline]
        fn bar_rhs(self, bar: Self::Output) -> Point<f64, D> {
            Point::from(self.matrix().transpose() * bar.coords)
        }
    }

    /// `a + b` and `a - b` of vectors, matrices and points, whose types
    /// differ where a point meets a vector (`p + v` is a point, `p - q` a
    /// vector): the cotangents go back in each operand's own type.
    pub trait Sum<B: Tangent>: Tangent {
        type Output: Tangent;
        fn plus(self, b: B) -> Self::Output;
        fn minus(self, b: B) -> Self::Output;
        fn bar_lhs(bar: Self::Output) -> Self;
        fn bar_rhs(bar: Self::Output) -> B;
    }
    impl<const R: usize, const C: usize> Sum<SMatrix<f64, R, C>> for SMatrix<f64, R, C> {
        type Output = SMatrix<f64, R, C>;
        #[inline]
        fn plus(self, b: Self) -> Self {
            self + b
        }
        #[inline]
        fn minus(self, b: Self) -> Self {
            self - b
        }
        #[inline]
        fn bar_lhs(bar: Self) -> Self {
            bar
        }
        #[inline]
        fn bar_rhs(bar: Self) -> Self {
            bar
        }
    }
    impl<const D: usize> Sum<SVector<f64, D>> for Point<f64, D> {
        type Output = Point<f64, D>;
        #[inline]
        fn plus(self, b: SVector<f64, D>) -> Self {
            self + b
        }
        #[inline]
        fn minus(self, b: SVector<f64, D>) -> Self {
            self - b
        }
        #[inline]
        fn bar_lhs(bar: Self) -> Self {
            bar
        }
        #[inline]
        fn bar_rhs(bar: Self) -> SVector<f64, D> {
            bar.coords
        }
    }
    /// `p - q` of points is the vector between them (`p + q` is refused by
    /// nalgebra, and so never reaches `plus`).
    impl<const D: usize> Sum<Point<f64, D>> for Point<f64, D> {
        type Output = SVector<f64, D>;
        #[inline]
        fn plus(self, b: Self) -> SVector<f64, D> {
            self.coords + b.coords
        }
        #[inline]
        fn minus(self, b: Self) -> SVector<f64, D> {
            self - b
        }
        #[inline]
        fn bar_lhs(bar: SVector<f64, D>) -> Self {
            Point::from(bar)
        }
        #[inline]
        fn bar_rhs(bar: SVector<f64, D>) -> Self {
            Point::from(bar)
        }
    }

    /// `a + b` of vectors, matrices, or a point and a vector.
    #[inline]
    pub fn add<A: Sum<B>, B: Tangent>(a: A, b: B) -> A::Output {
        a.plus(b)
    }
    companions!(add);
    impl add {
        #[inline]
        pub fn jvp_full<A: Sum<B>, B: Tangent>(a: A, b: B, da: A, db: B) -> (A::Output, A::Output) {
            (a.plus(b), da.plus(db))
        }
        #[inline]
        pub fn pullback_full<A: Sum<B>, B: Tangent>(
            a: A,
            b: B,
        ) -> (A::Output, impl FnOnce(A::Output) -> (A, B)) {
            (a.plus(b), |bar: A::Output| {
                (A::bar_lhs(bar), A::bar_rhs(bar))
            })
        }
    }

    /// `a - b` of vectors, matrices, points, or a point and a vector.
    #[inline]
    pub fn sub<A: Sum<B>, B: Tangent>(a: A, b: B) -> A::Output {
        a.minus(b)
    }
    companions!(sub);
    impl sub {
        #[inline]
        pub fn jvp_full<A: Sum<B>, B: Tangent>(a: A, b: B, da: A, db: B) -> (A::Output, A::Output) {
            (a.minus(b), da.minus(db))
        }
        #[inline]
        pub fn pullback_full<A: Sum<B>, B: Tangent>(
            a: A,
            b: B,
        ) -> (A::Output, impl FnOnce(A::Output) -> (A, B)) {
            (a.minus(b), |bar: A::Output| {
                let mut bar_b = A::bar_rhs(bar);
                bar_b.scale(-1.0);
                (A::bar_lhs(bar), bar_b)
            })
        }
    }

    impl<const R: usize, const C: usize> Quotient for SMatrix<f64, R, C> {
        #[inline]
        fn quotient(self, s: f64) -> Self {
            self / s
        }
    }

    // --- methods --------------------------------------------------------

    /// `a.dot(&b)`, the Euclidean (Frobenius) inner product.
    #[inline]
    pub fn dot<const R: usize, const C: usize>(
        a: SMatrix<f64, R, C>,
        b: SMatrix<f64, R, C>,
    ) -> f64 {
        a.dot(&b)
    }
    companions!(dot);
    impl dot {
        #[inline]
        pub fn jvp_full<const R: usize, const C: usize>(
            a: SMatrix<f64, R, C>,
            b: SMatrix<f64, R, C>,
            da: SMatrix<f64, R, C>,
            db: SMatrix<f64, R, C>,
        ) -> (f64, f64) {
            (a.dot(&b), da.dot(&b) + a.dot(&db))
        }
        #[inline]
        #[allow(clippy::type_complexity)]
        pub fn pullback_full<const R: usize, const C: usize>(
            a: SMatrix<f64, R, C>,
            b: SMatrix<f64, R, C>,
        ) -> (
            f64,
            impl FnOnce(f64) -> (SMatrix<f64, R, C>, SMatrix<f64, R, C>),
        ) {
            (a.dot(&b), move |bar: f64| (b * bar, a * bar))
        }
    }

    /// `a.cross(&b)` of 3-vectors.
    #[inline]
    pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
        a.cross(&b)
    }
    companions!(cross);
    impl cross {
        #[inline]
        pub fn jvp_full(a: Vec3, b: Vec3, da: Vec3, db: Vec3) -> (Vec3, Vec3) {
            (a.cross(&b), da.cross(&b) + a.cross(&db))
        }
        #[inline]
        pub fn pullback_full(a: Vec3, b: Vec3) -> (Vec3, impl FnOnce(Vec3) -> (Vec3, Vec3)) {
            // ȳ·(da×b) = da·(b×ȳ) and ȳ·(a×db) = db·(ȳ×a).
            (a.cross(&b), move |bar: Vec3| (b.cross(&bar), bar.cross(&a)))
        }
    }

    /// `a.component_mul(&b)`, the element-wise product.
    #[inline]
    pub fn component_mul<const R: usize, const C: usize>(
        a: SMatrix<f64, R, C>,
        b: SMatrix<f64, R, C>,
    ) -> SMatrix<f64, R, C> {
        a.component_mul(&b)
    }
    companions!(component_mul);
    impl component_mul {
        #[inline]
        pub fn jvp_full<const R: usize, const C: usize>(
            a: SMatrix<f64, R, C>,
            b: SMatrix<f64, R, C>,
            da: SMatrix<f64, R, C>,
            db: SMatrix<f64, R, C>,
        ) -> (SMatrix<f64, R, C>, SMatrix<f64, R, C>) {
            (
                a.component_mul(&b),
                da.component_mul(&b) + a.component_mul(&db),
            )
        }
        #[inline]
        #[allow(clippy::type_complexity)]
        pub fn pullback_full<const R: usize, const C: usize>(
            a: SMatrix<f64, R, C>,
            b: SMatrix<f64, R, C>,
        ) -> (
            SMatrix<f64, R, C>,
            impl FnOnce(SMatrix<f64, R, C>) -> (SMatrix<f64, R, C>, SMatrix<f64, R, C>),
        ) {
            (a.component_mul(&b), move |bar: SMatrix<f64, R, C>| {
                (bar.component_mul(&b), bar.component_mul(&a))
            })
        }
    }

    /// `a.norm()`, the Euclidean (Frobenius) norm. At `a = 0` its derivative
    /// is taken as 0, as `f64::hypot`'s is (a subgradient of the cone).
    #[inline]
    pub fn norm<const R: usize, const C: usize>(a: SMatrix<f64, R, C>) -> f64 {
        a.norm()
    }
    companions!(norm);
    impl norm {
        #[inline]
        pub fn jvp_full<const R: usize, const C: usize>(
            a: SMatrix<f64, R, C>,
            da: SMatrix<f64, R, C>,
        ) -> (f64, f64) {
            let n = a.norm();
            (n, if n == 0.0 { 0.0 } else { a.dot(&da) / n })
        }
        #[inline]
        pub fn pullback_full<const R: usize, const C: usize>(
            a: SMatrix<f64, R, C>,
        ) -> (f64, impl FnOnce(f64) -> (SMatrix<f64, R, C>,)) {
            let n = a.norm();
            (n, move |bar: f64| {
                (if n == 0.0 {
                    SMatrix::zeros()
                } else {
                    a * (bar / n)
                },)
            })
        }
    }

    /// `a.norm_squared()`.
    #[inline]
    pub fn norm_squared<const R: usize, const C: usize>(a: SMatrix<f64, R, C>) -> f64 {
        a.norm_squared()
    }
    companions!(norm_squared);
    impl norm_squared {
        #[inline]
        pub fn jvp_full<const R: usize, const C: usize>(
            a: SMatrix<f64, R, C>,
            da: SMatrix<f64, R, C>,
        ) -> (f64, f64) {
            (a.norm_squared(), 2.0 * a.dot(&da))
        }
        #[inline]
        pub fn pullback_full<const R: usize, const C: usize>(
            a: SMatrix<f64, R, C>,
        ) -> (f64, impl FnOnce(f64) -> (SMatrix<f64, R, C>,)) {
            (a.norm_squared(), move |bar: f64| (a * (2.0 * bar),))
        }
    }

    /// `a.normalize()`, `a / |a|`: not defined at `a = 0` (nalgebra gives
    /// NaN there, and so do its derivatives).
    #[inline]
    pub fn normalize<const R: usize, const C: usize>(a: SMatrix<f64, R, C>) -> SMatrix<f64, R, C> {
        a.normalize()
    }
    companions!(normalize);
    impl normalize {
        #[inline]
        pub fn jvp_full<const R: usize, const C: usize>(
            a: SMatrix<f64, R, C>,
            da: SMatrix<f64, R, C>,
        ) -> (SMatrix<f64, R, C>, SMatrix<f64, R, C>) {
            let u = a.normalize();
            let n = a.norm();
            (u, (da - u * u.dot(&da)) / n)
        }
        #[inline]
        #[allow(clippy::type_complexity)]
        pub fn pullback_full<const R: usize, const C: usize>(
            a: SMatrix<f64, R, C>,
        ) -> (
            SMatrix<f64, R, C>,
            impl FnOnce(SMatrix<f64, R, C>) -> (SMatrix<f64, R, C>,),
        ) {
            let u = a.normalize();
            let n = a.norm();
            (u, move |bar: SMatrix<f64, R, C>| {
                ((bar - u * u.dot(&bar)) / n,)
            })
        }
    }

    /// The transpose (of a matrix) or inverse (of a rotation), a linear map.
    pub trait Transpose: Tangent {
        type Output: Tangent;
        fn transposed(self) -> Self::Output;
        /// The transpose of the map itself, applied to a cotangent.
        fn untransposed(bar: Self::Output) -> Self;
    }
    impl<const R: usize, const C: usize> Transpose for SMatrix<f64, R, C> {
        type Output = SMatrix<f64, C, R>;
        #[inline]
        fn transposed(self) -> Self::Output {
            self.transpose()
        }
        #[inline]
        fn untransposed(bar: Self::Output) -> Self {
            bar.transpose()
        }
    }
    impl<const D: usize> Transpose for Rotation<f64, D> {
        type Output = Rotation<f64, D>;
        #[inline]
        fn transposed(self) -> Self::Output {
            self.transpose()
        }
        #[inline]
        fn untransposed(bar: Self::Output) -> Self {
            Rotation::from_matrix_unchecked(bar.matrix().transpose())
        }
    }

    /// `m.transpose()` of a matrix, or of a rotation (its inverse).
    #[inline]
    pub fn transpose<A: Transpose>(a: A) -> A::Output {
        a.transposed()
    }
    companions!(transpose);
    impl transpose {
        #[inline]
        pub fn jvp_full<A: Transpose>(a: A, da: A) -> (A::Output, A::Output) {
            (a.transposed(), da.transposed())
        }
        #[inline]
        pub fn pullback_full<A: Transpose>(a: A) -> (A::Output, impl FnOnce(A::Output) -> (A,)) {
            (a.transposed(), |bar| (A::untransposed(bar),))
        }
    }

    /// `r.inverse()` of a rotation: its transpose.
    #[inline]
    pub fn inverse<const D: usize>(r: Rotation<f64, D>) -> Rotation<f64, D> {
        r.inverse()
    }
    companions!(inverse);
    impl inverse {
        #[inline]
        pub fn jvp_full<const D: usize>(
            r: Rotation<f64, D>,
            dr: Rotation<f64, D>,
        ) -> (Rotation<f64, D>, Rotation<f64, D>) {
            (r.inverse(), dr.transposed())
        }
        #[inline]
        #[allow(clippy::type_complexity)]
        pub fn pullback_full<const D: usize>(
            r: Rotation<f64, D>,
        ) -> (
            Rotation<f64, D>,
            impl FnOnce(Rotation<f64, D>) -> (Rotation<f64, D>,),
        ) {
            (r.inverse(), |bar: Rotation<f64, D>| {
                (Rotation::<f64, D>::untransposed(bar),)
            })
        }
    }

    /// Square matrices whose determinant has a closed-form derivative: the
    /// cofactor matrix, `∂ det A / ∂A`.
    pub trait Determinant: Tangent {
        fn det(self) -> f64;
        fn cofactors(self) -> Self;
    }
    impl Determinant for Matrix2<f64> {
        #[inline]
        fn det(self) -> f64 {
            self.determinant()
        }
        #[inline]
        fn cofactors(self) -> Self {
            Matrix2::new(self[(1, 1)], -self[(1, 0)], -self[(0, 1)], self[(0, 0)])
        }
    }
    impl Determinant for Matrix3<f64> {
        #[inline]
        fn det(self) -> f64 {
            self.determinant()
        }
        #[inline]
        fn cofactors(self) -> Self {
            // det = r0·(r1×r2): the gradient in each row is the cross
            // product of the other two, in cyclic order.
            let r = |i: usize| Vec3::new(self[(i, 0)], self[(i, 1)], self[(i, 2)]);
            let (r0, r1, r2) = (r(0), r(1), r(2));
            let (c0, c1, c2) = (r1.cross(&r2), r2.cross(&r0), r0.cross(&r1));
            Matrix3::new(c0.x, c0.y, c0.z, c1.x, c1.y, c1.z, c2.x, c2.y, c2.z)
        }
    }

    impl Determinant for nalgebra::Matrix4<f64> {
        #[inline]
        fn det(self) -> f64 {
            self.determinant()
        }
        fn cofactors(self) -> Self {
            // (−1)^(i+j) times the determinant of the minor without row i
            // and column j.
            Self::from_fn(|i, j| {
                let minor: Matrix3<f64> = self.remove_row(i).remove_column(j);
                let sign = if (i + j) % 2 == 0 { 1.0 } else { -1.0 };
                sign * minor.determinant()
            })
        }
    }

    /// `m.determinant()` of a 2×2, 3×3 or 4×4 matrix.
    #[inline]
    pub fn determinant<A: Determinant>(a: A) -> f64 {
        a.det()
    }
    companions!(determinant);
    impl determinant {
        #[inline]
        pub fn jvp_full<A: Determinant>(a: A, da: A) -> (f64, f64) {
            (a.det(), a.cofactors().dot(&da))
        }
        #[inline]
        pub fn pullback_full<A: Determinant>(a: A) -> (f64, impl FnOnce(f64) -> (A,)) {
            (a.det(), move |bar: f64| {
                let mut c = a.cofactors();
                c.scale(bar);
                (c,)
            })
        }
    }

    /// nalgebra's methods under the names of a `#[differentiable]`
    /// method's companions (`__dot_jvp_full`, `__dot_pullback_full`), for a
    /// receiver whose type the macro cannot see (a field, a call's result, a
    /// type alias): `a.dot(&b)` is then nalgebra's for a nalgebra value and
    /// the user's own `#[differentiable]` method for a type of theirs (an
    /// inherent method takes precedence over these).
    #[doc(hidden)]
    pub mod methods {
        use super::{Determinant, Product, Transpose, Vec3};
        use crate::__private::TangentArg;
        use crate::Tangent;
        use nalgebra::{Rotation, SMatrix};

        macro_rules! unary {
            ($tr:ident, $jvp:ident, $pb:ident, $f:ident, [$($g:tt)*], [$($u:ident),*], $ty:ty, $out:ty) => {
                pub trait $tr: Sized {
                    type Out;
                    fn $jvp(&self, d: impl TangentArg<Self>) -> (Self::Out, Self::Out);
                    fn $pb(&self) -> (Self::Out, impl FnOnce(Self::Out) -> (Self,) + use<Self>);
                }
                impl<$($g)*> $tr for $ty {
                    type Out = $out;
                    #[inline]
                    fn $jvp(&self, d: impl TangentArg<Self>) -> ($out, $out) {
                        super::$f::jvp_full(*self, d.get())
                    }
                    #[inline]
                    fn $pb(&self) -> ($out, impl FnOnce($out) -> (Self,) + use<$($u),*>) {
                        super::$f::pullback_full(*self)
                    }
                }
            };
        }
        macro_rules! binary {
            ($tr:ident, $jvp:ident, $pb:ident, $f:ident, [$($g:tt)*], [$($u:ident),*], $ty:ty, $out:ty) => {
                pub trait $tr: Sized {
                    type Out;
                    fn $jvp(&self, b: &Self, d: impl TangentArg<Self>, db: &Self)
                        -> (Self::Out, Self::Out);
                    fn $pb(&self, b: &Self)
                        -> (Self::Out, impl FnOnce(Self::Out) -> (Self, Self) + use<Self>);
                }
                impl<$($g)*> $tr for $ty {
                    type Out = $out;
                    #[inline]
                    fn $jvp(&self, b: &Self, d: impl TangentArg<Self>, db: &Self) -> ($out, $out) {
                        super::$f::jvp_full(*self, *b, d.get(), *db)
                    }
                    #[inline]
                    fn $pb(&self, b: &Self) -> ($out, impl FnOnce($out) -> (Self, Self) + use<$($u),*>) {
                        super::$f::pullback_full(*self, *b)
                    }
                }
            };
        }
        type M<const R: usize, const C: usize> = SMatrix<f64, R, C>;
        binary!(AdriftDot, __dot_jvp_full, __dot_pullback_full, dot,
            [const R: usize, const C: usize], [R, C], M<R, C>, f64);
        binary!(
            AdriftCross,
            __cross_jvp_full,
            __cross_pullback_full,
            cross,
            [],
            [],
            Vec3,
            Vec3
        );
        binary!(AdriftComponentMul, __component_mul_jvp_full, __component_mul_pullback_full,
            component_mul, [const R: usize, const C: usize], [R, C], M<R, C>, M<R, C>);
        unary!(AdriftNorm, __norm_jvp_full, __norm_pullback_full, norm,
            [const R: usize, const C: usize], [R, C], M<R, C>, f64);
        unary!(AdriftMagnitude, __magnitude_jvp_full, __magnitude_pullback_full, norm,
            [const R: usize, const C: usize], [R, C], M<R, C>, f64);
        unary!(AdriftNormSquared, __norm_squared_jvp_full, __norm_squared_pullback_full,
            norm_squared, [const R: usize, const C: usize], [R, C], M<R, C>, f64);
        unary!(AdriftMagnitudeSquared, __magnitude_squared_jvp_full,
            __magnitude_squared_pullback_full, norm_squared,
            [const R: usize, const C: usize], [R, C], M<R, C>, f64);
        unary!(AdriftNormalize, __normalize_jvp_full, __normalize_pullback_full, normalize,
            [const R: usize, const C: usize], [R, C], M<R, C>, M<R, C>);
        unary!(AdriftInverse, __inverse_jvp_full, __inverse_pullback_full, inverse,
            [const D: usize], [D], Rotation<f64, D>, Rotation<f64, D>);
        unary!(AdriftTranspose, __transpose_jvp_full, __transpose_pullback_full, transpose,
            [A: Transpose], [A], A, A::Output);
        unary!(AdriftDeterminant, __determinant_jvp_full, __determinant_pullback_full,
            determinant, [A: Determinant], [A], A, f64);

        /// `a.scale(s)`.
        pub trait AdriftScale: Sized {
            type Out;
            fn __scale_jvp_full(
                &self,
                s: f64,
                d: impl TangentArg<Self>,
                ds: f64,
            ) -> (Self::Out, Self::Out);
            fn __scale_pullback_full(
                &self,
                s: f64,
            ) -> (Self::Out, impl FnOnce(Self::Out) -> (Self, f64) + use<Self>);
        }
        impl<A: Product<f64> + Tangent> AdriftScale for A {
            type Out = A::Output;
            #[inline]
            fn __scale_jvp_full(
                &self,
                s: f64,
                d: impl TangentArg<Self>,
                ds: f64,
            ) -> (A::Output, A::Output) {
                super::super::mul::jvp_full(*self, s, d.get(), ds)
            }
            #[inline]
            fn __scale_pullback_full(
                &self,
                s: f64,
            ) -> (A::Output, impl FnOnce(A::Output) -> (A, f64) + use<A>) {
                super::super::mul::pullback_full(*self, s)
            }
        }
    }

    /// Whether `m.try_inverse()` is `Some`: the decision of
    /// `if let Some(inv) = m.try_inverse()` (also `match`, `let .. else`,
    /// `?` and `.unwrap_or(d)`), which `#[differentiable]` reads as this
    /// test and `m.try_inverse().unwrap()` in the `Some` arm.
    ///
    /// ```
    /// use adrift::nalgebra::Matrix2;
    /// assert!(adrift::linalg::invertible(Matrix2::new(1.0, 2.0, 3.0, 4.0)));
    /// assert!(!adrift::linalg::invertible(Matrix2::new(1.0, 2.0, 2.0, 4.0)));
    /// ```
    #[inline]
    pub fn invertible<const D: usize>(a: SMatrix<f64, D, D>) -> bool {
        a.try_inverse().is_some()
    }

    /// `m.try_inverse().unwrap()` (or `.expect(..)`) of a square matrix:
    /// the inverse, panicking where the matrix is singular as the user's
    /// `unwrap` does. `d(A⁻¹) = −A⁻¹ dA A⁻¹`.
    #[inline]
    #[track_caller]
    pub fn inverse_matrix<const D: usize>(a: SMatrix<f64, D, D>) -> SMatrix<f64, D, D> {
        match a.try_inverse() {
            Some(y) => y,
            None => panic!("`try_inverse()` of a singular matrix: {a}"),
        }
    }
    companions!(inverse_matrix);
    impl inverse_matrix {
        #[inline]
        #[track_caller]
        pub fn jvp_full<const D: usize>(
            a: SMatrix<f64, D, D>,
            da: SMatrix<f64, D, D>,
        ) -> (SMatrix<f64, D, D>, SMatrix<f64, D, D>) {
            let y = inverse_matrix(a);
            (y, -(y * da * y))
        }
        #[inline]
        #[track_caller]
        #[allow(clippy::type_complexity)]
        pub fn pullback_full<const D: usize>(
            a: SMatrix<f64, D, D>,
        ) -> (
            SMatrix<f64, D, D>,
            impl FnOnce(SMatrix<f64, D, D>) -> (SMatrix<f64, D, D>,),
        ) {
            let y = inverse_matrix(a);
            (y, move |bar: SMatrix<f64, D, D>| {
                let yt = y.transpose();
                (-(yt * bar * yt),)
            })
        }
    }

    // --- constructors ---------------------------------------------------

    /// A constructor from scalars: `$build($args)`; its tangent is the same
    /// constructor of the tangents, and the cotangent of argument k is the
    /// element it filled (`$at` lists them in argument order).
    macro_rules! constructor {
        ($(#[$m:meta])* $name:ident -> $ty:ty = $build:path;
         [$($a:ident),+] [$($d:ident),+] [$($at:expr),+]) => {
            $(#[$m])*
            #[inline]
            #[allow(clippy::too_many_arguments)]
            pub fn $name($($a: f64),+) -> $ty {
                $build($($a),+)
            }
            companions!($name);
            impl $name {
                #[inline]
                #[allow(clippy::too_many_arguments)]
                pub fn jvp_full($($a: f64,)+ $($d: f64),+) -> ($ty, $ty) {
                    ($build($($a),+), $build($($d),+))
                }
                #[inline]
                #[allow(clippy::too_many_arguments, clippy::type_complexity)]
                pub fn pullback_full($($a: f64),+) -> ($ty, impl FnOnce($ty) -> ($(constructor!(@f64 $a),)+)) {
                    ($build($($a),+), |bar: $ty| ($(bar[$at],)+))
                }
            }
        };
        (@f64 $a:ident) => { f64 };
    }

    constructor!(
        /// `Vector2::new(x, y)`.
        vector2 -> nalgebra::Vector2<f64> = nalgebra::Vector2::new;
        [x, y] [dx, dy] [0, 1]
    );
    constructor!(
        /// `Vector3::new(x, y, z)`.
        vector3 -> nalgebra::Vector3<f64> = nalgebra::Vector3::new;
        [x, y, z] [dx, dy, dz] [0, 1, 2]
    );
    constructor!(
        /// `Vector4::new(x, y, z, w)`.
        vector4 -> nalgebra::Vector4<f64> = nalgebra::Vector4::new;
        [x, y, z, w] [dx, dy, dz, dw] [0, 1, 2, 3]
    );
    constructor!(
        /// `RowVector2::new(x, y)`.
        row_vector2 -> nalgebra::RowVector2<f64> = nalgebra::RowVector2::new;
        [x, y] [dx, dy] [0, 1]
    );
    constructor!(
        /// `RowVector3::new(x, y, z)`.
        row_vector3 -> nalgebra::RowVector3<f64> = nalgebra::RowVector3::new;
        [x, y, z] [dx, dy, dz] [0, 1, 2]
    );
    constructor!(
        /// `RowVector4::new(x, y, z, w)`.
        row_vector4 -> nalgebra::RowVector4<f64> = nalgebra::RowVector4::new;
        [x, y, z, w] [dx, dy, dz, dw] [0, 1, 2, 3]
    );
    constructor!(
        /// `Point2::new(x, y)`.
        point2 -> nalgebra::Point2<f64> = nalgebra::Point2::new;
        [x, y] [dx, dy] [0, 1]
    );
    constructor!(
        /// `Point3::new(x, y, z)`.
        point3 -> nalgebra::Point3<f64> = nalgebra::Point3::new;
        [x, y, z] [dx, dy, dz] [0, 1, 2]
    );
    constructor!(
        /// `Matrix2::new(m11, m12, m21, m22)`, row by row as nalgebra takes them.
        matrix2 -> nalgebra::Matrix2<f64> = nalgebra::Matrix2::new;
        [m11, m12, m21, m22] [d11, d12, d21, d22] [(0, 0), (0, 1), (1, 0), (1, 1)]
    );
    constructor!(
        /// `Matrix3::new(m11, .., m33)`, row by row as nalgebra takes them.
        matrix3 -> nalgebra::Matrix3<f64> = nalgebra::Matrix3::new;
        [m11, m12, m13, m21, m22, m23, m31, m32, m33]
        [d11, d12, d13, d21, d22, d23, d31, d32, d33]
        [(0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2), (2, 0), (2, 1), (2, 2)]
    );
    constructor!(
        /// `Matrix4::new(m11, .., m44)`, row by row as nalgebra takes them.
        matrix4 -> nalgebra::Matrix4<f64> = nalgebra::Matrix4::new;
        [m11, m12, m13, m14, m21, m22, m23, m24, m31, m32, m33, m34, m41, m42, m43, m44]
        [d11, d12, d13, d14, d21, d22, d23, d24, d31, d32, d33, d34, d41, d42, d43, d44]
        [(0, 0), (0, 1), (0, 2), (0, 3), (1, 0), (1, 1), (1, 2), (1, 3),
         (2, 0), (2, 1), (2, 2), (2, 3), (3, 0), (3, 1), (3, 2), (3, 3)]
    );

    /// `Rotation2::new(angle)`.
    #[inline]
    pub fn rotation2(angle: f64) -> nalgebra::Rotation2<f64> {
        nalgebra::Rotation2::new(angle)
    }
    companions!(rotation2);
    impl rotation2 {
        /// dR/dθ = R·J with J the quarter turn.
        fn slope(angle: f64) -> Matrix2<f64> {
            let (s, c) = angle.sin_cos();
            Matrix2::new(-s, -c, c, -s)
        }
        #[inline]
        pub fn jvp_full(
            angle: f64,
            d: f64,
        ) -> (nalgebra::Rotation2<f64>, nalgebra::Rotation2<f64>) {
            (
                nalgebra::Rotation2::new(angle),
                Rotation::from_matrix_unchecked(Self::slope(angle) * d),
            )
        }
        #[inline]
        pub fn pullback_full(
            angle: f64,
        ) -> (
            nalgebra::Rotation2<f64>,
            impl FnOnce(nalgebra::Rotation2<f64>) -> (f64,),
        ) {
            (
                nalgebra::Rotation2::new(angle),
                move |bar: nalgebra::Rotation2<f64>| (bar.matrix().dot(&Self::slope(angle)),),
            )
        }
    }

    /// `Rotation3::from_euler_angles(roll, pitch, yaw)`: `Rz(yaw) Ry(pitch)
    /// Rx(roll)`, nalgebra's convention.
    #[inline]
    pub fn rotation3_from_euler_angles(
        roll: f64,
        pitch: f64,
        yaw: f64,
    ) -> nalgebra::Rotation3<f64> {
        nalgebra::Rotation3::from_euler_angles(roll, pitch, yaw)
    }
    companions!(rotation3_from_euler_angles);
    impl rotation3_from_euler_angles {
        /// The three partial derivatives of the matrix, in argument order.
        fn slopes(roll: f64, pitch: f64, yaw: f64) -> [Matrix3<f64>; 3] {
            let (sr, cr) = roll.sin_cos();
            let (sp, cp) = pitch.sin_cos();
            let (sy, cy) = yaw.sin_cos();
            let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, cr, -sr, 0.0, sr, cr);
            let ry = Matrix3::new(cp, 0.0, sp, 0.0, 1.0, 0.0, -sp, 0.0, cp);
            let rz = Matrix3::new(cy, -sy, 0.0, sy, cy, 0.0, 0.0, 0.0, 1.0);
            let drx = Matrix3::new(0.0, 0.0, 0.0, 0.0, -sr, -cr, 0.0, cr, -sr);
            let dry = Matrix3::new(-sp, 0.0, cp, 0.0, 0.0, 0.0, -cp, 0.0, -sp);
            let drz = Matrix3::new(-sy, -cy, 0.0, cy, -sy, 0.0, 0.0, 0.0, 0.0);
            [rz * ry * drx, rz * dry * rx, drz * ry * rx]
        }
        #[inline]
        pub fn jvp_full(
            roll: f64,
            pitch: f64,
            yaw: f64,
            d_roll: f64,
            d_pitch: f64,
            d_yaw: f64,
        ) -> (nalgebra::Rotation3<f64>, nalgebra::Rotation3<f64>) {
            let [a, b, c] = Self::slopes(roll, pitch, yaw);
            (
                nalgebra::Rotation3::from_euler_angles(roll, pitch, yaw),
                Rotation::from_matrix_unchecked(a * d_roll + b * d_pitch + c * d_yaw),
            )
        }
        #[inline]
        #[allow(clippy::type_complexity)]
        pub fn pullback_full(
            roll: f64,
            pitch: f64,
            yaw: f64,
        ) -> (
            nalgebra::Rotation3<f64>,
            impl FnOnce(nalgebra::Rotation3<f64>) -> (f64, f64, f64),
        ) {
            (
                nalgebra::Rotation3::from_euler_angles(roll, pitch, yaw),
                move |bar: nalgebra::Rotation3<f64>| {
                    let [a, b, c] = Self::slopes(roll, pitch, yaw);
                    let m = bar.matrix();
                    (m.dot(&a), m.dot(&b), m.dot(&c))
                },
            )
        }
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        /// Central differences of the rotation's matrix in each angle.
        #[test]
        fn euler_slopes_are_the_matrix_derivatives() {
            let (r, p, y) = (0.3, -0.7, 1.1);
            let h = 1e-6;
            let m = |r, p, y| *nalgebra::Rotation3::from_euler_angles(r, p, y).matrix();
            let fd = [
                (m(r + h, p, y) - m(r - h, p, y)) / (2.0 * h),
                (m(r, p + h, y) - m(r, p - h, y)) / (2.0 * h),
                (m(r, p, y + h) - m(r, p, y - h)) / (2.0 * h),
            ];
            let slopes = rotation3_from_euler_angles::slopes(r, p, y);
            for (s, f) in slopes.iter().zip(&fd) {
                assert!((s - f).norm() < 1e-9, "{s} against {f}");
            }
        }

        #[test]
        fn cofactors_are_the_determinants_gradient() {
            let a = Matrix3::new(2.0, -1.0, 0.5, 0.3, 4.0, 1.0, -2.0, 0.7, 3.0);
            let h = 1e-6;
            let c = a.cofactors();
            for k in 0..9 {
                let mut e = Matrix3::zeros();
                e[k] = h;
                let fd = ((a + e).determinant() - (a - e).determinant()) / (2.0 * h);
                assert!((c[k] - fd).abs() < 1e-8, "{k}: {} against {fd}", c[k]);
            }
            let b = Matrix2::new(2.0, -1.0, 0.5, 3.0);
            let cb = b.cofactors();
            for k in 0..4 {
                let mut e = Matrix2::zeros();
                e[k] = h;
                let fd = ((b + e).determinant() - (b - e).determinant()) / (2.0 * h);
                assert!((cb[k] - fd).abs() < 1e-8);
            }
        }
    }
}
