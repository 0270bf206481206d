//! Foot contacts of an H36M motion: when each foot (its ankle joint; H36M has no toes) rests on
//! the floor.
//!
//! A foot touches down when it is near the floor and, where the motion has a world path, slow;
//! it lifts off only when it is clearly higher or faster. The two thresholds per test
//! (hysteresis) keep a foot resting on the floor from flickering in and out of contact with the
//! noise of capture or sampling. A contact shorter than [`ContactParams::min_frames`] is dropped.
//!
//! The floor is the motion's own: a low quantile of the lower ankle's height over the clip, so a
//! capture whose floor is not at y = 0 is read correctly.
//!
//! [`foot_stats`] sums up what the contacts say about a dance:
//! * **foot skating**, m/s: the mean horizontal speed of an ankle over the frames it is on the
//!   floor by height alone ([`Speed::Ignore`]). A foot held still scores 0. Real dances are
//!   not 0: a foot brushing the floor while it swings counts too, and pivots turn on the spot;
//! * **root travel**, metres per minute: the pelvis's horizontal path length;
//! * **jumps** per minute: spans of at least [`MIN_FLIGHT_S`] with both ankles higher than
//!   [`JUMP_CLEARANCE_M`] above the floor. Rising onto the toes lifts an ankle by up to 10 cm
//!   (H36M has no toe joint), which is why the contact test's 7 cm is not used here.

use crate::h36m::{HIP, LANKLE, RANKLE};
use crate::{Motion, MotionError};

/// Thresholds of the contact test, in metres and metres per second.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactParams {
    /// A foot touches down when its ankle is at most this high above the floor...
    pub height_on: f32,
    /// ...and lifts off when it is higher than this.
    pub height_off: f32,
    /// A foot touches down only when its horizontal speed is at most this (ignored where the
    /// motion has no world path, see [`Speed::Ignore`])...
    pub speed_on: f32,
    /// ...and lifts off when it is faster than this.
    pub speed_off: f32,
    /// Contacts shorter than this many frames are dropped.
    pub min_frames: usize,
}

impl Default for ContactParams {
    /// Measured on the CMU, boxing and DeepMimic clips: a standing foot's ankle stays within
    /// 4 cm of the clip's floor and under 0.3 m/s; a stepping foot rises past 7 cm.
    fn default() -> Self {
        Self {
            height_on: 0.04,
            height_off: 0.07,
            speed_on: 0.3,
            speed_off: 0.6,
            min_frames: 2,
        }
    }
}

/// Whether the horizontal speed of a foot is part of the test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speed {
    /// The motion moves through the world (capture): a planted foot is also still.
    Use,
    /// The motion is root-relative on a fixed spot (a sampled dance before its path is
    /// inferred): every foot slides with the body, so only height counts.
    Ignore,
}

/// Per-frame contact flags of the two feet.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Contacts {
    pub left: Vec<bool>,
    pub right: Vec<bool>,
}

impl Contacts {
    pub fn len(&self) -> usize {
        self.left.len()
    }

    pub fn is_empty(&self) -> bool {
        self.left.is_empty()
    }

    /// The flags of one foot: `0` left, `1` right.
    pub fn foot(&self, foot: usize) -> &[bool] {
        if foot == 0 { &self.left } else { &self.right }
    }
}

/// The ankle joints, left then right, in the order [`Contacts::foot`] numbers them.
pub const FEET: [usize; 2] = [LANKLE, RANKLE];

/// The height of the floor under `motion`: the 5th percentile of the lower ankle's height.
pub fn floor_height(motion: &Motion) -> Result<f32, MotionError> {
    check_h36m(motion)?;
    let mut lows: Vec<f32> = motion
        .frames()
        .map(|f| f[LANKLE][1].min(f[RANKLE][1]))
        .collect();
    lows.sort_by(f32::total_cmp);
    Ok(lows[(lows.len() - 1) * 5 / 100])
}

/// Detects both feet's contacts (see the module docs).
pub fn detect(
    motion: &Motion,
    params: &ContactParams,
    speed: Speed,
) -> Result<Contacts, MotionError> {
    Ok(detect_above(motion, floor_height(motion)?, params, speed))
}

