//! The small dense linear algebra of the fixed-point finder. Matrices and
//! vectors are nalgebra's fixed-size types ([`Mat5`] for `DP`). The Newton
//! solves (Householder QR) and their condition numbers (one-sided Jacobi)
//! are small loops on the stack, run once per Newton iteration; the
//! eigen-decomposition of the multipliers is faer's, run sequentially:
//! these 5 x 5 problems run inside rayon tasks.

use crate::types::Multiplier;
use faer::Mat;
use nalgebra::{SMatrix, SVector};

/// A 5 x 5 matrix: the Jacobian `DP` of the step map, `DP - I`.
pub type Mat5 = SMatrix<f64, 5, 5>;

/// Condition number above which a Newton matrix counts as singular.
pub const SINGULAR_CONDITION: f64 = 1e12;

fn to_mat<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>) -> Mat<f64> {
    Mat::from_fn(R, C, |i, j| a[(i, j)])
}

/// Ratio of the largest to the smallest singular value (infinite when `a`
/// is not finite or the smallest is zero).
///
/// The singular values come from one-sided Jacobi (Hestenes) rotations on
/// the columns of `a` (of `a^T` when it has more columns than rows), on the
/// stack: these 5 x 4 and 5 x 5 Newton matrices are decomposed once per
/// iteration, and a general SVD with heap workspaces cost more than the
/// solve itself. Jacobi's singular values have high relative accuracy, so
/// a condition number near [`SINGULAR_CONDITION`] is resolved.
pub fn condition_number<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>) -> f64 {
    if !a.iter().all(|x| x.is_finite()) {
        return f64::INFINITY;
    }
    let ratio = |s: &[f64]| {
        let max = s.iter().copied().fold(0.0, f64::max);
        let min = s.iter().copied().fold(f64::INFINITY, f64::min);
        if min > 0.0 && max.is_finite() { max / min } else { f64::INFINITY }
    };
    if R >= C {
        ratio(&jacobi_singular_values::<R, C>(std::array::from_fn(|j| std::array::from_fn(|i| a[(i, j)]))))
    } else {
        ratio(&jacobi_singular_values::<C, R>(std::array::from_fn(|i| std::array::from_fn(|j| a[(i, j)]))))
    }
}

/// The singular values of the `M x N` matrix (`M >= N`) with columns
/// `cols`, unordered: one-sided Jacobi rotates pairs of columns until every
/// pair is orthogonal to working precision (`|c_p . c_q| <= eps |c_p|
/// |c_q|`); the column norms are then the singular values. At most 60
/// sweeps (convergence is quadratic; 5 x 4 matrices take about 6).
fn jacobi_singular_values<const M: usize, const N: usize>(mut cols: [[f64; M]; N]) -> [f64; N] {
    let dot = |a: &[f64; M], b: &[f64; M]| {
        let mut d = 0.0;
        for i in 0..M {
            d += a[i] * b[i];
        }
        d
    };
    for _ in 0..60 {
        let mut rotated = false;
        for p in 0..N {
            for q in p + 1..N {
                let (alpha, beta, gamma) = (dot(&cols[p], &cols[p]), dot(&cols[q], &cols[q]), dot(&cols[p], &cols[q]));
                if gamma == 0.0 || gamma.abs() <= f64::EPSILON * (alpha * beta).sqrt() {
                    continue;
                }
                rotated = true;
                // The rotation that zeroes the pair's off-diagonal Gram
                // entry (Golub & Van Loan, Algorithm 8.5.1 on A^T A).
                let zeta = (beta - alpha) / (2.0 * gamma);
                // sqrt(1 + zeta^2) without overflow (|t| <= 1).
                let root = if zeta.abs() < 1e150 { (1.0 + zeta * zeta).sqrt() } else { zeta.abs() };
                let t = zeta.signum() / (zeta.abs() + root);
                let c = 1.0 / (1.0 + t * t).sqrt();
                let s = c * t;
                for i in 0..M {
                    let (x, y) = (cols[p][i], cols[q][i]);
                    cols[p][i] = c * x - s * y;
                    cols[q][i] = s * x + c * y;
                }
            }
        }
        if !rotated {
            break;
        }
    }
    cols.map(|c| dot(&c, &c).sqrt())
}

/// Solves the square system `a x = b` by Householder QR ([`solve_least_squares`]
/// with as many equations as unknowns); `None` when `a` is singular to
/// working precision (condition above [`SINGULAR_CONDITION`]) or the result
/// is not finite.
pub fn solve_square<const N: usize>(a: &SMatrix<f64, N, N>, b: &SVector<f64, N>) -> Option<SVector<f64, N>> {
    solve_least_squares(a, b)
}

