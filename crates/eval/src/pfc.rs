//! Physical Foot Contact score (PFC, Tseng et al. 2023 "EDGE", `eval/eval_pfc.py`), adapted to
//! the 17-joint skeleton. Lower is better.
//!
//! With up axis y and frame period dt:
//! * root acceleration a(t) = (r(t+2) − 2r(t+1) + r(t)) / dt², its vertical component clamped
//!   at ≥ 0 (falling is free, rising needs a push), |a(t)| normalised by its maximum over the
//!   sequence;
//! * foot speed: EDGE takes, per foot, the smaller horizontal per-frame displacement of its
//!   ankle and toe; H36M has no toes, so each foot is its ankle:
//!   v_L(t) = ‖(x_L(t+2) − x_L(t+1))_xz‖ and likewise v_R;
//! * PFC(sequence) = mean_t v_L(t) · v_R(t) · â(t), and the reported score is
//!   10⁴ · mean over sequences.
//!
//! EDGE's displacements are per frame at 30 fps; here they are rescaled to that rate
//! (× fps / 30) so scores at other frame rates stay comparable. A sequence whose root never
//! accelerates scores 0 (EDGE would divide by zero).

use choreo_motion::{Motion, h36m};

use crate::EvalError;
use crate::joint_angles::{check_h36m, frame_vectors};

/// PFC of one H36M motion (≥ 3 frames), before EDGE's ×10⁴ scaling.
pub fn pfc_sequence(motion: &Motion) -> Result<f64, EvalError> {
    check_h36m(motion, "PFC", 3)?;
    let fps = motion.fps().get();
    let n = motion.num_frames();
    let frames: Vec<_> = (0..n).map(|t| frame_vectors(motion, t)).collect();
    let mut acc = Vec::with_capacity(n - 2);
    let mut feet = Vec::with_capacity(n - 2);
    for t in 0..n - 2 {
        let r = |k: usize| frames[t + k][h36m::HIP];
        let mut a = (r(2) - 2.0 * r(1) + r(0)) * fps * fps;
        a.y = a.y.max(0.0);
        acc.push(a.length());
        let horizontal = |j: usize| {
            let d = frames[t + 2][j] - frames[t + 1][j];
            d.x.hypot(d.z) * fps / 30.0
        };
        feet.push(horizontal(h36m::LANKLE) * horizontal(h36m::RANKLE));
    }
    let max = acc.iter().copied().fold(0.0, f64::max);
    if max <= 0.0 {
        return Ok(0.0);
    }
    let total: f64 = acc.iter().zip(&feet).map(|(a, f)| a / max * f).sum();
    Ok(total / acc.len() as f64)
}

/// EDGE's reported PFC: 10⁴ × the mean of [`pfc_sequence`] over `motions` (≥ 1).
pub fn pfc(motions: &[&Motion]) -> Result<f64, EvalError> {
    if motions.is_empty() {
        return Err(EvalError::TooFew {
            what: "PFC".into(),
            needed: 1,
            got: 0,
        });
    }
    let mut sum = 0.0;
    for m in motions {
        sum += pfc_sequence(m)?;
    }
    Ok(1e4 * sum / motions.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{motion_from, rest_pose};
    use glam::DVec3;

    #[test]
    fn planted_feet_score_zero_and_sliding_feet_score_high() {
        let p = rest_pose();
        // The body bobs (root accelerates) while the feet stay planted: PFC 0.
        let bob: Vec<_> = (0..48)
            .map(|t| {
                let mut q = p;
                let y = 0.05 * (t as f64 * 0.5).sin();
                for j in [h36m::HIP, h36m::SPINE, h36m::THORAX, h36m::NECK, h36m::HEAD] {
                    q[j] += DVec3::new(0.0, y, 0.0);
                }
                q
            })
            .collect();
        assert_eq!(pfc_sequence(&motion_from(&bob, 24.0)).unwrap(), 0.0);
        // The same bobbing while the whole body, feet included, skates sideways.
        let skate: Vec<_> = bob
            .iter()
            .enumerate()
            .map(|(t, q)| q.map(|v| v + DVec3::new(0.02 * (t * t) as f64, 0.0, 0.0)))
            .collect();
        assert!(pfc_sequence(&motion_from(&skate, 24.0)).unwrap() > 1e-4);
        let frozen = motion_from(&vec![p; 5], 24.0);
        assert_eq!(pfc(&[&frozen]).unwrap(), 0.0);
        assert!(pfc(&[]).is_err());
    }
}
