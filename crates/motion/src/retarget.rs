//! Retargeting to the canonical 17-joint H36M layout (docs/ARCHITECTURE.md §3).
//!
//! One table per source skeleton, all in [`TABLES`]: each H36M joint is a source joint or a
//! point between two source joints. Source joints were chosen so that every H36M bone joins
//! two points fixed in one source segment, i.e. bone lengths stay constant over a clip:
//!
//! | H36M | CMU 31-joint BVH | DeepMimic humanoid | Boxing_Toes BVH (21 joints) | Mixamo (`mixamorig:`) |
//! |---|---|---|---|---|
//! | hip | Hips | root | Hips | Hips |
//! | r/l hip, knee, ankle | Right/LeftUpLeg, Leg, Foot | right/left_hip, knee, ankle | Right/LeftHip, Knee, Ankle | Right/LeftUpLeg, Leg, Foot |
//! | spine | Spine | chest | Chest | Spine1 |
//! | thorax | Spine1 (where neck and clavicles start) | neck | Neck | Spine2 |
//! | neck/nose | Neck1 | halfway neck to head centre | halfway Neck to Head | Head |
//! | head | Head | head (sphere centre) | Head | HeadTop_End |
//! | l/r shoulder, elbow, wrist | Left/RightArm, ForeArm, Hand | left/right_shoulder, elbow, wrist | Left/RightShoulder, Elbow, Wrist | Left/RightArm, ForeArm, Hand |
//!
//! Adding a skeleton (BlazePose, COCO, SMPL) means adding one [`Table`] here.

use crate::{Motion, MotionError, Skeleton, h36m};

/// Where an H36M joint comes from in a source skeleton.
#[derive(Debug, Clone, Copy)]
pub enum Source {
    Joint(&'static str),
    /// `a + t * (b - a)`.
    Between(&'static str, &'static str, f32),
}

/// A mapping from one source skeleton to H36M, in H36M joint order.
#[derive(Debug)]
pub struct Table {
    pub skeleton: &'static str,
    pub joints: [Source; h36m::NUM_JOINTS],
}

use Source::{Between, Joint as J};

/// Every known source skeleton; the first whose joint names are all present is used.
pub const TABLES: &[Table] = &[
    Table {
        skeleton: "CMU 31-joint BVH",
        joints: [
            J("Hips"),
            J("RightUpLeg"),
            J("RightLeg"),
            J("RightFoot"),
            J("LeftUpLeg"),
            J("LeftLeg"),
            J("LeftFoot"),
            J("Spine"),
            J("Spine1"),
            J("Neck1"),
            J("Head"),
            J("LeftArm"),
            J("LeftForeArm"),
            J("LeftHand"),
            J("RightArm"),
            J("RightForeArm"),
            J("RightHand"),
        ],
    },
    Table {
        skeleton: "DeepMimic humanoid",
        joints: [
            J("root"),
            J("right_hip"),
            J("right_knee"),
            J("right_ankle"),
            J("left_hip"),
            J("left_knee"),
            J("left_ankle"),
            J("chest"),
            J("neck"),
            Between("neck", "head", 0.5),
            J("head"),
            J("left_shoulder"),
            J("left_elbow"),
            J("left_wrist"),
            J("right_shoulder"),
            J("right_elbow"),
            J("right_wrist"),
        ],
    },
    Table {
        skeleton: "Boxing_Toes BVH (21 joints)",
        joints: [
            J("Hips"),
            J("RightHip"),
            J("RightKnee"),
            J("RightAnkle"),
            J("LeftHip"),
            J("LeftKnee"),
            J("LeftAnkle"),
            J("Chest"),
            J("Neck"),
            Between("Neck", "Head", 0.5),
            J("Head"),
            J("LeftShoulder"),
            J("LeftElbow"),
            J("LeftWrist"),
            J("RightShoulder"),
            J("RightElbow"),
            J("RightWrist"),
        ],
    },
    Table {
        skeleton: "Mixamo (choreo's BVH with Mixamo names)",
        joints: [
            J("mixamorig:Hips"),
            J("mixamorig:RightUpLeg"),
            J("mixamorig:RightLeg"),
            J("mixamorig:RightFoot"),
            J("mixamorig:LeftUpLeg"),
            J("mixamorig:LeftLeg"),
            J("mixamorig:LeftFoot"),
            J("mixamorig:Spine1"),
            J("mixamorig:Spine2"),
            J("mixamorig:Head"),
            J("mixamorig:HeadTop_End"),
            J("mixamorig:LeftArm"),
            J("mixamorig:LeftForeArm"),
            J("mixamorig:LeftHand"),
            J("mixamorig:RightArm"),
            J("mixamorig:RightForeArm"),
            J("mixamorig:RightHand"),
        ],
    },
];

/// Resolved source indices of a table for a skeleton, or `None` if a joint is missing.
fn resolve(table: &Table, sk: &Skeleton) -> Option<Vec<(usize, usize, f32)>> {
    table
        .joints
        .iter()
        .map(|s| match *s {
            Source::Joint(a) => sk.index_of(a).map(|i| (i, i, 0.0)),
            Source::Between(a, b, t) => Some((sk.index_of(a)?, sk.index_of(b)?, t)),
        })
        .collect()
}

/// The table that applies to a skeleton, if any.
pub fn table_for(sk: &Skeleton) -> Option<&'static Table> {
    TABLES.iter().find(|t| resolve(t, sk).is_some())
}