/// Least-squares solution of the overdetermined `a x = b` (R x C, R >= C) by
/// Householder QR on the stack (full rank is checked first, so no column
/// pivoting is needed: the QR least-squares solution is backward stable);
/// `None` when `a` is rank deficient (condition above
/// [`SINGULAR_CONDITION`]), `R < C`, or the result is not finite.
pub fn solve_least_squares<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    b: &SVector<f64, R>,
) -> Option<SVector<f64, C>> {
    if R < C || condition_number(a) > SINGULAR_CONDITION {
        return None;
    }
    // Columns of `a`, reduced in place to R (upper triangle) while the
    // same reflections turn `b` into Q^T b.
    let mut q: [[f64; R]; C] = std::array::from_fn(|j| std::array::from_fn(|i| a[(i, j)]));
    let mut rhs: [f64; R] = std::array::from_fn(|i| b[i]);
    let mut diag = [0.0; C];
    for k in 0..C {
        let mut norm2 = 0.0;
        for i in k..R {
            norm2 += q[k][i] * q[k][i];
        }
        let norm = norm2.sqrt();
        // Zero or NaN: a rank-deficient or non-finite column.
        if norm.is_nan() || norm <= 0.0 {
            return None;
        }
        // H = I - v v^T / (v^T v / 2) with v = x - alpha e_k, alpha of the
        // sign opposite to x_k (no cancellation).
        let alpha = if q[k][k] > 0.0 { -norm } else { norm };
        q[k][k] -= alpha;
        let half_vv = norm2 - alpha * (q[k][k] + alpha);
        // v^T v / 2 = norm^2 - alpha x_k = alpha^2 - alpha x_k.
        let apply = |v: &[f64; R], y: &mut [f64; R]| {
            let mut d = 0.0;
            for i in k..R {
                d += v[i] * y[i];
            }
            let f = d / half_vv;
            for i in k..R {
                y[i] -= f * v[i];
            }
        };
        let v = q[k];
        for col in q.iter_mut().skip(k + 1) {
            apply(&v, col);
        }
        apply(&v, &mut rhs);
        diag[k] = alpha;
    }
    // Back substitution R x = (Q^T b)[..C]; R's strict upper triangle is
    // q[j][i] for i < j.
    let mut x = [0.0; C];
    for i in (0..C).rev() {
        let mut s = rhs[i];
        for j in i + 1..C {
            s -= q[j][i] * x[j];
        }
        x[i] = s / diag[i];
    }
    let out = SVector::<f64, C>::from(x);
    out.iter().all(|v| v.is_finite()).then_some(out)
}

/// All eigenvalues of `a` (the Floquet multipliers when `a = DP`), ordered
/// by decreasing modulus, ties by decreasing real part, then imaginary part.
pub fn eigenvalues<const N: usize>(a: &SMatrix<f64, N, N>) -> Option<[Multiplier; N]> {
    let ev = to_mat(a).eigenvalues().ok()?;
    if ev.len() != N {
        return None;
    }
    let mut out: [Multiplier; N] = std::array::from_fn(|i| Multiplier { re: ev[i].re, im: ev[i].im });
    out.sort_by(|x, y| y.abs().total_cmp(&x.abs()).then(y.re.total_cmp(&x.re)).then(y.im.total_cmp(&x.im)));
    Some(out)
}

/// A complex vector, components as `(re, im)`.
pub type ComplexVector<const N: usize> = [(f64, f64); N];

