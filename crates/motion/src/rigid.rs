//! One rigid skeleton for a whole motion: every bone at its median length over the clip,
//! aimed from its (already placed) parent at where the motion puts its child. A sampled dance
//! stretches its bones a little from frame to frame; the BVH writer cannot (its offsets are
//! fixed), so writing every format from this fit makes BVH, NPZ and JSON hold the same joints,
//! and it is exactly what the BVH writer's forward kinematics reproduces.
//!
//! An H36M pelvis is rigid too: its two hip joints sit opposite each other through the hip, on
//! the line between where the motion has them. A sample can fold them towards each other
//! (73 degrees apart instead of 180 in one dance), which no body does, and which a humanoid
//! rig (VRM, MMD), whose legs hang from one pelvis bone, could not show.

use glam::Vec3;

use crate::h36m::{LHIP, RHIP};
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
    let pelvis = sk.is_h36m();
    let mut positions = Vec::with_capacity(motion.positions().len());
    let mut placed = vec![Vec3::ZERO; sk.len()];
    for frame in motion.frames() {
        // The pelvis's left-right axis, from the right hip to the left one.
        let across = pelvis
            .then(|| {
                (Vec3::from_array(frame[LHIP]) - Vec3::from_array(frame[RHIP])).try_normalize()
            })
            .flatten();
        for j in 0..sk.len() {
            let seen = Vec3::from_array(frame[j]);
            placed[j] = match sk.parent(j) {
                None => seen,
                Some(p) => {
                    // Skeletons list parents first, so `placed[p]` is this frame's.
                    let dir = match (across, j) {
                        (Some(a), RHIP) => -a,
                        (Some(a), LHIP) => a,
                        _ => (seen - placed[p]).try_normalize().unwrap_or(rest[j]),
                    };
                    placed[p] + dir * lengths[j]
                }
            };
        }
        positions.extend(placed.iter().map(|p| p.to_array()));
    }
    Motion::new(motion.fps(), sk.clone(), positions)
}

/// A knee counts as bent backwards when its hinge axis (thigh x shin) points more than 143
/// degrees away from the pelvis's left-right axis, and it is bent by more than 10 degrees.
const BACKWARDS_COS: f32 = -0.8;
const MIN_BEND_SIN: f32 = 0.17;

/// Knees of an H36M motion that bend backwards (see [`BACKWARDS_COS`]) turned half a turn about
/// the hip-ankle line, so they bend forwards by as much; hip, ankle and both bone lengths stay.
/// Knees are hinges: a sample can fold one the wrong way, and a rig then shows it snapping
/// through the leg. The test reads the bend against the hips' own axis, so tucks, kicks and
/// flips (a pelvis at any angle) are not mistaken for it. Other skeletons are returned as they
/// are. Returns the motion and how many knees were turned.
pub fn knees_forward(motion: &Motion) -> Result<(Motion, usize), MotionError> {
    use crate::h36m::{LANKLE, LHIP, LKNEE, RANKLE, RHIP, RKNEE};
    fix_h36m_frames(motion, |f| {
        let Some(left) = (v(f, LHIP) - v(f, RHIP)).try_normalize() else {
            return 0;
        };
        let mut turned = 0;
        for (hip, knee, ankle) in [(RHIP, RKNEE, RANKLE), (LHIP, LKNEE, LANKLE)] {
            if let Some(k) = knee_turned_forward(v(f, hip), v(f, knee), v(f, ankle), left) {
                f[knee] = k.to_array();
                turned += 1;
            }
        }
        turned
    })
}

/// Where a knee at `k` between hip `h` and ankle `a` goes when it bends backwards against the
/// pelvis's left axis `left` (unit): turned half a turn about the hip-ankle line. `None` when
/// it bends forwards, or too little to tell.
pub(crate) fn knee_turned_forward(h: Vec3, k: Vec3, a: Vec3, left: Vec3) -> Option<Vec3> {
    let (thigh, shin, axis) = (
        (k - h).try_normalize()?,
        (a - k).try_normalize()?,
        (a - h).try_normalize()?,
    );
    let hinge = thigh.cross(shin);
    (hinge.length() > MIN_BEND_SIN && hinge.normalize().dot(left) < BACKWARDS_COS).then(|| {
        let across = (k - h) - axis * (k - h).dot(axis);
        k - 2.0 * across
    })
}

