//! MikuMikuDance motion (`.vmd`) writer: bone keyframes by the standard Japanese bone names of
//! an MMD model, so MikuMikuDance, MikuMikuMoving, Blender's MMD Tools and three.js's MMD
//! loader play the dance on any standard model.
//!
//! - Keys at MMD's 30 frames per second, one per frame for every bone (resampled from the
//!   dance: rotations slerped, the path interpolated linearly), with linear interpolation.
//! - MMD units (12.5 per metre: a 1.6 m dancer is about 20 units tall), MMD's left-handed axes
//!   (z flipped; the dance faces the camera).
//! - A VMD rotation is relative to the model's rest pose, and MMD models rest in an A-pose:
//!   the arms 35 degrees below horizontal (the rest of the body as in choreo's T-pose). The
//!   upper-arm, elbow and wrist keys are rebased to that rest, so the arms point where the
//!   dance has them rather than 35 degrees off.
//! - The legs are keyed by rotation (下半身, 足, ひざ, 足首) and the file switches the leg IK off
//!   at frame 0 (the IK bones would otherwise override the leg rotations).
//! - センター carries the path: the hip's offset from where the rest pose stands it (the hip as
//!   high as the legs are long, plus the lowest the ankles get above the floor).
//!
//! | MMD bone | moves as |
//! |---|---|
//! | センター | the hip's position (no rotation) |
//! | 下半身 | the pelvis (the legs hang from it) |
//! | 上半身 / 上半身2 | the bone from the hip to the spine joint / from the spine to the thorax |
//! | 首 / 頭 | the bone from the thorax to the neck / from the neck to the head top |
//! | 左肩 / 左腕 / 左ひじ / 左手首 | thorax to shoulder / upper arm / forearm / hand |
//! | 左足 / 左ひざ / 左足首 | thigh / shin / foot (the right side likewise) |
//!
//! [`reference_model`] gives the rest skeleton those keys are exact on (choreo's bone lengths,
//! the A-pose above). Another model has its own bone lengths, as for any rotation-based format.

use encoding_rs::SHIFT_JIS;
use glam::{DQuat, DVec3};

use super::rig::{HUMANOID_HELPERS, Helpers, Posed, pose_with, rest_offset, standing_hips_height};
use crate::{Motion, MotionError, h36m};

/// MMD length units per metre.
pub const UNITS_PER_METRE: f64 = 12.5;
/// MMD's key rate.
pub const FPS: f64 = 30.0;
/// How far below horizontal an MMD model's arms rest (degrees).
pub const ARM_REST_DROP_DEGREES: f64 = 35.0;

const MAGIC: &[u8] = b"Vocaloid Motion Data 0002";
/// Bytes of the header, the model name and a bone name.
const MAGIC_BYTES: usize = 30;
const MODEL_NAME_BYTES: usize = 20;
const BONE_NAME_BYTES: usize = 15;
const IK_NAME_BYTES: usize = 20;
/// The IK bones of a standard model, all switched off.
const LEG_IK: [&str; 4] = ["左足ＩＫ", "右足ＩＫ", "左つま先ＩＫ", "右つま先ＩＫ"];

/// What an MMD bone's rotation is made of, from the rig (see [`pose_with`]).
#[derive(Debug, Clone, Copy)]
enum Turn {
    /// No rotation (センター only moves).
    None,
    /// The local rotation of an H36M joint.
    Joint(usize),
    /// The local rotation of an H36M joint's parent followed by the helper's above the joint
    /// (a bone that spans the parent and a humanoid bone of its own).
    Above(usize),
    /// An arm joint's local rotation rebased to the A-pose rest; `true` for the upper arm,
    /// whose parent (the shoulder) keeps the T-pose rest.
    Arm(usize, bool),
}

/// One bone of the reference model.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelBone {
    /// Its standard MMD name.
    pub name: &'static str,
    /// Index of its parent in [`reference_model`]'s list.
    pub parent: Option<usize>,
    /// The H36M joint at its pivot, where the dance puts it.
    pub joint: usize,
    /// Rest position (metres, choreo's axes: y up, the body facing +z).
    pub position: DVec3,
}

