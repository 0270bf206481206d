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
//! So the knees may only fold backwards (flexion 0..180°; 15° of hyperextension is tolerated
//! because captured or lifted positions put a straight knee a few degrees either side of 0:
//! the real clips reach −12.7°), and
//! the elbows 0..180°, which an unsigned angle from positions always satisfies (the sign needs
//! the humerus twist, which 17 positions do not observe). The spherical joints carry no limit in
//! the URDF (pybullet treats them as ±π per axis), so their rows are the normal human range of
//! motion (AAOS clinical values) widened for dance, and checked to accept every frame of the real
//! DeepMimic and CMU clips in `.data` (`tests/real_mocap.rs`).
//!
//! # Angular-speed limits
//! The largest joint angular speed a real performer reaches, measured on the real mocap in
//! `.data` (15 DeepMimic clips incl. backflip, spin-kick, cartwheel and two dances, 3 CMU BVH
//! clips), retargeted to H36M and resampled to 24 fps: 1.5 × the 99.9th percentile (see
//! [`ANGULAR_SPEED_LIMITS`]). `cargo run -p choreo-eval --example mocap_ranges` prints the
//! percentiles and maxima of every rotation and speed, and each clip's scores.

use crate::joint_angles::JointAngles;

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

const URDF_KNEE: &str = "humanoid.urdf revolute knee [-3.14, 0] rad, -15 deg noise tolerance";
const ROM: &str = "spherical in humanoid.urdf (no limit): AAOS range widened for dance";

/// The rotation limits of the humanoid (see the module docs for their derivation).
pub const ROTATION_LIMITS: [RotationLimit; 15] = [
    RotationLimit {
        name: "right knee flexion",
        rotation: Rotation::KneeFlexion(0),
        min_deg: -15.0,
        max_deg: 180.0,
        source: URDF_KNEE,
    },
    RotationLimit {
        name: "left knee flexion",
        rotation: Rotation::KneeFlexion(1),
        min_deg: -15.0,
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

/// The largest realistic angular speed of each joint of [`crate::joint_angles::SPEED_JOINTS`], rad/s.
///
/// Rule: 1.5 × the 99.9th percentile over all frames of the real clips (left and right pooled
/// by taking the larger side), rounded up to 0.5 rad/s. Measured p99.9 (rad/s): root 10.26,
/// chest 8.64, neck 7.78, hips 11.42 / 10.04, knees 14.16 / 12.11, shoulders 16.70 / 15.79,
/// elbows 22.04 / 18.48. The maxima are much higher (root 42.6 in a spin, left elbow 56.9 in a
/// CMU capture glitch) and are deliberately not used: a limit that admits glitches would not
/// catch twitching either.
pub const ANGULAR_SPEED_LIMITS: [f64; 11] = [
    15.5, // root
    13.0, // chest
    12.0, // neck
    17.5, // right hip
    21.5, // right knee
    17.5, // left hip
    21.5, // left knee
    25.5, // right shoulder
    33.5, // right elbow
    25.5, // left shoulder
    33.5, // left elbow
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
