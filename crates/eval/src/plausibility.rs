//! Physical plausibility (paper §5.1.1): **Authenticity** and **Coherence**.
//!
//! * Authenticity = (frames in which no joint exceeds its rotation limit) / (frames), with the
//!   joint rotations recovered from positions by [`crate::joint_angles`] and the limits of
//!   [`crate::limits::ROTATION_LIMITS`] (derived from the DeepMimic humanoid URDF).
//! * Coherence = (frame transitions in which every joint's angular speed stays within
//!   [`crate::limits::ANGULAR_SPEED_LIMITS`]) / (T − 1). A frozen pose scores 1; twitching
//!   (a joint turning faster than any real performer) lowers it.
//!
//! The paper ran the humanoid in Bullet; here the same checks run on the recovered angles
//! directly, which is deterministic and needs no simulator.

use choreo_motion::Motion;

use crate::EvalError;
use crate::joint_angles::{self, SPEED_JOINTS};
use crate::limits::{ANGULAR_SPEED_LIMITS, ROTATION_LIMITS};

/// Authenticity of one motion with per-limit violation counts (for diagnosing a model).
#[derive(Debug, Clone, PartialEq)]
pub struct AuthenticityDetail {
    /// Fraction of frames with no joint beyond its limit, in [0, 1].
    pub authenticity: f64,
    /// Frames that break each row of [`ROTATION_LIMITS`], in table order.
    pub violations: Vec<usize>,
    pub frames: usize,
}

/// Authenticity (paper §5.1.1) with per-limit counts. Needs an H36M motion of ≥ 1 frame.
pub fn authenticity_detail(motion: &Motion) -> Result<AuthenticityDetail, EvalError> {
    joint_angles::check_h36m(motion, "authenticity", 1)?;
    let mut violations = vec![0usize; ROTATION_LIMITS.len()];
    let mut good = 0usize;
    for t in 0..motion.num_frames() {
        let angles = joint_angles::joint_angles(&joint_angles::frame_vectors(motion, t));
        let mut ok = true;
        for (count, limit) in violations.iter_mut().zip(ROTATION_LIMITS.iter()) {
            if limit.violated(&angles) {
                *count += 1;
                ok = false;
            }
        }
        good += usize::from(ok);
    }
    Ok(AuthenticityDetail {
        authenticity: good as f64 / motion.num_frames() as f64,
        violations,
        frames: motion.num_frames(),
    })
}

/// Authenticity: the fraction of frames in which no joint exceeds its rotation limit.
pub fn authenticity(motion: &Motion) -> Result<f64, EvalError> {
    Ok(authenticity_detail(motion)?.authenticity)
}

/// Coherence of one motion with per-joint counts of too-fast transitions.
#[derive(Debug, Clone, PartialEq)]
pub struct CoherenceDetail {
    /// Fraction of frame transitions with every joint within its speed limit, in [0, 1].
    pub coherence: f64,
    /// Transitions in which each joint of [`SPEED_JOINTS`] exceeds its limit.
    pub violations: Vec<usize>,
    pub transitions: usize,
}

/// Coherence (paper §5.1.1) with per-joint counts. Needs an H36M motion of ≥ 2 frames.
pub fn coherence_detail(motion: &Motion) -> Result<CoherenceDetail, EvalError> {
    let speeds = joint_angles::motion_angular_speeds(motion)?;
    let mut violations = vec![0usize; SPEED_JOINTS.len()];
    let mut good = 0usize;
    for row in &speeds {
        let mut ok = true;
        for ((count, speed), limit) in violations.iter_mut().zip(row).zip(ANGULAR_SPEED_LIMITS) {
            // An undefined rotation (NaN) cannot be judged and is not counted as twitching.
            if *speed > limit {
                *count += 1;
                ok = false;
            }
        }
        good += usize::from(ok);
    }
    Ok(CoherenceDetail {
        coherence: good as f64 / speeds.len() as f64,
        violations,
        transitions: speeds.len(),
    })
}

/// Coherence: the fraction of frame transitions whose joint angular speeds all stay realistic.
pub fn coherence(motion: &Motion) -> Result<f64, EvalError> {
    Ok(coherence_detail(motion)?.coherence)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{motion_from, rest_pose};
    use choreo_motion::h36m;
    use glam::DVec3;

    #[test]
    fn frozen_pose_is_authentic_and_coherent() {
        let p = rest_pose();
        let m = motion_from(&vec![p; 48], 24.0);
        assert_eq!(authenticity(&m).unwrap(), 1.0);
        assert_eq!(coherence(&m).unwrap(), 1.0);
    }

    #[test]
    fn random_noise_is_neither() {
        let m = crate::testutil::noise(2000, 7);
        let a = authenticity_detail(&m).unwrap();
        assert!(a.authenticity < 0.05, "{a:?}");
        let c = coherence(&m).unwrap();
        assert!(c < 0.05, "coherence of noise {c}");
    }

    #[test]
    fn backward_knee_is_flagged_once_per_frame() {
        let mut bad = rest_pose();
        let k = bad[h36m::LKNEE];
        bad[h36m::LANKLE] = k + DVec3::new(0.0, -0.3, 0.3);
        let good = rest_pose();
        let m = motion_from(&[good, bad, good, bad], 24.0);
        let a = authenticity_detail(&m).unwrap();
        assert_eq!(a.authenticity, 0.5);
        assert_eq!(
            a.violations[1], 2,
            "left knee row counts the two bad frames"
        );
        assert_eq!(a.violations.iter().sum::<usize>(), 2);
    }

    #[test]
    fn a_single_jerk_breaks_one_transition_pair() {
        let p = rest_pose();
        let mut jerk = p;
        // The right elbow folds by 150° within one frame (≈ 63 rad/s at 24 fps).
        let a = 150f64.to_radians();
        jerk[h36m::RWRIST] = p[h36m::RELBOW] + DVec3::new(-a.cos(), a.sin(), 0.0) * 0.25;
        let mut frames = vec![p; 10];
        frames[5] = jerk;
        let c = coherence_detail(&motion_from(&frames, 24.0)).unwrap();
        assert_eq!(c.transitions, 9);
        assert!((c.coherence - 7.0 / 9.0).abs() < 1e-12, "{c:?}");
    }
}
