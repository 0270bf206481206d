//! One rigid skeleton for a whole motion: every bone at its median length over the clip,
//! aimed from its (already placed) parent at where the motion puts its child. A sampled dance
//! stretches its bones a little from frame to frame; the BVH writer cannot (its offsets are
//! fixed), so writing every format from this fit makes BVH, NPZ and JSON hold the same joints,
//! and it is exactly what the BVH writer's forward kinematics reproduces.

use glam::Vec3;

use crate::retarget::median_bone_lengths;
use crate::{Motion, MotionError};

/// `motion` with constant bone lengths (see the module docs). The root keeps its path; a bone
/// whose child coincides with its parent in some frame keeps its direction from the rest pose.
pub fn rigid(motion: &Motion) -> Result<Motion, MotionError> {
    let sk = motion.skeleton();
    let lengths = median_bone_lengths(motion);
    let rest: Vec<Vec3> = sk
        .joints()
        .iter()
        .map(|j| Vec3::from_array(j.offset).normalize_or(Vec3::Y))
        .collect();
    let mut positions = Vec::with_capacity(motion.positions().len());
    let mut placed = vec![Vec3::ZERO; sk.len()];
    for frame in motion.frames() {
        for j in 0..sk.len() {
            let seen = Vec3::from_array(frame[j]);
            placed[j] = match sk.parent(j) {
                None => seen,
                Some(p) => {
                    // Skeletons list parents first, so `placed[p]` is this frame's.
                    let dir = (seen - placed[p]).try_normalize().unwrap_or(rest[j]);
                    placed[p] + dir * lengths[j]
                }
            };
        }
        positions.extend(placed.iter().map(|p| p.to_array()));
    }
    Motion::new(motion.fps(), sk.clone(), positions)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Fps, Skeleton};

    /// A two-bone chain whose second bone stretches and shrinks.
    fn stretchy() -> Motion {
        let joints = vec![
            crate::Joint {
                name: "root".into(),
                parent: None,
                offset: [0.0, 0.0, 0.0],
            },
            crate::Joint {
                name: "knee".into(),
                parent: Some(0),
                offset: [0.0, -1.0, 0.0],
            },
            crate::Joint {
                name: "foot".into(),
                parent: Some(1),
                offset: [0.0, -1.0, 0.0],
            },
        ];
        let sk = Skeleton::new(joints).unwrap();
        let positions = (0..5)
            .flat_map(|t| {
                let shin = [0.3, 0.4, 0.5, 0.6, 0.7][t];
                [
                    [t as f32, 1.0, 0.0],
                    [t as f32, 0.5, 0.0],
                    [t as f32 + shin, 0.5, 0.0],
                ]
            })
            .collect();
        Motion::new(Fps::new(24.0).unwrap(), sk, positions).unwrap()
    }

    #[test]
    fn every_bone_gets_its_median_length_and_keeps_its_direction() {
        let m = rigid(&stretchy()).unwrap();
        for (t, f) in m.frames().enumerate() {
            assert_eq!(f[0], [t as f32, 1.0, 0.0], "the root keeps its path");
            let shin = Vec3::from_array(f[2]) - Vec3::from_array(f[1]);
            assert!((shin.length() - 0.5).abs() < 1e-6, "{t}: {shin}");
            assert!(shin.normalize().abs_diff_eq(Vec3::X, 1e-6));
        }
        // Already rigid: nothing moves.
        let again = rigid(&m).unwrap();
        for (a, b) in again.positions().iter().zip(m.positions()) {
            assert!(Vec3::from_array(*a).distance(Vec3::from_array(*b)) < 1e-6);
        }
    }
}
