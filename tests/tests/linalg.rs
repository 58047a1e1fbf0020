//! nalgebra inside differentiable models: fixed-size vectors, matrices,
//! points and rotations as arguments, fields, locals and results, with
//! their products, `dot`, `cross`, `norm`, `normalize`, `transpose` and
//! `determinant`. Each function's `check(..)` compares its companions with
//! central differences, the dot-product identity and its own primal.

use adrift::nalgebra::{Matrix2, Matrix3, Point3, Rotation3, Vector2, Vector3};
use adrift::{Tangent, differentiable};

/// A rigid body's parameters, with nalgebra fields.
#[derive(Clone, Copy, Debug, Tangent)]
pub struct Body {
    #[tangent(range = 0.5..2.0)]
    pub mass: f64,
    /// Inertia tensor about the centre of mass, body axes.
    #[tangent(range = -2.0..2.0)]
    pub inertia: Matrix3<f64>,
    /// Where the force acts, from the centre of mass.
    #[tangent(range = -1.0..1.0)]
    pub arm: Vector3<f64>,
}

/// The moment of a force about the centre of mass.
#[differentiable(check(f = -1.0..1.0, b = -1.0..1.0))]
pub fn moment(f: Vector3<f64>, b: &Body) -> Vector3<f64> {
    b.arm.cross(&f)
}

/// Euler's equations: ω̇ = I⁻¹ (M − ω × Iω), with I's inverse given.
#[differentiable(check(w = -1.0..1.0, m = -1.0..1.0, inv = -1.0..1.0, b = -1.0..1.0))]
pub fn euler(w: Vector3<f64>, m: Vector3<f64>, inv: Matrix3<f64>, b: &Body) -> Vector3<f64> {
    let iw = b.inertia * w;
    inv * (m - w.cross(&iw))
}

/// Kinetic energy of rotation, ½ ωᵀ I ω, by three routes that must agree.
#[differentiable(check(w = -1.0..1.0, b = -1.0..1.0))]
pub fn energy(w: Vector3<f64>, b: &Body) -> f64 {
    let a = 0.5 * w.dot(&(b.inertia * w));
    let t = (w.transpose() * b.inertia * w)[(0, 0)] * 0.5;
    let c = 0.5 * (b.inertia * w).dot(&w);
    (a + t + c) / 3.0
}

/// A wheel's contact point in the world: body rotation from Euler angles,
/// then the suspension's offset.
#[differentiable(check(roll = -0.3..0.3, pitch = -0.3..0.3, yaw = -3.0..3.0, cg = -5.0..5.0))]
pub fn contact(roll: f64, pitch: f64, yaw: f64, cg: Point3<f64>) -> Point3<f64> {
    let r = Rotation3::from_euler_angles(roll, pitch, yaw);
    let offset = Vector3::new(1.4, -0.8, -0.35);
    cg + r * offset
}

/// The unit direction of travel and the speed, from a velocity.
#[differentiable(check(v = 0.5..30.0))]
pub fn heading(v: Vector2<f64>) -> (Vector2<f64>, f64) {
    (v.normalize(), v.norm())
}

/// The area of a triangle and its normal's z component.
#[differentiable(check(a = -1.0..1.0, b = -1.0..1.0, c = -1.0..1.0))]
pub fn triangle(a: Vector3<f64>, b: Vector3<f64>, c: Vector3<f64>) -> [f64; 2] {
    let n = (b - a).cross(&(c - a));
    [0.5 * n.norm(), n.normalize().z]
}

/// Determinants and a matrix built from scalars (row by row).
#[differentiable(check(k = -2.0..2.0, c = -2.0..2.0))]
pub fn determinants(k: [f64; 4], c: f64) -> f64 {
    let m = Matrix2::new(k[0], k[1], k[2], k[3]);
    let m3 = Matrix3::new(k[0], c, 0.3, k[1], k[2], c * c, -0.5, k[3], 1.0 + c);
    m.determinant() * 2.0 + m3.determinant() - (m * m.transpose()).determinant()
}

/// Elements read and written: `v.x`, `v[1]`, `m[(i, j)]`, and assignment.
#[differentiable(check(v = -1.0..1.0, s = -2.0..2.0))]
pub fn elements(v: Vector3<f64>, s: f64) -> f64 {
    let mut w = v * s;
    w.x = v.y * v.z;
    w[2] = s;
    let m = Matrix3::identity() * s + w * v.transpose();
    m[(0, 1)] * w.x + w[1] - m[(2, 2)] + (-w).component_mul(&v).norm_squared()
}

