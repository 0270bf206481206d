//! The model's pose representation (docs/ARCHITECTURE.md §3): the root path plus the 16 non-root H36M joints
//! relative to the root (16 x 3 = 48 coordinates, metres), and left/right mirroring.
//!
//! The authors' public code drops the root joint from the pose tokens and predicts the global
//! path separately; [`to_root_relative`] and [`from_root_relative`] are exact inverses.
//!
//! ```
//! use choreo_motion::{Fps, Motion, Skeleton, pose};
//! let rest: Vec<[f32; 3]> = Skeleton::h36m().joints().iter().map(|j| j.offset).collect();
//! let m = Motion::new(Fps::new(24.0).unwrap(), Skeleton::h36m(), rest).unwrap();
//! let (root, poses) = pose::to_root_relative(&m).unwrap();
//! let back = pose::from_root_relative(m.fps(), &root, &poses).unwrap();
//! assert!(back.positions().iter().zip(m.positions()).all(|(a, b)| (a[1] - b[1]).abs() < 1e-6));
//! ```

use crate::{Fps, Motion, MotionError, Skeleton, h36m};

/// Coordinates of one root-relative pose: 16 non-root joints x 3.
pub const POSE_DIMS: usize = 48;

/// The root path (metres, one per frame) and the root-relative poses (one per frame).
pub type RootRelative = (Vec<[f32; 3]>, Vec<[f32; POSE_DIMS]>);

/// Splits an H36M motion into the root path (one position per frame, metres) and the
/// root-relative positions of joints 1..17 per frame (joint-major triples, metres).
pub fn to_root_relative(motion: &Motion) -> Result<RootRelative, MotionError> {
    if !motion.skeleton().is_h36m() {
        return Err(MotionError::NotH36m {
            operation: "root-relative poses",
            joints: motion.num_joints(),
        });
    }
    let mut root = Vec::with_capacity(motion.num_frames());
    let mut poses = Vec::with_capacity(motion.num_frames());
    for frame in motion.frames() {
        let r = frame[h36m::HIP];
        let mut pose = [0f32; POSE_DIMS];
        for (j, p) in frame.iter().enumerate().skip(1) {
            for c in 0..3 {
                pose[(j - 1) * 3 + c] = p[c] - r[c];
            }
        }
        root.push(r);
        poses.push(pose);
    }
    Ok((root, poses))
}

/// Inverse of [`to_root_relative`]: rebuilds an H36M motion (canonical rest offsets) from the
/// root path and root-relative poses, which must have the same number of frames.
pub fn from_root_relative(
    fps: Fps,
    root: &[[f32; 3]],
    poses: &[[f32; POSE_DIMS]],
) -> Result<Motion, MotionError> {
    if root.len() != poses.len() {
        return Err(MotionError::LengthMismatch {
            what: "root path and poses",
            left: root.len(),
            right: poses.len(),
        });
    }
    let mut positions = Vec::with_capacity(root.len() * h36m::NUM_JOINTS);
    for (r, pose) in root.iter().zip(poses) {
        positions.push(*r);
        for rel in pose.chunks_exact(3) {
            positions.push([r[0] + rel[0], r[1] + rel[1], r[2] + rel[2]]);
        }
    }
    Motion::new(fps, Skeleton::h36m(), positions)
}

/// Mirrors a motion left/right: x is negated and each joint swaps with its partner (the
/// H36M table [`h36m::MIRROR`]; for other skeletons partners are found by name, swapping
/// `left`/`right` words and `l`/`r` or `L`/`R` prefixes, and unpaired joints map to themselves).
pub fn mirror(motion: &Motion) -> Motion {
    let skeleton = motion.skeleton();
    let partner: Vec<usize> = if skeleton.is_h36m() {
        h36m::MIRROR.to_vec()
    } else {
        (0..skeleton.len())
            .map(|j| {
                mirrored_names(skeleton.name(j))
                    .iter()
                    .find_map(|n| skeleton.index_of(n))
                    .unwrap_or(j)
            })
            .collect()
    };
    let mut positions = Vec::with_capacity(motion.positions().len());
    for frame in motion.frames() {
        for &p in &partner {
            let [x, y, z] = frame[p];
            positions.push([-x, y, z]);
        }
    }
    let (fps, skeleton, _) = motion.clone().into_parts();
    // Same shape and only sign flips of finite values, so this cannot fail.
    Motion::new(fps, skeleton, positions).unwrap_or_else(|_| motion.clone())
}