/// Eigenvalues with unit eigenvectors, unordered.
pub fn eigen<const N: usize>(a: &SMatrix<f64, N, N>) -> Option<Vec<(Multiplier, ComplexVector<N>)>> {
    let e = to_mat(a).eigen().ok()?;
    let (s, u) = (e.S(), e.U());
    let vals = s.column_vector();
    let mut out = Vec::with_capacity(N);
    for k in 0..N {
        let v: [(f64, f64); N] = std::array::from_fn(|i| (u[(i, k)].re, u[(i, k)].im));
        let n = v.iter().map(|(r, i)| r * r + i * i).sum::<f64>().sqrt();
        if !(n > 0.0 && n.is_finite()) {
            return None;
        }
        out.push((Multiplier { re: vals[k].re, im: vals[k].im }, v.map(|(r, i)| (r / n, i / n))));
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eigenvalues_of_a_matrix_with_known_spectrum() {
        // A = V B V^-1 with spectrum {2, -0.5, 0.3 +- 0.6i, 1}:
        // block-diagonal B (the complex pair as a rotation-scaling block),
        // similarity by an upper-triangular V with unit diagonal, whose
        // inverse is computed exactly by back substitution below.
        let b = Mat5::from_row_slice(&[
            2.0, 0.0, 0.0, 0.0, 0.0, //
            0.0, -0.5, 0.0, 0.0, 0.0, //
            0.0, 0.0, 0.3, -0.6, 0.0, //
            0.0, 0.0, 0.6, 0.3, 0.0, //
            0.0, 0.0, 0.0, 0.0, 1.0,
        ]);
        let v = Mat5::from_row_slice(&[
            1.0, 0.5, -0.2, 0.1, 0.3, //
            0.0, 1.0, 0.4, -0.3, 0.2, //
            0.0, 0.0, 1.0, 0.7, -0.1, //
            0.0, 0.0, 0.0, 1.0, 0.6, //
            0.0, 0.0, 0.0, 0.0, 1.0,
        ]);
        let mut vinv = Mat5::zeros();
        for col in 0..5 {
            for i in (0..5).rev() {
                let e = if i == col { 1.0 } else { 0.0 };
                let s: f64 = (i + 1..5).map(|k| v[(i, k)] * vinv[(k, col)]).sum();
                vinv[(i, col)] = e - s;
            }
        }
        let a = v * b * vinv;
        let ev = eigenvalues(&a).unwrap();
        let expect = [(2.0, 0.0), (1.0, 0.0), (0.3, 0.6), (0.3, -0.6), (-0.5, 0.0)];
        for (m, (re, im)) in ev.iter().zip(expect) {
            assert!((m.re - re).abs() < 1e-12 && (m.im - im).abs() < 1e-12, "{ev:?}");
        }
    }

    #[test]
    fn condition_numbers_of_matrices_with_known_singular_values() {
        // A = U diag(s) V^T with U, V Householder reflections I - 2 w w^T /
        // (w^T w) (orthogonal), so the singular values are exactly s (up to
        // rounding) and the condition number is max(s) / min(s).
        let house = |w: &[f64]| {
            let n = w.len();
            let ww: f64 = w.iter().map(|x| x * x).sum();
            nalgebra::DMatrix::from_fn(n, n, |i, j| f64::from(u8::from(i == j)) - 2.0 * w[i] * w[j] / ww)
        };
        let u = house(&[1.0, -2.0, 0.5, 3.0, 1.5]);
        let v = house(&[0.3, 1.0, -1.0, 2.0]);
        for s in [[1e3, 1.0, 1e-3, 2.0], [1.0, 1.0, 1.0, 1.0], [5.0, 4.0, 3.0, 1e-9]] {
            let mut sigma = nalgebra::DMatrix::zeros(5, 4);
            for k in 0..4 {
                sigma[(k, k)] = s[k];
            }
            let a = &u * sigma * v.transpose();
            let a = SMatrix::<f64, 5, 4>::from_fn(|i, j| a[(i, j)]);
            let want = s.iter().copied().fold(0.0, f64::max) / s.iter().copied().fold(f64::INFINITY, f64::min);
            let got = condition_number(&a);
            assert!((got / want - 1.0).abs() < 1e-6, "{s:?}: {got} vs {want}");
            // The transpose has the same singular values.
            assert!((condition_number(&a.transpose()) / want - 1.0).abs() < 1e-6);
        }
        // Not finite: infinite, never a verdict of "regular".
        let mut a = Mat5::identity();
        a[(1, 2)] = f64::NAN;
        assert_eq!(condition_number(&a), f64::INFINITY);
        assert_eq!(condition_number(&Mat5::zeros()), f64::INFINITY);
    }

    #[test]
    fn solves_and_detects_singularity() {
        let a = SMatrix::<f64, 2, 2>::new(4.0, 1.0, 2.0, 3.0);
        let x = solve_square(&a, &SVector::from([1.0, 2.0])).unwrap();
        // Cramer's rule: det = 10, x = (1*3 - 1*2)/10, (4*2 - 2*1)/10.
        assert!((x[0] - 0.1).abs() < 1e-15 && (x[1] - 0.6).abs() < 1e-15);
        assert!(solve_square(&SMatrix::<f64, 2, 2>::new(1.0, 2.0, 2.0, 4.0), &SVector::from([1.0, 2.0])).is_none());
        // Consistent overdetermined system: exact solution (1, -1).
        let a3 = SMatrix::<f64, 3, 2>::new(1.0, 0.0, 0.0, 1.0, 1.0, 1.0);
        let x = solve_least_squares(&a3, &SVector::from([1.0, -1.0, 0.0])).unwrap();
        assert!((x[0] - 1.0).abs() < 1e-14 && (x[1] + 1.0).abs() < 1e-14);
        // Inconsistent: the normal equations A^T A x = A^T b, [2 1; 1 2] x
        // = (1, 2), give x = (0, 1) by hand.
        let x = solve_least_squares(&a3, &SVector::from([1.0, 2.0, 0.0])).unwrap();
        assert!(x[0].abs() < 1e-14 && (x[1] - 1.0).abs() < 1e-14, "{x:?}");
        // A 5 x 5 system with a known solution: b = A x* for x* = (1, -2, 3,
        // 0.5, -1), A = I - 2 w w^T / (w^T w) + diag(1..5) (well conditioned);
        // a negative first pivot exercises the reflection's sign choice.
        let w = [1.0, -2.0, 0.5, 3.0, 1.5];
        let ww: f64 = w.iter().map(|v| v * v).sum();
        let a5 = Mat5::from_fn(|i, j| {
            f64::from(u8::from(i == j)) * (2.0 + i as f64)
                - 2.0 * w[i] * w[j] / ww
                - if (i, j) == (0, 0) { 4.0 } else { 0.0 }
        });
        let xs = SVector::from([1.0, -2.0, 3.0, 0.5, -1.0]);
        let x = solve_square(&a5, &(a5 * xs)).unwrap();
        assert!((x - xs).amax() < 1e-13, "{x:?}");
    }
}