/// The keyed bones, parents first: name, parent, the H36M joint at its pivot, its rotation.
const BONES: [(&str, Option<usize>, usize, Turn); 20] = [
    ("センター", None, h36m::HIP, Turn::None),
    ("下半身", Some(0), h36m::HIP, Turn::Joint(h36m::HIP)),
    ("上半身", Some(0), h36m::HIP, Turn::Above(h36m::SPINE)),
    ("上半身2", Some(2), h36m::SPINE, Turn::Joint(h36m::SPINE)),
    ("首", Some(3), h36m::THORAX, Turn::Above(h36m::NECK)),
    ("頭", Some(4), h36m::NECK, Turn::Joint(h36m::NECK)),
    ("左肩", Some(3), h36m::THORAX, Turn::Above(h36m::LSHOULDER)),
    (
        "左腕",
        Some(6),
        h36m::LSHOULDER,
        Turn::Arm(h36m::LSHOULDER, true),
    ),
    (
        "左ひじ",
        Some(7),
        h36m::LELBOW,
        Turn::Arm(h36m::LELBOW, false),
    ),
    (
        "左手首",
        Some(8),
        h36m::LWRIST,
        Turn::Arm(h36m::LWRIST, false),
    ),
    ("右肩", Some(3), h36m::THORAX, Turn::Above(h36m::RSHOULDER)),
    (
        "右腕",
        Some(10),
        h36m::RSHOULDER,
        Turn::Arm(h36m::RSHOULDER, true),
    ),
    (
        "右ひじ",
        Some(11),
        h36m::RELBOW,
        Turn::Arm(h36m::RELBOW, false),
    ),
    (
        "右手首",
        Some(12),
        h36m::RWRIST,
        Turn::Arm(h36m::RWRIST, false),
    ),
    ("左足", Some(1), h36m::LHIP, Turn::Joint(h36m::LHIP)),
    ("左ひざ", Some(14), h36m::LKNEE, Turn::Joint(h36m::LKNEE)),
    ("左足首", Some(15), h36m::LANKLE, Turn::Joint(h36m::LANKLE)),
    ("右足", Some(1), h36m::RHIP, Turn::Joint(h36m::RHIP)),
    ("右ひざ", Some(17), h36m::RKNEE, Turn::Joint(h36m::RKNEE)),
    ("右足首", Some(18), h36m::RANKLE, Turn::Joint(h36m::RANKLE)),
];

/// The rotation that takes a T-pose arm bone of the side whose upper arm rests along
/// `upper_arm` down to the A-pose.
fn arm_drop(upper_arm: DVec3) -> DQuat {
    let axis = upper_arm
        .cross(DVec3::NEG_Y)
        .try_normalize()
        .unwrap_or(DVec3::Z);
    DQuat::from_axis_angle(axis, ARM_REST_DROP_DEGREES.to_radians())
}

/// The arm drop of the side an arm joint is on.
fn drop_for(posed: &Posed, joint: usize) -> DQuat {
    let elbow = match joint {
        h36m::LSHOULDER | h36m::LELBOW | h36m::LWRIST => h36m::LELBOW,
        _ => h36m::RELBOW,
    };
    arm_drop(rest_offset(posed, elbow))
}

fn check(motion: &Motion) -> Result<(), MotionError> {
    if motion.skeleton().is_h36m() {
        Ok(())
    } else {
        Err(MotionError::NotH36m {
            operation: "an MMD motion (its bones are the H36M joints')",
            joints: motion.skeleton().len(),
        })
    }
}

fn model(motion: &Motion, posed: &Posed) -> Vec<ModelBone> {
    let hip = DVec3::new(0.0, standing_hips_height(motion, posed), 0.0);
    // T-pose rest position of every H36M joint.
    let mut t_pose = vec![hip; h36m::NUM_JOINTS];
    for j in 1..h36m::NUM_JOINTS {
        let parent = h36m::PARENTS[j].unwrap_or(h36m::HIP);
        t_pose[j] = t_pose[parent] + rest_offset(posed, j);
    }
    let mut out: Vec<ModelBone> = Vec::with_capacity(BONES.len());
    for (name, parent, pivot, turn) in BONES {
        let position = match (turn, parent) {
            // The forearm and the hand hang from the dropped upper arm.
            (Turn::Arm(j, false), Some(p)) => {
                out[p].position + drop_for(posed, j) * rest_offset(posed, j)
            }
            _ => t_pose[pivot],
        };
        out.push(ModelBone {
            name,
            parent,
            joint: pivot,
            position,
        });
    }
    out
}