/// Joint `j` of frame `f`.
fn v(f: &[[f32; 3]], j: usize) -> Vec3 {
    Vec3::from_array(f[j])
}

/// `fix` applied to every frame of an H36M motion; it returns how many joints it changed in
/// that frame. Other skeletons are returned as they are. Returns the motion and the total.
fn fix_h36m_frames(
    motion: &Motion,
    mut fix: impl FnMut(&mut [[f32; 3]]) -> usize,
) -> Result<(Motion, usize), MotionError> {
    if !motion.skeleton().is_h36m() {
        return Ok((motion.clone(), 0));
    }
    let mut positions = motion.positions().to_vec();
    let fixed = positions
        .chunks_exact_mut(motion.num_joints())
        .map(&mut fix)
        .sum();
    Ok((
        Motion::new(motion.fps(), motion.skeleton().clone(), positions)?,
        fixed,
    ))
}

/// The most a knee or an elbow may fold (degrees between the two bones' directions): a bone
/// folded flat onto its parent goes through it and leaves a rig's twist undefined. Captured
/// knees reach 164 degrees in a deep crouch (CMU Boxing_Toes), so the limit sits above that.
pub const MAX_FLEXION_DEG: f32 = 170.0;

/// The most the neck and the two spine joints may fold: captured motion folds the neck 55, the
/// upper spine 51 and the lower spine 75 degrees at most (a roll), a sample sometimes folds the
/// head down into the chest (177).
pub const MAX_NECK_FOLD_DEG: f32 = 90.0;
pub const MAX_SPINE_FOLD_DEG: f32 = 110.0;

/// How far past its limit a fold must be to be opened (radians, 0.01 degrees): rounding.
const FOLD_TOLERANCE: f32 = 1.75e-4;

/// Every fold of an H36M skeleton that has a limit: (parent, joint, child, degrees), proximal
/// first, so opening one carries the folds below it along unchanged.
const FOLDS: [(usize, usize, usize, f32); 7] = {
    use crate::h36m::*;
    [
        (HIP, SPINE, THORAX, MAX_SPINE_FOLD_DEG),
        (SPINE, THORAX, NECK, MAX_SPINE_FOLD_DEG),
        (THORAX, NECK, HEAD, MAX_NECK_FOLD_DEG),
        (RHIP, RKNEE, RANKLE, MAX_FLEXION_DEG),
        (LHIP, LKNEE, LANKLE, MAX_FLEXION_DEG),
        (RSHOULDER, RELBOW, RWRIST, MAX_FLEXION_DEG),
        (LSHOULDER, LELBOW, LWRIST, MAX_FLEXION_DEG),
    ]
};

