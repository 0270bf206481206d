//! glTF 2.0 binary (`.glb`) writer: the motion's rig ([`super::rig`]) as a node hierarchy with a
//! skin, a simple skinned body (an eight-sided prism along every bone, each bound to the joint
//! that moves it) so it is visible in any viewer, and one animation: every joint's rotation and
//! the root's translation, one key per frame, linear.
//!
//! glTF's axes are choreo's (y up, metres, the rest pose facing +z). Rest rotations are the
//! identity, so each node's rest translation is its rig offset and each inverse bind matrix
//! a translation. Quaternions are kept on one hemisphere from key to key, so no viewer's
//! interpolation takes the long way round.

use std::collections::BTreeMap;

use glam::{DQuat, DVec3, Vec3};
use serde_json::{Value, json};

use super::rig::{Posed, pose};
use crate::{Motion, MotionError};

/// Radius of the body's prisms (metres), and of the head's.
const LIMB_RADIUS: f32 = 0.045;
const HEAD_RADIUS: f32 = 0.09;
/// Sides of each prism.
const SIDES: usize = 8;

/// glTF constants.
const FLOAT: u32 = 5126;
const UNSIGNED_SHORT: u32 = 5123;
const UNSIGNED_INT: u32 = 5125;
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;

/// The binary buffer and the JSON that describes its pieces.
#[derive(Default)]
pub(super) struct Builder {
    pub(super) bin: Vec<u8>,
    pub(super) views: Vec<Value>,
    pub(super) accessors: Vec<Value>,
}

