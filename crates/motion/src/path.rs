//! The global path of a dance sampled on one spot, inferred from its feet, feet that stay
//! planted, and jumps that keep their flight.
//!
//! The model predicts joints relative to the root, so a sampled dance has no horizontal root
//! motion: when the body sways over a standing foot, that foot slides instead. A foot on the
//! floor does not slide on a real floor, so the body must be moving over it; [`anchor_path`]
//! moves the root by exactly what keeps the planted feet still:
//!
//! * each frame step, the root moves by minus the mean horizontal step (relative to the root)
//!   of the feet planted in both frames. With one foot planted it does not move at all;
//! * with neither foot planted (a hop, or a sample that lifts both feet), the root keeps its
//!   last velocity, fading by [`PathParams::flight_fade`] per frame;
//! * with both feet planted and moving apart, neither can be still by moving the root alone;
//!   each planted foot is then held at its mean position over its contact by two-bone inverse
//!   kinematics (hip fixed, knee in the leg's own bending plane, bone lengths kept), blended in
//!   and out over [`PathParams::blend_frames`] frames around the contact.
//!
//! [`keep_flight`] does the vertical part: a root height set from the floor under the lowest
//! joint never leaves the floor, so a fast take-off is continued on a parabola under gravity.
//!
//! The same inference on captured mocap, whose root path is known, measures it: see
//! [`trajectory_error`].

use glam::Vec3;

use crate::contact::{self, ContactParams, Contacts, FEET, Speed};
use crate::h36m::{HIP, LHIP, LKNEE, RHIP, RKNEE};
use crate::{Motion, MotionError};

/// Settings of [`anchor_path`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathParams {
    pub contacts: ContactParams,
    /// The fraction of its velocity the root keeps per frame while no foot is planted.
    pub flight_fade: f32,
    /// Frames over which a foot lock blends in before a contact and out after it.
    pub blend_frames: usize,
    /// The root stays within this distance of where it starts, metres (infinite: anywhere).
    /// An excursion r becomes R tanh(r / R): unchanged while short, never past R, so nearby
    /// dancers cannot meet; the feet are locked after this, on the path as limited.
    pub radius_m: f32,
}

impl Default for PathParams {
    fn default() -> Self {
        Self {
            contacts: ContactParams::default(),
            flight_fade: 0.8,
            blend_frames: 3,
            radius_m: f32::INFINITY,
        }
    }
}

/// What [`anchor_path`] did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PathInfo {
    /// Horizontal distance the root travelled, metres.
    pub travel_m: f32,
    /// The largest horizontal distance of the root from where it started, metres.
    pub max_excursion_m: f32,
    /// Frames in which a foot was held by inverse kinematics.
    pub locked_frames: usize,
}

/// `motion` (H36M) with its root moved along the path its planted feet imply and those feet
/// held still (see the module docs). The first frame keeps its place; heights are unchanged.
pub fn anchor_path(
    motion: &Motion,
    params: &PathParams,
) -> Result<(Motion, PathInfo), MotionError> {
    let contacts = contact::detect(motion, &params.contacts, Speed::Ignore)?;
    let mut root = inferred_root(motion, &contacts, params.flight_fade);
    leash(&mut root, params.radius_m);
    let n = motion.num_frames();
    let joints = motion.num_joints();
    let mut positions = motion.positions().to_vec();
    let mut info = PathInfo::default();
    for t in 0..n {
        let old = motion.frame(t)[HIP];
        let (dx, dz) = (root[t][0] - old[0], root[t][1] - old[2]);
        for p in &mut positions[t * joints..(t + 1) * joints] {
            p[0] += dx;
            p[2] += dz;
        }
        if t > 0 {
            info.travel_m += (root[t][0] - root[t - 1][0]).hypot(root[t][1] - root[t - 1][1]);
        }
        info.max_excursion_m = info
            .max_excursion_m
            .max((root[t][0] - root[0][0]).hypot(root[t][1] - root[0][1]));
    }
    info.locked_frames = lock_feet(&mut positions, joints, &contacts, params.blend_frames);
    let moved = Motion::new(motion.fps(), motion.skeleton().clone(), positions)?;
    Ok((moved, info))
}