/// Folds of an H36M motion past their limits (knees and elbows [`MAX_FLEXION_DEG`], the spine
/// [`MAX_SPINE_FOLD_DEG`], the neck [`MAX_NECK_FOLD_DEG`]) opened to them, by turning the lower
/// bone and everything hanging from it about the fold's axis; bone lengths stay. Other
/// skeletons are returned as they are. Returns the motion and how many folds were opened.
pub fn limit_flexion(motion: &Motion) -> Result<(Motion, usize), MotionError> {
    let children = motion.skeleton().children();
    // Each fold's child and all its descendants (parents come first, so one pass collects them).
    let moving: Vec<Vec<usize>> = FOLDS
        .iter()
        .map(|&(_, _, child, _)| {
            let mut set = vec![child];
            let mut k = 0;
            while k < set.len() {
                set.extend(children.get(set[k]).into_iter().flatten().copied());
                k += 1;
            }
            set
        })
        .collect();
    fix_h36m_frames(motion, |f| {
        let mut opened = 0;
        for (&(parent, joint, child, limit), moving) in FOLDS.iter().zip(&moving) {
            let (p, j) = (v(f, parent), v(f, joint));
            let (upper, lower) = (j - p, v(f, child) - j);
            let folded = upper.angle_between(lower);
            // (NaN for a bone of zero length: nothing to open.) A fold opened to its limit
            // may read back a rounding error past it: that is not past it.
            let max = limit.to_radians();
            if folded.is_nan() || folded <= max + FOLD_TOLERANCE {
                continue;
            }
            // Folded flat, the two bones fix no axis: open it sideways from the upper bone.
            let axis = upper
                .cross(lower)
                .try_normalize()
                .unwrap_or_else(|| upper.any_orthonormal_vector());
            let open = glam::Quat::from_axis_angle(axis, max - folded);
            for &m in moving {
                f[m] = (j + open * (v(f, m) - j)).to_array();
            }
            opened += 1;
        }
        opened
    })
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
    fn a_folded_pelvis_is_opened_along_its_hip_axis() {
        use crate::h36m::{HIP, LKNEE, RKNEE};
        let sk = Skeleton::h36m();
        let mut rest = vec![Vec3::ZERO; sk.len()];
        for j in 0..sk.len() {
            let base = sk.parent(j).map_or(Vec3::new(0.0, 1.0, 0.0), |p| rest[p]);
            rest[j] = base + Vec3::from_array(sk.joints()[j].offset);
        }
        // Three frames of the rest pose, the middle one with both hips swung 30 cm forward
        // (the pelvis folded to about 90 degrees), the knees where they were.
        let mut frames = [rest.clone(), rest.clone(), rest.clone()];
        frames[1][RHIP].z += 0.13;
        frames[1][LHIP].z += 0.13;
        let positions = frames.iter().flatten().map(|p| p.to_array()).collect();
        let m = rigid(&Motion::new(Fps::new(24.0).unwrap(), sk, positions).unwrap()).unwrap();
        let f = |t: usize, j: usize| Vec3::from_array(m.frame(t)[j]);
        for (t, seen) in frames.iter().enumerate() {
            let (right, left) = (f(t, RHIP) - f(t, HIP), f(t, LHIP) - f(t, HIP));
            assert!(right.normalize().dot(left.normalize()) < -1.0 + 1e-6, "{t}");
            assert!((right.length() - 0.13).abs() < 1e-6 && (left.length() - 0.13).abs() < 1e-6);
            // Each thigh is aimed from its placed hip at its knee.
            let thigh = f(t, RKNEE) - f(t, RHIP);
            let aim = seen[RKNEE] - f(t, RHIP);
            assert!(thigh.normalize().dot(aim.normalize()) > 1.0 - 1e-6);
        }
        // The axis is the line between where the motion has the two hips (still along x).
        assert!(
            (f(1, LHIP) - f(1, RHIP))
                .normalize()
                .abs_diff_eq(Vec3::X, 1e-6)
        );
        assert!(f(1, LKNEE).distance(rest[LKNEE]) < 1e-6);
    }

    #[test]
    fn a_knee_bent_backwards_is_turned_to_bend_forwards() {
        use crate::h36m::{LANKLE, LKNEE, RANKLE, RKNEE};
        let sk = Skeleton::h36m();
        // The rest pose (facing +z), its right knee pushed 10 cm back, the left 10 cm forward.
        let mut rest = vec![[0f32; 3]; sk.len()];
        for j in 0..sk.len() {
            let o = Vec3::from_array(sk.joints()[j].offset);
            rest[j] = (sk
                .parent(j)
                .map_or(Vec3::new(0.0, 1.0, 0.0), |p| Vec3::from_array(rest[p]))
                + o)
                .to_array();
        }
        let mut bent = rest.clone();
        bent[RKNEE][2] -= 0.1;
        bent[LKNEE][2] += 0.1;
        let m = Motion::new(Fps::new(24.0).unwrap(), sk, bent.clone()).unwrap();
        let (fixed, turned) = knees_forward(&m).unwrap();
        assert_eq!(turned, 1);
        let f = fixed.frame(0);
        assert!(
            (f[RKNEE][2] - (rest[RKNEE][2] + 0.1)).abs() < 1e-6,
            "{:?}",
            f[RKNEE]
        );
        assert_eq!(f[LKNEE], bent[LKNEE]);
        assert_eq!((f[RANKLE], f[LANKLE]), (bent[RANKLE], bent[LANKLE]));
        // Forward-bent knees are left alone.
        assert_eq!(knees_forward(&fixed).unwrap().1, 0);
    }

    #[test]
    fn a_limb_folded_too_far_is_opened_to_the_limit() {
        use crate::h36m::{LELBOW, LSHOULDER, LWRIST, RANKLE, RHIP, RKNEE};
        let sk = Skeleton::h36m();
        let mut pose = vec![[0f32, 1.0, 0.0]; sk.len()];
        // The right shin folded 175 degrees back along the thigh, the left forearm 120.
        pose[RHIP] = [-0.1, 1.0, 0.0];
        pose[RKNEE] = [-0.1, 0.6, 0.0];
        let back = 175f32.to_radians();
        pose[RANKLE] = [-0.1, 0.6 + 0.4 * back.cos().abs(), 0.4 * back.sin()];
        pose[LSHOULDER] = [0.2, 1.5, 0.0];
        pose[LELBOW] = [0.5, 1.5, 0.0];
        let bend = 120f32.to_radians();
        pose[LWRIST] = [0.5 + 0.25 * bend.cos(), 1.5 + 0.25 * bend.sin(), 0.0];
        let m = Motion::new(Fps::new(24.0).unwrap(), sk, pose.clone()).unwrap();
        let (fixed, opened) = limit_flexion(&m).unwrap();
        assert_eq!(opened, 1);
        let f = fixed.frame(0);
        let v = |j: usize| Vec3::from_array(f[j]);
        let folded = (v(RKNEE) - v(RHIP)).angle_between(v(RANKLE) - v(RKNEE));
        assert!(
            (folded.to_degrees() - MAX_FLEXION_DEG).abs() < 1e-3,
            "{}",
            folded.to_degrees()
        );
        assert!(((v(RANKLE) - v(RKNEE)).length() - 0.4).abs() < 1e-5);
        assert_eq!(
            f[LWRIST], pose[LWRIST],
            "a limb within the limit is left alone"
        );
    }

    #[test]
    fn a_spine_folded_too_far_opens_with_everything_above_it() {
        use crate::h36m::{HEAD, HIP, LWRIST, NECK, RANKLE, SPINE, THORAX};
        let sk = Skeleton::h36m();
        let mut pose = vec![[0f32, 0.0, 0.0]; sk.len()];
        pose[HIP] = [0.0, 1.0, 0.0];
        pose[SPINE] = [0.0, 1.2, 0.0];
        // The upper body folded 150 degrees forward and down at the spine joint.
        let fold = 150f32.to_radians();
        let down = |r: f32| [0.0, 1.2 + r * fold.cos(), r * fold.sin()];
        pose[THORAX] = down(0.2);
        pose[NECK] = down(0.3);
        pose[HEAD] = down(0.4);
        // Limbs sit at the origin (no length), so only the spine's folds count.
        let m = Motion::new(Fps::new(24.0).unwrap(), sk, pose.clone()).unwrap();
        let (fixed, opened) = limit_flexion(&m).unwrap();
        assert_eq!(opened, 1);
        let f = fixed.frame(0);
        let v = |j: usize| Vec3::from_array(f[j]);
        let folded = (v(SPINE) - v(HIP)).angle_between(v(THORAX) - v(SPINE));
        assert!((folded.to_degrees() - MAX_SPINE_FOLD_DEG).abs() < 1e-3);
        // Neck and head came along: the upper body is still one straight line.
        for (a, b, len) in [(SPINE, THORAX, 0.2), (THORAX, NECK, 0.1), (NECK, HEAD, 0.1)] {
            assert!(((v(b) - v(a)).length() - len).abs() < 1e-5);
        }
        assert!((v(HEAD) - v(THORAX)).angle_between(v(THORAX) - v(SPINE)) < 1e-3);
        // The arms hang from the thorax and come along; the legs stay.
        assert_ne!(f[LWRIST], pose[LWRIST]);
        assert_eq!(f[RANKLE], pose[RANKLE]);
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
