//! BVH writer: joint positions to a rotation-driven BVH that Blender, MotionBuilder, Unity and
//! Unreal import, and that re-reads to the same positions.
//!
//! The rig (rest offsets, helper joints, rotations solved from bone directions) is
//! [`super::rig`]'s. Here: the root has 6 channels (position in metres, then 3 rotations),
//! every other joint 3 rotation channels; a joint's rotation is the product of its channels'
//! rotations in the order they are listed. Root `OFFSET` is zero so readers that add the offset
//! and readers that replace it agree.
//!
//! Each joint's channel order puts a small angle in the middle, where an Euler triple locks
//! (at ±90° there the outer two angles trade off and jump while the rotation hardly moves).
//! By default:
//! - the root and other branching joints: `Yrotation Xrotation Zrotation` (heading first, so
//!   turning round never comes near the lock; pitch and roll stay small);
//! - a joint aiming a bone along x (the arms of a T-pose): `Zrotation Xrotation Yrotation`,
//!   along z: `Yrotation Zrotation Xrotation`, along y (legs, spine, neck) and leaves:
//!   `Zrotation Yrotation Xrotation`: the middle angle is the twist about the bone, which the
//!   rig keeps at zero.
//!
//! A clip that takes a joint near the default order's lock (a pelvis lying flat in a floor
//! spin) gets, for that joint, the order whose middle angle stays farthest from it.
//!
//! Euler angles are unwrapped against the previous frame (no ±360° jumps).
//!
//! [`BoneNames::Mixamo`] writes an H36M dance on Mixamo's skeleton instead, so retargeting
//! tools (Blender's, Unity's Humanoid, Unreal's IK Retargeter, Rokoko, Auto-Rig Pro) map it
//! onto Mixamo characters by name: the helpers above the spine, the neck and the shoulders
//! become `Spine`, `Neck` and `LeftShoulder`/`RightShoulder` (see [`super::rig::Helpers::Above`]),
//! every joint is named as in [`MIXAMO_NAMES`], with Mixamo's `mixamorig:` prefix.

use std::fmt::Write as _;

use glam::{DQuat, EulerRot};

use super::rig::{HUMANOID_HELPERS, Helpers, Posed, RigJoint, pose, pose_with};
use crate::{Motion, MotionError, h36m};

/// How the joints of a written BVH are named.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum BoneNames {
    /// choreo's own: the H36M joint names, helpers `<child>__link`; any skeleton.
    #[default]
    Choreo,
    /// Mixamo's (H36M dances only; see the module docs).
    Mixamo,
}

/// Mixamo's name of each H36M joint (prefix [`MIXAMO_PREFIX`]): the joint at the H36M joint's
/// position. H36M's neck joint (the skull's base) is Mixamo's `Head` and its head top
/// `HeadTop_End`.
pub const MIXAMO_NAMES: [&str; h36m::NUM_JOINTS] = [
    "Hips",
    "RightUpLeg",
    "RightLeg",
    "RightFoot",
    "LeftUpLeg",
    "LeftLeg",
    "LeftFoot",
    "Spine1",
    "Spine2",
    "Head",
    "HeadTop_End",
    "LeftArm",
    "LeftForeArm",
    "LeftHand",
    "RightArm",
    "RightForeArm",
    "RightHand",
];

/// Mixamo's name of the bone above each of [`HUMANOID_HELPERS`], in that order; it starts at
/// the H36M parent joint.
pub const MIXAMO_NAMES_ABOVE: [&str; 4] = ["Spine", "Neck", "LeftShoulder", "RightShoulder"];

/// The prefix of every bone of a Mixamo character.
pub const MIXAMO_PREFIX: &str = "mixamorig:";

/// The rig of `motion` with the joints named as `names` asks.
fn named_rig(motion: &Motion, names: BoneNames) -> Result<Posed, MotionError> {
    match names {
        BoneNames::Choreo => pose(motion),
        BoneNames::Mixamo => {
            if !motion.skeleton().is_h36m() {
                return Err(MotionError::NotH36m {
                    operation: "Mixamo bone names",
                    joints: motion.skeleton().len(),
                });
            }
            let mut posed = pose_with(motion, Helpers::Above(&HUMANOID_HELPERS))?;
            let names: Vec<String> = posed
                .joints
                .iter()
                .map(|j| {
                    let name = if j.helper {
                        // A helper is named by the joint below it.
                        let child = j.children.first().map(|&c| posed.joints[c].source);
                        HUMANOID_HELPERS
                            .iter()
                            .position(|&h| Some(h) == child)
                            .map_or("Helper", |k| MIXAMO_NAMES_ABOVE[k])
                    } else {
                        MIXAMO_NAMES[j.source]
                    };
                    format!("{MIXAMO_PREFIX}{name}")
                })
                .collect();
            for (joint, name) in posed.joints.iter_mut().zip(names) {
                joint.name = name;
            }
            Ok(posed)
        }
    }
}

/// The rotation order of a joint's channels (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Order {
    Zyx,
    Zxy,
    Yxz,
    Yzx,
    Xyz,
    Xzy,
}

