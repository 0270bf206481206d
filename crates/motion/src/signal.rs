//! One-dimensional signals over a motion: joint speed per frame step, Gaussian smoothing with
//! reflected edges, and local minima.
//!
//! These are the building blocks of every "motion beat" in choreo: the corpus builder's speed
//! minima (`choreo_data::speed_minima`), the Beat Align Scores (`choreo_eval::bas`), the
//! music-following scores (`choreo_eval::music_following`) and Kim et al.'s
//! angular-acceleration beats (`choreo_eval::motion_beats`). The callers differ in
//! details that change results, so each detail is a parameter rather than a default, and each
//! caller states its choice:
//!
//! | caller | speed | smoothing | minima |
//! |---|---|---|---|
//! | data, speed minima | [`Reduce::Mean`], [`Precision::F64`], × fps | [`GaussianKernel::CeilRadius`], truncate 4 | [`MinimumRule::LeftStrict`] |
//! | eval, BAS (FACT) | [`Reduce::Sum`], [`Precision::F32`] | none | [`MinimumRule::Strict`], order 10 @ 60 fps |
//! | eval, BAS (Bailando) | [`Reduce::Mean`], [`Precision::F32`] | [`GaussianKernel::Scipy`], truncate 4 | [`MinimumRule::Strict`], order 1 |
//! | eval, Kim et al. beats | (angular speed) | [`GaussianKernel::Scipy`], truncate 4 | (zero crossings) |
//! | eval, energy following | [`Reduce::Mean`], [`Precision::F64`], × fps | [`GaussianKernel::Scipy`], truncate 4, FWHM 2 s | none |
//! | eval, groove alignment | (pelvis height) | none | [`MinimumRule::Strict`], order 10 @ 60 fps |
//!
//! The SciPy variants reproduce `scipy.ndimage.gaussian_filter1d` and
//! `scipy.signal.argrelextrema`, which the oracles in `tools/oracles/eval_bas.py` call.
//!
//! ```
//! use choreo_motion::signal::{GaussianKernel, MinimumRule, gaussian_smooth, local_minima};
//! let x = [3.0, 1.0, 2.0, 4.0, 0.5, 4.0];
//! let smooth = gaussian_smooth(&x, 1.0, GaussianKernel::Scipy { truncate: 4.0 });
//! assert_eq!(smooth.len(), x.len());
//! assert_eq!(local_minima(&x, MinimumRule::Strict { order: 1 }), vec![1, 4]);
//! ```

use crate::Motion;

/// How [`joint_speed`] combines the joints of one frame step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reduce {
    /// Σ_j ‖x_j(t) − x_j(t−1)‖ (the AIST++ "kinetic envelope").
    Sum,
    /// (1/J) Σ_j ‖x_j(t) − x_j(t−1)‖.
    Mean,
}

/// The precision in which [`joint_speed`] sums a joint's three squared coordinate differences.
///
/// The differences themselves are always taken in `f32`, as the positions are stored; the two
/// variants differ in the last bits of the speed, which can flip a near-tie between minima.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Precision {
    /// Square and sum in `f32`, take the root in `f64`.
    F32,
    /// Square, sum and take the root in `f64`.
    F64,
}

/// Joint speed of every frame step of `motion`, in metres per frame: element `t − 1` is the
/// step from frame `t − 1` to frame `t`, so the result has `frames − 1` elements (none for a
/// single frame). Multiply by the frame rate for metres per second.
pub fn joint_speed(motion: &Motion, reduce: Reduce, precision: Precision) -> Vec<f64> {
    let joints = motion.num_joints() as f64;
    (1..motion.num_frames())
        .map(|t| {
            let (a, b) = (motion.frame(t - 1), motion.frame(t));
            let sum: f64 = a
                .iter()
                .zip(b)
                .map(|(p, q)| joint_distance(p, q, precision))
                .sum();
            match reduce {
                Reduce::Sum => sum,
                Reduce::Mean => sum / joints,
            }
        })
        .collect()
}

/// ‖q − p‖ in metres, with the squares summed in `precision`.
fn joint_distance(p: &[f32; 3], q: &[f32; 3], precision: Precision) -> f64 {
    match precision {
        Precision::F32 => {
            let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
            ((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) as f64).sqrt()
        }
        Precision::F64 => {
            let d: f64 = (0..3).map(|k| f64::from(q[k] - p[k]).powi(2)).sum();
            d.sqrt()
        }
    }
}

