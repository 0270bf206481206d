//! DeepMimic humanoid motion clips (`humanoid3d_*.txt` of the `pybullet` wheel) with forward
//! kinematics of the DeepMimic humanoid.
//!
//! A clip is JSON: `{"Loop": ..., "Frames": [[...44 numbers...], ...]}`. Each frame holds the
//! frame duration (s), the root position (3, metres), the root orientation (quaternion
//! `w, x, y, z`), then per joint in this order: chest, neck, right hip (quaternions), right
//! knee (angle, rad), right ankle, right shoulder (quaternions), right elbow (angle), left hip,
//! left knee, left ankle, left shoulder, left elbow. Joint rotations are local to the parent.
//!
//! Link offsets come from `pybullet_data/humanoid/humanoid.urdf` (the joint `<origin xyz>` of
//! each joint; knees and elbows are revolute about z), hard-coded here because the URDF is not
//! shipped with choreo, and scaled by 0.25: pybullet's DeepMimic environment loads that URDF
//! with `globalScaling=0.25`, which puts the thigh at 0.42 m and the standing root at 0.85 m,
//! matching the root heights in the clips. Three fixed points are added as joints: both wrists
//! (the URDF's fixed wrist joints) and the head (the centre of the neck link's sphere).
//!
//! The DeepMimic character faces +x with its right side at +z; choreo's convention (docs/ARCHITECTURE.md §3)
//! faces +z with the left side at +x, so the whole motion is turned by -90° about y.

use glam::{DQuat, DVec3};

use crate::{Fps, Joint, Motion, Skeleton};

/// Values per DeepMimic humanoid frame.
pub const FRAME_VALUES: usize = 44;

/// `pybullet`'s `globalScaling` for the DeepMimic humanoid URDF.
const URDF_SCALE: f64 = 0.25;

#[derive(Clone, Copy)]
enum Dof {
    /// Root: position then quaternion.
    Root,
    /// Quaternion `w, x, y, z`.
    Spherical,
    /// One angle (rad) about the joint's z axis.
    Revolute,
    /// No data.
    Fixed,
}

/// (name, parent, URDF origin xyz, degrees of freedom), in frame-data order then fixed points.
/// Offsets: `humanoid.urdf` joint origins (unscaled URDF units).
const JOINTS: [(&str, Option<usize>, [f64; 3], Dof); 16] = [
    ("root", None, [0.0, 0.0, 0.0], Dof::Root),
    ("chest", Some(0), [0.0, 0.944604, 0.0], Dof::Spherical),
    ("neck", Some(1), [0.0, 0.895576, 0.0], Dof::Spherical),
    ("right_hip", Some(0), [0.0, 0.0, 0.339548], Dof::Spherical),
    ("right_knee", Some(3), [0.0, -1.686184, 0.0], Dof::Revolute),
    (
        "right_ankle",
        Some(4),
        [0.0, -1.639480, 0.0],
        Dof::Spherical,
    ),
    (
        "right_shoulder",
        Some(1),
        [-0.0962, 0.974, 0.73244],
        Dof::Spherical,
    ),
    ("right_elbow", Some(6), [0.0, -1.099152, 0.0], Dof::Revolute),
    ("left_hip", Some(0), [0.0, 0.0, -0.339548], Dof::Spherical),
    ("left_knee", Some(8), [0.0, -1.686184, 0.0], Dof::Revolute),
    ("left_ankle", Some(9), [0.0, -1.639480, 0.0], Dof::Spherical),
    (
        "left_shoulder",
        Some(1),
        [-0.0962, 0.974, -0.73244],
        Dof::Spherical,
    ),
    ("left_elbow", Some(11), [0.0, -1.099152, 0.0], Dof::Revolute),
    ("right_wrist", Some(7), [0.0, -1.035788, 0.0], Dof::Fixed),
    ("left_wrist", Some(12), [0.0, -1.035788, 0.0], Dof::Fixed),
    // Centre of the head sphere: the neck link's collision origin.
    ("head", Some(2), [0.0, 0.7, 0.0], Dof::Fixed),
];

/// Turns DeepMimic's frame (facing +x, right at +z) into choreo's (facing +z, left at +x).
fn to_choreo_frame() -> DQuat {
    DQuat::from_rotation_y(-std::f64::consts::FRAC_PI_2)
}

/// Whether a text looks like a DeepMimic clip (a JSON object with a `"Frames"` key).
pub fn looks_like_deepmimic(text: &str) -> bool {
    text.trim_start().starts_with('{') && text.contains("\"Frames\"")
}

/// The DeepMimic humanoid skeleton in choreo's frame (metres).
pub fn skeleton() -> Skeleton {
    let turn = to_choreo_frame();
    let joints = JOINTS
        .iter()
        .map(|(name, parent, o, _)| Joint {
            name: (*name).to_string(),
            parent: *parent,
            offset: (turn * DVec3::from_array(*o) * URDF_SCALE)
                .as_vec3()
                .to_array(),
        })
        .collect();
    // The table above is in topological order with one root.
    Skeleton::new(joints).unwrap_or_else(|_| Skeleton::h36m())
}

#[derive(serde::Deserialize)]
struct Clip {
    #[serde(rename = "Frames")]
    frames: Vec<Vec<f64>>,
}

fn quat(v: &[f64], frame: usize, joint: &str) -> Result<DQuat, String> {
    let q = DQuat::from_xyzw(v[1], v[2], v[3], v[0]);
    let n = q.length();
    if !(n.is_finite() && n > 1e-6) {
        return Err(format!("frame {frame}: {joint} quaternion has length {n}"));
    }
    Ok(q / n)
}

