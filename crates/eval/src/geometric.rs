//! The 32 geometric (Müller-style relational) features of the AIST++ protocol (Müller et al.
//! 2005 "Efficient content-based retrieval of motion capture data"; the list of
//! `extract_manual_features` in FACT/Bailando/EDGE), adapted to the 17-joint H36M skeleton.
//!
//! Each feature is a boolean relation per frame (a joint moving faster than a threshold along a
//! direction, lying in front of a plane, an angle inside a range); the sequence feature is the
//! fraction of frames 1..T in which it holds. Thresholds are in the reference's body units:
//! humerus length `hl` = 0.2568 m, shoulder width `sw` = 0.3908 m, hip width `hw` = 0.1192 m
//! (the reference's generic SMPL values), velocities in m/s (the reference divides per-frame
//! displacements by 1/60 s; here by the motion's frame period).
//!
//! Joint mapping SMPL → H36M: root → hip, belly → spine, chest → thorax, neck → neck/nose,
//! shoulders/elbows/wrists/hips/knees/ankles → the same-named joints; H36M has no toes, so
//! `ltoes`/`rtoes` (which only span the leg planes of features 15 and 16) become the ankles
//! of the same side. The oracle is `tools/oracles/eval_features.py`.

use choreo_motion::{Motion, h36m};
use glam::DVec3;

use crate::EvalError;
use crate::joint_angles::{check_h36m, frame_vectors};

pub const GEOMETRIC_DIMS: usize = 32;

// Distances between the reference's GENERIC_HUMERUS / GENERIC_SHOULDER / GENERIC_HIP point
// pairs (SMPL rest pose, metres), evaluated in f64.
const HL: f64 = 0.256_838_109_211_520_7;
const SW: f64 = 0.390_848_358_549_455_27;
const HW: f64 = 0.119_247_065_868_862_04;

/// A point a feature refers to: a joint or one of the reference's virtual points.
#[derive(Clone, Copy)]
enum P {
    J(usize),
    Zero,
    YUnit,
    MinusYUnit,
    /// (0, lowest joint height of the frame, 0).
    YMin,
}

use P::J;
const ROOT: P = J(h36m::HIP);
const LHIP: P = J(h36m::LHIP);
const RHIP: P = J(h36m::RHIP);
const BELLY: P = J(h36m::SPINE);
const CHEST: P = J(h36m::THORAX);
const NECK: P = J(h36m::NECK);
const LSH: P = J(h36m::LSHOULDER);
const RSH: P = J(h36m::RSHOULDER);
const LEL: P = J(h36m::LELBOW);
const REL: P = J(h36m::RELBOW);
const LWR: P = J(h36m::LWRIST);
const RWR: P = J(h36m::RWRIST);
const LKN: P = J(h36m::LKNEE);
const RKN: P = J(h36m::RKNEE);
const LAN: P = J(h36m::LANKLE);
const RAN: P = J(h36m::RANKLE);
const LTOES: P = LAN;
const RTOES: P = RAN;

enum F {
    /// Velocity of p relative to j1, along j1 → j2, above threshold (m/s). `p` is the
    /// reference's *third* argument: its `f_move(j1, j2, j3, j4)` passes j3, not j4, to
    /// `velocity_direction_above_threshold`, so features 5, 6 and 10 measure the chest and the
    /// right wrist; kept as is so scores stay comparable with published AIST++ numbers.
    Move(P, P, P, f64),
    /// Velocity of p relative to j1, along the normal (j3 − j1) × (j2 − j1), above threshold.
    NMove(P, P, P, P, f64),
    /// Signed distance of p from the plane through a, b, c (normal (c − a) × (b − a)).
    Plane(P, P, P, P, f64),
    /// Distance of p − a along the direction n1 → n2.
    NPlane(P, P, P, P, f64),
    /// Angle between j1 → j2 and k1 → k2 inside (lo, hi) degrees.
    Angle(P, P, P, P, f64, f64),
    /// Speed of a joint above threshold.
    Fast(P, f64),
}