/// The root's horizontal path `[x, z]` per frame that keeps planted feet still.
fn inferred_root(motion: &Motion, contacts: &Contacts, flight_fade: f32) -> Vec<[f32; 2]> {
    let n = motion.num_frames();
    let rel = |t: usize, joint: usize| {
        let (f, r) = (motion.frame(t)[joint], motion.frame(t)[HIP]);
        [f[0] - r[0], f[2] - r[2]]
    };
    let start = motion.frame(0)[HIP];
    let mut root = vec![[start[0], start[2]]; n];
    let mut velocity = [0.0f32; 2];
    for t in 1..n {
        let mut step = [0.0f32; 2];
        let mut planted = 0.0f32;
        for (foot, &joint) in FEET.iter().enumerate() {
            let flags = contacts.foot(foot);
            if flags[t - 1] && flags[t] {
                let (a, b) = (rel(t - 1, joint), rel(t, joint));
                step[0] -= b[0] - a[0];
                step[1] -= b[1] - a[1];
                planted += 1.0;
            }
        }
        velocity = if planted > 0.0 {
            [step[0] / planted, step[1] / planted]
        } else {
            [velocity[0] * flight_fade, velocity[1] * flight_fade]
        };
        root[t] = [root[t - 1][0] + velocity[0], root[t - 1][1] + velocity[1]];
    }
    root
}

/// Pulls every point of `root` to within `radius` of its first point (see
/// [`PathParams::radius_m`]).
fn leash(root: &mut [[f32; 2]], radius: f32) {
    let Some(&start) = root.first() else { return };
    if radius.is_nan() || radius == f32::INFINITY {
        return;
    }
    for p in root.iter_mut() {
        let (dx, dz) = (p[0] - start[0], p[1] - start[1]);
        let r = dx.hypot(dz);
        if r > 1e-9 {
            let k = if radius > 0.0 {
                radius * (r / radius).tanh() / r
            } else {
                0.0
            };
            *p = [start[0] + dx * k, start[1] + dz * k];
        }
    }
}

/// Holds each planted foot at its mean horizontal position over its contact; returns the number
/// of (foot, frame) pairs touched.
fn lock_feet(
    positions: &mut [[f32; 3]],
    joints: usize,
    contacts: &Contacts,
    blend: usize,
) -> usize {
    let n = contacts.len();
    let mut touched = 0;
    for (foot, &ankle) in FEET.iter().enumerate() {
        let (hip, knee) = if foot == 0 {
            (LHIP, LKNEE)
        } else {
            (RHIP, RKNEE)
        };
        // Per frame: the lock target and its weight (1 inside a contact, fading outside).
        let mut target: Vec<Option<([f32; 2], f32)>> = vec![None; n];
        for span in contact::spans(contacts.foot(foot)) {
            let len = span.len() as f32;
            let mut mean = [0.0f32; 2];
            for t in span.clone() {
                let a = positions[t * joints + ankle];
                mean[0] += a[0] / len;
                mean[1] += a[2] / len;
            }
            let lo = span.start.saturating_sub(blend);
            let hi = (span.end + blend).min(n);
            for (t, slot) in target.iter_mut().enumerate().take(hi).skip(lo) {
                let w = if span.contains(&t) {
                    1.0
                } else {
                    let gap = if t < span.start {
                        span.start - t
                    } else {
                        t + 1 - span.end
                    };
                    1.0 - gap as f32 / (blend + 1) as f32
                };
                if slot.is_none_or(|(_, old)| w > old) {
                    *slot = Some((mean, w));
                }
            }
        }
        for (t, slot) in target.iter().enumerate() {
            let Some((goal, w)) = *slot else { continue };
            let frame = &mut positions[t * joints..(t + 1) * joints];
            let a = Vec3::from_array(frame[ankle]);
            let want = Vec3::new(a.x + (goal[0] - a.x) * w, a.y, a.z + (goal[1] - a.z) * w);
            let across = Vec3::from_array(frame[LHIP]) - Vec3::from_array(frame[RHIP]);
            let forward = Vec3::new(-across.z, 0.0, across.x);
            let h = Vec3::from_array(frame[hip]);
            let (mut k, a) = two_bone_ik(h, Vec3::from_array(frame[knee]), a, want, forward);
            // The knee is a hinge: never leave it bent backwards (as the rigid fit does not).
            if let Some(left) = across.try_normalize()
                && let Some(turned) = crate::rigid::knee_turned_forward(h, k, a, left)
            {
                k = turned;
            }
            frame[knee] = k.to_array();
            frame[ankle] = a.to_array();
            touched += 1;
        }
    }
    touched
}

