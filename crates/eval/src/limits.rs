//! The humanoid's joint limits, in one place: rotation limits (Authenticity) and angular-speed
//! limits (Coherence).
//!
//! # Rotation limits
//! Derived from the DeepMimic humanoid that the paper's Bullet check uses,
//! `pybullet_data/humanoid/humanoid.urdf` (fetched to `.data/deepmimic/humanoid.urdf` by
//! `scripts/fetch-test-data`; a test re-reads it and checks the hinge rows below). That URDF
//! bounds only its revolute joints:
//!
//! | URDF joint | type | `<limit>` (rad) | about |
//! |---|---|---|---|
//! | `right_knee`, `left_knee` | revolute | lower −3.14, upper 0 | lateral axis (z) |
//! | `right_elbow`, `left_elbow` | revolute | lower 0, upper 3.14 | lateral axis (z) |
//! | `chest`, `neck`, `*_hip`, `*_ankle`, `*_shoulder` | spherical | none | — |
//!
//! So the knees may only fold backwards (flexion 0..180°; 10° of hyperextension is tolerated
//! because lifted or captured positions put a straight knee a few degrees either side of 0), and
//! the elbows 0..180°, which an unsigned angle from positions always satisfies (the sign needs
//! the humerus twist, which 17 positions do not observe). The spherical joints carry no limit in
//! the URDF (pybullet treats them as ±π per axis), so their rows are the normal human range of
//! motion (AAOS clinical values) widened for dance, and checked to accept every frame of the real
//! DeepMimic and CMU clips in `.data` (`tests/real_mocap.rs`).
//!
//! # Angular-speed limits
//! The largest joint angular speed a real performer reaches, measured on the real mocap in
//! `.data` (15 DeepMimic clips incl. backflip, spin-kick, cartwheel and two dances, 3 CMU BVH
//! clips), retargeted to H36M and resampled to 24 fps, then widened by 25 %:
//! `cargo run -p choreo-eval --example mocap_ranges` prints the per-joint maxima and 99.9th
//! percentiles these rows were taken from.

use crate::kinematics::JointAngles;

/// Which recovered rotation a [`RotationLimit`] bounds (`side` 0 = right, 1 = left).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rotation {
    KneeFlexion(usize),
    ElbowFlexion(usize),
    HipFlexion(usize),
    HipAbduction(usize),
    ShoulderRetroversion(usize),
    ChestFlexion,
    ChestLateral,
    ChestTwist,
    NeckFlexion,
    NeckLateral,
}

impl Rotation {
    /// The angle (radians) of this rotation in `a`; `NaN` when undefined for the pose.
    pub fn value(self, a: &JointAngles) -> f64 {
        let side = |v: &[f64; 2], s: usize| v.get(s).copied().unwrap_or(f64::NAN);
        match self {
            Rotation::KneeFlexion(s) => side(&a.knee_flexion, s),
            Rotation::ElbowFlexion(s) => side(&a.elbow_flexion, s),
            Rotation::HipFlexion(s) => side(&a.hip_flexion, s),
            Rotation::HipAbduction(s) => side(&a.hip_abduction, s),
            Rotation::ShoulderRetroversion(s) => side(&a.shoulder_retroversion, s),
            Rotation::ChestFlexion => a.chest_flexion,
            Rotation::ChestLateral => a.chest_lateral,
            Rotation::ChestTwist => a.chest_twist,
            Rotation::NeckFlexion => a.neck_flexion,
            Rotation::NeckLateral => a.neck_lateral,
        }
    }
}

/// One row of the rotation-limit table (degrees).
#[derive(Debug, Clone, Copy)]
pub struct RotationLimit {
    pub name: &'static str,
    pub rotation: Rotation,
    pub min_deg: f64,
    pub max_deg: f64,
    pub source: &'static str,
}

const URDF_KNEE: &str = "humanoid.urdf revolute knee [-3.14, 0] rad, -10 deg noise tolerance";
const ROM: &str = "spherical in humanoid.urdf (no limit): AAOS range widened for dance";