impl Order {
    const ALL: [Order; 6] = [
        Order::Zyx,
        Order::Zxy,
        Order::Yxz,
        Order::Yzx,
        Order::Xyz,
        Order::Xzy,
    ];

    /// The order for joint `i` of a posed clip: the one whose middle angle stays farthest
    /// from the lock over the whole clip, [`Order::preferred`] unless another keeps it
    /// clearly (10 degrees) farther.
    fn for_clip(posed: &Posed, i: usize) -> Order {
        let preferred = Order::preferred(&posed.joints[i], &posed.joints);
        // Each order's largest middle angle over the clip, computed once.
        let worst: Vec<(f64, Order)> = Order::ALL
            .into_iter()
            .map(|o| {
                let w = (0..posed.num_frames())
                    .map(|t| o.euler(posed.frame(t)[i])[1].abs())
                    .fold(0.0f64, f64::max);
                (w, o)
            })
            .collect();
        let mine = worst
            .iter()
            .find(|(_, o)| *o == preferred)
            .map_or(0.0, |(w, _)| *w);
        worst
            .into_iter()
            .filter(|(w, _)| *w < mine - 10f64.to_radians())
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map_or(preferred, |(_, o)| o)
    }

    fn preferred(joint: &RigJoint, joints: &[RigJoint]) -> Order {
        match joint.children.as_slice() {
            [c] => {
                let d = joints[*c].offset.abs();
                if d.x > d.y && d.x >= d.z {
                    Order::Zxy
                } else if d.z > d.y && d.z > d.x {
                    Order::Yzx
                } else {
                    Order::Zyx
                }
            }
            [] => Order::Zyx,
            _ => Order::Yxz,
        }
    }

    fn glam(self) -> EulerRot {
        match self {
            Order::Zyx => EulerRot::ZYX,
            Order::Zxy => EulerRot::ZXY,
            Order::Yxz => EulerRot::YXZ,
            Order::Yzx => EulerRot::YZX,
            Order::Xyz => EulerRot::XYZ,
            Order::Xzy => EulerRot::XZY,
        }
    }

    fn channels(self) -> &'static str {
        match self {
            Order::Zyx => "Zrotation Yrotation Xrotation",
            Order::Zxy => "Zrotation Xrotation Yrotation",
            Order::Yxz => "Yrotation Xrotation Zrotation",
            Order::Yzx => "Yrotation Zrotation Xrotation",
            Order::Xyz => "Xrotation Yrotation Zrotation",
            Order::Xzy => "Xrotation Zrotation Yrotation",
        }
    }

    /// The angles (radians) of `q` in this order: `q = R1(a) * R2(b) * R3(c)`.
    fn euler(self, q: DQuat) -> [f64; 3] {
        let (a, b, c) = q.to_euler(self.glam());
        [a, b, c]
    }
}

/// The Euler triple equivalent to `e` that is closest to `prev` (both solutions, 2π shifts).
fn unwrap_euler(e: [f64; 3], prev: [f64; 3]) -> [f64; 3] {
    use std::f64::consts::PI;
    let near = |a: f64, r: f64| a + (2.0 * PI) * ((r - a) / (2.0 * PI)).round();
    let alt = [e[0] + PI, PI - e[1], e[2] + PI];
    let mut best = e;
    let mut best_d = f64::INFINITY;
    for cand in [e, alt] {
        let c = [
            near(cand[0], prev[0]),
            near(cand[1], prev[1]),
            near(cand[2], prev[2]),
        ];
        let d: f64 = (0..3).map(|i| (c[i] - prev[i]).abs()).sum();
        if d < best_d {
            best_d = d;
            best = c;
        }
    }
    best
}

/// Serialises a motion as BVH text (metres, see the module docs).
pub fn to_string(motion: &Motion) -> Result<String, MotionError> {
    to_string_named(motion, BoneNames::Choreo)
}

/// Serialises a motion as BVH text with its joints named as `names` asks.
pub fn to_string_named(motion: &Motion, names: BoneNames) -> Result<String, MotionError> {
    let posed = named_rig(motion, names)?;
    let joints = &posed.joints;
    let (frames, n) = (posed.num_frames(), joints.len());
    let mut text = String::with_capacity(frames * n * 30 + 4096);
    let orders: Vec<Order> = (0..n).map(|i| Order::for_clip(&posed, i)).collect();
    write_hierarchy(joints, &orders, &mut text);
    let _ = write!(
        text,
        "MOTION\nFrames: {frames}\nFrame Time: {}\n",
        1.0 / motion.fps().get()
    );
    let mut euler_prev = vec![[0.0f64; 3]; n];
    for (t, r) in posed.root.iter().enumerate() {
        let _ = write!(text, "{:.6} {:.6} {:.6} ", r.x, r.y, r.z);
        for (i, q) in posed.frame(t).iter().enumerate() {
            let e = unwrap_euler(orders[i].euler(*q), euler_prev[i]);
            euler_prev[i] = e;
            let _ = write!(
                text,
                "{:.6} {:.6} {:.6}{}",
                e[0].to_degrees(),
                e[1].to_degrees(),
                e[2].to_degrees(),
                if i + 1 == n { "\n" } else { " " }
            );
        }
    }
    Ok(text)
}

