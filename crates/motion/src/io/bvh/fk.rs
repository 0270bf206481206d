//! Forward kinematics of a parsed BVH: global joint positions from channel values, the file's
//! unit, and conversion to a [`Motion`] in metres.

use glam::{DQuat, DVec3};

use super::{Bvh, BvhJoint, Channel, HELPER_SUFFIX};
use crate::{Fps, Joint, Motion, MotionError, Skeleton};

/// Local rotation of a joint from its channel values (degrees), composed in listed order.
pub(crate) fn local_transform(joint: &BvhJoint, values: &[f64]) -> (DQuat, DVec3) {
    let mut q = DQuat::IDENTITY;
    let mut t = DVec3::from_array(joint.offset);
    for (c, &v) in joint.channels.iter().zip(values) {
        match c {
            Channel::Xposition => t.x += v,
            Channel::Yposition => t.y += v,
            Channel::Zposition => t.z += v,
            Channel::Xrotation => q *= DQuat::from_rotation_x(v.to_radians()),
            Channel::Yrotation => q *= DQuat::from_rotation_y(v.to_radians()),
            Channel::Zrotation => q *= DQuat::from_rotation_z(v.to_radians()),
        }
    }
    (q, t)
}

impl Bvh {
    pub fn num_channels(&self) -> usize {
        self.joints.iter().map(|j| j.channels.len()).sum()
    }

    pub fn num_frames(&self) -> usize {
        self.values.len() / self.num_channels().max(1)
    }

    /// Global joint positions (file units) of every joint for one frame of channel values.
    pub fn forward_kinematics(&self, frame: &[f64], out: &mut Vec<DVec3>) {
        out.clear();
        let mut rot: Vec<DQuat> = Vec::with_capacity(self.joints.len());
        let mut k = 0;
        for j in &self.joints {
            let n = j.channels.len();
            let (q, t) = local_transform(j, frame.get(k..k + n).unwrap_or(&[]));
            k += n;
            let (gq, gp) = match j.parent {
                Some(p) => (rot[p] * q, out[p] + rot[p] * t),
                None => (q, t),
            };
            rot.push(gq);
            out.push(gp);
        }
    }

    /// Rest-pose positions (file units) of joints and end sites.
    fn rest_points(&self) -> Vec<DVec3> {
        let mut pos: Vec<DVec3> = Vec::with_capacity(self.joints.len());
        let mut points = Vec::new();
        for j in &self.joints {
            let base = j.parent.map_or(DVec3::ZERO, |p| pos[p]);
            let p = base + DVec3::from_array(j.offset);
            points.extend(j.end_sites.iter().map(|e| p + DVec3::from_array(*e)));
            pos.push(p);
        }
        points.extend(pos);
        points
    }

