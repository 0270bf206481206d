//! BVH writer: joint positions to a rotation-driven BVH that Blender, MotionBuilder, Unity and
//! Unreal import, and that re-reads to the same positions.
//!
//! The rig (rest offsets, helper joints, rotations solved from bone directions) is
//! [`super::rig`]'s. Here: the root has 6 channels (position in metres, then `Zrotation
//! Yrotation Xrotation`), every other joint 3 rotation channels in the same order, so a
//! joint's rotation is `Rz * Ry * Rx` of its channels. Root `OFFSET` is zero so readers that
//! add the offset and readers that replace it agree. Euler angles are unwrapped against the
//! previous frame (no ±360° jumps).

use std::fmt::Write as _;

use glam::{DMat3, DQuat};

use super::rig::{RigJoint, pose};
use crate::{Motion, MotionError};

/// `q = Rz(z) · Ry(y) · Rx(x)`: returns (z, y, x) in radians.
fn euler_zyx(q: DQuat) -> [f64; 3] {
    let m = DMat3::from_quat(q);
    let y = (-m.x_axis.z).clamp(-1.0, 1.0).asin();
    let x = m.y_axis.z.atan2(m.z_axis.z);
    let z = m.x_axis.y.atan2(m.x_axis.x);
    [z, y, x]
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
    let posed = pose(motion)?;
    let joints = &posed.joints;
    let (frames, n) = (posed.num_frames(), joints.len());
    let mut text = String::with_capacity(frames * n * 30 + 4096);
    write_hierarchy(joints, &mut text);
    let _ = write!(
        text,
        "MOTION\nFrames: {frames}\nFrame Time: {}\n",
        1.0 / motion.fps().get()
    );
    let mut euler_prev = vec![[0.0f64; 3]; n];
    for (t, r) in posed.root.iter().enumerate() {
        let _ = write!(text, "{:.6} {:.6} {:.6} ", r.x, r.y, r.z);
        for (i, q) in posed.frame(t).iter().enumerate() {
            let e = unwrap_euler(euler_zyx(*q), euler_prev[i]);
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

fn write_hierarchy(joints: &[RigJoint], text: &mut String) {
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
        let channels = if j.parent.is_none() {
            "CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation"
        } else {
            "CHANNELS 3 Zrotation Yrotation Xrotation"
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
    fn euler_zyx_matches_channel_composition() {
        let q = DQuat::from_rotation_z(0.3)
            * DQuat::from_rotation_y(-0.7)
            * DQuat::from_rotation_x(1.1);
        let [z, y, x] = euler_zyx(q);
        assert!((z - 0.3).abs() < 1e-12 && (y + 0.7).abs() < 1e-12 && (x - 1.1).abs() < 1e-12);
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
