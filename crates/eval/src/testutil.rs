//! Synthetic H36M dances for unit tests (real-data tests live in `tests/`).

use choreo_motion::{Fps, Motion, Skeleton, h36m};
use glam::{DQuat, DVec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The rest pose of `Skeleton::h36m()` in world positions.
pub fn rest_pose() -> [DVec3; h36m::NUM_JOINTS] {
    let mut p = [DVec3::ZERO; h36m::NUM_JOINTS];
    for j in 0..h36m::NUM_JOINTS {
        let o = h36m::REST_OFFSETS[j];
        let o = DVec3::new(o[0] as f64, o[1] as f64, o[2] as f64);
        p[j] = match h36m::PARENTS[j] {
            Some(par) => p[par] + o,
            None => o,
        };
    }
    p
}

pub fn motion_from(frames: &[[DVec3; h36m::NUM_JOINTS]], fps: f64) -> Motion {
    let positions = frames
        .iter()
        .flat_map(|f| f.iter().map(|v| [v.x as f32, v.y as f32, v.z as f32]))
        .collect();
    Motion::new(Fps::new(fps).unwrap(), Skeleton::h36m(), positions).unwrap()
}

/// A plausible rhythmic dance: arms, legs and torso swing with random amplitudes (inside the
/// human range) at the beat period, pausing on every beat (frame 0, `beat_period`, ...) and
/// half-beat; the body bobs and turns slowly.
pub fn dance(frames: usize, beat_period: f64, seed: u64) -> Motion {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let amp: [f64; 6] = std::array::from_fn(|_| rng.random_range(0.2..0.9));
    let turn: f64 = rng.random_range(-0.3..0.3);
    let rest = rest_pose();
    let out: Vec<_> = (0..frames)
        .map(|t| {
            // 1 − cos gives speed 0 at every beat: the dance stops on the beat.
            let x = 2.0 * std::f64::consts::PI * (t as f64 / beat_period);
            let w = (1.0 - x.cos()) * 0.5;
            let s = (x * 0.5).sin();
            let mut p = [DVec3::ZERO; h36m::NUM_JOINTS];
            let root = DVec3::new(0.0, 0.95 - 0.05 * w, 0.0);
            let yaw = DQuat::from_rotation_y(turn * t as f64 / 24.0);
            let hip_flex = [amp[0] * w * 0.8, amp[1] * (1.0 - w) * 0.8];
            let knee = [amp[0] * w * 1.2, amp[1] * (1.0 - w) * 1.2];
            let chest = DQuat::from_rotation_x(0.2 * amp[4] * s);
            p[h36m::HIP] = root;
            for (side, (hip, kn, an)) in [
                (h36m::RHIP, h36m::RKNEE, h36m::RANKLE),
                (h36m::LHIP, h36m::LKNEE, h36m::LANKLE),
            ]
            .into_iter()
            .enumerate()
            {
                let o = rest[hip] - rest[h36m::HIP];
                p[hip] = root + o;
                // Flexion rotates the thigh forward (−y towards +z): about −x.
                let thigh = DQuat::from_rotation_x(-hip_flex[side]);
                p[kn] = p[hip] + thigh * DVec3::new(0.0, -0.42, 0.0);
                let shank = thigh * DQuat::from_rotation_x(knee[side]);
                p[an] = p[kn] + shank * DVec3::new(0.0, -0.42, 0.0);
            }
            p[h36m::SPINE] = root + chest * DVec3::new(0.0, 0.23, 0.0);
            let up = chest * DVec3::new(0.0, 0.25, 0.0);
            p[h36m::THORAX] = p[h36m::SPINE] + up;
            p[h36m::NECK] = p[h36m::THORAX] + chest * DVec3::new(0.0, 0.11, 0.0);
            p[h36m::HEAD] = p[h36m::NECK] + chest * DVec3::new(0.0, 0.12, 0.0);
            for (sign, (sh, el, wr), a) in [
                (-1.0, (h36m::RSHOULDER, h36m::RELBOW, h36m::RWRIST), amp[2]),
                (1.0, (h36m::LSHOULDER, h36m::LELBOW, h36m::LWRIST), amp[3]),
            ] {
                p[sh] = p[h36m::THORAX] + chest * DVec3::new(0.16 * sign, -0.03, 0.0);
                // The arm hangs 60° below horizontal and swings forward with the beat.
                let lower = DQuat::from_rotation_z(-sign + sign * 0.8 * a * w);
                let fwd = DQuat::from_rotation_y(-sign * 0.6 * a * s);
                let upper = chest * fwd * lower;
                p[el] = p[sh] + upper * DVec3::new(0.28 * sign, 0.0, 0.0);
                let fore = upper * DQuat::from_rotation_y(-sign * (0.3 + 1.2 * a * w));
                p[wr] = p[el] + fore * DVec3::new(0.25 * sign, 0.0, 0.0);
            }
            p.map(|v| yaw * v)
        })
        .collect();
    motion_from(&out, 24.0)
}

/// Uniform random joint positions in a 1 × 1.8 × 1 m box: no body at all.
pub fn noise(frames: usize, seed: u64) -> Motion {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let f: Vec<[DVec3; h36m::NUM_JOINTS]> = (0..frames)
        .map(|_| {
            std::array::from_fn(|_| {
                DVec3::new(
                    rng.random_range(-0.5..0.5),
                    rng.random_range(0.0..1.8),
                    rng.random_range(-0.5..0.5),
                )
            })
        })
        .collect();
    motion_from(&f, 24.0)
}
