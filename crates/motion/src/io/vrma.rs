//! VRM Animation (`.vrma`) writer: a glTF 2.0 binary with the `VRMC_vrm_animation` extension,
//! which maps the VRM humanoid bones onto the file's nodes, so any VRM avatar plays the dance
//! (three-vrm, UniVRM, VSeeFace-style tools).
//!
//! The nodes are the H36M joints plus one zero-length node above the spine, the neck and each
//! shoulder ([`Helpers::Above`]), which carry the VRM bones between: a VRM reader keeps the
//! rotations of humanoid bones only, each relative to its humanoid parent, so every node whose
//! rotation matters is a humanoid bone. The legs hang from the hips directly (VRM has no bone
//! between), so the hips aim their axis at both hip joints and take only their roll from the
//! spine. The rest pose is the T-pose facing +z with every rotation the identity, as the
//! extension asks, so each key is also the bone's rotation relative to the T-pose, and the
//! hips' rest position stands the T-pose on the floor (readers scale the hips' path by its
//! height).
//!
//! | H36M joint (or the node above it) | VRM bone |
//! |---|---|
//! | hip | hips |
//! | rhip, rknee, rankle (and the left ones) | rightUpperLeg, rightLowerLeg, rightFoot |
//! | above spine (at the hip) / spine | spine / chest |
//! | thorax (where arms and neck branch) | upperChest |
//! | above neck (at the thorax) / neck (the skull's base) | neck / head |
//! | above lshoulder (at the thorax) | leftShoulder |
//! | lshoulder, lelbow, lwrist (and the right ones) | leftUpperArm, leftLowerArm, leftHand |
//!
//! The H36M head top is a plain node at the end of the head bone.

use glam::DVec3;
use serde_json::{Map, Value, json};

use super::glb::{Builder, animation, container};
use super::rig::{HUMANOID_HELPERS, Helpers, RigJoint, pose_with, standing_hips_height};
use crate::{Motion, MotionError, h36m};

/// The VRM humanoid bone of each H36M joint, `None` for the head top.
pub const VRM_BONES: [Option<&str>; h36m::NUM_JOINTS] = [
    Some("hips"),
    Some("rightUpperLeg"),
    Some("rightLowerLeg"),
    Some("rightFoot"),
    Some("leftUpperLeg"),
    Some("leftLowerLeg"),
    Some("leftFoot"),
    Some("chest"),
    Some("upperChest"),
    Some("head"),
    None,
    Some("leftUpperArm"),
    Some("leftLowerArm"),
    Some("leftHand"),
    Some("rightUpperArm"),
    Some("rightLowerArm"),
    Some("rightHand"),
];

/// The H36M joints with a zero-length node above them, and the VRM bone each such node is; it
/// sits at the joint's parent (the hip for the spine, the thorax for the others).
pub const BONES_ABOVE: [(usize, &str); 4] = [
    (h36m::SPINE, "spine"),
    (h36m::NECK, "neck"),
    (h36m::LSHOULDER, "leftShoulder"),
    (h36m::RSHOULDER, "rightShoulder"),
];

/// The VRM bone of rig joint `i`, if it is one.
fn vrm_bone(joints: &[RigJoint], i: usize) -> Option<&'static str> {
    let joint = &joints[i];
    if joint.helper {
        let child = joints[*joint.children.first()?].source;
        BONES_ABOVE
            .iter()
            .find(|(j, _)| *j == child)
            .map(|(_, b)| *b)
    } else {
        VRM_BONES[joint.source]
    }
}

/// Serialises an H36M motion as a VRM Animation file (see the module docs); `name` names the
/// scene and the animation.
pub fn to_bytes(motion: &Motion, name: &str) -> Result<Vec<u8>, MotionError> {
    if !motion.skeleton().is_h36m() {
        return Err(MotionError::NotH36m {
            operation: "a VRM Animation (its bones are the H36M joints')",
            joints: motion.skeleton().len(),
        });
    }
    let posed = pose_with(motion, Helpers::Above(&HUMANOID_HELPERS))?;
    let n = posed.joints.len();
    let mut b = Builder::default();

    let (samplers, channels) = animation(&mut b, &posed, motion.fps().get(), |i| {
        vrm_bone(&posed.joints, i).is_some()
    });

    let hips_height = standing_hips_height(motion, &posed);
    let nodes: Vec<Value> = posed
        .joints
        .iter()
        .enumerate()
        .map(|(i, j)| {
            let t = if i == 0 {
                DVec3::new(0.0, hips_height, 0.0)
            } else {
                j.offset
            };
            let name = vrm_bone(&posed.joints, i).unwrap_or(&j.name);
            let mut node = json!({ "name": name, "translation": t.as_vec3().to_array() });
            if !j.children.is_empty() {
                node["children"] = json!(j.children);
            }
            node
        })
        .collect();
    let mut bones = Map::new();
    for i in 0..n {
        if let Some(bone) = vrm_bone(&posed.joints, i) {
            bones.insert(bone.to_string(), json!({ "node": i }));
        }
    }
    let gltf = json!({
        "asset": { "version": "2.0", "generator": concat!("choreo ", env!("CARGO_PKG_VERSION")) },
        "extensionsUsed": ["VRMC_vrm_animation"],
        "extensions": {
            "VRMC_vrm_animation": { "specVersion": "1.0", "humanoid": { "humanBones": bones } },
        },
        "scene": 0,
        "scenes": [{ "name": name, "nodes": [0] }],
        "nodes": nodes,
        "animations": [{ "name": name, "samplers": samplers, "channels": channels }],
        "buffers": [{ "byteLength": b.bin.len() }],
        "bufferViews": b.views,
        "accessors": b.accessors,
    });
    debug_assert_eq!(n, h36m::NUM_JOINTS + BONES_ABOVE.len());
    container(&gltf.to_string(), b.bin)
}
