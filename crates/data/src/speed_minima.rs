//! Motion beats: the instants where a dancer's movement momentarily slows down.
//!
//! Follows the kinematic-beat definition used by the Beat Align Score of AIST++ / Bailando
//! (local minima of the mean joint speed after Gaussian smoothing), which is also the
//! "motion beat" of Kim et al. 2003 (*Rhythmic-motion synthesis based on motion-beat analysis*):
//! moments of near-zero joint velocity, where the direction of movement changes. The corpus
//! builder segments clips into moves at these frames, and the pairing tests detect them again
//! after time-warping to check that they landed on music beats.

use choreo_motion::Motion;

/// Parameters of [`motion_beats`]; [`Default`] gives the values used for the corpus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeatParams {
    /// Standard deviation of the Gaussian that smooths the speed curve, in seconds (default
    /// 0.083 s = 5 frames at 60 fps, the AIST++ setting).
    pub smooth_seconds: f64,
    /// Minimum time between two beats in seconds (default 0.25 s, i.e. at most 240 beats per
    /// minute); of two minima closer than this the slower one is kept.
    pub min_interval_seconds: f64,
    /// A minimum only counts when the speed around it (within `min_interval_seconds`) rises by
    /// at least this fraction of the clip's median speed (default 0.1); this drops the ripples
    /// of a dancer standing still.
    pub min_prominence: f64,
}

impl Default for BeatParams {
    fn default() -> Self {
        Self {
            smooth_seconds: 0.083,
            min_interval_seconds: 0.25,
            min_prominence: 0.1,
        }
    }
}

/// Mean joint speed per frame in metres per second (length = frames; frame 0 copies frame 1,
/// a single-frame motion has speed 0).
pub fn joint_speed(motion: &Motion) -> Vec<f64> {
    let frames = motion.num_frames();
    let fps = motion.fps().get();
    let joints = motion.num_joints() as f64;
    let mut speed = vec![0.0; frames];
    for (t, v) in speed.iter_mut().enumerate().skip(1) {
        let (a, b) = (motion.frame(t - 1), motion.frame(t));
        let sum: f64 = a
            .iter()
            .zip(b)
            .map(|(p, q)| {
                let d: f64 = (0..3).map(|k| f64::from(q[k] - p[k]).powi(2)).sum();
                d.sqrt()
            })
            .sum();
        *v = sum / joints * fps;
    }
    if frames > 1 {
        speed[0] = speed[1];
    }
    speed
}

/// Gaussian smoothing with reflected borders (like `scipy.ndimage.gaussian_filter1d`, truncate 4).
pub fn gaussian_smooth(series: &[f64], sigma: f64) -> Vec<f64> {
    let n = series.len();
    if n == 0 || sigma.is_nan() || sigma <= 0.0 {
        return series.to_vec();
    }
    let radius = (4.0 * sigma).ceil() as isize;
    let kernel: Vec<f64> = (-radius..=radius)
        .map(|i| (-0.5 * (i as f64 / sigma).powi(2)).exp())
        .collect();
    let norm: f64 = kernel.iter().sum();
    let reflect = |i: isize| -> usize {
        // scipy's "reflect" mode: d c b a | a b c d | d c b a, repeated for long kernels.
        let period = 2 * n as isize;
        let mut m = i.rem_euclid(period);
        if m >= n as isize {
            m = period - 1 - m;
        }
        m as usize
    };
    (0..n as isize)
        .map(|t| {
            kernel
                .iter()
                .zip(-radius..=radius)
                .map(|(w, k)| w * series[reflect(t + k)])
                .sum::<f64>()
                / norm
        })
        .collect()
}

/// Frames of the motion beats of `motion`, ascending.
///
/// Speed is [`joint_speed`] smoothed by [`BeatParams::smooth_seconds`]; a beat is a strict local
/// minimum that is at least `min_prominence` x median speed below the highest speed within
/// `min_interval_seconds` on both sides, thinned so no two beats are closer than
/// `min_interval_seconds` (the slower minimum wins). The first and last frame are never beats.
pub fn motion_beats(motion: &Motion, params: &BeatParams) -> Vec<usize> {
    let fps = motion.fps().get();
    let speed = gaussian_smooth(&joint_speed(motion), params.smooth_seconds * fps);
    beats_from_speed(&speed, fps, params)
}