/// The Gaussian kernel of [`gaussian_smooth`]: how far it reaches and how it is normalised.
///
/// Both variants weight offset `d` (samples) by exp(−d²/(2σ²)) and sum to 1; they differ in the
/// radius, which changes results, and in the order of the floating-point operations, which
/// changes the last bits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GaussianKernel {
    /// `scipy.ndimage.gaussian_filter1d(x, sigma, mode="reflect", truncate=truncate)`: radius
    /// `int(truncate · σ + 0.5)`, kernel normalised to sum 1 before the convolution.
    Scipy {
        /// Radius in standard deviations (SciPy's default is 4.0).
        truncate: f64,
    },
    /// Radius ⌈truncate · σ⌉, each output divided by the sum of the kernel afterwards.
    CeilRadius {
        /// Radius in standard deviations.
        truncate: f64,
    },
}

/// Gaussian smoothing of `x` with standard deviation `sigma` in samples, edges extended by
/// reflection (SciPy's `reflect`: `d c b a | a b c d | d c b a`).
///
/// A non-positive or non-finite `sigma` returns `x` unchanged; so does an empty `x`. A kernel
/// longer than the signal reflects again at the far edge, as SciPy does.
pub fn gaussian_smooth(x: &[f64], sigma: f64, kernel: GaussianKernel) -> Vec<f64> {
    if x.is_empty() || !(sigma.is_finite() && sigma > 0.0) {
        return x.to_vec();
    }
    let n = x.len() as isize;
    match kernel {
        GaussianKernel::Scipy { truncate } => {
            let radius = (truncate * sigma + 0.5) as usize;
            let mut weights: Vec<f64> = (0..=2 * radius)
                .map(|i| {
                    let d = i as f64 - radius as f64;
                    (-0.5 * d * d / (sigma * sigma)).exp()
                })
                .collect();
            let sum: f64 = weights.iter().sum();
            weights.iter_mut().for_each(|w| *w /= sum);
            (0..n)
                .map(|i| {
                    weights
                        .iter()
                        .enumerate()
                        .map(|(k, w)| w * x[reflect(i + k as isize - radius as isize, n)])
                        .sum()
                })
                .collect()
        }
        GaussianKernel::CeilRadius { truncate } => {
            let radius = (truncate * sigma).ceil() as isize;
            let weights: Vec<f64> = (-radius..=radius)
                .map(|i| (-0.5 * (i as f64 / sigma).powi(2)).exp())
                .collect();
            let norm: f64 = weights.iter().sum();
            (0..n)
                .map(|t| {
                    weights
                        .iter()
                        .zip(-radius..=radius)
                        .map(|(w, k)| w * x[reflect(t + k, n)])
                        .sum::<f64>()
                        / norm
                })
                .collect()
        }
    }
}

/// SciPy's `reflect` boundary (`d c b a | a b c d | d c b a`), periodic for offsets beyond
/// one signal length so that any kernel radius stays in bounds. `n` must be positive.
fn reflect(i: isize, n: isize) -> usize {
    let period = 2 * n;
    let mut k = i.rem_euclid(period);
    if k >= n {
        k = period - 1 - k;
    }
    k as usize
}

/// Which samples [`local_minima`] counts as minima. Neither rule ever counts the first or the
/// last sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MinimumRule {
    /// `x[i] < x[i ± s]` for every `s` in `1..=order` with indices clipped to the signal, as
    /// `scipy.signal.argrelextrema(x, np.less, order=order)`; a flat valley floor is no
    /// minimum. An `order` of 0 is taken as 1.
    Strict {
        /// Half-width of the neighbourhood in samples.
        order: usize,
    },
    /// `x[t] < x[t − 1]` and `x[t] ≤ x[t + 1]`: a flat valley floor counts once, at its first
    /// sample.
    LeftStrict,
}

