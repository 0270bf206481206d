//! A motion as a rig: a joint hierarchy with fixed rest offsets and, per frame, each joint's
//! local rotation and the root's position, the form every rotation-driven format (BVH, glTF)
//! writes.
//!
//! - Rest offsets: each bone's direction is the skeleton's rest offset (for H36M a T-pose,
//!   facing +z) and its length the median of that bone's length over the clip.
//! - Rotations are solved from bone directions. A joint with one child gets the swing that
//!   takes the rest direction to the observed one, in its parent's frame, with no twist about
//!   the bone (positions do not determine it, and twist that builds up shows as candy-wrapper
//!   limbs on a skinned character). Only within 6 degrees of the bone pointing opposite to its
//!   rest direction, where that swing is ill-defined, is the last frame's rotation turned
//!   minimally instead, so rotations stay continuous across frames. A joint with
//!   several children (hip, thorax) gets the rotation that best turns all its children's rest
//!   directions onto the observed ones (Kabsch), so the root carries the pelvis orientation
//!   (from both hips and the spine); each child hangs from a zero-offset helper joint named
//!   `<child>`[`HELPER_SUFFIX`] whose swing places it exactly; readers of choreo's files fold
//!   those helpers away, so positions survive a write-read round trip up to bone-length
//!   changes within the clip (FK-derived motion has none: < 1 mm MPJPE).
//! - End sites continue their bone by 10 cm, except an H36M ankle's, which points forward to
//!   the toes.
//! - [`Helpers::None`] builds the rig without helpers, and [`Helpers::Above`] with helpers
//!   above some children only, for formats whose readers keep only the bones they know by
//!   name (VRM Animation, MikuMikuDance). A child with no helper hangs directly from its
//!   branching parent and sits where the parent's rotation puts it, so the fit weighs those
//!   children a thousand times more than the ones a helper places exactly: a pelvis whose
//!   legs hang from it aims its hip axis at the hips and takes only its roll from the spine.

use glam::{DMat3, DQuat, DVec3};

use super::bvh::HELPER_SUFFIX;
use crate::{Motion, MotionError, h36m};

/// End Site of an H36M ankle (metres, the ankle's rest frame): the toes, 14 cm forward and
/// 6 cm down.
const FOOT_END_SITE: DVec3 = DVec3::new(0.0, -0.06, 0.14);

/// One joint of a rig.
#[derive(Debug, Clone, PartialEq)]
pub struct RigJoint {
    /// The motion joint's name, or `<child>`[`HELPER_SUFFIX`] for a helper.
    pub name: String,
    /// Index of the parent joint in the rig (parents come first).
    pub parent: Option<usize>,
    /// Rest offset (metres) in the parent's frame.
    pub offset: DVec3,
    /// Motion joint at this joint's origin.
    pub source: usize,
    /// Rig children.
    pub children: Vec<usize>,
    /// Rest offset of an End Site (where the bone of a leaf ends).
    pub end_site: Option<DVec3>,
    /// A zero-offset helper between a branching joint and one of its children.
    pub helper: bool,
}

/// Whether the children of a branching joint hang from helper joints (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Helpers {
    /// One zero-offset helper per child: every joint lands exactly where the motion has it.
    PerChild,
    /// No helpers: the joints are the motion's own, one per motion joint, in its order.
    None,
    /// A helper above each of these motion joints (whose parent branches) and no others.
    Above(&'static [usize]),
}

impl Helpers {
    /// Whether motion joint `child`, whose parent branches, hangs from a helper.
    fn above(self, child: usize) -> bool {
        match self {
            Helpers::PerChild => true,
            Helpers::None => false,
            Helpers::Above(children) => children.contains(&child),
        }
    }
}

/// The H36M joints above which a humanoid rig (VRM, MikuMikuDance) has a bone of its own,
/// starting where the H36M parent joint is: the spine (at the hip), the neck and the shoulders
/// (at the thorax). Used as [`Helpers::Above`].
pub const HUMANOID_HELPERS: [usize; 4] =
    [h36m::SPINE, h36m::NECK, h36m::LSHOULDER, h36m::RSHOULDER];

