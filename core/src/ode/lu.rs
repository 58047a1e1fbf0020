//! A dense LU factorisation with partial pivoting of the `N × N` iteration
//! matrices of the implicit stages, `I − hγJ`, and its solves, plain and
//! transposed.
//!
//! The systems are the model's size (a handful to a few dozen states) and
//! are solved several times a step, in every Newton iteration and every
//! derivative stage: at that size the cost is the loops' overhead, not the
//! flops. nalgebra's dynamic LU spent a quarter of a stiff car's run in its
//! generic triangular solves (and allocated in each); these loops have the
//! size as a constant, and the storage is allocated once a factorisation.
//! (A fixed-size nalgebra matrix would put `N²` values on the stack for
//! any model size.)

/// `P·A = L·U`, packed in `N` rows (`L` below the diagonal, unit diagonal
/// implied), with the row permutation.
pub(crate) struct Lu<const N: usize> {
    a: Vec<[f64; N]>,
    /// Row `i` of `P·A` is row `perm[i]` of `A`.
    perm: Vec<usize>,
    /// A zero (or non-finite) pivot: no solve.
    singular: bool,
}

impl<const N: usize> Lu<N> {
    /// Factorises the row-major `a` (length `N²`).
    pub(crate) fn new(m: Vec<f64>) -> Self {
        debug_assert_eq!(m.len(), N * N);
        let mut a = vec![[0.0; N]; N];
        for (i, row) in a.iter_mut().enumerate() {
            row.copy_from_slice(&m[i * N..(i + 1) * N]);
        }
        let mut perm: Vec<usize> = (0..N).collect();
        let mut singular = false;
        for k in 0..N {
            let (mut p, mut best) = (k, a[k][k].abs());
            for i in k + 1..N {
                let v = a[i][k].abs();
                if v > best {
                    (p, best) = (i, v);
                }
            }
            // `!(best > 0)`: also a NaN pivot.
            if !(best > 0.0 && best.is_finite()) {
                singular = true;
                continue;
            }
            if p != k {
                a.swap(k, p);
                perm.swap(k, p);
            }
            let inv = 1.0 / a[k][k];
            let pivot = a[k];
            for row in &mut a[k + 1..] {
                let l = row[k] * inv;
                row[k] = l;
                if l != 0.0 {
                    for j in k + 1..N {
                        row[j] -= l * pivot[j];
                    }
                }
            }
        }
        Lu { a, perm, singular }
    }

    /// `A⁻¹·b`; `None` if `A` is singular or the solution is not finite.
    pub(crate) fn solve(&self, b: &[f64; N]) -> Option<[f64; N]> {
        if self.singular {
            return None;
        }
        let a = &self.a[..N];
        let mut y = [0.0; N];
        for i in 0..N {
            let mut v = b[self.perm[i]];
            for j in 0..i {
                v -= a[i][j] * y[j];
            }
            y[i] = v;
        }
        for i in (0..N).rev() {
            let mut v = y[i];
            for j in i + 1..N {
                v -= a[i][j] * y[j];
            }
            y[i] = v / a[i][i];
        }
        y.iter().all(|v| v.is_finite()).then_some(y)
    }

    /// `A⁻ᵀ·b` (`Aᵀ = Uᵀ·Lᵀ·P`), from the same factorisation.
    pub(crate) fn solve_transpose(&self, b: &[f64; N]) -> Option<[f64; N]> {
        if self.singular {
            return None;
        }
        let a = &self.a[..N];
        let mut w = [0.0; N];
        for i in 0..N {
            let mut v = b[i];
            for j in 0..i {
                v -= a[j][i] * w[j];
            }
            w[i] = v / a[i][i];
        }
        for i in (0..N).rev() {
            let mut v = w[i];
            for j in i + 1..N {
                v -= a[j][i] * w[j];
            }
            w[i] = v;
        }
        let mut x = [0.0; N];
        for i in 0..N {
            x[self.perm[i]] = w[i];
        }
        x.iter().all(|v| v.is_finite()).then_some(x)
    }
}

#[cfg(test)]
mod tests {
    use super::Lu;

    fn apply<const N: usize>(a: &[f64], x: &[f64; N], transpose: bool) -> [f64; N] {
        let mut y = [0.0; N];
        for i in 0..N {
            for j in 0..N {
                y[i] += if transpose {
                    a[j * N + i]
                } else {
                    a[i * N + j]
                } * x[j];
            }
        }
        y
    }

    #[test]
    fn solves_needing_pivots_plain_and_transposed() {
        // A zero leading entry forces a row exchange; the rest is mixed-scale.
        let a = vec![0.0, 2.0, -1.0, 1e3, 0.5, 4.0, -3.0, 7.0, 1e-3];
        let b = [1.0, -2.0, 0.25];
        let lu = Lu::<3>::new(a.clone());
        for transpose in [false, true] {
            let x = if transpose {
                lu.solve_transpose(&b)
            } else {
                lu.solve(&b)
            }
            .unwrap();
            let r = apply(&a, &x, transpose);
            for i in 0..3 {
                assert!((r[i] - b[i]).abs() < 1e-12, "{transpose}: {r:?} vs {b:?}");
            }
        }
    }

    #[test]
    fn a_singular_matrix_gives_no_solve() {
        let lu = Lu::<2>::new(vec![1.0, 2.0, 2.0, 4.0]);
        assert!(lu.solve(&[1.0, 1.0]).is_none());
        assert!(lu.solve_transpose(&[1.0, 1.0]).is_none());
        let lu = Lu::<2>::new(vec![f64::NAN, 0.0, 0.0, 1.0]);
        assert!(lu.solve(&[1.0, 1.0]).is_none());
    }
}
