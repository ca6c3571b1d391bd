//! Ordinary least squares with several regressors and an intercept, for the one question
//! a line against K or against depth cannot answer alone: with a balanced tree K and depth
//! rise together (depth ≈ log₂ K + 1), so each one-variable line credits one with the
//! other's effect. Pooled with flat-tree runs (depth 2 at any K) the two come apart, and
//! the fit's coefficient of depth is what one more level costs *at equal K*.
//!
//! The normal equations (XᵀX) β = Xᵀy are at most 4 × 4 here, so they are solved by
//! Gauss–Jordan elimination with partial pivoting; the standard error of βⱼ is
//! √(s² · [(XᵀX)⁻¹]ⱼⱼ) with s² = Σ residual² ÷ (runs − parameters).

/// A fit y ≈ β₀ + Σⱼ βⱼ₊₁ xⱼ over `P` regressors.
#[derive(Clone, Debug, PartialEq)]
pub struct Regression<const P: usize> {
    pub intercept: f64,
    /// βⱼ₊₁ for each regressor xⱼ, in the order given.
    pub slopes: [f64; P],
    /// The standard error of each slope.
    pub slope_errors: [f64; P],
    pub r2: f64,
    pub points: usize,
}

/// The least-squares fit of `y` on `x`, or `None` when it is not determined: fewer points
/// than parameters plus one (no degrees of freedom left to estimate the error), or a
/// regressor that is constant or a combination of the others over these points.
pub fn regression<const P: usize>(points: &[([f64; P], f64)]) -> Option<Regression<P>> {
    let q = P + 1;
    if points.len() <= q {
        return None;
    }
    let mut xtx = vec![vec![0.0; q]; q];
    let mut xty = vec![0.0; q];
    for (x, y) in points {
        for (i, a) in row(x).enumerate() {
            xty[i] += a * y;
            for (j, b) in row(x).enumerate() {
                xtx[i][j] += a * b;
            }
        }
    }
    let inverse = invert(xtx)?;
    let beta: Vec<f64> = (0..q)
        .map(|i| (0..q).map(|j| inverse[i][j] * xty[j]).sum())
        .collect();
    let fitted = |x: &[f64; P]| row(x).zip(&beta).map(|(a, b)| a * b).sum::<f64>();
    let residual: f64 = points.iter().map(|(x, y)| (y - fitted(x)).powi(2)).sum();
    let mean = points.iter().map(|p| p.1).sum::<f64>() / points.len() as f64;
    let spread: f64 = points.iter().map(|p| (p.1 - mean).powi(2)).sum();
    let s2 = residual / (points.len() - q) as f64;
    Some(Regression {
        intercept: beta[0],
        slopes: std::array::from_fn(|j| beta[j + 1]),
        slope_errors: std::array::from_fn(|j| (s2 * inverse[j + 1][j + 1]).max(0.0).sqrt()),
        r2: if spread > 0.0 {
            1.0 - residual / spread
        } else {
            1.0
        },
        points: points.len(),
    })
}

/// A row of the design matrix X: the intercept's 1, then the regressors.
fn row<const P: usize>(x: &[f64; P]) -> impl Iterator<Item = f64> + '_ {
    std::iter::once(1.0).chain(x.iter().copied())
}

/// The inverse of a symmetric positive semi-definite `m`, or `None` when it is singular
/// (a pivot vanishes against the matrix's own scale).
fn invert(mut m: Vec<Vec<f64>>) -> Option<Vec<Vec<f64>>> {
    let q = m.len();
    let scale = m.iter().flatten().fold(0.0_f64, |a, v| a.max(v.abs()));
    let mut inv: Vec<Vec<f64>> = (0..q)
        .map(|i| (0..q).map(|j| f64::from(u8::from(i == j))).collect())
        .collect();
    for c in 0..q {
        let p = (c..q).max_by(|&a, &b| m[a][c].abs().total_cmp(&m[b][c].abs()))?;
        if m[p][c].abs() <= scale * 1e-12 {
            return None;
        }
        m.swap(c, p);
        inv.swap(c, p);
        let d = m[c][c];
        for j in 0..q {
            m[c][j] /= d;
            inv[c][j] /= d;
        }
        for r in (0..q).filter(|&r| r != c) {
            let f = m[r][c];
            for j in 0..q {
                m[r][j] -= f * m[c][j];
                inv[r][j] -= f * inv[c][j];
            }
        }
    }
    Some(inv)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scaling::report::least_squares;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()))
    }

    #[test]
    fn an_exact_plane_is_recovered_with_no_error() {
        let pts: Vec<([f64; 2], f64)> = [(1., 1.), (2., 1.), (4., 3.), (8., 4.), (8., 2.)]
            .iter()
            .map(|&(k, d)| ([k, d], 3.0 + 2.0 * k - 5.0 * d))
            .collect();
        let f = regression(&pts).unwrap();
        assert!(close(f.intercept, 3.0), "{f:?}");
        assert!(close(f.slopes[0], 2.0) && close(f.slopes[1], -5.0), "{f:?}");
        assert!(f.slope_errors.iter().all(|&e| e < 1e-6), "{f:?}");
        assert!(close(f.r2, 1.0));
    }

    /// With one regressor the fit is the line of `least_squares`, written separately.
    #[test]
    fn one_regressor_agrees_with_the_line() {
        let pts = [(1.0, 2.0), (2.0, 2.5), (3.0, 4.5), (5.0, 5.0), (8.0, 9.5)];
        let (slope, intercept, r2) = least_squares(&pts);
        let f = regression(&pts.map(|(x, y)| ([x], y))).unwrap();
        assert!(close(f.slopes[0], slope) && close(f.intercept, intercept) && close(f.r2, r2));
    }

    /// A textbook case worked by hand: x = 1..5, y = 1, 3, 2, 5, 4 gives Sxy = 8, Sxx = 10,
    /// β = (0.6, 0.8), residuals (−0.4, 0.8, −1.0, 1.2, −0.6), s² = 3.6 ÷ 3 = 1.2, so
    /// se(slope) = √(1.2 ÷ 10).
    #[test]
    fn the_standard_error_is_the_textbook_one() {
        let pts = [1.0, 3.0, 2.0, 5.0, 4.0]
            .iter()
            .enumerate()
            .map(|(i, &y)| ([i as f64 + 1.0], y))
            .collect::<Vec<_>>();
        let f = regression(&pts).unwrap();
        assert!(close(f.intercept, 0.6) && close(f.slopes[0], 0.8), "{f:?}");
        assert!(close(f.slope_errors[0], (1.2_f64 / 10.0).sqrt()), "{f:?}");
    }

    /// Depth 2 at every K (flat trees alone): depth is the intercept's twin, not a
    /// regressor, and the fit says so instead of dividing by zero.
    #[test]
    fn a_constant_or_collinear_regressor_is_no_fit() {
        let flat: Vec<([f64; 2], f64)> = [2.0, 4.0, 8.0, 16.0]
            .iter()
            .map(|&k| ([k, 2.0], 100.0 * k))
            .collect();
        assert_eq!(regression(&flat), None);
        let twins: Vec<([f64; 2], f64)> = [1.0, 2.0, 3.0, 5.0]
            .iter()
            .map(|&k| ([k, 3.0 * k], k))
            .collect();
        assert_eq!(regression(&twins), None);
        assert_eq!(regression(&[([1.0], 1.0), ([2.0], 2.0)]), None);
    }
}
