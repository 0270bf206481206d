//! Motion beats (Kim et al. 2003, "Rhythmic-motion synthesis based on motion-beat analysis")
//! and their precision / recall / F-score against reference beats (paper §5.1.2).
//!
//! Kim et al. place a motion beat where the motion changes direction sharply, detected as a
//! zero crossing of the joint angular acceleration. The procedure here:
//!
//! 1. joint angular speeds ω_j(t) (rad/s) of the 11 observable joints
//!    ([`crate::joint_angles::SPEED_JOINTS`]: root, chest, neck, hips, knees, shoulders, elbows);
//! 2. the body's angular speed s(t) = Σ_j ω_j(t), smoothed with a Gaussian of
//!    σ = 1 frame at 24 fps (scaled with the frame rate) so that capture jitter does not
//!    produce crossings;
//! 3. angular acceleration a(t) = s(t+1) − s(t); a motion beat is a frame where a(t) crosses
//!    zero from negative to positive, i.e. the body decelerates into a stop and reverses —
//!    the sharp direction change of Kim et al. Frames where |a| stays below 1e-9 (a frozen
//!    pose) never cross.
//!
//! Matching ([`beat_prf`]): one-to-one, each reference beat matched to at most one estimated
//! beat within ±`tolerance` frames (the paper uses ±2), greedily in time order, which for
//! points on a line yields a maximum matching (same counts as `mir_eval.util.match_events`).

use choreo_motion::Motion;
use choreo_motion::signal::{GaussianKernel, gaussian_smooth, scale_frames};
use serde::{Deserialize, Serialize};

use crate::EvalError;
use crate::joint_angles;

/// `scipy.ndimage.gaussian_filter1d` with its default truncate 4.0 and `reflect` edges, the
/// smoother of the BAS too, so both metrics smooth alike and the oracle can reproduce it.
const SMOOTHING: GaussianKernel = GaussianKernel::Scipy { truncate: 4.0 };

/// Tolerance of the paper's beat matching, in frames.
pub const BEAT_TOLERANCE_FRAMES: usize = 2;

/// Frame indices of the motion beats of an H36M motion (≥ 2 frames; fewer than 4 give none).
pub fn motion_beats(motion: &Motion) -> Result<Vec<usize>, EvalError> {
    let speeds = joint_angles::motion_angular_speeds(motion)?;
    // NaN (undefined rotation) contributes nothing rather than poisoning the sum.
    let s: Vec<f64> = speeds
        .iter()
        .map(|row| row.iter().filter(|v| v.is_finite()).sum())
        .collect();
    let sigma = scale_frames(1.0, 24.0, motion.fps().get());
    Ok(zero_crossing_beats(&gaussian_smooth(&s, sigma, SMOOTHING)))
}

/// Frames where the derivative of `speed` crosses zero from negative to positive.
///
/// `speed[k]` describes the transition from frame `k` to `k + 1`, i.e. the instant `k + 0.5`;
/// a valley floor spanning transitions `j + 1 ..= i` is centred at `(j + 1 + i) / 2 + 0.5`,
/// reported as the frame `(j + i + 2) / 2` (rounded down).
fn zero_crossing_beats(speed: &[f64]) -> Vec<usize> {
    const EPS: f64 = 1e-9;
    let acc: Vec<f64> = speed.windows(2).map(|w| w[1] - w[0]).collect();
    let mut beats = Vec::new();
    // Remember the sign of the last clearly non-zero acceleration so that a flat stretch
    // between deceleration and acceleration still counts as one crossing.
    let mut last_negative_at: Option<usize> = None;
    for (i, &a) in acc.iter().enumerate() {
        if a < -EPS {
            last_negative_at = Some(i);
        } else if a > EPS
            && let Some(j) = last_negative_at.take()
        {
            beats.push((j + i + 2) / 2);
        }
    }
    beats
}