/// Parses a DeepMimic clip and runs FK; the message says which frame is bad.
///
/// The frame rate is 1 / the first frame's duration, snapped to the nearest integer when within
/// 0.01 fps (the clips store durations such as 0.016666 for 60 fps).
pub fn parse(text: &str) -> Result<Motion, String> {
    let clip: Clip =
        serde_json::from_str(text).map_err(|e| format!("not a DeepMimic clip: {e}"))?;
    let first = clip.frames.first().ok_or("DeepMimic clip has no frames")?;
    if let Some((t, f)) = clip
        .frames
        .iter()
        .enumerate()
        .find(|(_, f)| f.len() != FRAME_VALUES)
    {
        return Err(format!(
            "frame {t} has {} values, the DeepMimic humanoid needs {FRAME_VALUES}",
            f.len()
        ));
    }
    if let Some(t) = clip
        .frames
        .iter()
        .position(|f| f.iter().any(|v| !v.is_finite()))
    {
        return Err(format!("frame {t} has a non-finite value"));
    }
    let duration = first.first().copied().unwrap_or(0.0);
    if duration.is_nan() || duration <= 0.0 {
        return Err(format!("frame duration {duration} must be positive"));
    }
    let mut rate = 1.0 / duration;
    if (rate - rate.round()).abs() < 0.01 {
        rate = rate.round();
    }
    let fps = Fps::new(rate).map_err(|e| e.to_string())?;
    let turn = to_choreo_frame();
    let mut positions = Vec::with_capacity(clip.frames.len() * JOINTS.len());
    let mut rot = [DQuat::IDENTITY; JOINTS.len()];
    let mut pos = [DVec3::ZERO; JOINTS.len()];
    for (t, f) in clip.frames.iter().enumerate() {
        let mut k = 1; // skip the duration
        for (j, (name, parent, o, dof)) in JOINTS.iter().enumerate() {
            let offset = DVec3::from_array(*o) * URDF_SCALE;
            let (local_t, local_q) = match dof {
                Dof::Root => {
                    let p = DVec3::new(f[k], f[k + 1], f[k + 2]);
                    let q = quat(&f[k + 3..k + 7], t, name)?;
                    k += 7;
                    (p, q)
                }
                Dof::Spherical => {
                    let q = quat(&f[k..k + 4], t, name)?;
                    k += 4;
                    (offset, q)
                }
                Dof::Revolute => {
                    let q = DQuat::from_rotation_z(f[k]);
                    k += 1;
                    (offset, q)
                }
                Dof::Fixed => (offset, DQuat::IDENTITY),
            };
            match parent {
                Some(p) => {
                    pos[j] = pos[*p] + rot[*p] * local_t;
                    rot[j] = rot[*p] * local_q;
                }
                None => {
                    pos[j] = local_t;
                    rot[j] = local_q;
                }
            }
        }
        positions.extend(pos.iter().map(|p| (turn * *p).as_vec3().to_array()));
    }
    Motion::new(fps, skeleton(), positions).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(knee: f64) -> Vec<f64> {
        let mut f = vec![0.0; FRAME_VALUES];
        f[0] = 1.0 / 30.0;
        f[2] = 0.85;
        // identity quaternions (w first) for the root and every spherical joint
        for k in [4, 8, 12, 16, 21, 25, 30, 35, 39] {
            f[k] = 1.0;
        }
        f[20] = knee;
        f
    }

    #[test]
    fn rest_pose_stands_and_faces_plus_z() {
        let text = serde_json::json!({ "Loop": "none", "Frames": [frame(0.0)] }).to_string();
        let m = parse(&text).unwrap();
        assert_eq!(m.fps().get(), 30.0);
        let sk = m.skeleton();
        let p = |n: &str| m.frame(0)[sk.index_of(n).unwrap()];
        // The right hip is on the subject's right: -x in choreo's frame.
        assert!(p("right_hip")[0] < -0.05 && p("left_hip")[0] > 0.05);
        let thigh = (p("right_hip")[1] - p("right_knee")[1]).abs();
        assert!((thigh - 0.4215).abs() < 1e-3, "{thigh}");
        assert!(p("head")[1] > p("neck")[1] && p("neck")[1] > p("chest")[1]);
    }

    #[test]
    fn knee_bends_backwards_for_negative_angles() {
        // URDF knee limits are [-3.14, 0]: a negative angle bends the shin backwards (-z here).
        let text =
            serde_json::json!({ "Frames": [frame(-std::f64::consts::FRAC_PI_2)] }).to_string();
        let m = parse(&text).unwrap();
        let sk = m.skeleton();
        let knee = m.frame(0)[sk.index_of("right_knee").unwrap()];
        let ankle = m.frame(0)[sk.index_of("right_ankle").unwrap()];
        assert!((ankle[1] - knee[1]).abs() < 1e-3);
        assert!(ankle[2] < knee[2] - 0.3, "{knee:?} {ankle:?}");
    }

    #[test]
    fn bad_clips_are_errors() {
        assert!(parse("{\"Frames\": []}").unwrap_err().contains("no frames"));
        let short = serde_json::json!({ "Frames": [[0.1, 0.0]] }).to_string();
        assert!(parse(&short).unwrap_err().contains("frame 0 has 2 values"));
        let mut f = frame(0.0);
        f[4] = 0.0;
        let zero_q = serde_json::json!({ "Frames": [f] }).to_string();
        assert!(parse(&zero_q).unwrap_err().contains("quaternion"));
        assert!(parse("{\"Frames\": ").is_err());
    }
}