/// The reference list, in order (feature index = position).
const FEATURES: [F; GEOMETRIC_DIMS] = [
    F::NMove(NECK, RHIP, LHIP, RWR, 1.8 * HL),
    F::NMove(NECK, LHIP, RHIP, LWR, 1.8 * HL),
    F::NPlane(CHEST, NECK, NECK, RWR, 0.2 * HL),
    F::NPlane(CHEST, NECK, NECK, LWR, 0.2 * HL),
    F::Move(BELLY, CHEST, CHEST, 1.8 * HL),
    F::Move(BELLY, CHEST, CHEST, 1.8 * HL),
    F::Angle(REL, RSH, REL, RWR, 0.0, 110.0),
    F::Angle(LEL, LSH, LEL, LWR, 0.0, 110.0),
    F::NPlane(LSH, RSH, LWR, RWR, 2.5 * SW),
    F::Move(LWR, RWR, RWR, 1.4 * HL),
    F::Move(RWR, ROOT, LWR, 1.4 * HL),
    F::Move(LWR, ROOT, RWR, 1.4 * HL),
    F::Fast(RWR, 2.5 * HL),
    F::Fast(LWR, 2.5 * HL),
    F::Plane(ROOT, LHIP, LTOES, RAN, 0.38 * HL),
    F::Plane(ROOT, RHIP, RTOES, LAN, 0.38 * HL),
    F::NPlane(P::Zero, P::YUnit, P::YMin, RAN, 1.2 * HL),
    F::NPlane(P::Zero, P::YUnit, P::YMin, LAN, 1.2 * HL),
    F::NPlane(LHIP, RHIP, LAN, RAN, 2.1 * HW),
    F::Angle(RKN, RHIP, RKN, RAN, 0.0, 110.0),
    F::Angle(LKN, LHIP, LKN, LAN, 0.0, 110.0),
    F::Fast(RAN, 2.5 * HL),
    F::Fast(LAN, 2.5 * HL),
    F::Angle(NECK, ROOT, RSH, REL, 25.0, 180.0),
    F::Angle(NECK, ROOT, LSH, LEL, 25.0, 180.0),
    F::Angle(NECK, ROOT, RHIP, RKN, 50.0, 180.0),
    F::Angle(NECK, ROOT, LHIP, LKN, 50.0, 180.0),
    F::Plane(RAN, NECK, LAN, ROOT, 0.5 * HL),
    F::Angle(NECK, ROOT, P::Zero, P::YUnit, 70.0, 110.0),
    F::NPlane(P::Zero, P::MinusYUnit, P::YMin, RWR, -1.2 * HL),
    F::NPlane(P::Zero, P::MinusYUnit, P::YMin, LWR, -1.2 * HL),
    F::Fast(ROOT, 2.3 * HL),
];

struct Frame {
    p: [DVec3; h36m::NUM_JOINTS],
    y_min: f64,
}

impl Frame {
    fn get(&self, p: P) -> DVec3 {
        match p {
            J(j) => self.p[j],
            P::Zero => DVec3::ZERO,
            P::YUnit => DVec3::Y,
            P::MinusYUnit => DVec3::NEG_Y,
            P::YMin => DVec3::new(0.0, self.y_min, 0.0),
        }
    }
}

fn velocity_along(cur: &Frame, prev: &Frame, j1: P, p: P, dir: DVec3, fps: f64, thr: f64) -> bool {
    let len = dir.length();
    if len == 0.0 {
        return false;
    }
    let v = (cur.get(p) - cur.get(j1)) - (prev.get(p) - prev.get(j1));
    v.dot(dir) / len * fps > thr
}