/// The rest skeleton the written keys are exact on (see the module docs).
pub fn reference_model(motion: &Motion) -> Result<Vec<ModelBone>, MotionError> {
    check(motion)?;
    let posed = pose_with(motion, Helpers::Above(&HUMANOID_HELPERS))?;
    Ok(model(motion, &posed))
}

/// The rig joint of H36M joint `j` (or of the helper above it).
fn rig_index(posed: &Posed, j: usize, helper: bool) -> usize {
    posed
        .joints
        .iter()
        .position(|r| {
            if helper {
                r.helper && r.children.first().map(|&c| posed.joints[c].source) == Some(j)
            } else {
                !r.helper && r.source == j
            }
        })
        .unwrap_or(0)
}

/// Every bone's rotation in source frame `t` (choreo's axes).
fn rotations(posed: &Posed, t: usize) -> [DQuat; BONES.len()] {
    let local = posed.frame(t);
    let joint = |j: usize| local[rig_index(posed, j, false)];
    BONES.map(|(_, _, _, turn)| match turn {
        Turn::None => DQuat::IDENTITY,
        Turn::Joint(j) => joint(j),
        Turn::Above(j) => {
            let parent = h36m::PARENTS[j].unwrap_or(h36m::HIP);
            joint(parent) * local[rig_index(posed, j, true)]
        }
        Turn::Arm(j, upper) => {
            let c = drop_for(posed, j);
            if upper {
                joint(j) * c.inverse()
            } else {
                c * joint(j) * c.inverse()
            }
        }
    })
}

/// `text` in Shift-JIS, cut to `bytes` (at a character boundary) and padded with zeros;
/// characters Shift-JIS lacks are left out.
fn sjis(text: &str, bytes: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(bytes);
    let mut buf = [0u8; 4];
    for ch in text.chars() {
        let (encoded, _, unmappable) = SHIFT_JIS.encode(ch.encode_utf8(&mut buf));
        if unmappable {
            continue;
        }
        if out.len() + encoded.len() > bytes {
            break;
        }
        out.extend_from_slice(&encoded);
    }
    out.resize(bytes, 0);
    out
}

/// Linear interpolation for x, y, z and rotation: both Bezier control points on the diagonal
/// (20, 20) and (107, 107), in MMD's layout of four rows, each the one before shifted by a byte.
fn linear_interpolation() -> [u8; 64] {
    let mut row = [0u8; 16];
    row[..8].fill(20);
    row[8..].fill(107);
    let mut out = [0u8; 64];
    for r in 0..4 {
        out[r * 16..r * 16 + 16 - r].copy_from_slice(&row[r..]);
    }
    out
}