/// Products of two fields whose types the macro cannot see are matrix
/// products, in order: `I·I` is not taken as a product of scalars.
#[differentiable(check(b = -1.0..1.0))]
pub fn field_products(b: &Body) -> f64 {
    let sq = b.inertia * b.inertia;
    let k = b.mass * b.mass;
    sq[(0, 1)] * k + (b.inertia * b.arm).x + (b.arm.transpose() * b.inertia)[(0, 2)]
}

/// A loop that accumulates vectors.
#[differentiable(check(xs = -1.0..1.0))]
pub fn centroid(xs: [Vector3<f64>; 4]) -> Vector3<f64> {
    let mut c = Vector3::zeros();
    for x in xs {
        c += x / 4.0;
    }
    c
}

/// A linear solve through the inverse: the deflection of two springs in
/// series under two loads (the stiffness matrix is positive definite over
/// the ranges).
#[differentiable(check(k = 1.0..3.0, f = -1.0..1.0))]
pub fn deflection(k: [f64; 3], f: Vector2<f64>) -> Vector2<f64> {
    let m = Matrix2::new(k[0] + k[1], -k[1], -k[1], k[1] + k[2]);
    m.try_inverse().unwrap() * f
}

/// The same solve where the matrix may be singular, in the forms a
/// `try_inverse()` is tested in: `if let`, `match` and `unwrap_or`.
#[differentiable(check(k = -1.0..3.0, f = -1.0..1.0))]
pub fn guarded_deflection(k: [f64; 3], f: Vector2<f64>) -> f64 {
    let m = Matrix2::new(k[0] + k[1], -k[1], -k[1], k[1] + k[2]);
    let a = if let Some(inv) = m.try_inverse() {
        (inv * f).norm_squared()
    } else {
        0.0
    };
    let b = match (m * m).try_inverse() {
        Some(inv) => (inv * f).x,
        None => f.y,
    };
    let c = m.transpose().try_inverse().unwrap_or(Matrix2::identity()) * f;
    a + b + c.y
}

#[test]
fn a_singular_matrix_takes_the_none_arm() {
    let k = [1.0, -0.5, 1.0]; // m = [[0.5, 0.5], [0.5, 0.5]], singular
    let f = Vector2::new(1.0, 2.0);
    assert_eq!(guarded_deflection(k, f), 0.0 + 2.0 + 2.0);
    let (y, (bk, bf)) = guarded_deflection_vjp(k, f, 1.0);
    assert_eq!(y, 4.0);
    assert_eq!(bk, [0.0; 3]);
    assert_eq!(bf, Vector2::new(0.0, 2.0));
}

/// A plane vector of one's own, with methods named like nalgebra's.
#[derive(Clone, Copy, Debug, Tangent)]
pub struct V2 {
    pub x: f64,
    pub y: f64,
}

#[differentiable]
impl V2 {
    pub fn dot(&self, o: &V2) -> f64 {
        self.x * o.x + self.y * o.y
    }
    pub fn norm(&self) -> f64 {
        self.x.hypot(self.y)
    }
    pub fn scale(&self, s: f64) -> V2 {
        V2 {
            x: s * self.x,
            y: s * self.y,
        }
    }
}

/// Both in one body: the own type's methods are its own, a nalgebra
/// field's are nalgebra's (neither type is visible to the macro).
#[differentiable(check(a = -1.0..1.0, f = -1.0..1.0, b = -1.0..1.0))]
pub fn own_and_nalgebra(a: &V2, f: Vector3<f64>, b: &Body) -> f64 {
    let c = a.scale(2.0);
    let m = b.arm;
    c.dot(a) + a.norm() + m.dot(&f) + m.scale(0.5).norm() + b.arm.cross(&f).norm_squared()
}

/// A type alias the macro cannot see through: its values are of unknown
/// type, so their products and methods go through `adrift::linalg` too.
type V3 = Vector3<f64>;

#[differentiable(check(a = -1.0..1.0, s = -1.0..1.0))]
pub fn through_alias(a: V3, s: f64) -> f64 {
    let b = a * s;
    (b.cross(&a) + b).norm_squared() + (a / 2.0).norm()
}

