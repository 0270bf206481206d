//! Joint rotations recovered from 17-joint Human3.6M positions.
//!
//! Positions alone fix a bone's direction but not its twist, so only the rotations that a
//! 17-joint skeleton actually observes are recovered (angles in radians):
//!
//! * two body frames: the **pelvis** (x = right hip → left hip, y = hip → spine made orthogonal,
//!   z = x × y = forward) and the **thorax** (x = right shoulder → left shoulder, y = spine →
//!   thorax made orthogonal, z forward);
//! * **knee** flexion, signed about the pelvis' lateral axis made perpendicular to the thigh
//!   (positive = the shank folds backwards, the only way the URDF's hinge bends);
//! * **elbow** flexion, the unsigned angle between upper arm and forearm (the humerus twist that
//!   would give it a sign is not observable);
//! * **hip** swing of the thigh in the pelvis frame (flexion forward, abduction outwards),
//!   **shoulder** swing of the upper arm in the thorax frame (how far it points behind the body),
//!   **chest** (thorax relative to pelvis: flexion, lateral bend, twist) and **neck** (head
//!   direction in the thorax frame: flexion, lateral bend).
//!
//! Ankles are not observable (no foot joints) and the wrists are fixed in the URDF.
//! Angles that are undefined for a pose (a thigh pointing straight along the lateral axis, a
//! zero-length bone) come out `NaN`, which the limit checks treat as "not violated".

use choreo_motion::{Motion, h36m};
use glam::DVec3;

use crate::EvalError;

/// Checks that `motion` uses the canonical 17-joint layout and has at least `min_frames` frames.
pub fn check_h36m(motion: &Motion, what: &str, min_frames: usize) -> Result<(), EvalError> {
    if !motion.skeleton().is_h36m() {
        return Err(EvalError::NotH36m {
            what: what.to_string(),
            joints: motion.num_joints(),
        });
    }
    if motion.num_frames() < min_frames {
        return Err(EvalError::TooShort {
            what: what.to_string(),
            needed: min_frames,
            got: motion.num_frames(),
        });
    }
    Ok(())
}

/// Frame `t` of an H36M motion as `f64` vectors.
pub fn frame_vectors(motion: &Motion, t: usize) -> [DVec3; h36m::NUM_JOINTS] {
    let mut out = [DVec3::ZERO; h36m::NUM_JOINTS];
    for (o, p) in out.iter_mut().zip(motion.frame(t)) {
        *o = DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64);
    }
    out
}

/// An orthonormal body frame (columns x = left, y = up, z = forward), or `None` if degenerate.
#[derive(Debug, Clone, Copy)]
pub struct BodyFrame {
    pub x: DVec3,
    pub y: DVec3,
    pub z: DVec3,
}

impl BodyFrame {
    /// Frame from a lateral vector (right → left) and an up vector, Gram-Schmidt on `up`.
    pub fn from_lateral_up(lateral: DVec3, up: DVec3) -> Option<Self> {
        let x = lateral.try_normalize()?;
        let y = (up - x * up.dot(x)).try_normalize()?;
        Some(Self {
            x,
            y,
            z: x.cross(y),
        })
    }

    /// `v` expressed in this frame.
    pub fn local(&self, v: DVec3) -> DVec3 {
        DVec3::new(v.dot(self.x), v.dot(self.y), v.dot(self.z))
    }

    /// Rotation angle (radians, 0..π) taking this frame to `other`.
    pub fn angle_to(&self, other: &BodyFrame) -> f64 {
        // R = Aᵀ B. cos θ = (tr R − 1)/2 and 2 sin θ = ‖skew part of R‖: atan2 of the two is
        // accurate near 0, where acos of the trace alone loses half the digits.
        let a = [self.x, self.y, self.z];
        let b = [other.x, other.y, other.z];
        let r = |i: usize, j: usize| a[i].dot(b[j]);
        let tr = r(0, 0) + r(1, 1) + r(2, 2);
        let skew = DVec3::new(r(2, 1) - r(1, 2), r(0, 2) - r(2, 0), r(1, 0) - r(0, 1));
        (skew.length() * 0.5).atan2((tr - 1.0) * 0.5)
    }
}

pub fn pelvis_frame(p: &[DVec3; h36m::NUM_JOINTS]) -> Option<BodyFrame> {
    BodyFrame::from_lateral_up(p[h36m::LHIP] - p[h36m::RHIP], p[h36m::SPINE] - p[h36m::HIP])
}

pub fn thorax_frame(p: &[DVec3; h36m::NUM_JOINTS]) -> Option<BodyFrame> {
    BodyFrame::from_lateral_up(
        p[h36m::LSHOULDER] - p[h36m::RSHOULDER],
        p[h36m::THORAX] - p[h36m::SPINE],
    )
}

