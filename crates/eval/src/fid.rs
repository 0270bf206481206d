//! Fréchet distance between two feature distributions (Heusel et al. 2017, FID):
//!
//! FID = ‖μ₁ − μ₂‖² + tr(Σ₁) + tr(Σ₂) − 2 tr((Σ₁ Σ₂)^{1/2})
//!
//! with μ the mean and Σ the unbiased covariance (`np.cov(x, rowvar=False)`) of each set.
//! The trace of the matrix square root is computed the numerically careful way: Σ₁Σ₂ is not
//! symmetric, but it is similar to the symmetric PSD matrix M = Σ₁^{1/2} Σ₂ Σ₁^{1/2}, so
//! tr((Σ₁Σ₂)^{1/2}) = Σ_i √λ_i(M), with Σ₁^{1/2} and M from symmetric eigendecompositions
//! (the product symmetrised as (M + Mᵀ)/2, eigenvalues clamped at 0). When that yields a
//! non-finite value, εI (ε = 1e-6) is added to both covariances and the computation repeated,
//! as the reference `calculate_frechet_distance` (pytorch-fid) does. The oracle is
//! `scipy.linalg.sqrtm` in `tools/oracles/eval_fid.py`.

use nalgebra::{DMatrix, DVector, SymmetricEigen};

use crate::EvalError;

/// Mean and unbiased covariance of a set of feature vectors.
#[derive(Debug, Clone)]
pub struct Gaussian {
    pub mean: DVector<f64>,
    pub cov: DMatrix<f64>,
}

/// Checks that `features` is non-empty, rectangular and finite; returns the dimension.
pub fn check_features(features: &[Vec<f64>], what: &str, min: usize) -> Result<usize, EvalError> {
    if features.len() < min {
        return Err(EvalError::TooFew {
            what: what.to_string(),
            needed: min,
            got: features.len(),
        });
    }
    let dim = features.first().map_or(0, Vec::len);
    for f in features {
        if f.len() != dim {
            return Err(EvalError::DimensionMismatch {
                what: what.to_string(),
                expected: dim,
                found: f.len(),
            });
        }
        if let Some(v) = f.iter().find(|v| !v.is_finite()) {
            return Err(EvalError::NonFinite {
                what: what.to_string(),
                value: *v,
            });
        }
    }
    Ok(dim)
}

impl Gaussian {
    /// Fits mean and covariance (divisor n − 1) to ≥ 2 feature vectors of equal length.
    pub fn fit(features: &[Vec<f64>], what: &str) -> Result<Self, EvalError> {
        let dim = check_features(features, what, 2)?;
        let n = features.len();
        let mut mean = DVector::zeros(dim);
        for f in features {
            mean += DVector::from_column_slice(f);
        }
        mean /= n as f64;
        let mut centred = DMatrix::zeros(n, dim);
        for (i, f) in features.iter().enumerate() {
            for (k, v) in f.iter().enumerate() {
                centred[(i, k)] = v - mean[k];
            }
        }
        let cov = centred.transpose() * &centred / (n as f64 - 1.0);
        Ok(Self { mean, cov })
    }
}

/// Symmetric PSD square root via eigendecomposition (negative eigenvalues clamped to 0).
fn sqrt_psd(m: &DMatrix<f64>) -> DMatrix<f64> {
    let sym = (m + m.transpose()) * 0.5;
    let eig = SymmetricEigen::new(sym);
    let s = eig.eigenvalues.map(|l| l.max(0.0).sqrt());
    &eig.eigenvectors * DMatrix::from_diagonal(&s) * eig.eigenvectors.transpose()
}

/// tr((a b)^{1/2}) for symmetric PSD `a`, `b`.
fn trace_sqrt_product(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    let ra = sqrt_psd(a);
    let m = &ra * b * &ra;
    let sym = (&m + m.transpose()) * 0.5;
    SymmetricEigen::new(sym)
        .eigenvalues
        .iter()
        .map(|l| l.max(0.0).sqrt())
        .sum()
}

/// Fréchet distance between two fitted Gaussians (≥ 0).
pub fn frechet_distance(g1: &Gaussian, g2: &Gaussian) -> Result<f64, EvalError> {
    if g1.mean.len() != g2.mean.len() {
        return Err(EvalError::DimensionMismatch {
            what: "FID".into(),
            expected: g1.mean.len(),
            found: g2.mean.len(),
        });
    }
    let diff = &g1.mean - &g2.mean;
    let mut tr_covmean = trace_sqrt_product(&g1.cov, &g2.cov);
    if !tr_covmean.is_finite() {
        let eps = DMatrix::identity(g1.cov.nrows(), g1.cov.ncols()) * 1e-6;
        tr_covmean = trace_sqrt_product(&(&g1.cov + &eps), &(&g2.cov + &eps));
    }
    let d = diff.dot(&diff) + g1.cov.trace() + g2.cov.trace() - 2.0 * tr_covmean;
    if !d.is_finite() {
        return Err(EvalError::NonFinite {
            what: "FID".into(),
            value: d,
        });
    }
    // Rounding can leave −1e-12 for identical sets.
    Ok(d.max(0.0))
}

/// FID between two sets of feature vectors (each ≥ 2 vectors of the same length).
pub fn fid(a: &[Vec<f64>], b: &[Vec<f64>]) -> Result<f64, EvalError> {
    frechet_distance(
        &Gaussian::fit(a, "FID, first set")?,
        &Gaussian::fit(b, "FID, second set")?,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn sample(n: usize, dim: usize, shift: f64, scale: f64, seed: u64) -> Vec<Vec<f64>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                (0..dim)
                    .map(|_| shift + scale * (rng.random::<f64>() - 0.5))
                    .collect()
            })
            .collect()
    }

    #[test]
    fn identical_sets_give_zero() {
        let a = sample(200, 8, 0.0, 1.0, 1);
        assert!(fid(&a, &a).unwrap() < 1e-9);
    }

    #[test]
    fn one_dimensional_closed_form() {
        // 1-D: FID = (μ₁−μ₂)² + (σ₁ − σ₂)².
        let a: Vec<Vec<f64>> = [1.0, 2.0, 3.0, 4.0].iter().map(|v| vec![*v]).collect();
        let b: Vec<Vec<f64>> = [2.0, 6.0, 10.0, 14.0].iter().map(|v| vec![*v]).collect();
        let (m1, m2) = (2.5, 8.0);
        let v1: f64 = a.iter().map(|x| (x[0] - m1).powi(2)).sum::<f64>() / 3.0;
        let v2: f64 = b.iter().map(|x| (x[0] - m2).powi(2)).sum::<f64>() / 3.0;
        let expect = (m1 - m2).powi(2) + (v1.sqrt() - v2.sqrt()).powi(2);
        assert!((fid(&a, &b).unwrap() - expect).abs() < 1e-9);
    }

    #[test]
    fn rank_deficient_covariances_stay_finite() {
        // Fewer samples than dimensions: singular covariances.
        let a = sample(3, 10, 0.0, 1.0, 2);
        let b = sample(3, 10, 1.0, 1.0, 3);
        let d = fid(&a, &b).unwrap();
        assert!(d.is_finite() && d > 5.0, "{d}");
    }

    #[test]
    fn bad_input_is_an_error() {
        assert!(fid(&[vec![1.0]], &[vec![1.0], vec![2.0]]).is_err());
        assert!(fid(&[vec![1.0], vec![2.0, 3.0]], &[vec![1.0], vec![2.0]]).is_err());
        assert!(fid(&[vec![f64::NAN], vec![2.0]], &[vec![1.0], vec![2.0]]).is_err());
    }
}