/// Places knee and ankle so the ankle reaches `goal` (or as near as the leg allows) with the
/// thigh and shin keeping their lengths and the knee staying in the leg's current bending plane
/// (a straight leg bends towards `forward`).
fn two_bone_ik(hip: Vec3, knee: Vec3, ankle: Vec3, goal: Vec3, forward: Vec3) -> (Vec3, Vec3) {
    let (thigh, shin) = (knee.distance(hip), ankle.distance(knee));
    let Some(dir) = (goal - hip).try_normalize() else {
        return (knee, ankle);
    };
    // Never folded past the rigid fit's limit, never quite straight.
    let fold = crate::rigid::MAX_FLEXION_DEG.to_radians();
    let shortest = (thigh * thigh + shin * shin + 2.0 * thigh * shin * fold.cos())
        .max(0.0)
        .sqrt();
    let reach = (goal - hip).length().clamp(
        shortest.max((thigh - shin).abs() + 1e-4),
        thigh + shin - 1e-4,
    );
    // The knee's side of the hip-goal line: where it points now, else forwards.
    let off_line = |v: Vec3| (v - dir * v.dot(dir)).try_normalize();
    let pole = off_line(knee - hip)
        .or_else(|| off_line(forward))
        .unwrap_or(Vec3::X);
    let cos =
        ((thigh * thigh + reach * reach - shin * shin) / (2.0 * thigh * reach)).clamp(-1.0, 1.0);
    let sin = (1.0 - cos * cos).max(0.0).sqrt();
    let knee = hip + dir * (thigh * cos) + pole * (thigh * sin);
    (knee, hip + dir * reach)
}

/// Gravity, m/s².
pub const GRAVITY: f32 = 9.81;

/// The slowest upward root speed, m/s, that takes off into a flight in [`keep_flight`]: a
/// launch at 0.5 m/s peaks 1.3 cm up.
pub const MIN_TAKEOFF_M_PER_S: f32 = 0.5;

/// `motion` with its jumps kept in the air. A root height set from the floor under the lowest
/// joint drops as soon as the legs tuck in the air, so a sampled jump never leaves the floor.
/// Once the root rises at [`MIN_TAKEOFF_M_PER_S`] or faster and the floor would then pull it
/// down faster than gravity can (feet push, they cannot pull), the pelvis (standing in for the
/// centre of mass) flies instead: up from the take-off on a parabola and down onto the floor
/// wherever the floor height meets it again. A body that drops from rest is left alone, even
/// faster than free fall: holding it in the air would make it float. Nothing is lowered.
/// Returns the motion and the frames it lifted.
pub fn keep_flight(motion: &Motion) -> Result<(Motion, usize), MotionError> {
    let n = motion.num_frames();
    let joints = motion.num_joints();
    let dt = 1.0 / motion.fps().get() as f32;
    let fall = GRAVITY * dt * dt;
    let takeoff = MIN_TAKEOFF_M_PER_S * dt;
    let mut height: Vec<f32> = motion.frames().map(|f| f[HIP][1]).collect();
    let (mut lifted, mut flying) = (0, false);
    for t in 2..n {
        let rise = height[t - 1] - height[t - 2];
        let free = height[t - 1] + rise - fall;
        flying = free > height[t] && (flying || rise >= takeoff);
        if flying {
            height[t] = free;
            lifted += 1;
        }
    }
    let mut positions = motion.positions().to_vec();
    for (t, frame) in positions.chunks_exact_mut(joints).enumerate() {
        let up = height[t] - motion.frame(t)[HIP][1];
        frame.iter_mut().for_each(|p| p[1] += up);
    }
    Ok((
        Motion::new(motion.fps(), motion.skeleton().clone(), positions)?,
        lifted,
    ))
}

/// The whole path of a dance sampled on one spot: its jumps kept in the air ([`keep_flight`]),
/// then its root anchored on the planted feet ([`anchor_path`]).
pub fn infer_path(motion: &Motion, params: &PathParams) -> Result<Motion, MotionError> {
    let (flown, _) = keep_flight(motion)?;
    Ok(anchor_path(&flown, params)?.0)
}

/// Root trajectory error of a path inference on captured motion whose root path is known.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryError {
    /// Mean horizontal distance between the inferred and the true root over the window, metres,
    /// after placing both at the same first-frame position.
    pub mean_m: f32,
    /// The same distance at the window's last frame, metres.
    pub final_m: f32,
}