/// How much more a branching joint's fit weighs a child hanging directly from it than one a
/// helper places (see the module docs).
const DIRECT_CHILD_WEIGHT: f64 = 1e3;

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn p(motion: &Motion, t: usize, j: usize) -> DVec3 {
    DVec3::from_array(motion.frame(t)[j].map(f64::from))
}

/// Builds the written hierarchy with median-length rest offsets (and helper joints, if asked).
fn hierarchy(motion: &Motion, helpers: Helpers) -> Vec<RigJoint> {
    let sk = motion.skeleton();
    let children = sk.children();
    let t_count = motion.num_frames();
    let mut out: Vec<RigJoint> = Vec::new();
    // Motion joint -> output index of the real joint.
    let mut real = vec![usize::MAX; sk.len()];
    for j in 0..sk.len() {
        let parent_out = sk.parent(j).map(|p| real[p]);
        let (parent_out, offset) = match sk.parent(j) {
            None => (None, DVec3::ZERO),
            Some(pj) => {
                let len = median(
                    (0..t_count)
                        .map(|t| (p(motion, t, j) - p(motion, t, pj)).length())
                        .collect(),
                );
                let rest = DVec3::from_array(sk.joints()[j].offset.map(f64::from));
                let dir = if rest.length() > 1e-9 {
                    rest.normalize()
                } else {
                    (p(motion, 0, j) - p(motion, 0, pj))
                        .try_normalize()
                        .unwrap_or(DVec3::Y)
                };
                let offset = dir * len;
                if children[pj].len() > 1 && helpers.above(j) {
                    // A zero-offset helper between the branching parent and this child.
                    let h = out.len();
                    out.push(RigJoint {
                        name: format!("{}{HELPER_SUFFIX}", sk.name(j)),
                        parent: parent_out,
                        offset: DVec3::ZERO,
                        source: pj,
                        children: Vec::new(),
                        end_site: None,
                        helper: true,
                    });
                    if let Some(po) = parent_out {
                        out[po].children.push(h);
                    }
                    (Some(h), offset)
                } else {
                    (parent_out, offset)
                }
            }
        };
        real[j] = out.len();
        let end_site = children[j].is_empty().then(|| {
            if sk.is_h36m() && (j == h36m::RANKLE || j == h36m::LANKLE) {
                // A foot: forward (the rest pose faces +z) and down to the sole, so a rig's
                // foot bone points where the toes are instead of continuing the shin.
                FOOT_END_SITE
            } else {
                offset.try_normalize().unwrap_or(DVec3::Y) * 0.1
            }
        });
        out.push(RigJoint {
            name: sk.name(j).to_string(),
            parent: parent_out,
            offset,
            source: j,
            children: Vec::new(),
            end_site,
            helper: false,
        });
        if let Some(po) = parent_out {
            out[po].children.push(real[j]);
        }
    }
    out
}

/// The rotation that best turns each rest direction `rest[i]` onto `now[i]`, each weighing
/// `weight[i]` (Wahba's problem, solved by SVD as in Kabsch's method), or `None` when the
/// directions do not fix a rotation (fewer than two that are not parallel).
fn best_rotation(rest: &[DVec3], now: &[DVec3], weight: &[f64]) -> Option<DQuat> {
    use nalgebra::{Matrix3, Vector3};
    let v = |d: DVec3| Vector3::new(d.x, d.y, d.z);
    let mut b = Matrix3::<f64>::zeros();
    for ((r, n), w) in rest.iter().zip(now).zip(weight) {
        b += *w * v(n.try_normalize()?) * v(r.try_normalize()?).transpose();
    }
    let svd = b.svd(true, true);
    let mut sv: Vec<f64> = svd.singular_values.iter().copied().collect();
    sv.sort_by(|a, b| b.total_cmp(a));
    if sv[1] < 1e-9 {
        return None;
    }
    let (u, v_t) = (svd.u?, svd.v_t?);
    // A reflection is not a rotation: flip the axis of the smallest singular value.
    let d = (u * v_t).determinant().signum();
    let smallest = svd.singular_values.imin();
    let mut sign = Vector3::new(1.0, 1.0, 1.0);
    sign[smallest] = d;
    let r = u * Matrix3::from_diagonal(&sign) * v_t;
    Some(DQuat::from_mat3(&DMat3::from_cols_slice(r.as_slice())).normalize())
}

