//! The small dense linear algebra of the fixed-point finder. Matrices and
//! vectors are nalgebra's fixed-size types ([`Mat5`] for `DP`); the
//! decompositions (LU, column-pivoted QR, SVD, eigen) are faer's, run
//! sequentially: these 5 x 5 problems run inside rayon tasks.

use crate::types::Multiplier;
use faer::Mat;
use faer::linalg::solvers::{Solve, SolveLstsq};
use nalgebra::{SMatrix, SVector};

/// A 5 x 5 matrix: the Jacobian `DP` of the step map, `DP - I`.
pub type Mat5 = SMatrix<f64, 5, 5>;

/// Condition number above which a Newton matrix counts as singular.
pub const SINGULAR_CONDITION: f64 = 1e12;

fn to_mat<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>) -> Mat<f64> {
    Mat::from_fn(R, C, |i, j| a[(i, j)])
}

/// Ratio of the largest to the smallest singular value (infinite when the
/// decomposition fails or the smallest is zero).
pub fn condition_number<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>) -> f64 {
    match to_mat(a).singular_values() {
        Ok(s) if !s.is_empty() => {
            let max = s.iter().copied().fold(0.0, f64::max);
            let min = s.iter().copied().fold(f64::INFINITY, f64::min);
            if min > 0.0 { max / min } else { f64::INFINITY }
        }
        _ => f64::INFINITY,
    }
}

/// Solves the square system `a x = b` by LU with partial pivoting; `None`
/// when `a` is singular to working precision (condition above
/// [`SINGULAR_CONDITION`]) or the result is not finite.
pub fn solve_square<const N: usize>(a: &SMatrix<f64, N, N>, b: &SVector<f64, N>) -> Option<SVector<f64, N>> {
    if condition_number(a) > SINGULAR_CONDITION {
        return None;
    }
    let m = to_mat(a);
    let rhs = Mat::from_fn(N, 1, |i, _| b[i]);
    let x = m.partial_piv_lu().solve(&rhs);
    let out = SVector::<f64, N>::from_fn(|i, _| x[(i, 0)]);
    out.iter().all(|v| v.is_finite()).then_some(out)
}

/// Least-squares solution of the overdetermined `a x = b` (R x C, R >= C) by
/// column-pivoted QR; `None` when `a` is rank deficient (condition above
/// [`SINGULAR_CONDITION`]).
pub fn solve_least_squares<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    b: &SVector<f64, R>,
) -> Option<SVector<f64, C>> {
    if condition_number(a) > SINGULAR_CONDITION {
        return None;
    }
    let m = to_mat(a);
    let rhs = Mat::from_fn(R, 1, |i, _| b[i]);
    let x = m.col_piv_qr().solve_lstsq(&rhs);
    let out = SVector::<f64, C>::from_fn(|i, _| x[(i, 0)]);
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
    }
}