/// Unsigned angle between two vectors (radians), robust near 0 and π; `NaN` for a zero vector.
pub fn angle_between(a: DVec3, b: DVec3) -> f64 {
    if a.length_squared() == 0.0 || b.length_squared() == 0.0 {
        return f64::NAN;
    }
    a.cross(b).length().atan2(a.dot(b))
}

/// The observable rotations of one pose, in radians (`NaN` = undefined for this pose).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointAngles {
    pub knee_flexion: [f64; 2],
    pub elbow_flexion: [f64; 2],
    pub hip_flexion: [f64; 2],
    pub hip_abduction: [f64; 2],
    /// Angle of the upper arm behind the thorax' coronal plane (asin of −z in the thorax frame).
    pub shoulder_retroversion: [f64; 2],
    pub chest_flexion: f64,
    pub chest_lateral: f64,
    pub chest_twist: f64,
    pub neck_flexion: f64,
    pub neck_lateral: f64,
}

/// Index 0 of every `[f64; 2]` above is the right side, 1 the left side.
pub const SIDES: [&str; 2] = ["right", "left"];

/// Sagittal angle of a unit direction `d` (in a body frame) measured from straight down,
/// positive forwards; `NaN` when `d` is too close to the lateral axis for the angle to mean much.
fn sagittal_from_down(d: DVec3) -> f64 {
    if d.y.hypot(d.z) < 0.2 {
        return f64::NAN;
    }
    d.z.atan2(-d.y)
}

fn sagittal_from_up(d: DVec3) -> f64 {
    if d.y.hypot(d.z) < 0.2 {
        return f64::NAN;
    }
    d.z.atan2(d.y)
}

fn asin_clamped(v: f64) -> f64 {
    v.clamp(-1.0, 1.0).asin()
}

/// Recovers the observable joint rotations of one pose.
pub fn joint_angles(p: &[DVec3; h36m::NUM_JOINTS]) -> JointAngles {
    let nan2 = [f64::NAN; 2];
    let mut a = JointAngles {
        knee_flexion: nan2,
        elbow_flexion: nan2,
        hip_flexion: nan2,
        hip_abduction: nan2,
        shoulder_retroversion: nan2,
        chest_flexion: f64::NAN,
        chest_lateral: f64::NAN,
        chest_twist: f64::NAN,
        neck_flexion: f64::NAN,
        neck_lateral: f64::NAN,
    };
    let legs = [
        (h36m::RHIP, h36m::RKNEE, h36m::RANKLE, -1.0),
        (h36m::LHIP, h36m::LKNEE, h36m::LANKLE, 1.0),
    ];
    let arms = [
        (h36m::RSHOULDER, h36m::RELBOW, h36m::RWRIST),
        (h36m::LSHOULDER, h36m::LELBOW, h36m::LWRIST),
    ];
    for (s, &(_, el, wr)) in arms.iter().enumerate() {
        let sh = arms[s].0;
        a.elbow_flexion[s] = angle_between(p[el] - p[sh], p[wr] - p[el]);
    }
    let pelvis = pelvis_frame(p);
    let thorax = thorax_frame(p);
    if let Some(pf) = pelvis {
        for (s, &(hip, knee, ankle, outward)) in legs.iter().enumerate() {
            let thigh = p[knee] - p[hip];
            let shank = p[ankle] - p[knee];
            if let Some(u) = thigh.try_normalize() {
                // Hinge axis: the pelvis' lateral axis made perpendicular to the thigh.
                let axis = pf.x - u * pf.x.dot(u);
                if axis.length() > 0.3 && shank.length_squared() > 0.0 {
                    let axis = axis.normalize();
                    a.knee_flexion[s] = thigh.cross(shank).dot(axis).atan2(thigh.dot(shank));
                }
                let d = pf.local(u);
                a.hip_flexion[s] = sagittal_from_down(d);
                a.hip_abduction[s] = asin_clamped(d.x * outward);
            }
        }
        if let Some(tf) = thorax {
            let up = pf.local(tf.y);
            a.chest_flexion = sagittal_from_up(up);
            a.chest_lateral = asin_clamped(up.x);
            let lat = pf.local(tf.x);
            if lat.x.hypot(lat.z) > 0.2 {
                a.chest_twist = (-lat.z).atan2(lat.x);
            }
        }
    }
    if let Some(tf) = thorax {
        for (s, &(sh, el, _)) in arms.iter().enumerate() {
            if let Some(u) = (p[el] - p[sh]).try_normalize() {
                a.shoulder_retroversion[s] = asin_clamped(-tf.local(u).z);
            }
        }
        if let Some(h) = (p[h36m::HEAD] - p[h36m::NECK]).try_normalize() {
            let d = tf.local(h);
            a.neck_flexion = sagittal_from_up(d);
            a.neck_lateral = asin_clamped(d.x);
        }
    }
    a
}