fn evaluate(f: &F, cur: &Frame, prev: &Frame, fps: f64) -> bool {
    match *f {
        F::Move(j1, j2, p, thr) => {
            velocity_along(cur, prev, j1, p, cur.get(j2) - cur.get(j1), fps, thr)
        }
        F::NMove(j1, j2, j3, p, thr) => {
            let n = (cur.get(j3) - cur.get(j1)).cross(cur.get(j2) - cur.get(j1));
            velocity_along(cur, prev, j1, p, n, fps, thr)
        }
        F::Plane(a, b, c, p, thr) => {
            let a = cur.get(a);
            let n = (cur.get(c) - a).cross(cur.get(b) - a);
            let len = n.length();
            len > 0.0 && n.dot(cur.get(p) - a) / len > thr
        }
        F::NPlane(n1, n2, a, p, thr) => {
            let n = cur.get(n2) - cur.get(n1);
            let len = n.length();
            len > 0.0 && n.dot(cur.get(p) - cur.get(a)) / len > thr
        }
        F::Angle(j1, j2, k1, k2, lo, hi) => {
            let j = cur.get(j2) - cur.get(j1);
            let k = cur.get(k2) - cur.get(k1);
            let denom = j.length() * k.length();
            if denom == 0.0 {
                return false;
            }
            let ang = (j.dot(k) / denom).clamp(-1.0, 1.0).acos().to_degrees();
            lo < ang && ang < hi
        }
        F::Fast(p, thr) => (cur.get(p) - prev.get(p)).length() * fps > thr,
    }
}

/// The 32 geometric features (fractions of frames, in [0, 1]) of an H36M motion (≥ 2 frames).
pub fn geometric_features(motion: &Motion) -> Result<Vec<f64>, EvalError> {
    check_h36m(motion, "geometric features", 2)?;
    let fps = motion.fps().get();
    let frame = |t: usize| {
        let p = frame_vectors(motion, t);
        let y_min = p.iter().map(|v| v.y).fold(f64::INFINITY, f64::min);
        Frame { p, y_min }
    };
    let mut counts = [0usize; GEOMETRIC_DIMS];
    let mut prev = frame(0);
    for t in 1..motion.num_frames() {
        let cur = frame(t);
        for (c, f) in counts.iter_mut().zip(FEATURES.iter()) {
            *c += usize::from(evaluate(f, &cur, &prev, fps));
        }
        prev = cur;
    }
    let n = (motion.num_frames() - 1) as f64;
    Ok(counts.iter().map(|&c| c as f64 / n).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{motion_from, rest_pose};

    #[test]
    fn standing_still_in_t_pose() {
        let m = motion_from(&vec![rest_pose(); 10], 24.0);
        let g = geometric_features(&m).unwrap();
        assert_eq!(g.len(), GEOMETRIC_DIMS);
        // Straight elbows and knees: the angle at the joint between its two bones is 180°,
        // outside the (0, 110)° "bent" range.
        for i in [6, 7, 19, 20] {
            assert_eq!(g[i], 0.0, "feature {i}");
        }
        // Arms horizontal: the upper arm is 90° from the spine (inside 25..180).
        assert_eq!(g[23], 1.0);
        assert_eq!(g[24], 1.0);
        // The torso is upright, so "torso near horizontal" (70..110° from up) is off.
        assert_eq!(g[28], 0.0);
        // Nothing moves.
        for i in [0, 1, 4, 5, 9, 10, 11, 12, 13, 21, 22, 31] {
            assert_eq!(g[i], 0.0, "feature {i}");
        }
    }

    #[test]
    fn fast_root_is_detected() {
        let p = rest_pose();
        // 2 m/s forward is above 2.3 hl ≈ 0.59 m/s.
        let f: Vec<_> = (0..10)
            .map(|t| p.map(|v| v + DVec3::new(0.0, 0.0, 2.0 * t as f64 / 24.0)))
            .collect();
        let g = geometric_features(&motion_from(&f, 24.0)).unwrap();
        assert_eq!(g[31], 1.0);
        assert_eq!(g[12], 1.0);
    }
}