/// How a root path is guessed from root-relative poses, for [`trajectory_error`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PathGuess {
    /// The root stays where it starts (today's sampled dances).
    Fixed,
    /// The root moves at a constant velocity, metres per second, along the body's facing
    /// direction (+z rotated by the pelvis's yaw) at the first frame of the window.
    ConstantVelocity { forward: f32, sideways: f32 },
    /// [`anchor_path`] with these settings.
    Anchored(PathParams),
}

/// Error of `guess` against `motion`'s own root path (H36M with world root motion), over
/// `window`-frame stretches starting every `window / 2` frames, averaged.
pub fn trajectory_error(
    motion: &Motion,
    guess: PathGuess,
    window: usize,
) -> Result<TrajectoryError, MotionError> {
    let n = motion.num_frames();
    let window = window.clamp(2, n.max(2));
    if n < 2 {
        return Err(MotionError::Empty);
    }
    let (mut mean, mut last, mut count) = (0.0f32, 0.0f32, 0usize);
    let mut start = 0;
    while start + window <= n {
        let clip = motion.slice(start..start + window);
        let truth: Vec<[f32; 3]> = clip.frames().map(|f| f[HIP]).collect();
        let guessed = guessed_root(&clip, guess)?;
        let mut sum = 0.0;
        for (g, t) in guessed.iter().zip(&truth) {
            sum += (g[0] - t[0]).hypot(g[1] - t[2]);
        }
        mean += sum / window as f32;
        let (g, t) = (guessed[window - 1], truth[window - 1]);
        last += (g[0] - t[0]).hypot(g[1] - t[2]);
        count += 1;
        start += (window / 2).max(1);
    }
    Ok(TrajectoryError {
        mean_m: mean / count as f32,
        final_m: last / count as f32,
    })
}

/// The root path `[x, z]` per frame that `guess` makes of `clip`'s root-relative poses, from
/// the clip's true first-frame root position.
fn guessed_root(clip: &Motion, guess: PathGuess) -> Result<Vec<[f32; 2]>, MotionError> {
    let n = clip.num_frames();
    let start = clip.frame(0)[HIP];
    let fixed = on_one_spot(clip)?;
    Ok(match guess {
        PathGuess::Fixed => vec![[start[0], start[2]]; n],
        PathGuess::ConstantVelocity { forward, sideways } => {
            let (fwd, side) = facing(&fixed, 0);
            let dt = 1.0 / clip.fps().get() as f32;
            (0..n)
                .map(|t| {
                    let s = t as f32 * dt;
                    [
                        start[0] + (fwd[0] * forward + side[0] * sideways) * s,
                        start[2] + (fwd[1] * forward + side[1] * sideways) * s,
                    ]
                })
                .collect()
        }
        PathGuess::Anchored(params) => {
            let (moved, _) = anchor_path(&fixed, &params)?;
            moved.frames().map(|f| [f[HIP][0], f[HIP][2]]).collect()
        }
    })
}

/// `motion` with its root held on the first frame's horizontal spot and every joint moved
/// with it, as the sampler makes dances: the inverse of [`anchor_path`] on captured motion.
pub fn on_one_spot(motion: &Motion) -> Result<Motion, MotionError> {
    let joints = motion.num_joints();
    let Some(start) = motion.frames().next().map(|f| f[HIP]) else {
        return Ok(motion.clone());
    };
    let mut positions = motion.positions().to_vec();
    for (frame, moved) in motion.frames().zip(positions.chunks_exact_mut(joints)) {
        let (dx, dz) = (start[0] - frame[HIP][0], start[2] - frame[HIP][2]);
        for p in moved {
            p[0] += dx;
            p[2] += dz;
        }
    }
    Motion::new(motion.fps(), motion.skeleton().clone(), positions)
}

/// The body's horizontal facing direction and its left at frame `t`: the pelvis's left-right
/// axis turned a quarter towards the front.
pub fn facing(motion: &Motion, t: usize) -> ([f32; 2], [f32; 2]) {
    let f = motion.frame(t);
    let (l, r) = (f[LHIP], f[RHIP]);
    let (ax, az) = (l[0] - r[0], l[2] - r[2]);
    let len = ax.hypot(az);
    if len < 1e-6 {
        return ([0.0, 1.0], [1.0, 0.0]);
    }
    let left = [ax / len, az / len];
    // Facing +z at rest with the left hip at +x: forward is left turned by -90 degrees about y.
    ([-left[1], left[0]], left)
}

