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
}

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

/// Builds the written hierarchy with helper joints and median-length rest offsets.
fn hierarchy(motion: &Motion) -> Vec<RigJoint> {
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
                if children[pj].len() > 1 {
                    // A zero-offset helper between the branching parent and this child.
                    let h = out.len();
                    out.push(RigJoint {
                        name: format!("{}{HELPER_SUFFIX}", sk.name(j)),
                        parent: parent_out,
                        offset: DVec3::ZERO,
                        source: pj,
                        children: Vec::new(),
                        end_site: None,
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
        });
        if let Some(po) = parent_out {
            out[po].children.push(real[j]);
        }
    }
    out
}

/// The rotation that best turns each rest direction `rest[i]` onto `now[i]` (Wahba's problem,
/// solved by SVD as in Kabsch's method; every direction weighs the same), or `None` when the
/// directions do not fix a rotation (fewer than two that are not parallel).
fn best_rotation(rest: &[DVec3], now: &[DVec3]) -> Option<DQuat> {
    use nalgebra::{Matrix3, Vector3};
    let v = |d: DVec3| Vector3::new(d.x, d.y, d.z);
    let mut b = Matrix3::<f64>::zeros();
    for (r, n) in rest.iter().zip(now) {
        b += v(n.try_normalize()?) * v(r.try_normalize()?).transpose();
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

/// Solves the rig of `motion` (see the module docs).
pub fn pose(motion: &Motion) -> Result<Posed, MotionError> {
    let frames = motion.num_frames();
    if frames == 0 {
        return Err(MotionError::Empty);
    }
    let joints = hierarchy(motion);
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
                helpers => {
                    // Branching joint: children hang from helpers (each has exactly its one
                    // real child). Oriented by all its children at once, so a pelvis whose
                    // two hips point exactly apart still turns with the spine.
                    let (rest, now): (Vec<DVec3>, Vec<DVec3>) = helpers
                        .iter()
                        .map(|&h| {
                            let c = &joints[joints[h].children.first().map_or(h, |&c| c)];
                            let now = p(motion, t, c.source) - p(motion, t, j.source);
                            (c.offset, parent_rot.inverse() * now)
                        })
                        .unzip();
                    match best_rotation(&rest, &now) {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn best_rotation_recovers_a_rotation() {
        let r = DQuat::from_rotation_y(0.8) * DQuat::from_rotation_x(0.3);
        let (a, b) = (DVec3::new(0.0, 1.0, 0.0), DVec3::new(1.0, 0.0, 0.2));
        let q = best_rotation(&[a, b], &[r * a, r * b]).unwrap();
        assert!(q.dot(r).abs() > 1.0 - 1e-12);
        // Two opposite directions and a third across them (a pelvis: both hips, the spine).
        let (right, left, up) = (DVec3::X, -DVec3::X, DVec3::Y);
        let q = best_rotation(&[right, left, up], &[r * right, r * left, r * up]).unwrap();
        assert!(q.dot(r).abs() > 1.0 - 1e-12);
        assert!(best_rotation(&[a, a], &[a, a]).is_none());
        assert!(best_rotation(&[right, left], &[right, left]).is_none());
    }
}