/// [`detect`] over a floor at height `floor` (from [`floor_height`], which checks the motion).
fn detect_above(motion: &Motion, floor: f32, params: &ContactParams, speed: Speed) -> Contacts {
    let fps = motion.fps().get() as f32;
    let n = motion.num_frames();
    let mut feet = [Vec::with_capacity(n), Vec::with_capacity(n)];
    for (flags, &joint) in feet.iter_mut().zip(&FEET) {
        let mut down = false;
        for t in 0..n {
            let height = motion.frame(t)[joint][1] - floor;
            let v = match speed {
                Speed::Ignore => 0.0,
                Speed::Use => horizontal_speed(motion, joint, t, fps),
            };
            down = if down {
                height <= params.height_off && v <= params.speed_off
            } else {
                height <= params.height_on && v <= params.speed_on
            };
            flags.push(down);
        }
        drop_short(flags, params.min_frames);
    }
    let [left, right] = feet;
    Contacts { left, right }
}

/// The shortest flight that counts as a jump, seconds (3 frames at 24 fps).
pub const MIN_FLIGHT_S: f64 = 0.125;

/// How high both ankles must be for a flight to count as a jump, metres.
pub const JUMP_CLEARANCE_M: f32 = 0.10;

/// What the contacts of one dance say (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootStats {
    pub foot_skating: f64,
    pub root_travel_per_min: f64,
    pub jumps_per_min: f64,
}

/// [`FootStats`] of one H36M motion with the default thresholds.
pub fn foot_stats(motion: &Motion) -> Result<FootStats, MotionError> {
    let floor = floor_height(motion)?;
    let contacts = detect_above(motion, floor, &ContactParams::default(), Speed::Ignore);
    let fps = motion.fps().get();
    let (mut sum, mut count) = (0.0f64, 0usize);
    for (foot, &joint) in FEET.iter().enumerate() {
        for (t, &down) in contacts.foot(foot).iter().enumerate() {
            if down {
                sum += f64::from(horizontal_speed(motion, joint, t, fps as f32));
                count += 1;
            }
        }
    }
    let minutes = (motion.num_frames() as f64 / fps / 60.0).max(f64::MIN_POSITIVE);
    // Travel happens between frames: n frames span n - 1 frame steps.
    let travel_minutes = (motion.num_frames().saturating_sub(1).max(1) as f64) / fps / 60.0;
    let mut travel = 0.0f64;
    for t in 1..motion.num_frames() {
        let (a, b) = (motion.frame(t - 1)[HIP], motion.frame(t)[HIP]);
        travel += f64::from((b[0] - a[0]).hypot(b[2] - a[2]));
    }
    let min_flight = (MIN_FLIGHT_S * fps).round().max(1.0) as usize;
    let flying: Vec<bool> = motion
        .frames()
        .map(|f| f[LANKLE][1].min(f[RANKLE][1]) - floor > JUMP_CLEARANCE_M)
        .collect();
    let jumps = spans(&flying)
        .iter()
        .filter(|s| s.len() >= min_flight)
        .count();
    Ok(FootStats {
        foot_skating: if count == 0 { 0.0 } else { sum / count as f64 },
        root_travel_per_min: travel / travel_minutes,
        jumps_per_min: jumps as f64 / minutes,
    })
}

/// Horizontal speed of `joint` at frame `t`, m/s, by central differences (one-sided at the ends).
pub fn horizontal_speed(motion: &Motion, joint: usize, t: usize, fps: f32) -> f32 {
    let n = motion.num_frames();
    if n < 2 {
        return 0.0;
    }
    let (a, b) = (t.saturating_sub(1), (t + 1).min(n - 1));
    let (p, q) = (motion.frame(a)[joint], motion.frame(b)[joint]);
    (q[0] - p[0]).hypot(q[2] - p[2]) * fps / (b - a) as f32
}

/// Clears runs of `true` shorter than `min` frames.
fn drop_short(flags: &mut [bool], min: usize) {
    for span in spans(flags) {
        if span.len() < min {
            flags[span].fill(false);
        }
    }
}

/// The half-open frame ranges over which `flags` is `true`.
pub fn spans(flags: &[bool]) -> Vec<std::ops::Range<usize>> {
    let mut out = Vec::new();
    let mut t = 0;
    while t < flags.len() {
        if flags[t] {
            let start = t;
            while t < flags.len() && flags[t] {
                t += 1;
            }
            out.push(start..t);
        } else {
            t += 1;
        }
    }
    out
}