/// Serialises an H36M motion as a VMD file (see the module docs); `name` is written as the
/// model name (MMD shows it; any model plays the motion).
pub fn to_bytes(motion: &Motion, name: &str) -> Result<Vec<u8>, MotionError> {
    check(motion)?;
    let posed = pose_with(motion, Helpers::Above(&HUMANOID_HELPERS))?;
    let rest_hip = model(motion, &posed)[0].position;
    let frames = posed.num_frames();
    let per_source: Vec<[DQuat; BONES.len()]> = (0..frames).map(|t| rotations(&posed, t)).collect();
    let ratio = motion.fps().get() / FPS;
    let keys = ((frames - 1) as f64 / ratio + 1e-9).floor() as u64 + 1;
    // A slow clip resampled to 30 fps gains frames: bounded like any resampling.
    let keys =
        choreo_limits::at_most("frames at MMD's 30 fps", keys, choreo_limits::MAX_FRAMES)? as usize;
    // At most 2 000 000 x 20 keys: within a u32.
    let count = (keys * BONES.len()) as u32;
    let interpolation = linear_interpolation();
    let names: Vec<Vec<u8>> = BONES
        .iter()
        .map(|(n, ..)| sjis(n, BONE_NAME_BYTES))
        .collect();

    let mut out =
        Vec::with_capacity(MAGIC_BYTES + MODEL_NAME_BYTES + 64 + keys * BONES.len() * 111);
    let mut magic = MAGIC.to_vec();
    magic.resize(MAGIC_BYTES, 0);
    out.extend_from_slice(&magic);
    out.extend_from_slice(&sjis(name, MODEL_NAME_BYTES));
    out.extend_from_slice(&count.to_le_bytes());
    let mut prev = [DQuat::IDENTITY; BONES.len()];
    for k in 0..keys {
        let s = k as f64 * ratio;
        let i0 = (s.floor() as usize).min(frames - 1);
        let i1 = (i0 + 1).min(frames - 1);
        let a = s - i0 as f64;
        let root = posed.root[i0].lerp(posed.root[i1], a) - rest_hip;
        for (b, name) in names.iter().enumerate() {
            let mut q = per_source[i0][b].slerp(per_source[i1][b], a).normalize();
            // Keep each bone's keys on one hemisphere, so no reader turns the long way round.
            if q.dot(prev[b]) < 0.0 {
                q = -q;
            }
            prev[b] = q;
            let position = if b == 0 {
                root * UNITS_PER_METRE
            } else {
                DVec3::ZERO
            };
            out.extend_from_slice(name);
            out.extend_from_slice(&(k as u32).to_le_bytes());
            // MMD's axes are left-handed: z flips, and with it a rotation's x and y.
            for v in [position.x, position.y, -position.z] {
                out.extend_from_slice(&(v as f32).to_le_bytes());
            }
            for v in [-q.x, -q.y, q.z, q.w] {
                out.extend_from_slice(&(v as f32).to_le_bytes());
            }
            out.extend_from_slice(&interpolation);
        }
    }
    // No morph, camera, light or self-shadow keys.
    for _ in 0..4 {
        out.extend_from_slice(&0u32.to_le_bytes());
    }
    // One visibility-and-IK key at frame 0: the model shown, every leg IK off.
    out.extend_from_slice(&1u32.to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    out.push(1);
    out.extend_from_slice(&(LEG_IK.len() as u32).to_le_bytes());
    for ik in LEG_IK {
        out.extend_from_slice(&sjis(ik, IK_NAME_BYTES));
        out.push(0);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_fit_their_fields_in_shift_jis() {
        for (name, ..) in BONES {
            let (encoded, _, unmappable) = SHIFT_JIS.encode(name);
            assert!(!unmappable && encoded.len() <= BONE_NAME_BYTES, "{name}");
        }
        // Cut at a character boundary, never in the middle of a two-byte character.
        let cut = sjis("ダンスダンスダンスダンスダンス", MODEL_NAME_BYTES);
        assert_eq!(cut.len(), MODEL_NAME_BYTES);
        assert_eq!(
            SHIFT_JIS.decode(&cut).0.trim_end_matches('\0'),
            "ダンスダンスダンスダ"
        );
        assert_eq!(&sjis("a😀b", 4)[..], b"ab\0\0");
    }

    #[test]
    fn interpolation_rows_shift_by_a_byte() {
        let ip = linear_interpolation();
        assert_eq!(&ip[..4], &[20; 4]);
        assert_eq!(&ip[12..16], &[107; 4]);
        assert_eq!(ip[16], 20);
        assert_eq!(&ip[16 + 14..32], &[107, 0]);
    }

    #[test]
    fn a_skeleton_other_than_h36m_is_refused() {
        let joints = vec![
            crate::Joint {
                name: "root".into(),
                parent: None,
                offset: [0.0, 0.0, 0.0],
            },
            crate::Joint {
                name: "tip".into(),
                parent: Some(0),
                offset: [0.0, 1.0, 0.0],
            },
        ];
        let sk = crate::Skeleton::new(joints).unwrap();
        let m = Motion::new(
            crate::Fps::new(24.0).unwrap(),
            sk,
            vec![[0.0; 3], [0.0, 1.0, 0.0]],
        )
        .unwrap();
        let err = to_bytes(&m, "x").unwrap_err();
        assert!(
            matches!(err, MotionError::NotH36m { joints: 2, .. }),
            "{err}"
        );
        assert!(super::super::vrma::to_bytes(&m, "x").is_err());
    }

    #[test]
    fn the_arm_drop_turns_a_t_pose_arm_down_and_keeps_its_side() {
        for side in [1.0, -1.0] {
            let arm = DVec3::new(side * 0.3, 0.0, 0.0);
            let dropped = arm_drop(arm) * arm;
            assert!(dropped.y < 0.0 && dropped.x * side > 0.0);
            let angle = (-dropped.y / dropped.length()).asin().to_degrees();
            assert!((angle - ARM_REST_DROP_DEGREES).abs() < 1e-9);
        }
    }
}