/// Names of the joints whose angular speed [`joint_angular_speeds`] reports, in order.
pub const SPEED_JOINTS: [&str; 11] = [
    "root",
    "chest",
    "neck",
    "right_hip",
    "right_knee",
    "left_hip",
    "left_knee",
    "right_shoulder",
    "right_elbow",
    "left_shoulder",
    "left_elbow",
];

/// Per-frame state from which joint angular speeds are differenced.
#[derive(Debug, Clone, Copy)]
pub struct JointState {
    pelvis: Option<BodyFrame>,
    /// Thorax orientation relative to the pelvis, as a body frame in pelvis coordinates.
    chest: Option<BodyFrame>,
    head_in_thorax: Option<DVec3>,
    thigh_in_pelvis: [Option<DVec3>; 2],
    upper_arm_in_thorax: [Option<DVec3>; 2],
    knee: [f64; 2],
    elbow: [f64; 2],
}

pub fn joint_state(p: &[DVec3; h36m::NUM_JOINTS]) -> JointState {
    let pelvis = pelvis_frame(p);
    let thorax = thorax_frame(p);
    let angles = joint_angles(p);
    let chest = match (pelvis, thorax) {
        (Some(pf), Some(tf)) => Some(BodyFrame {
            x: pf.local(tf.x),
            y: pf.local(tf.y),
            z: pf.local(tf.z),
        }),
        _ => None,
    };
    let local_dir = |f: Option<BodyFrame>, a: usize, b: usize| {
        f.and_then(|f| (p[b] - p[a]).try_normalize().map(|u| f.local(u)))
    };
    JointState {
        pelvis,
        chest,
        head_in_thorax: local_dir(thorax, h36m::NECK, h36m::HEAD),
        thigh_in_pelvis: [
            local_dir(pelvis, h36m::RHIP, h36m::RKNEE),
            local_dir(pelvis, h36m::LHIP, h36m::LKNEE),
        ],
        upper_arm_in_thorax: [
            local_dir(thorax, h36m::RSHOULDER, h36m::RELBOW),
            local_dir(thorax, h36m::LSHOULDER, h36m::LELBOW),
        ],
        // The unsigned knee angle: its rate is the hinge speed whatever the sign convention.
        knee: [
            angle_between(
                p[h36m::RKNEE] - p[h36m::RHIP],
                p[h36m::RANKLE] - p[h36m::RKNEE],
            ),
            angle_between(
                p[h36m::LKNEE] - p[h36m::LHIP],
                p[h36m::LANKLE] - p[h36m::LKNEE],
            ),
        ],
        elbow: angles.elbow_flexion,
    }
}

/// Angular speed of every joint of [`SPEED_JOINTS`] between two consecutive states, in rad/s
/// (`NaN` where the rotation is undefined in either frame). `dt` is the frame period in seconds.
pub fn joint_angular_speeds(a: &JointState, b: &JointState, dt: f64) -> [f64; 11] {
    let frame_speed = |x: Option<BodyFrame>, y: Option<BodyFrame>| match (x, y) {
        (Some(x), Some(y)) => x.angle_to(&y) / dt,
        _ => f64::NAN,
    };
    let dir_speed = |x: Option<DVec3>, y: Option<DVec3>| match (x, y) {
        (Some(x), Some(y)) => angle_between(x, y) / dt,
        _ => f64::NAN,
    };
    [
        frame_speed(a.pelvis, b.pelvis),
        frame_speed(a.chest, b.chest),
        dir_speed(a.head_in_thorax, b.head_in_thorax),
        dir_speed(a.thigh_in_pelvis[0], b.thigh_in_pelvis[0]),
        (b.knee[0] - a.knee[0]).abs() / dt,
        dir_speed(a.thigh_in_pelvis[1], b.thigh_in_pelvis[1]),
        (b.knee[1] - a.knee[1]).abs() / dt,
        dir_speed(a.upper_arm_in_thorax[0], b.upper_arm_in_thorax[0]),
        (b.elbow[0] - a.elbow[0]).abs() / dt,
        dir_speed(a.upper_arm_in_thorax[1], b.upper_arm_in_thorax[1]),
        (b.elbow[1] - a.elbow[1]).abs() / dt,
    ]
}