/// Candidate names of the left/right partner of a joint name.
fn mirrored_names(name: &str) -> Vec<String> {
    let mut out = Vec::new();
    for (a, b) in [
        ("Left", "Right"),
        ("left", "right"),
        ("LEFT", "RIGHT"),
        ("Right", "Left"),
        ("right", "left"),
        ("RIGHT", "LEFT"),
    ] {
        if name.contains(a) {
            out.push(name.replacen(a, b, 1));
        }
    }
    for (a, b) in [('l', 'r'), ('r', 'l'), ('L', 'R'), ('R', 'L')] {
        if let Some(rest) = name.strip_prefix(a) {
            out.push(format!("{b}{rest}"));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Joint;

    fn h36m_motion(frames: usize) -> Motion {
        let rest: Vec<[f32; 3]> = crate::h36m::REST_OFFSETS.to_vec();
        let positions: Vec<[f32; 3]> = (0..frames)
            .flat_map(|t| {
                rest.iter()
                    .enumerate()
                    .map(move |(j, o)| [o[0] + t as f32 * 0.01, o[1] + j as f32 * 0.1, o[2] - 0.02])
            })
            .collect();
        Motion::new(Fps::new(24.0).unwrap(), Skeleton::h36m(), positions).unwrap()
    }

    #[test]
    fn root_relative_round_trip_is_exact_and_root_is_zeroed() {
        let m = h36m_motion(5);
        let (root, poses) = to_root_relative(&m).unwrap();
        assert_eq!(root.len(), 5);
        assert_eq!(root[3], m.frame(3)[0]);
        let f = m.frame(2);
        assert!((poses[2][0] - (f[1][0] - f[0][0])).abs() < 1e-7);
        assert!((poses[2][47] - (f[16][2] - f[0][2])).abs() < 1e-7);
        let back = from_root_relative(m.fps(), &root, &poses).unwrap();
        for (a, b) in back.positions().iter().zip(m.positions()) {
            for c in 0..3 {
                assert!((a[c] - b[c]).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn root_relative_rejects_other_skeletons_and_length_mismatch() {
        let sk = Skeleton::new(vec![Joint {
            name: "a".into(),
            parent: None,
            offset: [0.0; 3],
        }])
        .unwrap();
        let m = Motion::new(Fps::new(24.0).unwrap(), sk, vec![[0.0; 3]]).unwrap();
        assert!(to_root_relative(&m).is_err());
        assert!(from_root_relative(m.fps(), &[[0.0; 3]], &[]).is_err());
    }

    #[test]
    fn mirror_swaps_sides_negates_x_and_is_an_involution() {
        let m = h36m_motion(3);
        let mm = mirror(&m);
        let (a, b) = (m.frame(1), mm.frame(1));
        assert_eq!(
            b[h36m::LWRIST],
            [-a[h36m::RWRIST][0], a[h36m::RWRIST][1], a[h36m::RWRIST][2]]
        );
        assert_eq!(b[h36m::HEAD][0], -a[h36m::HEAD][0]);
        assert_eq!(mirror(&mm), m);
    }

    #[test]
    fn mirror_by_name_for_other_skeletons() {
        let joint = |name: &str, parent| Joint {
            name: name.into(),
            parent,
            offset: [0.0; 3],
        };
        let sk = Skeleton::new(vec![
            joint("Hips", None),
            joint("LeftUpLeg", Some(0)),
            joint("RightUpLeg", Some(0)),
            joint("LHipJoint", Some(0)),
            joint("RHipJoint", Some(0)),
        ])
        .unwrap();
        let p = vec![
            [1.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
            [3.0, 0.0, 0.0],
            [4.0, 0.0, 0.0],
            [5.0, 0.0, 0.0],
        ];
        let m = Motion::new(Fps::new(30.0).unwrap(), sk, p).unwrap();
        let xs: Vec<f32> = mirror(&m).frame(0).iter().map(|p| p[0]).collect();
        assert_eq!(xs, vec![-1.0, -3.0, -2.0, -5.0, -4.0]);
    }
}