impl Builder {
    /// Appends `bytes` as a buffer view (4-byte aligned) and an accessor over it; returns the
    /// accessor's index.
    pub(super) fn add(&mut self, bytes: &[u8], target: Option<u32>, mut accessor: Value) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let mut view =
            json!({ "buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len() });
        if let Some(t) = target {
            view["target"] = json!(t);
        }
        self.bin.extend_from_slice(bytes);
        accessor["bufferView"] = json!(self.views.len());
        self.views.push(view);
        self.accessors.push(accessor);
        self.accessors.len() - 1
    }

    pub(super) fn floats(
        &mut self,
        values: &[f32],
        kind: &str,
        target: Option<u32>,
        bounds: bool,
    ) -> usize {
        let width = match kind {
            "SCALAR" => 1,
            "VEC3" => 3,
            "VEC4" => 4,
            _ => 16,
        };
        let mut accessor = json!({
            "componentType": FLOAT,
            "count": values.len() / width,
            "type": kind,
        });
        if bounds {
            let (mut lo, mut hi) = (vec![f32::INFINITY; width], vec![f32::NEG_INFINITY; width]);
            for c in values.chunks_exact(width) {
                for k in 0..width {
                    lo[k] = lo[k].min(c[k]);
                    hi[k] = hi[k].max(c[k]);
                }
            }
            accessor["min"] = json!(lo);
            accessor["max"] = json!(hi);
        }
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.add(&bytes, target, accessor)
    }
}

/// Rest position of every rig joint (the root at its first frame's position).
fn rest_positions(posed: &Posed) -> Vec<Vec3> {
    let mut rest: Vec<Vec3> = Vec::with_capacity(posed.joints.len());
    for j in &posed.joints {
        let at = match j.parent {
            Some(p) => rest[p] + j.offset.as_vec3(),
            None => posed.root[0].as_vec3(),
        };
        rest.push(at);
    }
    rest
}

/// The body: a prism from each joint to each child (or End Site), bound to that joint.
struct Body {
    positions: Vec<f32>,
    normals: Vec<f32>,
    joints: Vec<u16>,
    weights: Vec<f32>,
    indices: Vec<u32>,
}

fn body(posed: &Posed, rest: &[Vec3]) -> Body {
    let mut b = Body {
        positions: Vec::new(),
        normals: Vec::new(),
        joints: Vec::new(),
        weights: Vec::new(),
        indices: Vec::new(),
    };
    for (i, j) in posed.joints.iter().enumerate() {
        let mut ends: Vec<(Vec3, f32)> = j
            .children
            .iter()
            .filter(|&&c| posed.joints[c].offset.length() > 1e-6)
            .map(|&c| (rest[c], LIMB_RADIUS))
            .collect();
        if let Some(e) = j.end_site {
            let head = posed.joints[i].name == "head";
            ends.push((
                rest[i] + e.as_vec3(),
                if head { HEAD_RADIUS } else { LIMB_RADIUS },
            ));
        }
        for (end, radius) in ends {
            prism(&mut b, rest[i], end, radius, i as u16);
        }
    }
    b
}

/// An eight-sided prism with flat caps from `a` to `b`, every vertex bound to `joint`.
fn prism(b: &mut Body, a: Vec3, end: Vec3, radius: f32, joint: u16) {
    let Some(axis) = (end - a).try_normalize() else {
        return;
    };
    let u = axis.any_orthonormal_vector();
    let v = axis.cross(u);
    let ring = |k: usize| {
        let angle = std::f32::consts::TAU * k as f32 / SIDES as f32;
        u * angle.cos() + v * angle.sin()
    };
    let mut vertex = |p: Vec3, n: Vec3| -> u32 {
        let at = (b.positions.len() / 3) as u32;
        b.positions.extend_from_slice(&p.to_array());
        b.normals.extend_from_slice(&n.to_array());
        b.joints.extend_from_slice(&[joint, 0, 0, 0]);
        b.weights.extend_from_slice(&[1.0, 0.0, 0.0, 0.0]);
        at
    };
    // Sides: two vertices per ring position (at both ends), normals pointing out.
    let sides: Vec<(u32, u32)> = (0..SIDES)
        .map(|k| {
            let r = ring(k);
            (vertex(a + r * radius, r), vertex(end + r * radius, r))
        })
        .collect();
    let mut tris = Vec::new();
    for k in 0..SIDES {
        let (a0, b0) = sides[k];
        let (a1, b1) = sides[(k + 1) % SIDES];
        tris.extend_from_slice(&[a0, a1, b1, a0, b1, b0]);
    }
    // Caps: a fan around each end, normals along the axis.
    for (centre, normal, flip) in [(a, -axis, true), (end, axis, false)] {
        let mid = vertex(centre, normal);
        let rim: Vec<u32> = (0..SIDES)
            .map(|k| vertex(centre + ring(k) * radius, normal))
            .collect();
        for k in 0..SIDES {
            let (p, q) = (rim[k], rim[(k + 1) % SIDES]);
            if flip {
                tris.extend_from_slice(&[mid, q, p]);
            } else {
                tris.extend_from_slice(&[mid, p, q]);
            }
        }
    }
    b.indices.extend_from_slice(&tris);
}

/// Rotations of joint `i` over all frames as glTF `[x, y, z, w]`, each on the previous key's
/// hemisphere.
fn rotation_keys(posed: &Posed, i: usize) -> Vec<f32> {
    let mut prev = DQuat::IDENTITY;
    let mut out = Vec::with_capacity(posed.num_frames() * 4);
    for t in 0..posed.num_frames() {
        let mut q = posed.frame(t)[i].normalize();
        if q.dot(prev) < 0.0 {
            q = -q;
        }
        prev = q;
        out.extend_from_slice(&q.as_quat().normalize().to_array());
    }
    out
}

/// The samplers and channels of a rig's animation, one key per frame (`fps`): the rotation of
/// every node `animated` accepts, and the root's translation.
pub(super) fn animation(
    b: &mut Builder,
    posed: &Posed,
    fps: f64,
    animated: impl Fn(usize) -> bool,
) -> (Vec<Value>, Vec<Value>) {
    let times: Vec<f32> = (0..posed.num_frames())
        .map(|t| (t as f64 / fps) as f32)
        .collect();
    let input = b.floats(&times, "SCALAR", None, true);
    let mut samplers = Vec::new();
    let mut channels = Vec::new();
    for i in (0..posed.joints.len()).filter(|&i| animated(i)) {
        let keys = b.floats(&rotation_keys(posed, i), "VEC4", None, false);
        channels.push(
            json!({ "sampler": samplers.len(), "target": { "node": i, "path": "rotation" } }),
        );
        samplers.push(json!({ "input": input, "output": keys, "interpolation": "LINEAR" }));
    }
    let root_keys: Vec<f32> = posed
        .root
        .iter()
        .flat_map(|p: &DVec3| p.as_vec3().to_array())
        .collect();
    let root_keys = b.floats(&root_keys, "VEC3", None, false);
    channels
        .push(json!({ "sampler": samplers.len(), "target": { "node": 0, "path": "translation" } }));
    samplers.push(json!({ "input": input, "output": root_keys, "interpolation": "LINEAR" }));
    (samplers, channels)
}

/// Serialises a motion as a GLB file (see the module docs); `name` names the scene and the
/// animation.
pub fn to_bytes(motion: &Motion, name: &str) -> Result<Vec<u8>, MotionError> {
    let posed = pose(motion)?;
    let rest = rest_positions(&posed);
    let n = posed.joints.len();
    let mut b = Builder::default();

    // Skin: rest rotations are the identity, so each inverse bind matrix is a translation.
    let ibm: Vec<f32> = rest
        .iter()
        .flat_map(|p| glam::Mat4::from_translation(-*p).to_cols_array())
        .collect();
    let ibm = b.floats(&ibm, "MAT4", None, false);

    let body = body(&posed, &rest);
    let position = b.floats(&body.positions, "VEC3", Some(ARRAY_BUFFER), true);
    let normal = b.floats(&body.normals, "VEC3", Some(ARRAY_BUFFER), false);
    let weights = b.floats(&body.weights, "VEC4", Some(ARRAY_BUFFER), false);
    let joint_bytes: Vec<u8> = body.joints.iter().flat_map(|j| j.to_le_bytes()).collect();
    let joints = b.add(
        &joint_bytes,
        Some(ARRAY_BUFFER),
        json!({ "componentType": UNSIGNED_SHORT, "count": body.joints.len() / 4, "type": "VEC4" }),
    );
    let index_bytes: Vec<u8> = body.indices.iter().flat_map(|i| i.to_le_bytes()).collect();
    let indices = b.add(
        &index_bytes,
        Some(ELEMENT_ARRAY_BUFFER),
        json!({ "componentType": UNSIGNED_INT, "count": body.indices.len(), "type": "SCALAR" }),
    );

    // Animation: one key per frame.
    let (samplers, channels) = animation(&mut b, &posed, motion.fps().get(), |_| true);

    let mut nodes: Vec<Value> = posed
        .joints
        .iter()
        .enumerate()
        .map(|(i, j)| {
            let t = if i == 0 { rest[0] } else { j.offset.as_vec3() };
            let mut node = json!({ "name": j.name, "translation": t.to_array() });
            if !j.children.is_empty() {
                node["children"] = json!(j.children);
            }
            node
        })
        .collect();
    nodes.push(json!({ "name": "body", "mesh": 0, "skin": 0 }));
    let mut attributes = BTreeMap::new();
    attributes.insert("POSITION", position);
    attributes.insert("NORMAL", normal);
    attributes.insert("JOINTS_0", joints);
    attributes.insert("WEIGHTS_0", weights);
    let gltf = json!({
        "asset": { "version": "2.0", "generator": concat!("choreo ", env!("CARGO_PKG_VERSION")) },
        "scene": 0,
        "scenes": [{ "name": name, "nodes": [0, n] }],
        "nodes": nodes,
        "skins": [{ "joints": (0..n).collect::<Vec<_>>(), "inverseBindMatrices": ibm, "skeleton": 0 }],
        "meshes": [{
            "name": "body",
            "primitives": [{ "attributes": attributes, "indices": indices, "material": 0 }],
        }],
        "materials": [{
            "name": "dancer",
            "pbrMetallicRoughness": {
                "baseColorFactor": [0.85, 0.55, 0.3, 1.0],
                "metallicFactor": 0.0,
                "roughnessFactor": 0.7,
            },
        }],
        "animations": [{ "name": name, "samplers": samplers, "channels": channels }],
        "buffers": [{ "byteLength": b.bin.len() }],
        "bufferViews": b.views,
        "accessors": b.accessors,
    });
    container(&gltf.to_string(), b.bin)
}

/// The GLB container: a 12-byte header, the JSON chunk (space-padded) and the binary chunk
/// (zero-padded), each to a multiple of 4 bytes.
pub(super) fn container(json_text: &str, mut bin: Vec<u8>) -> Result<Vec<u8>, MotionError> {
    let mut json_bytes = json_text.as_bytes().to_vec();
    while !json_bytes.len().is_multiple_of(4) {
        json_bytes.push(b' ');
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + json_bytes.len() + 8 + bin.len();
    // GLB lengths are 32-bit (the motion budget keeps real files far below).
    choreo_limits::at_most("the GLB file's size (bytes)", total, u32::MAX as usize)
        .map_err(|e| MotionError::Limit(Box::new(e)))?;
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json_bytes.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json_bytes);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Fps, Skeleton};