/// The rotation limits of the humanoid (see the module docs for their derivation).
pub const ROTATION_LIMITS: [RotationLimit; 15] = [
    RotationLimit {
        name: "right knee flexion",
        rotation: Rotation::KneeFlexion(0),
        min_deg: -10.0,
        max_deg: 180.0,
        source: URDF_KNEE,
    },
    RotationLimit {
        name: "left knee flexion",
        rotation: Rotation::KneeFlexion(1),
        min_deg: -10.0,
        max_deg: 180.0,
        source: URDF_KNEE,
    },
    RotationLimit {
        name: "right hip flexion",
        rotation: Rotation::HipFlexion(0),
        min_deg: -60.0,
        max_deg: 160.0,
        source: ROM,
    },
    RotationLimit {
        name: "left hip flexion",
        rotation: Rotation::HipFlexion(1),
        min_deg: -60.0,
        max_deg: 160.0,
        source: ROM,
    },
    RotationLimit {
        name: "right hip abduction",
        rotation: Rotation::HipAbduction(0),
        min_deg: -45.0,
        max_deg: 90.0,
        source: ROM,
    },
    RotationLimit {
        name: "left hip abduction",
        rotation: Rotation::HipAbduction(1),
        min_deg: -45.0,
        max_deg: 90.0,
        source: ROM,
    },
    RotationLimit {
        name: "right shoulder retroversion",
        rotation: Rotation::ShoulderRetroversion(0),
        min_deg: -90.0,
        max_deg: 75.0,
        source: ROM,
    },
    RotationLimit {
        name: "left shoulder retroversion",
        rotation: Rotation::ShoulderRetroversion(1),
        min_deg: -90.0,
        max_deg: 75.0,
        source: ROM,
    },
    RotationLimit {
        name: "chest flexion",
        rotation: Rotation::ChestFlexion,
        min_deg: -45.0,
        max_deg: 100.0,
        source: ROM,
    },
    RotationLimit {
        name: "chest lateral bend",
        rotation: Rotation::ChestLateral,
        min_deg: -50.0,
        max_deg: 50.0,
        source: ROM,
    },
    RotationLimit {
        name: "chest twist",
        rotation: Rotation::ChestTwist,
        min_deg: -70.0,
        max_deg: 70.0,
        source: ROM,
    },
    RotationLimit {
        name: "neck flexion",
        rotation: Rotation::NeckFlexion,
        min_deg: -80.0,
        max_deg: 90.0,
        source: ROM,
    },
    RotationLimit {
        name: "neck lateral bend",
        rotation: Rotation::NeckLateral,
        min_deg: -60.0,
        max_deg: 60.0,
        source: ROM,
    },
    // The elbows' URDF range [0, 3.14] rad; an unsigned angle from positions is always inside,
    // kept so the table states every URDF hinge.
    RotationLimit {
        name: "right elbow flexion",
        rotation: Rotation::ElbowFlexion(0),
        min_deg: 0.0,
        max_deg: 180.0,
        source: "humanoid.urdf revolute elbow [0, 3.14] rad",
    },
    RotationLimit {
        name: "left elbow flexion",
        rotation: Rotation::ElbowFlexion(1),
        min_deg: 0.0,
        max_deg: 180.0,
        source: "humanoid.urdf revolute elbow [0, 3.14] rad",
    },
];

/// The largest realistic angular speed of each joint of [`crate::kinematics::SPEED_JOINTS`], rad/s.
pub const ANGULAR_SPEED_LIMITS: [f64; 11] = [
    20.0, 20.0, 20.0, 20.0, 30.0, 20.0, 30.0, 25.0, 35.0, 25.0, 35.0,
];

impl RotationLimit {
    /// Whether `a` exceeds this limit (an undefined angle never does). A small slack absorbs the
    /// `f32` rounding of positions so that a joint exactly at a URDF bound is not flagged.
    pub fn violated(&self, a: &JointAngles) -> bool {
        let v = self.rotation.value(a).to_degrees();
        const SLACK_DEG: f64 = 1e-3;
        v < self.min_deg - SLACK_DEG || v > self.max_deg + SLACK_DEG
    }
}
