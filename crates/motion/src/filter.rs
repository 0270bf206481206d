//! Hodrick-Prescott filter (the paper's trajectory smoothing, λ = 1).
//!
//! The trend `τ` of a series `y` minimises `Σ (y_t − τ_t)² + λ Σ (τ_{t+1} − 2τ_t + τ_{t−1})²`,
//! i.e. solves `(I + λ DᵀD) τ = y` with `D` the `(T−2) × T` second-difference matrix. That
//! matrix is symmetric positive definite and pentadiagonal, so a banded Cholesky factorisation
//! solves it in O(T) time and memory. Same result as
//! `statsmodels.tsa.filters.hp_filter.hpfilter(y, lamb=λ)[1]` (the trend; tested to 1e-6 on
//! fixtures made by `tools/oracles/hp_filter_fixtures.py`).
//!
//! ```
//! let y: Vec<f64> = (0..50).map(|t| (t as f64 * 0.3).sin() + if t % 2 == 0 { 0.1 } else { -0.1 }).collect();
//! let trend = choreo_motion::filter::hp_filter(&y, 1.0);
//! assert_eq!(trend.len(), y.len());
//! ```

use crate::Motion;

/// The paper's smoothing parameter.
pub const DEFAULT_LAMBDA: f64 = 1.0;

/// HP trend of `series` with smoothing `lambda` (≥ 0; 0 returns the series). Series shorter
/// than 3 samples have no second differences and are returned unchanged, as is the series for a
/// negative or NaN `lambda`. Non-finite samples propagate into the trend.
pub fn hp_filter(series: &[f64], lambda: f64) -> Vec<f64> {
    let n = series.len();
    if n < 3 || lambda.is_nan() || lambda <= 0.0 {
        return series.to_vec();
    }
    // A = I + λ DᵀD as its diagonal and two sub-diagonals, accumulated row by row of D
    // (each row is [1, −2, 1] at columns i, i+1, i+2, adding its outer product times λ).
    let mut d0 = vec![1.0; n];
    let mut d1 = vec![0.0; n]; // d1[i] = A[i][i-1]
    let mut d2 = vec![0.0; n]; // d2[i] = A[i][i-2]
    for i in 0..n - 2 {
        d0[i] += lambda;
        d0[i + 1] += 4.0 * lambda;
        d0[i + 2] += lambda;
        d1[i + 1] -= 2.0 * lambda;
        d1[i + 2] -= 2.0 * lambda;
        d2[i + 2] += lambda;
    }
    // Banded Cholesky A = L Lᵀ, L with two sub-diagonals l1, l2.
    let mut l0 = vec![0.0; n];
    let mut l1 = vec![0.0; n];
    let mut l2 = vec![0.0; n];
    for i in 0..n {
        if i >= 2 {
            l2[i] = d2[i] / l0[i - 2];
        }
        if i >= 1 {
            let corr = if i >= 2 { l2[i] * l1[i - 1] } else { 0.0 };
            l1[i] = (d1[i] - corr) / l0[i - 1];
        }
        l0[i] = (d0[i] - l1[i] * l1[i] - l2[i] * l2[i]).sqrt();
    }
    // Forward substitution L z = y, then back substitution Lᵀ τ = z.
    let mut z = vec![0.0; n];
    for i in 0..n {
        let mut s = series[i];
        if i >= 1 {
            s -= l1[i] * z[i - 1];
        }
        if i >= 2 {
            s -= l2[i] * z[i - 2];
        }
        z[i] = s / l0[i];
    }
    let mut x = vec![0.0; n];
    for i in (0..n).rev() {
        let mut s = z[i];
        if i + 1 < n {
            s -= l1[i + 1] * x[i + 1];
        }
        if i + 2 < n {
            s -= l2[i + 2] * x[i + 2];
        }
        x[i] = s / l0[i];
    }
    x
}

