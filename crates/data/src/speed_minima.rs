//! Speed-minimum beats: the frames where a dancer's movement momentarily slows down, at which
//! the corpus builder cuts clips into moves.
//!
//! Follows the kinematic-beat definition used by the Beat Align Score of AIST++ / Bailando
//! (local minima of the mean joint speed after Gaussian smoothing), which is also the
//! "motion beat" of Kim et al. 2003 (*Rhythmic-motion synthesis based on motion-beat analysis*):
//! moments of near-zero joint velocity, where the direction of movement changes. The corpus
//! builder segments clips into moves at these frames, the pairing tests detect them again
//! after time-warping to check that they landed on music beats, and [`crate::retime`] moves a
//! generated dance's beats onto the music's.
//!
//! Not the same beats as `choreo_eval::motion_beats`, which the beat precision/recall metric
//! uses: those are zero crossings of the angular acceleration of 11 joints (Kim et al.'s
//! direction changes, recovered from joint rotations), with no thinning. Here the signal is the
//! positional mean joint speed, and a minimum must be prominent and at least
//! [`BeatParams::min_interval_seconds`] from the next, because every beat becomes a cut.

use choreo_motion::Motion;
use choreo_motion::signal::{
    self, GaussianKernel, MinimumRule, Precision, Reduce, gaussian_smooth, local_minima,
};

/// The smoothing of the speed curve: radius ⌈4σ⌉, the kernel every corpus so far was built
/// with. SciPy's `int(4σ + 0.5)` is one sample shorter at some rates (25 fps: 8 against 9) and
/// rounds differently in the last bits, so switching would move beats and change the corpus.
const SMOOTHING: GaussianKernel = GaussianKernel::CeilRadius { truncate: 4.0 };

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
/// a single-frame motion has speed 0). Squares are summed in `f64` ([`Precision::F64`]).
pub fn mean_speed(motion: &Motion) -> Vec<f64> {
    if motion.num_frames() == 0 {
        return Vec::new();
    }
    let fps = motion.fps().get();
    let steps = signal::joint_speed(motion, Reduce::Mean, Precision::F64);
    let first = steps.first().map_or(0.0, |v| v * fps);
    std::iter::once(first)
        .chain(steps.iter().map(|v| v * fps))
        .collect()
}

/// [`mean_speed`] smoothed by a Gaussian of [`BeatParams::smooth_seconds`] (reflected edges,
/// radius ⌈4σ⌉), in metres per second: the curve whose minima are the beats.
pub fn smoothed_speed(motion: &Motion, params: &BeatParams) -> Vec<f64> {
    let sigma = params.smooth_seconds * motion.fps().get();
    gaussian_smooth(&mean_speed(motion), sigma, SMOOTHING)
}

/// Frames of the motion beats of `motion`, ascending.
///
/// Speed is [`smoothed_speed`]; a beat is a local minimum (lower than the frame before, not
/// higher than the frame after: [`MinimumRule::LeftStrict`]) that is at least
/// `min_prominence` x median speed below the highest speed within `min_interval_seconds` on
/// both sides, thinned so no two beats are closer than `min_interval_seconds` (the slower
/// minimum wins). The first and last frame are never beats.
pub fn motion_beats(motion: &Motion, params: &BeatParams) -> Vec<usize> {
    beats_from_speed(&smoothed_speed(motion, params), motion.fps().get(), params)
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
    // A plateau counts once, at its first frame.
    let mut candidates: Vec<usize> = local_minima(speed, MinimumRule::LeftStrict)
        .into_iter()
        .filter(|&t| {
            let left = speed[t.saturating_sub(reach)..t]
                .iter()
                .copied()
                .fold(f64::MIN, f64::max);
            let right = speed[t + 1..(t + 1 + reach).min(n)]
                .iter()
                .copied()
                .fold(f64::MIN, f64::max);
            left.min(right) - speed[t] >= params.min_prominence * median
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
    fn tiny_inputs_do_not_panic() {
        assert!(beats_from_speed(&[], 24.0, &BeatParams::default()).is_empty());
        assert!(beats_from_speed(&[1.0, 0.0], 24.0, &BeatParams::default()).is_empty());
        let one = swing(24.0, 1.0 / 24.0, 1.0);
        assert_eq!(mean_speed(&one), vec![0.0]);
    }
}