fn write_hierarchy(joints: &[RigJoint], orders: &[Order], text: &mut String) {
    text.push_str("HIERARCHY\n");
    // Iterative depth-first walk: (joint, depth, entering?).
    let mut stack: Vec<(usize, usize, bool)> = joints
        .iter()
        .enumerate()
        .filter(|(_, j)| j.parent.is_none())
        .map(|(i, _)| (i, 0, true))
        .collect();
    while let Some((i, depth, enter)) = stack.pop() {
        let pad = "\t".repeat(depth);
        let j = &joints[i];
        if !enter {
            if let Some(e) = j.end_site {
                let _ = writeln!(
                    text,
                    "{pad}\tEnd Site\n{pad}\t{{\n{pad}\t\tOFFSET {:.6} {:.6} {:.6}\n{pad}\t}}",
                    e.x, e.y, e.z
                );
            }
            let _ = writeln!(text, "{pad}}}");
            continue;
        }
        let kw = if j.parent.is_none() { "ROOT" } else { "JOINT" };
        let order = orders[i].channels();
        let channels = if j.parent.is_none() {
            format!("CHANNELS 6 Xposition Yposition Zposition {order}")
        } else {
            format!("CHANNELS 3 {order}")
        };
        let o = j.offset;
        let _ = writeln!(
            text,
            "{pad}{kw} {}\n{pad}{{\n{pad}\tOFFSET {:.6} {:.6} {:.6}\n{pad}\t{channels}",
            j.name, o.x, o.y, o.z
        );
        stack.push((i, depth, false));
        for &c in j.children.iter().rev() {
            stack.push((c, depth + 1, true));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn h36m_feet_end_in_toes_that_point_forward() {
        let sk = crate::Skeleton::h36m();
        let mut rest = vec![glam::DVec3::new(0.0, 1.0, 0.0); sk.len()];
        for j in 1..sk.len() {
            let p = sk.parent(j).expect("only the root has no parent");
            rest[j] = rest[p] + glam::DVec3::from_array(sk.joints()[j].offset.map(f64::from));
        }
        let positions = rest.iter().map(|p| p.as_vec3().to_array()).collect();
        let fps = crate::Fps::new(24.0).expect("24 fps");
        let motion = Motion::new(fps, sk, positions).expect("a rest pose");
        let parsed = super::super::bvh::parse(&to_string(&motion).expect("writes")).expect("reads");
        for name in ["rankle", "lankle"] {
            let joint = parsed
                .joints
                .iter()
                .find(|j| j.name == name)
                .expect("the ankle");
            assert_eq!(joint.end_sites.len(), 1, "{name}");
            let [x, y, z] = joint.end_sites[0];
            assert!(
                z > 0.1 && y < 0.0 && x.abs() < 1e-9,
                "{name}: {:?}",
                joint.end_sites
            );
        }
        let head = parsed
            .joints
            .iter()
            .find(|j| j.name == "head")
            .expect("the head");
        assert!(
            head.end_sites[0][1] > 0.05,
            "the head's end site continues upwards"
        );
    }

    #[test]
    fn every_order_matches_its_channel_composition_and_its_other_solution() {
        use std::f64::consts::PI;
        let axis = |c: char, a: f64| match c {
            'X' => DQuat::from_rotation_x(a),
            'Y' => DQuat::from_rotation_y(a),
            _ => DQuat::from_rotation_z(a),
        };
        for order in Order::ALL {
            let letters: Vec<char> = order
                .channels()
                .split_whitespace()
                .map(|c| c.chars().next().unwrap_or('X'))
                .collect();
            let compose = |e: [f64; 3]| {
                axis(letters[0], e[0]) * axis(letters[1], e[1]) * axis(letters[2], e[2])
            };
            let q = compose([0.3, -0.7, 1.1]);
            let e = order.euler(q);
            assert!(compose(e).dot(q).abs() > 1.0 - 1e-12, "{order:?}: {e:?}");
            assert!((e[1] + 0.7).abs() < 1e-12, "{order:?}: {e:?}");
            // The unwrapping's other solution is the same rotation in every order.
            let alt = [e[0] + PI, PI - e[1], e[2] + PI];
            assert!(compose(alt).dot(q).abs() > 1.0 - 1e-12, "{order:?}");
        }
    }

    #[test]
    fn unwrap_picks_the_continuous_equivalent() {
        use std::f64::consts::PI;
        let prev = [PI - 0.01, 0.2, -0.1];
        let e = [-PI + 0.01, 0.2, -0.1];
        let u = unwrap_euler(e, prev);
        assert!((u[0] - (PI + 0.01)).abs() < 1e-12, "{u:?}");
        let q = |e: [f64; 3]| {
            DQuat::from_rotation_z(e[0])
                * DQuat::from_rotation_y(e[1])
                * DQuat::from_rotation_x(e[2])
        };
        assert!(q(u).dot(q(e)).abs() > 1.0 - 1e-12);
    }
}