/// Precision, recall and F-score of estimated against reference beats.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BeatScores {
    pub precision: f64,
    pub recall: f64,
    pub f_score: f64,
}

/// Matches `estimated` to `reference` beats (frame indices, any order) within ±`tolerance`
/// frames one-to-one. Both empty: all scores 1 (nothing to find, nothing spurious); exactly
/// one empty: all 0.
pub fn beat_prf(reference: &[usize], estimated: &[usize], tolerance: usize) -> BeatScores {
    if reference.is_empty() && estimated.is_empty() {
        return BeatScores {
            precision: 1.0,
            recall: 1.0,
            f_score: 1.0,
        };
    }
    if reference.is_empty() || estimated.is_empty() {
        return BeatScores {
            precision: 0.0,
            recall: 0.0,
            f_score: 0.0,
        };
    }
    let mut r = reference.to_vec();
    let mut e = estimated.to_vec();
    r.sort_unstable();
    e.sort_unstable();
    // Greedy: each reference (in time order) takes the earliest unmatched estimate within the
    // window; intervals of equal width on a line make this a maximum matching.
    let mut matched = 0usize;
    let mut j = 0usize;
    for &ref_beat in &r {
        while j < e.len() && e[j] + tolerance < ref_beat {
            j += 1;
        }
        if j < e.len() && e[j] <= ref_beat + tolerance {
            matched += 1;
            j += 1;
        }
    }
    let precision = matched as f64 / e.len() as f64;
    let recall = matched as f64 / r.len() as f64;
    let f_score = if matched == 0 {
        0.0
    } else {
        2.0 * precision * recall / (precision + recall)
    };
    BeatScores {
        precision,
        recall,
        f_score,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{motion_from, rest_pose};
    use choreo_motion::h36m;
    use glam::DVec3;

    /// The right forearm swings up and down with period `period` frames (a pendulum, whose
    /// speed drops to zero at each turning point).
    pub(crate) fn swinging_arm(frames: usize, period: f64, phase: f64) -> Motion {
        let p = rest_pose();
        let f: Vec<_> = (0..frames)
            .map(|t| {
                let mut q = p;
                let ang = 1.2 * (2.0 * std::f64::consts::PI * (t as f64 + phase) / period).sin();
                q[h36m::RWRIST] = p[h36m::RELBOW] + DVec3::new(-ang.cos(), ang.sin(), 0.0) * 0.25;
                q
            })
            .collect();
        motion_from(&f, 24.0)
    }

    #[test]
    fn frozen_pose_has_no_beats() {
        let m = motion_from(&vec![rest_pose(); 100], 24.0);
        assert!(motion_beats(&m).unwrap().is_empty());
    }

    #[test]
    fn pendulum_beats_at_turning_points() {
        // Period 24 frames: turning points (speed minima) at t = 6, 18, 30, ...
        let m = swinging_arm(120, 24.0, 0.0);
        let beats = motion_beats(&m).unwrap();
        let expected: Vec<usize> = (0..10).map(|k| 6 + 12 * k).filter(|&t| t < 118).collect();
        let s = beat_prf(&expected, &beats, 1);
        assert!(s.f_score > 0.95, "beats {beats:?} expected {expected:?}");
    }

    #[test]
    fn prf_known_cases() {
        let gt = [10, 20, 30, 40];
        assert_eq!(beat_prf(&gt, &gt, 2).f_score, 1.0);
        let s = beat_prf(&gt, &[12, 23, 41, 60], 2);
        assert_eq!((s.precision, s.recall), (0.5, 0.5));
        // One estimate cannot match two references.
        let s = beat_prf(&[10, 11], &[10], 2);
        assert_eq!((s.precision, s.recall), (1.0, 0.5));
        assert_eq!(beat_prf(&[], &[], 2).f_score, 1.0);
        assert_eq!(beat_prf(&[3], &[], 2).f_score, 0.0);
    }
}
