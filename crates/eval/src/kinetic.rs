//! Kinetic features of the AIST++ protocol (Li et al. 2021; `extract_kinetic_features` from
//! fairmotion, as used by FACT, Bailando and EDGE), adapted to the 17 H36M joints:
//! 3 features per joint, 51 in all, joint-major:
//!
//! * mean horizontal kinetic energy: (1/(T−1)) Σ_{i=1}^{T−1} ‖v̄_xz(i)‖²
//! * mean vertical kinetic energy:   (1/(T−1)) Σ_i |v̄_y(i)|²
//! * mean energy expenditure:        (1/(T−1)) Σ_i ‖ā(i)‖
//!
//! where v̄(i) averages the finite-difference velocity x(k) − x(k−1) (divided by the frame
//! period) over the window k ∈ [i − w, i + w] clipped to the motion, and ā(i) averages
//! (x(k+1) − 2x(k) + x(k−1)) / dt² likewise. `w` = 2 frames at 60 fps, scaled to the motion's
//! rate (at least 1). Units: m²/s² and m/s². y is up.
//!
//! Note: fairmotion's `calc_average_acceleration` has an operator-precedence slip
//! (`x[k] - x[k-1] / dt`); this follows the intended formula, as later reference copies do.
//! The oracle is `tools/oracles/eval_features.py`.

use choreo_motion::Motion;

use crate::EvalError;
use crate::joint_angles::check_h36m;

/// Number of kinetic features (3 per joint).
pub const KINETIC_DIMS: usize = 3 * 17;

/// The sliding window half-width `w` in frames for a motion at `fps`.
pub fn kinetic_window(fps: f64) -> usize {
    ((2.0 * fps / 60.0).round() as usize).max(1)
}

/// The 51 kinetic features of an H36M motion with ≥ 2 frames.
pub fn kinetic_features(motion: &Motion) -> Result<Vec<f64>, EvalError> {
    check_h36m(motion, "kinetic features", 2)?;
    let fps = motion.fps().get();
    let w = kinetic_window(fps) as isize;
    let n = motion.num_frames() as isize;
    let joints = motion.num_joints();
    let pos = |t: isize, j: usize, axis: usize| -> f64 { motion.frame(t as usize)[j][axis] as f64 };
    let mut out = Vec::with_capacity(3 * joints);
    for j in 0..joints {
        let (mut horizontal, mut vertical, mut expenditure) = (0.0, 0.0, 0.0);
        for i in 1..n {
            let mut v = [0.0; 3];
            let mut count = 0.0;
            let mut a = [0.0; 3];
            let mut count_a = 0.0;
            for k in (i - w)..=(i + w) {
                if k > 0 && k < n {
                    for (axis, vv) in v.iter_mut().enumerate() {
                        *vv += pos(k, j, axis) - pos(k - 1, j, axis);
                    }
                    count += 1.0;
                }
                if k > 0 && k + 1 < n {
                    for (axis, aa) in a.iter_mut().enumerate() {
                        *aa += pos(k + 1, j, axis) - 2.0 * pos(k, j, axis) + pos(k - 1, j, axis);
                    }
                    count_a += 1.0;
                }
            }
            if count > 0.0 {
                let s = fps / count;
                horizontal += (v[0] * s).powi(2) + (v[2] * s).powi(2);
                vertical += (v[1] * s).powi(2);
            }
            if count_a > 0.0 {
                let s = fps * fps / count_a;
                expenditure +=
                    ((a[0] * s).powi(2) + (a[1] * s).powi(2) + (a[2] * s).powi(2)).sqrt();
            }
        }
        let denom = (n - 1) as f64;
        out.extend([horizontal / denom, vertical / denom, expenditure / denom]);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{motion_from, rest_pose};
    use glam::DVec3;

    #[test]
    fn frozen_pose_has_no_energy_and_constant_velocity_has_exact_energy() {
        let p = rest_pose();
        let m = motion_from(&vec![p; 30], 24.0);
        assert!(kinetic_features(&m).unwrap().iter().all(|v| *v == 0.0));
        // Walking along x at 1.2 m/s and rising at 0.5 m/s: every joint has horizontal energy
        // 1.44, vertical 0.25, no acceleration.
        let f: Vec<_> = (0..48)
            .map(|t| {
                let s = t as f64 / 24.0;
                p.map(|v| v + DVec3::new(1.2 * s, 0.5 * s, 0.0))
            })
            .collect();
        let k = kinetic_features(&motion_from(&f, 24.0)).unwrap();
        assert_eq!(k.len(), KINETIC_DIMS);
        for j in 0..17 {
            assert!((k[3 * j] - 1.44).abs() < 1e-3, "{}", k[3 * j]);
            assert!((k[3 * j + 1] - 0.25).abs() < 1e-3);
            assert!(k[3 * j + 2].abs() < 0.05, "{}", k[3 * j + 2]);
        }
    }
}