    /// Factor from file units to metres (see the module docs): the candidate unit that makes
    /// the rest skeleton's largest extent closest to 1.7 m.
    pub fn detect_unit_scale(&self) -> f64 {
        let pts = self.rest_points();
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for p in &pts {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        let extent = (hi - lo).max_element();
        if !(extent.is_finite() && extent > 0.0) {
            return 1.0;
        }
        const UNITS: [f64; 5] = [1.0, 0.01, 0.001, 0.0254, 0.0254 / 0.45];
        UNITS
            .into_iter()
            .min_by(|a, b| {
                let da = (extent * a / 1.7).ln().abs();
                let db = (extent * b / 1.7).ln().abs();
                da.total_cmp(&db)
            })
            .unwrap_or(1.0)
    }

    /// Joint positions in metres (scale from [`Self::detect_unit_scale`]) as a [`Motion`],
    /// with choreo's alignment helper joints folded away.
    pub fn to_motion(&self) -> Result<Motion, MotionError> {
        self.to_motion_scaled(self.detect_unit_scale())
    }

    /// As [`Self::to_motion`] with an explicit factor from file units to metres.
    pub fn to_motion_scaled(&self, scale: f64) -> Result<Motion, MotionError> {
        // Map BVH joints to kept joints; helpers pass their parent on to their children.
        let mut kept_index: Vec<Option<usize>> = Vec::with_capacity(self.joints.len());
        let mut effective_parent: Vec<Option<usize>> = Vec::with_capacity(self.joints.len());
        let mut carried_offset: Vec<DVec3> = Vec::with_capacity(self.joints.len());
        let mut joints = Vec::new();
        for (i, j) in self.joints.iter().enumerate() {
            let own = DVec3::from_array(j.offset);
            let (parent, offset) = match j.parent {
                Some(p) => match kept_index[p] {
                    Some(k) => (Some(k), own),
                    None => (effective_parent[p], carried_offset[p] + own),
                },
                None => (None, own),
            };
            let is_helper = j.parent.is_some() && j.name.ends_with(HELPER_SUFFIX);
            if is_helper {
                kept_index.push(None);
            } else {
                kept_index.push(Some(joints.len()));
                joints.push(Joint {
                    name: j.name.clone(),
                    parent,
                    offset: (offset * scale).as_vec3().to_array(),
                });
            }
            effective_parent.push(parent);
            carried_offset.push(if is_helper { offset } else { DVec3::ZERO });
            debug_assert_eq!(kept_index.len(), i + 1);
        }
        let skeleton = Skeleton::new(joints)?;
        let nc = self.num_channels();
        let mut positions = Vec::with_capacity(self.num_frames() * skeleton.len());
        let mut buf = Vec::new();
        for frame in self.values.chunks_exact(nc) {
            self.forward_kinematics(frame, &mut buf);
            for (p, k) in buf.iter().zip(&kept_index) {
                if k.is_some() {
                    positions.push((*p * scale).as_vec3().to_array());
                }
            }
        }
        Motion::new(Fps::new(1.0 / self.frame_time)?, skeleton, positions)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::bvh::parse;

    #[test]
    fn channel_order_is_respected() {
        // Rz(90)·Rx(90) applied to (0,-1,0): Rx takes it to (0,0,-1), Rz keeps it there.
        // Rx(90)·Rz(90): Rz takes it to (1,0,0), Rx keeps it.
        for (order, want) in [
            ("Zrotation Xrotation", DVec3::new(0.0, 0.0, -1.0)),
            ("Xrotation Zrotation", DVec3::new(1.0, 0.0, 0.0)),
        ] {
            let text = format!(
                "HIERARCHY\nROOT a\n{{\nOFFSET 0 0 0\nCHANNELS 2 {order}\nJOINT b\n{{\nOFFSET 0 -1 0\nCHANNELS 0\n}}\n}}\nMOTION\nFrames: 1\nFrame Time: 1\n90 90\n"
            );
            let b = parse(&text).unwrap();
            let mut out = Vec::new();
            b.forward_kinematics(&b.values, &mut out);
            assert!((out[1] - want).length() < 1e-9, "{order}: {:?}", out[1]);
        }
    }

    #[test]
    fn helpers_fold_into_their_parent() {
        let text = "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\nJOINT c__link\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Yrotation Xrotation\nJOINT c\n{\nOFFSET 0 1 0\nCHANNELS 0\n}\n}\n}\nMOTION\nFrames: 1\nFrame Time: 0.04\n0 0 0 90 0 0\n";
        let m = parse(text).unwrap().to_motion_scaled(1.0).unwrap();
        assert_eq!(m.num_joints(), 2);
        assert_eq!(m.skeleton().parent(1), Some(0));
        assert_eq!(m.skeleton().joints()[1].offset, [0.0, 1.0, 0.0]);
        let p = m.frame(0)[1];
        assert!((p[0] + 1.0).abs() < 1e-6 && p[1].abs() < 1e-6, "{p:?}");
        assert!((m.fps().get() - 25.0).abs() < 1e-9);
    }

    #[test]
    fn six_channel_child_joint_translates_from_its_offset() {
        // A non-root joint with position channels: translation = OFFSET + channels, in the
        // parent's rotated frame (root turned 90° about z maps +x to +y).
        let text = "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 1 Zrotation\nJOINT c\n{\nOFFSET 1 0 0\nCHANNELS 6 Zrotation Xposition Yposition Zposition Xrotation Yrotation\nEnd Site\n{\nOFFSET 0 0 1\n}\n}\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n90 0 2 0 0 0 0\n";
        let b = parse(text).unwrap();
        assert_eq!(b.num_channels(), 7);
        let mut out = Vec::new();
        b.forward_kinematics(&b.values, &mut out);
        assert!(
            (out[1] - DVec3::new(0.0, 3.0, 0.0)).length() < 1e-9,
            "{out:?}"
        );
        let m = b.to_motion_scaled(1.0).unwrap();
        assert_eq!(m.num_joints(), 2);
        assert!((m.fps().get() - 10.0).abs() < 1e-9);
    }
}