#[test]
fn a_norm_at_zero_has_a_zero_derivative() {
    let (n, dn) = heading_jvp(Vector2::zeros(), Vector2::x());
    assert_eq!(n.1, 0.0);
    assert_eq!(dn.1, 0.0);
    let (_, (bar_a, bar_s)) = through_alias_vjp(Vector3::zeros(), 0.0, 1.0);
    assert_eq!((bar_a, bar_s), (Vector3::zeros(), 0.0));
}

#[test]
#[should_panic(expected = "singular")]
fn a_singular_inverse_panics_as_the_primal_does() {
    deflection_jvp(
        [0.0, 0.0, 0.0],
        Vector2::x(),
        [1.0, 0.0, 0.0],
        Vector2::zeros(),
    );
}

/// A field holding a matrix or vector, times and over scalars: the scalar's
/// cotangent is the dot product with the field.
#[differentiable(check(b = -1.0..1.0, s = 0.5..2.0, w = -1.0..1.0))]
pub fn scaled_fields(b: &Body, s: f64, w: Vector3<f64>) -> Vector3<f64> {
    (b.inertia * s) * w + s * b.inertia * w + (b.inertia / s) * w + b.arm * s
        - b.inertia / b.mass * b.arm
}

/// Suspension hardpoints as fields: a difference of two fields bound
/// without a type is still a vector.
#[derive(Clone, Copy, Debug, Tangent)]
pub struct Strut {
    #[tangent(range = 0.3..0.7)]
    pub top: Vector3<f64>,
    #[tangent(range = -0.2..0.2)]
    pub bottom: Vector3<f64>,
}

#[differentiable(check(s = -1.0..1.0, k = 1.0..2.0))]
pub fn strut_length(s: &Strut, k: f64) -> f64 {
    let d = s.top - s.bottom;
    let e = -(s.bottom - s.top);
    d.norm() * k + e.dot(&d) + (d * k).x
}

/// Points and vectors passed by reference, as a helper would take them.
#[differentiable(check(a = -1.0..1.0, b = 2.0..3.0, v = -1.0..1.0))]
pub fn by_reference(a: &Point3<f64>, b: &Point3<f64>, v: &Vector3<f64>) -> f64 {
    (a - b).norm() + v.dot(v) + (b - a).dot(v)
}

/// A 4×4 determinant and a row vector.
#[differentiable(check(k = -1.0..1.0))]
pub fn four_by_four(k: [f64; 4]) -> f64 {
    let m = adrift::nalgebra::Matrix4::new(
        2.0, k[0], 0.0, 0.1, k[1], 1.5, k[2], 0.0, 0.0, k[3], 3.0, 0.2, 0.3, 0.0, k[0], 1.0,
    );
    let r = adrift::nalgebra::RowVector3::new(k[0], k[1], 1.0);
    m.determinant() + (r * Vector3::new(1.0, 2.0, k[2]))[0]
}

/// An inertia tensor turned into the world frame, `R I Rᵀ`, with the
/// rotation on both sides of the matrix.
#[differentiable(check(yaw = -3.0..3.0, b = -1.0..1.0))]
pub fn world_inertia(yaw: f64, b: &Body) -> f64 {
    let r = Rotation3::from_euler_angles(0.1, -0.2, yaw);
    let i = r * b.inertia * r.inverse();
    i[(0, 1)] + i[(2, 2)]
}

/// Products of two integer fields (unseen types too) stay integers, with no
/// derivative: a loop bound from a grid's size.
#[derive(Clone, Copy, Debug, Tangent)]
pub struct Grid {
    pub rows: usize,
    pub cols: usize,
    #[tangent(range = 0.1..1.0)]
    pub h: f64,
}

#[differentiable(check(g = Grid { rows: 2, cols: 3, h: 0.5 }, x = -1.0..1.0))]
pub fn over_cells(g: &Grid, x: f64) -> f64 {
    let n = g.rows * g.cols;
    let mut s = 0.0;
    for i in 0..n {
        s += x * g.h * (i as f64);
    }
    s
}