    #[test]
    fn the_container_holds_json_describing_the_binary_chunk() {
        let sk = Skeleton::h36m();
        let mut rest = vec![Vec3::new(0.0, 1.0, 0.0); sk.len()];
        for j in 1..sk.len() {
            let p = sk.parent(j).expect("only the root has no parent");
            rest[j] = rest[p] + Vec3::from_array(sk.joints()[j].offset);
        }
        let positions = (0..3)
            .flat_map(|t| {
                rest.iter()
                    .map(move |p| (*p + Vec3::X * t as f32).to_array())
            })
            .collect();
        let motion = Motion::new(Fps::new(30.0).expect("30 fps"), sk, positions).expect("rest");
        let glb = to_bytes(&motion, "test").expect("writes");
        assert_eq!(&glb[..4], b"glTF");
        let word = |at: usize| u32::from_le_bytes(glb[at..at + 4].try_into().expect("4 bytes"));
        assert_eq!((word(4), word(8) as usize), (2, glb.len()));
        let json_len = word(12) as usize;
        assert_eq!(&glb[16..20], b"JSON");
        let doc: Value = serde_json::from_slice(&glb[20..20 + json_len]).expect("JSON");
        let bin_len = word(20 + json_len) as usize;
        assert_eq!(&glb[24 + json_len..28 + json_len], b"BIN\0");
        assert_eq!(
            doc["buffers"][0]["byteLength"].as_u64(),
            Some(bin_len as u64)
        );
        // One key per frame, the last at (frames - 1) / fps.
        let input = doc["animations"][0]["samplers"][0]["input"]
            .as_u64()
            .expect("input") as usize;
        assert_eq!(doc["accessors"][input]["count"], 3);
        assert!(
            (doc["accessors"][input]["max"][0].as_f64().expect("max") - 2.0 / 30.0).abs() < 1e-6
        );
        // Every rig joint is a skin joint with a rotation channel; the root also translates.
        let joints = doc["skins"][0]["joints"].as_array().expect("joints").len();
        assert_eq!(
            doc["animations"][0]["channels"]
                .as_array()
                .expect("channels")
                .len(),
            joints + 1
        );
        assert_eq!(doc["nodes"].as_array().expect("nodes").len(), joints + 1);
    }
}