/// The mean root velocity of `motions` (H36M, with world root motion) in each one's own facing
/// frame, metres per second `(forward, sideways)`: the "constant mean velocity" guess.
pub fn mean_body_velocity(motions: &[&Motion]) -> (f32, f32) {
    let (mut fwd, mut side, mut count) = (0.0f64, 0.0f64, 0usize);
    for m in motions {
        let fps = m.fps().get();
        for t in 1..m.num_frames() {
            let (a, b) = (m.frame(t - 1)[HIP], m.frame(t)[HIP]);
            let (f, s) = facing(m, t);
            let (dx, dz) = ((b[0] - a[0]) as f64 * fps, (b[2] - a[2]) as f64 * fps);
            fwd += dx * f[0] as f64 + dz * f[1] as f64;
            side += dx * s[0] as f64 + dz * s[1] as f64;
            count += 1;
        }
    }
    if count == 0 {
        return (0.0, 0.0);
    }
    ((fwd / count as f64) as f32, (side / count as f64) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::h36m::{LANKLE, RANKLE, RKNEE};
    use crate::{Fps, Skeleton, h36m};

    fn rest() -> Vec<Vec3> {
        let mut p = vec![Vec3::ZERO; h36m::NUM_JOINTS];
        for j in 0..h36m::NUM_JOINTS {
            let o = Vec3::from_array(h36m::REST_OFFSETS[j]);
            p[j] = h36m::PARENTS[j].map_or(o, |q| p[q] + o);
        }
        p
    }

    /// The body glides +z at 0.96 m/s over a left foot planted at z = 0, the right foot lifted
    /// 20 cm: 24 frames of world motion, and the same put on one spot.
    fn glide() -> (Motion, Motion) {
        let base = rest();
        let (mut world, mut spot) = (Vec::new(), Vec::new());
        for t in 0..24 {
            let shift = Vec3::new(0.0, 0.0, -0.46 + 0.04 * t as f32);
            for (j, &p) in base.iter().enumerate() {
                let q = match j {
                    LANKLE => p,              // planted
                    LKNEE => p + shift * 0.5, // the shin leans over it
                    RANKLE => p + shift + Vec3::Y * 0.2,
                    RKNEE => p + shift + Vec3::Y * 0.1,
                    _ => p + shift,
                };
                world.push(q.to_array());
                spot.push((q - shift).to_array());
            }
        }
        let fps = Fps::new(24.0).unwrap();
        (
            Motion::new(fps, Skeleton::h36m(), world).unwrap(),
            Motion::new(fps, Skeleton::h36m(), spot).unwrap(),
        )
    }

    #[test]
    fn a_body_gliding_over_a_planted_foot_gets_its_root_path_back() {
        let (world, spot) = glide();
        let (moved, info) = anchor_path(&spot, &PathParams::default()).unwrap();
        let start = world.frame(0)[HIP];
        for t in 0..24 {
            let (want, got) = (world.frame(t)[HIP], moved.frame(t)[HIP]);
            let (want_dz, got_dz) = (want[2] - start[2], got[2] - spot.frame(0)[HIP][2]);
            assert!(
                (want_dz - got_dz).abs() < 1e-4,
                "frame {t}: {want_dz} vs {got_dz}"
            );
            // The planted foot does not move.
            let a = moved.frame(t)[LANKLE];
            let a0 = moved.frame(0)[LANKLE];
            assert!((a[0] - a0[0]).hypot(a[2] - a0[2]) < 1e-4, "frame {t}");
        }
        assert!((info.travel_m - 0.92).abs() < 1e-3, "{info:?}");
        // A fixed root is off by the whole glide; the anchored guess recovers it.
        let fixed = trajectory_error(&world, PathGuess::Fixed, 24).unwrap();
        let anchored =
            trajectory_error(&world, PathGuess::Anchored(PathParams::default()), 24).unwrap();
        assert!(
            fixed.final_m > 0.9 && anchored.final_m < 1e-3,
            "{fixed:?} {anchored:?}"
        );
    }

    #[test]
    fn a_leashed_root_stays_in_its_radius_and_the_legs_keep_their_lengths() {
        let (_, spot) = glide();
        let params = PathParams {
            radius_m: 0.2,
            ..PathParams::default()
        };
        let (moved, info) = anchor_path(&spot, &params).unwrap();
        assert!(info.max_excursion_m <= 0.2 + 1e-5, "{info:?}");
        assert!(info.locked_frames > 0);
        let bone = |m: &Motion, t: usize, a: usize, b: usize| {
            Vec3::from_array(m.frame(t)[a]).distance(Vec3::from_array(m.frame(t)[b]))
        };
        for t in 0..24 {
            for (a, b) in [
                (LHIP, LKNEE),
                (LKNEE, LANKLE),
                (RHIP, RKNEE),
                (RKNEE, RANKLE),
            ] {
                let (before, after) = (bone(&spot, t, a, b), bone(&moved, t, a, b));
                assert!((before - after).abs() < 1e-4, "frame {t} bone {a}-{b}");
            }
        }
    }

    /// The rest pose with its root at each of `heights` (the whole body moved up and down).
    fn bobbing(heights: &[f32]) -> Motion {
        let base = rest();
        let positions = heights
            .iter()
            .flat_map(|&h| {
                base.iter()
                    .map(move |p| (*p + Vec3::Y * (h - 0.95)).to_array())
            })
            .collect();
        Motion::new(Fps::new(24.0).unwrap(), Skeleton::h36m(), positions).unwrap()
    }

    #[test]
    fn a_take_off_flies_a_parabola_and_a_drop_from_rest_is_left_alone() {
        // The floor-placed root rises at 2.4 m/s for 3 frames, then falls back at once (the
        // legs tuck): it flies instead, up to v^2 / 2g above the take-off, and lands.
        let mut h = vec![0.95; 40];
        for (k, v) in h.iter_mut().enumerate().skip(5).take(3) {
            *v = 0.95 + 0.1 * (k - 4) as f32;
        }
        let (flown, lifted) = keep_flight(&bobbing(&h)).unwrap();
        let root: Vec<f32> = flown.frames().map(|f| f[HIP][1]).collect();
        let peak = root.iter().copied().fold(f32::MIN, f32::max);
        let (v, dt) = (0.1 * 24.0, 1.0 / 24.0);
        let expected = 1.25 + v * v / (2.0 * GRAVITY);
        // Stepped frame by frame, the parabola peaks about half a frame's rise (5 cm) lower.
        assert!(
            (peak - (expected - 0.05)).abs() < 0.01,
            "peak {peak}, expected {expected}"
        );
        assert!(lifted > 8 && lifted < 15, "{lifted} frames in the air");
        assert!((root[39] - 0.95).abs() < 1e-6, "it lands");
        for t in 9..20 {
            let accel = (root[t + 1] - 2.0 * root[t] + root[t - 1]) / (dt * dt);
            assert!(
                accel >= -GRAVITY - 1e-2 || root[t + 1] == 0.95,
                "frame {t}: {accel}"
            );
        }
        assert!(
            root.iter().zip(&h).all(|(a, b)| a >= b),
            "nothing is lowered"
        );
        // From rest the body drops 30 cm in one frame: no flight, no floating.
        let mut drop = vec![0.95; 20];
        drop[10..].iter_mut().for_each(|v| *v = 0.65);
        let (same, lifted) = keep_flight(&bobbing(&drop)).unwrap();
        assert_eq!(lifted, 0);
        assert_eq!(same.positions(), bobbing(&drop).positions());
    }

    #[test]
    fn two_bone_ik_reaches_a_reachable_goal_and_stops_short_of_an_unreachable_one() {
        let (hip, knee, ankle) = (
            Vec3::ZERO,
            Vec3::new(0.0, -0.4, 0.05),
            Vec3::new(0.0, -0.8, 0.0),
        );
        let goal = Vec3::new(0.1, -0.7, 0.1);
        let (k, a) = two_bone_ik(hip, knee, ankle, goal, Vec3::Z);
        assert!(a.distance(goal) < 1e-5);
        assert!((k.distance(hip) - knee.distance(hip)).abs() < 1e-5);
        assert!((a.distance(k) - ankle.distance(knee)).abs() < 1e-5);
        let (_, far) = two_bone_ik(hip, knee, ankle, Vec3::new(0.0, -2.0, 0.0), Vec3::Z);
        assert!((far.length() - (knee.length() + ankle.distance(knee))).abs() < 1e-3);
    }
}