/// The remaining operations: rotation · rotation, a rotation's transpose,
/// rotation · point, `Point2`/`Vector4` constructors, `.scale`, `.magnitude`.
#[differentiable(check(a = -3.0..3.0, b = -3.0..3.0, s = 0.5..2.0))]
pub fn compositions(a: f64, b: f64, s: f64) -> f64 {
    let r = Rotation3::from_euler_angles(a, 0.2, b);
    let q = Rotation3::from_euler_angles(0.1, b, a);
    let p = (r * q.transpose()) * Point3::new(1.0, s, -0.5);
    let p2 = adrift::nalgebra::Point2::new(s, a);
    let v4 = adrift::nalgebra::Vector4::new(a, b, s, 1.0).scale(s);
    p.x + p.coords.magnitude() + p2.coords.norm_squared() + v4.w
}

/// Quotients and products of fields in an `order = 2` function: its JVP
/// is differentiated again, through `linalg::div_jvp` and `mul_jvp`.
#[derive(Clone, Copy, Debug, Tangent)]
pub struct Axle {
    #[tangent(range = 1.0..2.0)]
    pub track: f64,
    #[tangent(range = 0.3..0.6)]
    pub height: f64,
    #[tangent(range = 500.0..900.0)]
    pub mass: f64,
}

#[differentiable(order = 2, check(ay = -8.0..8.0, a = -1.0..1.0))]
pub fn load_transfer(ay: f64, a: &Axle) -> f64 {
    let moment = a.mass * a.height;
    (moment * ay) / a.track + a.mass / a.track * (ay * ay).sin()
}

#[test]
fn companions_give_the_primal_bit_for_bit() {
    let b = Body {
        mass: 1.2,
        inertia: Matrix3::new(1.0, 0.1, 0.0, 0.1, 2.0, 0.2, 0.0, 0.2, 3.0),
        arm: Vector3::new(0.3, -0.2, 0.5),
    };
    let w = Vector3::new(0.4, -1.0, 0.7);
    let (e, de) = energy_jvp(w, &b, Vector3::x(), &Body::zero());
    assert_eq!(e, energy(w, &b));
    // d(½ ωᵀIω)/dω · eₓ = (Iω)ₓ, with I symmetric.
    assert!((de - (b.inertia * w).x).abs() < 1e-12, "{de}");
    let (_, (bar_w, bar_b)) = energy_vjp(w, &b, 1.0);
    assert!((bar_w - b.inertia * w).norm() < 1e-12);
    assert!((bar_b.inertia - 0.5 * w * w.transpose()).norm() < 1e-12);
    assert_eq!(bar_b.mass, 0.0);
}

#[test]
fn the_gradient_of_a_matrix_product_of_fields_is_transposed() {
    // d(I²)₀₁/dI = e₀ (I e₁)ᵀ + (Iᵀ e₀) e₁ᵀ, not the scalar rule's.
    let i = Matrix3::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0);
    let b = Body {
        mass: 1.0,
        inertia: i,
        arm: Vector3::zeros(),
    };
    let (_, (bar,)) = field_products_vjp(&b, 1.0);
    let mut want = Matrix3::zeros();
    for k in 0..3 {
        want[(0, k)] += i[(k, 1)];
        want[(k, 1)] += i[(0, k)];
    }
    assert!(
        (bar.inertia - want).norm() < 1e-12,
        "{} against {want}",
        bar.inertia
    );
}

#[test]
fn vectors_flatten_by_column_and_name_their_elements() {
    assert_eq!(<Matrix2<f64> as Tangent>::DIM, 4);
    assert_eq!(
        adrift::names::<Body>("b"),
        [
            "b.mass",
            "b.inertia[(0, 0)]",
            "b.inertia[(1, 0)]",
            "b.inertia[(2, 0)]",
            "b.inertia[(0, 1)]",
            "b.inertia[(1, 1)]",
            "b.inertia[(2, 1)]",
            "b.inertia[(0, 2)]",
            "b.inertia[(1, 2)]",
            "b.inertia[(2, 2)]",
            "b.arm[0]",
            "b.arm[1]",
            "b.arm[2]"
        ]
    );
    let m = Matrix2::new(1.0, 2.0, 3.0, 4.0);
    assert_eq!(adrift::flatten(&m), [1.0, 3.0, 2.0, 4.0]);
    assert_eq!(
        adrift::unflatten::<Matrix2<f64>>(&[1.0, 3.0, 2.0, 4.0]),
        Some(m)
    );
}