/// Maps a motion to the 17-joint H36M skeleton (identity for H36M input). The result's rest
/// offsets are the H36M T-pose directions scaled to this subject's median bone lengths.
pub fn to_h36m(motion: &Motion) -> Result<Motion, MotionError> {
    if motion.skeleton().is_h36m() {
        return Ok(motion.clone());
    }
    let sk = motion.skeleton();
    let map =
        TABLES
            .iter()
            .find_map(|t| resolve(t, sk))
            .ok_or_else(|| MotionError::UnknownSkeleton {
                joints: sk.len(),
                root: sk.name(0).to_string(),
                reason: format!(
                    "known skeletons: {}",
                    TABLES
                        .iter()
                        .map(|t| t.skeleton)
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            })?;
    let mut positions = Vec::with_capacity(motion.num_frames() * h36m::NUM_JOINTS);
    for frame in motion.frames() {
        for &(a, b, t) in &map {
            let (pa, pb) = (frame[a], frame[b]);
            positions.push([
                pa[0] + t * (pb[0] - pa[0]),
                pa[1] + t * (pb[1] - pa[1]),
                pa[2] + t * (pb[2] - pa[2]),
            ]);
        }
    }
    let fps = motion.fps();
    let plain = Motion::new(fps, Skeleton::h36m(), positions)?;
    let lengths = median_bone_lengths(&plain);
    let joints = Skeleton::h36m()
        .joints()
        .iter()
        .zip(&lengths)
        .enumerate()
        .map(|(j, (joint, &len))| {
            let mut joint = joint.clone();
            if j != h36m::HIP {
                let o = glam::Vec3::from_array(joint.offset).normalize_or_zero() * len;
                joint.offset = o.to_array();
            }
            joint
        })
        .collect();
    let (fps, _, positions) = plain.into_parts();
    Motion::new(fps, Skeleton::new(joints)?, positions)
}

/// Median over frames of each joint's distance to its parent (metres; 0 for the root).
pub fn median_bone_lengths(motion: &Motion) -> Vec<f32> {
    let sk = motion.skeleton();
    (0..sk.len())
        .map(|j| match sk.parent(j) {
            None => 0.0,
            Some(p) => {
                let mut d: Vec<f32> = motion
                    .frames()
                    .map(|f| {
                        let (a, b) = (glam::Vec3::from_array(f[j]), glam::Vec3::from_array(f[p]));
                        a.distance(b)
                    })
                    .collect();
                d.sort_by(f32::total_cmp);
                d.get(d.len() / 2).copied().unwrap_or(0.0)
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Fps, Joint};

    #[test]
    fn every_table_names_distinct_joints_and_matches_only_its_skeleton() {
        for t in TABLES {
            let names: Vec<&str> = t
                .joints
                .iter()
                .flat_map(|s| match *s {
                    Source::Joint(a) => vec![a],
                    Source::Between(a, b, _) => vec![a, b],
                })
                .collect();
            // A fake skeleton holding exactly this table's names resolves to this table.
            let mut uniq: Vec<&str> = Vec::new();
            for n in names {
                if !uniq.contains(&n) {
                    uniq.push(n);
                }
            }
            let joints = uniq
                .iter()
                .enumerate()
                .map(|(i, n)| Joint {
                    name: (*n).to_string(),
                    parent: (i > 0).then_some(0),
                    offset: [0.0; 3],
                })
                .collect();
            let sk = Skeleton::new(joints).unwrap();
            assert_eq!(table_for(&sk).unwrap().skeleton, t.skeleton);
        }
    }

    #[test]
    fn unknown_skeleton_is_an_error_and_h36m_is_identity() {
        let sk = Skeleton::new(vec![Joint {
            name: "pelvis".into(),
            parent: None,
            offset: [0.0; 3],
        }])
        .unwrap();
        let m = Motion::new(Fps::new(30.0).unwrap(), sk, vec![[0.0; 3]]).unwrap();
        let e = to_h36m(&m).unwrap_err().to_string();
        assert!(e.contains("CMU") && e.contains("pelvis"), "{e}");
        let h = Motion::new(
            Fps::new(24.0).unwrap(),
            Skeleton::h36m(),
            h36m::REST_OFFSETS.to_vec(),
        )
        .unwrap();
        assert_eq!(to_h36m(&h).unwrap(), h);
    }
}