/// Indices of the local minima of `x` under `rule`, ascending.
pub fn local_minima(x: &[f64], rule: MinimumRule) -> Vec<usize> {
    let n = x.len();
    match rule {
        MinimumRule::Strict { order } => {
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
        MinimumRule::LeftStrict => {
            if n < 3 {
                return Vec::new();
            }
            (1..n - 1)
                .filter(|&t| x[t] < x[t - 1] && x[t] <= x[t + 1])
                .collect()
        }
    }
}

/// A length that a reference implementation states in frames at `ref_fps`, expressed in frames
/// at `fps` (`frames_at_ref · fps / ref_fps`, not rounded).
pub fn scale_frames(frames_at_ref: f64, ref_fps: f64, fps: f64) -> f64 {
    frames_at_ref * fps / ref_fps
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Fps, Skeleton};

    const SCIPY: GaussianKernel = GaussianKernel::Scipy { truncate: 4.0 };
    const CEIL: GaussianKernel = GaussianKernel::CeilRadius { truncate: 4.0 };

    #[test]
    fn gaussian_preserves_constant_and_mass() {
        for kernel in [SCIPY, CEIL] {
            for v in gaussian_smooth(&[2.5; 7], 1.7, kernel) {
                assert!((v - 2.5).abs() < 1e-12, "{kernel:?}");
            }
            // An impulse far from the edges spreads but keeps its mass.
            let mut imp = vec![0.0; 41];
            imp[20] = 1.0;
            let y = gaussian_smooth(&imp, 2.0, kernel);
            assert!((y.iter().sum::<f64>() - 1.0).abs() < 1e-9, "{kernel:?}");
            assert!(y[20] > y[19] && y[19] > y[17], "{kernel:?}");
            assert!(gaussian_smooth(&[], 2.0, kernel).is_empty());
            assert_eq!(gaussian_smooth(&[1.0, 3.0], f64::NAN, kernel), [1.0, 3.0]);
            assert_eq!(
                gaussian_smooth(&[1.0, 3.0], f64::INFINITY, kernel),
                [1.0, 3.0]
            );
        }
    }

    #[test]
    fn kernel_radius_rules_differ() {
        // σ = 2.075 (0.083 s at 25 fps): ⌈8.3⌉ = 9 but int(8.8) = 8, so an impulse 9 samples
        // away reaches only through the ceil-radius kernel.
        let mut imp = vec![0.0; 30];
        imp[0] = 1.0;
        assert_eq!(gaussian_smooth(&imp, 2.075, SCIPY)[9], 0.0);
        assert!(gaussian_smooth(&imp, 2.075, CEIL)[9] > 0.0);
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
    fn strict_minima_are_argrelmin() {
        let strict = |x: &[f64], order| local_minima(x, MinimumRule::Strict { order });
        let x = [3.0, 1.0, 2.0, 2.0, 0.5, 4.0, 4.0];
        assert_eq!(strict(&x, 1), vec![1, 4]);
        assert_eq!(strict(&x, 3), vec![4]);
        // Plateaus are not strict minima; the ends never qualify.
        assert!(strict(&[1.0, 1.0, 1.0], 1).is_empty());
        assert!(strict(&[0.0, 1.0], 1).is_empty());
        assert!(strict(&[], 2).is_empty());
    }

    #[test]
    fn left_strict_minima_count_a_plateau_once() {
        let left = |x: &[f64]| local_minima(x, MinimumRule::LeftStrict);
        assert_eq!(left(&[3.0, 1.0, 1.0, 2.0, 0.5, 4.0]), vec![1, 4]);
        assert!(left(&[1.0, 1.0, 1.0]).is_empty());
        assert!(left(&[1.0, 0.0]).is_empty());
        assert!(left(&[]).is_empty());
    }

    #[test]
    fn joint_speed_of_a_steady_walk() {
        // Two joints, both moving 0.3 m along x and 0.4 m along z per frame: 0.5 m per frame.
        let skeleton = Skeleton::new(vec![
            crate::Joint {
                name: "a".into(),
                parent: None,
                offset: [0.0; 3],
            },
            crate::Joint {
                name: "b".into(),
                parent: Some(0),
                offset: [0.0, 1.0, 0.0],
            },
        ])
        .unwrap();
        let positions: Vec<[f32; 3]> = (0..4)
            .flat_map(|t| {
                let (x, z) = (0.3 * t as f32, 0.4 * t as f32);
                [[x, 0.0, z], [x, 1.0, z]]
            })
            .collect();
        let motion = Motion::new(Fps::new(10.0).unwrap(), skeleton, positions).unwrap();
        for precision in [Precision::F32, Precision::F64] {
            let mean = joint_speed(&motion, Reduce::Mean, precision);
            let sum = joint_speed(&motion, Reduce::Sum, precision);
            assert_eq!(mean.len(), 3);
            for (m, s) in mean.iter().zip(&sum) {
                assert!((m - 0.5).abs() < 1e-6 && (s - 1.0).abs() < 1e-6, "{m} {s}");
            }
        }
        let still = Motion::new(
            Fps::new(10.0).unwrap(),
            motion.skeleton().clone(),
            motion.frame(0).to_vec(),
        )
        .unwrap();
        assert!(joint_speed(&still, Reduce::Mean, Precision::F64).is_empty());
    }
}