/// Joint angular speeds of a whole motion: `T - 1` rows of [`SPEED_JOINTS`] (rad/s).
pub fn motion_angular_speeds(motion: &Motion) -> Result<Vec<[f64; 11]>, EvalError> {
    check_h36m(motion, "joint angular speed", 2)?;
    let dt = 1.0 / motion.fps().get();
    let states: Vec<JointState> = (0..motion.num_frames())
        .map(|t| joint_state(&frame_vectors(motion, t)))
        .collect();
    Ok(states
        .windows(2)
        .map(|w| joint_angular_speeds(&w[0], &w[1], dt))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{motion_from, rest_pose};

    #[test]
    fn rest_pose_is_neutral() {
        let a = joint_angles(&rest_pose());
        for v in [
            a.knee_flexion[0],
            a.knee_flexion[1],
            a.hip_flexion[0],
            a.hip_abduction[1],
            a.chest_flexion,
            a.chest_twist,
            a.neck_flexion,
            a.neck_lateral,
        ] {
            assert!(v.abs() < 1e-6, "{a:?}");
        }
        // T-pose: straight arms pointing sideways, neither in front nor behind.
        assert!(a.elbow_flexion[0].abs() < 1e-6);
        assert!(a.shoulder_retroversion[1].abs() < 1e-6);
    }

    #[test]
    fn knee_bend_sign_follows_the_hinge() {
        let mut p = rest_pose();
        // Fold the right shank backwards (−z) by 60°: flexion +60°.
        let k = p[h36m::RKNEE];
        p[h36m::RANKLE] = k + DVec3::new(0.0, -0.42 * 0.5, -0.42 * 3f64.sqrt() / 2.0);
        // Fold the left shank forwards (+z) by 60°: a knee bending the wrong way, −60°.
        let k = p[h36m::LKNEE];
        p[h36m::LANKLE] = k + DVec3::new(0.0, -0.42 * 0.5, 0.42 * 3f64.sqrt() / 2.0);
        let a = joint_angles(&p);
        assert!((a.knee_flexion[0].to_degrees() - 60.0).abs() < 1e-6);
        assert!((a.knee_flexion[1].to_degrees() + 60.0).abs() < 1e-6);
    }

    #[test]
    fn hip_and_chest_angles() {
        let mut p = rest_pose();
        // Right thigh forward 90° (horizontal, pointing +z), shank hanging.
        let h = p[h36m::RHIP];
        p[h36m::RKNEE] = h + DVec3::new(0.0, 0.0, 0.42);
        p[h36m::RANKLE] = p[h36m::RKNEE] + DVec3::new(0.0, -0.42, 0.0);
        // Left thigh out sideways by 30°.
        let h = p[h36m::LHIP];
        let d = DVec3::new(30f64.to_radians().sin(), -30f64.to_radians().cos(), 0.0);
        p[h36m::LKNEE] = h + d * 0.42;
        p[h36m::LANKLE] = p[h36m::LKNEE] + d * 0.42;
        let a = joint_angles(&p);
        assert!((a.hip_flexion[0].to_degrees() - 90.0).abs() < 1e-6);
        assert!((a.hip_abduction[1].to_degrees() - 30.0).abs() < 1e-6);
        assert!((a.knee_flexion[0].to_degrees() - 90.0).abs() < 1e-6);
    }

    #[test]
    fn frozen_pose_has_zero_speed_and_rotation_speed_is_measured() {
        let p = rest_pose();
        let m = motion_from(&[p, p, p], 24.0);
        for row in motion_angular_speeds(&m).unwrap() {
            assert!(row.iter().all(|v| *v == 0.0), "{row:?}");
        }
        // Rotate the whole body about y by 10° per frame: the root turns at 240°/s, the
        // joints (relative rotations) do not move.
        let rot = |deg: f64| glam::DQuat::from_rotation_y(deg.to_radians());
        let frames: Vec<_> = (0..3)
            .map(|t| p.map(|v| rot(10.0 * t as f64) * v))
            .collect();
        let m = motion_from(&frames, 24.0);
        let s = motion_angular_speeds(&m).unwrap();
        assert!((s[0][0].to_degrees() - 240.0).abs() < 1e-3, "{:?}", s[0]);
        assert!(s[0][1..].iter().all(|v| v.abs() < 1e-3), "{:?}", s[0]);
    }

    #[test]
    fn rejects_wrong_skeleton_and_short_motion() {
        let m = motion_from(&[rest_pose()], 24.0);
        assert!(matches!(
            motion_angular_speeds(&m),
            Err(EvalError::TooShort { .. })
        ));
        let joint = |name: &str, parent| choreo_motion::Joint {
            name: name.into(),
            parent,
            offset: [0.0, 0.1, 0.0],
        };
        let sk =
            choreo_motion::Skeleton::new(vec![joint("root", None), joint("tip", Some(0))]).unwrap();
        let two = choreo_motion::Motion::new(
            choreo_motion::Fps::new(24.0).unwrap(),
            sk,
            vec![[0.0; 3]; 6],
        )
        .unwrap();
        let e = crate::plausibility::authenticity(&two).unwrap_err();
        assert!(e.to_string().contains("17-joint"), "{e}");
        assert!(crate::bas::bas_fact(&two, &[1.0]).is_err());
        assert!(crate::kinetic::kinetic_features(&two).is_err());
        assert!(crate::pfc::pfc_sequence(&two).is_err());
    }
}