/// The beat picking of [`motion_beats`] on a precomputed (smoothed) speed curve at `fps`.
pub fn beats_from_speed(speed: &[f64], fps: f64, params: &BeatParams) -> Vec<usize> {
    let n = speed.len();
    if n < 3 {
        return Vec::new();
    }
    let mut sorted: Vec<f64> = speed.iter().copied().filter(|v| v.is_finite()).collect();
    sorted.sort_by(f64::total_cmp);
    let median = sorted.get(sorted.len() / 2).copied().unwrap_or(0.0);
    let reach = ((params.min_interval_seconds * fps).round() as usize).max(1);
    let mut candidates: Vec<usize> = (1..n - 1)
        .filter(|&t| {
            // A plateau counts once, at its first frame.
            speed[t] < speed[t - 1] && speed[t] <= speed[t + 1] && {
                let left = speed[t.saturating_sub(reach)..t]
                    .iter()
                    .copied()
                    .fold(f64::MIN, f64::max);
                let right = speed[t + 1..(t + 1 + reach).min(n)]
                    .iter()
                    .copied()
                    .fold(f64::MIN, f64::max);
                left.min(right) - speed[t] >= params.min_prominence * median
            }
        })
        .collect();
    // Thin by speed: keep the slowest minima first, drop any that come too close to a kept one.
    candidates.sort_by(|&a, &b| speed[a].total_cmp(&speed[b]));
    let mut kept: Vec<usize> = Vec::with_capacity(candidates.len());
    for t in candidates {
        if kept.iter().all(|&k| k.abs_diff(t) >= reach) {
            kept.push(t);
        }
    }
    kept.sort_unstable();
    kept
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::swing;

    #[test]
    fn beats_of_a_swing_are_its_turning_points() {
        // 1 Hz swing: turning points at 0.25 s + k * 0.5 s.
        let motion = swing(60.0, 4.0, 1.0);
        let beats = motion_beats(&motion, &BeatParams::default());
        let expected: Vec<f64> = (0..8).map(|k| 0.25 + 0.5 * k as f64).collect();
        assert_eq!(beats.len(), expected.len(), "beats {beats:?}");
        for (b, e) in beats.iter().zip(&expected) {
            assert!(
                (*b as f64 / 60.0 - e).abs() <= 1.5 / 60.0,
                "beat {b} vs {e} s"
            );
        }
    }

    #[test]
    fn still_motion_has_no_beats() {
        let motion = swing(24.0, 3.0, 0.0);
        assert!(motion_beats(&motion, &BeatParams::default()).is_empty());
    }

    #[test]
    fn beats_respect_the_minimum_interval() {
        // 6 Hz swing: minima every 1/12 s, closer than 0.25 s, so they get thinned.
        let motion = swing(120.0, 2.0, 6.0);
        let params = BeatParams {
            smooth_seconds: 0.005,
            ..BeatParams::default()
        };
        let beats = motion_beats(&motion, &params);
        assert!(!beats.is_empty());
        for w in beats.windows(2) {
            assert!(w[1] - w[0] >= 30, "{beats:?}");
        }
    }

    #[test]
    fn smoothing_keeps_constants_and_mass() {
        let flat = gaussian_smooth(&[2.0; 10], 3.0);
        assert!(flat.iter().all(|v| (v - 2.0).abs() < 1e-12));
        let mut impulse = vec![0.0; 41];
        impulse[20] = 1.0;
        let s = gaussian_smooth(&impulse, 2.0);
        assert!((s.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        assert!(s[20] > s[19] && s[19] > s[17]);
        assert!(gaussian_smooth(&[], 2.0).is_empty());
    }

    #[test]
    fn tiny_inputs_do_not_panic() {
        assert!(beats_from_speed(&[], 24.0, &BeatParams::default()).is_empty());
        assert!(beats_from_speed(&[1.0, 0.0], 24.0, &BeatParams::default()).is_empty());
        let one = swing(24.0, 1.0 / 24.0, 1.0);
        assert_eq!(joint_speed(&one), vec![0.0]);
    }
}