/// Applies [`hp_filter`] to every joint coordinate over time (the paper's λ = 1 on 3-D poses).
pub fn hp_filter_motion(motion: &Motion, lambda: f64) -> Motion {
    let (t_count, j_count) = (motion.num_frames(), motion.num_joints());
    let mut out = motion.positions().to_vec();
    let mut series = vec![0.0f64; t_count];
    for coord in 0..j_count * 3 {
        let (j, c) = (coord / 3, coord % 3);
        for (t, s) in series.iter_mut().enumerate() {
            *s = f64::from(motion.positions()[t * j_count + j][c]);
        }
        for (t, v) in hp_filter(&series, lambda).into_iter().enumerate() {
            out[t * j_count + j][c] = v as f32;
        }
    }
    let (fps, skeleton, _) = motion.clone().into_parts();
    // A convex smoother of finite input stays finite; keep the input if that ever failed.
    Motion::new(fps, skeleton, out).unwrap_or_else(|_| motion.clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Dense reference: builds A and solves it by Gaussian elimination (textbook index form,
    /// which reads clearer than iterators here).
    #[allow(clippy::needless_range_loop)]
    fn dense(y: &[f64], lambda: f64) -> Vec<f64> {
        let n = y.len();
        let mut a = vec![vec![0.0; n + 1]; n];
        for (i, row) in a.iter_mut().enumerate() {
            row[i] = 1.0;
            row[n] = y[i];
        }
        for i in 0..n - 2 {
            let d = [1.0, -2.0, 1.0];
            for p in 0..3 {
                for q in 0..3 {
                    a[i + p][i + q] += lambda * d[p] * d[q];
                }
            }
        }
        for k in 0..n {
            for r in k + 1..n {
                let f = a[r][k] / a[k][k];
                for c in k..=n {
                    a[r][c] -= f * a[k][c];
                }
            }
        }
        let mut x = vec![0.0; n];
        for k in (0..n).rev() {
            let s: f64 = (k + 1..n).map(|c| a[k][c] * x[c]).sum();
            x[k] = (a[k][n] - s) / a[k][k];
        }
        x
    }

    #[test]
    fn banded_solver_matches_dense_solve() {
        for n in [3, 4, 5, 9, 40] {
            let y: Vec<f64> = (0..n).map(|t| ((t * 7919) % 13) as f64 - 6.0).collect();
            for lambda in [0.5, 1.0, 100.0, 1600.0] {
                let a = hp_filter(&y, lambda);
                let b = dense(&y, lambda);
                for (u, v) in a.iter().zip(&b) {
                    assert!((u - v).abs() < 1e-9, "n {n} λ {lambda}: {u} vs {v}");
                }
            }
        }
    }

    #[test]
    fn lines_pass_through_and_edge_cases_are_identity() {
        let line: Vec<f64> = (0..20).map(|t| 2.0 * t as f64 - 3.0).collect();
        for (a, b) in hp_filter(&line, 1e4).iter().zip(&line) {
            assert!((a - b).abs() < 1e-9);
        }
        assert_eq!(hp_filter(&[1.0, 5.0], 1.0), vec![1.0, 5.0]);
        assert_eq!(hp_filter(&[1.0, 5.0, 2.0], 0.0), vec![1.0, 5.0, 2.0]);
        assert_eq!(hp_filter(&[1.0, 5.0, 2.0], f64::NAN), vec![1.0, 5.0, 2.0]);
        assert!(hp_filter(&[], 1.0).is_empty());
    }

    #[test]
    fn smoothing_reduces_roughness() {
        let y: Vec<f64> = (0..200)
            .map(|t| (t as f64 * 0.05).sin() + if t % 2 == 0 { 0.2 } else { -0.2 })
            .collect();
        let rough = |s: &[f64]| -> f64 {
            s.windows(3)
                .map(|w| (w[0] - 2.0 * w[1] + w[2]).powi(2))
                .sum()
        };
        let tr = hp_filter(&y, DEFAULT_LAMBDA);
        assert!(rough(&tr) < 0.1 * rough(&y));
    }
}