/// The rotation that turns `rest` onto `target` about their common normal (a swing with no
/// twist about the bone), or `None` near the opposite direction, where that normal, and with
/// it the rotation, is ill-defined.
fn twist_free(rest: DVec3, target: DVec3) -> Option<DQuat> {
    let (a, b) = (rest.try_normalize()?, target.try_normalize()?);
    (a.dot(b) > -0.995).then(|| DQuat::from_rotation_arc(a, b))
}

/// Minimal rotation update: `prev` turned so that `prev * rest` points along `target`.
fn swing_from(prev: DQuat, rest: DVec3, target: DVec3) -> DQuat {
    let (Some(a), Some(b)) = ((prev * rest).try_normalize(), target.try_normalize()) else {
        return prev;
    };
    (DQuat::from_rotation_arc(a, b) * prev).normalize()
}

/// A motion as a rig (see the module docs).
#[derive(Debug, Clone)]
pub struct Posed {
    /// The joints, parents first; the first is the root.
    pub joints: Vec<RigJoint>,
    /// Local rotation of every joint in every frame, frame-major (`frames * joints.len()`).
    pub rotations: Vec<DQuat>,
    /// The root's position in every frame (metres).
    pub root: Vec<DVec3>,
}

impl Posed {
    /// Frames.
    pub fn num_frames(&self) -> usize {
        self.root.len()
    }

    /// The local rotations of frame `t`, one per joint.
    pub fn frame(&self, t: usize) -> &[DQuat] {
        let n = self.joints.len();
        &self.rotations[t * n..(t + 1) * n]
    }
}

/// Solves the rig of `motion` with a helper per child of a branching joint (see the module
/// docs).
pub fn pose(motion: &Motion) -> Result<Posed, MotionError> {
    pose_with(motion, Helpers::PerChild)
}

/// Solves the rig of `motion` (see the module docs).
pub fn pose_with(motion: &Motion, helpers: Helpers) -> Result<Posed, MotionError> {
    let frames = motion.num_frames();
    if frames == 0 {
        return Err(MotionError::Empty);
    }
    let joints = hierarchy(motion, helpers);
    let n = joints.len();
    let mut rotations = Vec::with_capacity(frames * n);
    let mut root = Vec::with_capacity(frames);
    let mut local = vec![DQuat::IDENTITY; n];
    let mut global = vec![DQuat::IDENTITY; n];
    let mut fk = vec![DVec3::ZERO; n];
    for t in 0..frames {
        for (i, j) in joints.iter().enumerate() {
            let parent_rot = j.parent.map_or(DQuat::IDENTITY, |pp| global[pp]);
            fk[i] = match j.parent {
                Some(pp) => fk[pp] + global[pp] * j.offset,
                None => p(motion, t, j.source),
            };
            local[i] = match j.children.as_slice() {
                [] => DQuat::IDENTITY,
                [c] => {
                    let c = &joints[*c];
                    if c.offset.length() < 1e-9 {
                        // A helper child (zero offset) or a coincident joint: nothing to aim.
                        if t == 0 { DQuat::IDENTITY } else { local[i] }
                    } else {
                        // Solved in the parent's frame: the bone's own swing, no twist.
                        let target = parent_rot.inverse() * (p(motion, t, c.source) - fk[i]);
                        let start = if t == 0 { DQuat::IDENTITY } else { local[i] };
                        twist_free(c.offset, target)
                            .unwrap_or_else(|| swing_from(start, c.offset, target))
                    }
                }
                branches => {
                    // Branching joint: children hang from it or from helpers (each with exactly
                    // its one real child). Oriented by all its children at once, so a pelvis
                    // whose two hips point exactly apart still turns with the spine.
                    let mut rest = Vec::with_capacity(branches.len());
                    let mut now = Vec::with_capacity(branches.len());
                    let mut weight = Vec::with_capacity(branches.len());
                    for &h in branches {
                        let (real, w) = if joints[h].helper {
                            (joints[h].children.first().map_or(h, |&c| c), 1.0)
                        } else {
                            (h, DIRECT_CHILD_WEIGHT)
                        };
                        let c = &joints[real];
                        let observed = p(motion, t, c.source) - p(motion, t, j.source);
                        rest.push(c.offset);
                        now.push(parent_rot.inverse() * observed);
                        weight.push(w);
                    }
                    match best_rotation(&rest, &now, &weight) {
                        Some(q) => q,
                        None if t > 0 => local[i],
                        None => DQuat::IDENTITY,
                    }
                }
            };
            global[i] = parent_rot * local[i];
        }
        rotations.extend_from_slice(&local);
        root.push(fk[0]);
    }
    Ok(Posed {
        joints,
        rotations,
        root,
    })
}