fn check_h36m(motion: &Motion) -> Result<(), MotionError> {
    if !motion.skeleton().is_h36m() {
        return Err(MotionError::NotH36m {
            operation: "foot contact detection",
            joints: motion.num_joints(),
        });
    }
    if motion.num_frames() == 0 {
        return Err(MotionError::Empty);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Fps, Skeleton, h36m};

    /// A standing rest pose whose left ankle follows `heights` (metres above the right one).
    fn lifting(heights: &[f32]) -> Motion {
        let mut rest = vec![[0.0f32; 3]; h36m::NUM_JOINTS];
        for j in 0..h36m::NUM_JOINTS {
            let o = h36m::REST_OFFSETS[j];
            let b = h36m::PARENTS[j].map_or([0.0; 3], |q| rest[q]);
            rest[j] = [b[0] + o[0], b[1] + o[1], b[2] + o[2]];
        }
        let positions = heights
            .iter()
            .flat_map(|&h| {
                let mut f = rest.clone();
                f[LANKLE][1] += h;
                f
            })
            .collect();
        Motion::new(Fps::new(24.0).unwrap(), Skeleton::h36m(), positions).unwrap()
    }

    #[test]
    fn hysteresis_keeps_a_resting_foot_down_and_short_contacts_are_dropped() {
        // Up to 5 cm after touching down stays down (off at 7); 5 cm from the air stays up (on
        // at 4); a one-frame dip is dropped.
        let h = [0.0, 0.05, 0.0, 0.08, 0.05, 0.03, 0.03, 0.1, 0.02, 0.1];
        let c = detect(&lifting(&h), &ContactParams::default(), Speed::Ignore).unwrap();
        let want = [
            true, true, true, false, false, true, true, false, false, false,
        ];
        assert_eq!(c.left, want);
        assert!(c.right.iter().all(|&d| d));
        assert_eq!(spans(&c.left), vec![0..3, 5..7]);
    }

    #[test]
    fn a_standing_dancer_neither_skates_travels_nor_jumps() {
        let s = foot_stats(&lifting(&[0.0; 48])).unwrap();
        assert_eq!(
            (s.foot_skating, s.root_travel_per_min, s.jumps_per_min),
            (0.0, 0.0, 0.0)
        );
    }

    #[test]
    fn sliding_the_whole_body_is_travel_with_skating_at_the_slide_speed() {
        let m = lifting(&[0.0; 48]);
        let j = m.num_joints();
        let mut pos = m.positions().to_vec();
        for (i, p) in pos.iter_mut().enumerate() {
            p[0] += 0.5 * (i / j) as f32 / 24.0; // 0.5 m/s along x: 30 m per minute
        }
        let s = foot_stats(&Motion::new(m.fps(), m.skeleton().clone(), pos).unwrap()).unwrap();
        assert!((s.foot_skating - 0.5).abs() < 1e-3, "{s:?}");
        assert!((s.root_travel_per_min - 30.0).abs() < 0.05, "{s:?}");
    }

    #[test]
    fn a_jump_counts_once_and_a_raised_foot_does_not() {
        let m = lifting(&[0.0; 60]);
        let j = m.num_joints();
        let mut pos = m.positions().to_vec();
        for t in 20..28 {
            // The whole body 30 cm up: both feet off the floor for 8 frames.
            pos[t * j..(t + 1) * j].iter_mut().for_each(|p| p[1] += 0.3);
        }
        for t in 40..50 {
            pos[t * j + LANKLE][1] += 0.3; // one foot up, the other planted
        }
        let s = foot_stats(&Motion::new(m.fps(), m.skeleton().clone(), pos).unwrap()).unwrap();
        let minutes = 60.0 / 24.0 / 60.0;
        assert!((s.jumps_per_min - 1.0 / minutes).abs() < 1e-9, "{s:?}");
    }

    #[test]
    fn a_sliding_foot_is_planted_by_height_but_not_when_speed_counts() {
        let m = lifting(&[0.0; 12]);
        let j = m.num_joints();
        let mut pos = m.positions().to_vec();
        for t in 0..12 {
            pos[t * j + LANKLE][0] += 0.05 * t as f32; // 1.2 m/s sideways
        }
        let m = Motion::new(m.fps(), m.skeleton().clone(), pos).unwrap();
        let p = ContactParams::default();
        assert!(
            detect(&m, &p, Speed::Ignore)
                .unwrap()
                .left
                .iter()
                .all(|&d| d)
        );
        assert!(detect(&m, &p, Speed::Use).unwrap().left.iter().all(|&d| !d));
        let empty = Motion::new(m.fps(), Skeleton::h36m(), vec![]).unwrap();
        assert!(matches!(
            detect(&empty, &p, Speed::Ignore),
            Err(MotionError::Empty)
        ));
    }
}
