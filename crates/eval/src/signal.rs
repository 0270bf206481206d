//! One-dimensional signal helpers shared by the beat metrics, written to match SciPy exactly:
//! [`gaussian_filter1d`] is `scipy.ndimage.gaussian_filter1d(x, sigma)` (mode `reflect`,
//! truncate 4.0) and [`argrelmin`] is `scipy.signal.argrelextrema(x, np.less, order=k)`
//! (mode `clip`). The Python oracles in `tools/oracles/eval_bas.py` call those functions.

/// `scipy.ndimage.gaussian_filter1d(x, sigma, mode="reflect", truncate=4.0)`.
///
/// `sigma` is in samples; a non-positive or non-finite `sigma` returns the input unchanged.
/// The kernel has radius `int(4 * sigma + 0.5)` and is normalised to sum 1, as in SciPy.
pub fn gaussian_filter1d(x: &[f64], sigma: f64) -> Vec<f64> {
    if x.is_empty() || !(sigma.is_finite() && sigma > 0.0) {
        return x.to_vec();
    }
    let radius = (4.0 * sigma + 0.5) as usize;
    let mut kernel: Vec<f64> = (0..=2 * radius)
        .map(|i| {
            let d = i as f64 - radius as f64;
            (-0.5 * d * d / (sigma * sigma)).exp()
        })
        .collect();
    let sum: f64 = kernel.iter().sum();
    kernel.iter_mut().for_each(|k| *k /= sum);
    let n = x.len() as isize;
    (0..n)
        .map(|i| {
            kernel
                .iter()
                .enumerate()
                .map(|(k, w)| {
                    let j = reflect(i + k as isize - radius as isize, n);
                    w * x[j]
                })
                .sum()
        })
        .collect()
}

/// SciPy's `reflect` boundary (`d c b a | a b c d | d c b a`), periodic for offsets beyond
/// one signal length so that any kernel radius stays in bounds.
fn reflect(i: isize, n: isize) -> usize {
    let period = 2 * n;
    let mut k = i.rem_euclid(period);
    if k >= n {
        k = period - 1 - k;
    }
    k as usize
}

/// Indices of strict local minima: `x[i] < x[i ± s]` for every `s` in `1..=order`, with indices
/// clipped to the signal (so the first and last samples never qualify), as
/// `scipy.signal.argrelextrema(x, np.less, order=order)`.
pub fn argrelmin(x: &[f64], order: usize) -> Vec<usize> {
    let n = x.len();
    if n == 0 {
        return Vec::new();
    }
    let order = order.max(1);
    (0..n)
        .filter(|&i| {
            (1..=order).all(|s| {
                let right = (i + s).min(n - 1);
                let left = i.saturating_sub(s);
                x[i] < x[right] && x[i] < x[left]
            })
        })
        .collect()
}

/// A length that a reference implementation states in frames at `ref_fps`, expressed at `fps`.
pub fn scale_frames(frames_at_ref: f64, ref_fps: f64, fps: f64) -> f64 {
    frames_at_ref * fps / ref_fps
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_preserves_constant_and_mass() {
        let x = vec![2.5; 7];
        for v in gaussian_filter1d(&x, 1.7) {
            assert!((v - 2.5).abs() < 1e-12);
        }
        // An impulse far from the edges spreads but keeps its mass.
        let mut imp = vec![0.0; 41];
        imp[20] = 1.0;
        let y = gaussian_filter1d(&imp, 2.0);
        assert!((y.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(y[20] > y[19] && y[19] > y[18]);
    }

    #[test]
    fn reflect_matches_scipy_convention() {
        // scipy reflect of [0,1,2] at -1 is index 0, at -2 index 1, at 3 index 2, at 4 index 1.
        assert_eq!(reflect(-1, 3), 0);
        assert_eq!(reflect(-2, 3), 1);
        assert_eq!(reflect(3, 3), 2);
        assert_eq!(reflect(4, 3), 1);
        // A kernel wider than the signal stays in bounds.
        assert!(reflect(-17, 3) < 3);
    }

    #[test]
    fn argrelmin_strict_and_ordered() {
        let x = [3.0, 1.0, 2.0, 2.0, 0.5, 4.0, 4.0];
        assert_eq!(argrelmin(&x, 1), vec![1, 4]);
        assert_eq!(argrelmin(&x, 3), vec![4]);
        // Plateaus are not strict minima; the ends never qualify.
        assert!(argrelmin(&[1.0, 1.0, 1.0], 1).is_empty());
        assert!(argrelmin(&[0.0, 1.0], 1).is_empty());
        assert!(argrelmin(&[], 2).is_empty());
    }
}