/// The rest offset of motion joint `j`'s own rig joint (not a helper above it).
pub(super) fn rest_offset(posed: &Posed, j: usize) -> DVec3 {
    posed
        .joints
        .iter()
        .find(|r| r.source == j && !r.helper)
        .map_or(DVec3::ZERO, |r| r.offset)
}

/// How high an H36M rig's hip stands when its T-pose is on the floor: as high as the legs are
/// long, plus the lowest the ankles get above the floor in the dance (an ankle is a few
/// centimetres above the sole).
pub(super) fn standing_hips_height(motion: &Motion, posed: &Posed) -> f64 {
    let leg = |hip: usize, knee: usize, ankle: usize| {
        rest_offset(posed, knee).length() + rest_offset(posed, ankle).length()
            - rest_offset(posed, hip).y.min(0.0)
    };
    let ankle_floor = (0..motion.num_frames())
        .flat_map(|t| [h36m::RANKLE, h36m::LANKLE].map(|j| f64::from(motion.frame(t)[j][1])))
        .fold(f64::INFINITY, f64::min)
        .max(0.0);
    0.5 * (leg(h36m::RHIP, h36m::RKNEE, h36m::RANKLE) + leg(h36m::LHIP, h36m::LKNEE, h36m::LANKLE))
        + ankle_floor
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn best_rotation_recovers_a_rotation() {
        let r = DQuat::from_rotation_y(0.8) * DQuat::from_rotation_x(0.3);
        let (a, b) = (DVec3::new(0.0, 1.0, 0.0), DVec3::new(1.0, 0.0, 0.2));
        let q = best_rotation(&[a, b], &[r * a, r * b], &[1.0, 1.0]).unwrap();
        assert!(q.dot(r).abs() > 1.0 - 1e-12);
        // Two opposite directions and a third across them (a pelvis: both hips, the spine).
        let (right, left, up) = (DVec3::X, -DVec3::X, DVec3::Y);
        let three = [1.0; 3];
        let q = best_rotation(&[right, left, up], &[r * right, r * left, r * up], &three).unwrap();
        assert!(q.dot(r).abs() > 1.0 - 1e-12);
        assert!(best_rotation(&[a, a], &[a, a], &three).is_none());
        assert!(best_rotation(&[right, left], &[right, left], &three).is_none());
        // A heavy pair decides the axis it spans; the light direction, tilted across that axis,
        // only the roll about it. Weighed the same, the fit would tilt the axis too.
        let tilted = [r * right, r * left, r * (DQuat::from_rotation_z(0.4) * up)];
        let heavy = [DIRECT_CHILD_WEIGHT, DIRECT_CHILD_WEIGHT, 1.0];
        let q = best_rotation(&[right, left, up], &tilted, &heavy).unwrap();
        assert!((q * right).distance(r * right) < 1e-3);
        let q = best_rotation(&[right, left, up], &tilted, &three).unwrap();
        assert!((q * right).distance(r * right) > 0.05);
    }
}
