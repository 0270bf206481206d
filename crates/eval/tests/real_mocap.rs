//! End-to-end checks of the metrics on the real mocap in `.data` (DeepMimic clips, CMU BVH),
//! retargeted to H36M and resampled to 24 fps, plus the URDF the rotation limits come from.

use choreo_eval::report::{Sample, evaluate};
use choreo_eval::{bas, limits, motion_beats, music_following, plausibility};
use choreo_motion::{Fps, Motion, Skeleton, io, resample, retarget};

fn clip(rel: &str) -> Motion {
    let m = io::read(&choreo_testdata::path(rel)).unwrap();
    resample::resample(&retarget::to_h36m(&m).unwrap(), Fps::new(24.0).unwrap())
}

fn all_clips() -> Vec<(String, Motion)> {
    let mut paths = choreo_testdata::files("deepmimic", "txt");
    paths.extend(choreo_testdata::files("bvh", "bvh"));
    paths
        .iter()
        .map(|p| {
            let m = io::read(p).unwrap();
            let m = resample::resample(&retarget::to_h36m(&m).unwrap(), Fps::new(24.0).unwrap());
            (p.display().to_string(), m)
        })
        .collect()
}

#[test]
fn urdf_hinge_limits_are_the_tables() {
    let urdf = std::fs::read_to_string(choreo_testdata::path("deepmimic/humanoid.urdf")).unwrap();
    // (joint, lower, upper) of every revolute joint, read from the XML text.
    let mut hinges = Vec::new();
    for part in urdf.split("<joint name=\"").skip(1) {
        let name = part.split('"').next().unwrap().to_string();
        if !part.contains("type=\"revolute\"") {
            continue;
        }
        let limit = part.split("<limit").nth(1).unwrap();
        let attr = |a: &str| -> f64 {
            let v = limit.split(&format!("{a}=\"")).nth(1).unwrap();
            v.split('"').next().unwrap().parse().unwrap()
        };
        hinges.push((name, attr("lower"), attr("upper")));
    }
    assert_eq!(hinges.len(), 4, "{hinges:?}");
    for (name, lower, upper) in hinges {
        let side = if name.starts_with("right") {
            "right"
        } else {
            "left"
        };
        let kind = if name.ends_with("knee") {
            "knee"
        } else {
            "elbow"
        };
        let row = limits::ROTATION_LIMITS
            .iter()
            .find(|l| l.name == format!("{side} {kind} flexion"))
            .unwrap();
        // The URDF knee bends negatively about z; the table measures flexion positively.
        let (lo, hi) = if kind == "knee" {
            (-upper, -lower)
        } else {
            (lower, upper)
        };
        assert!(
            (row.max_deg - hi.to_degrees()).abs() < 0.1,
            "{name}: {row:?}"
        );
        let tolerance = if kind == "knee" { 15.0 } else { 0.0 };
        assert!(
            (row.min_deg + tolerance - lo.to_degrees()).abs() < 0.1,
            "{name}: {row:?}"
        );
    }
}

#[test]
fn real_mocap_is_authentic_and_coherent() {
    let clips = all_clips();
    assert_eq!(clips.len(), 18);
    let mut frames = 0usize;
    let (mut a_sum, mut c_sum) = (0.0, 0.0);
    for (name, m) in &clips {
        let a = plausibility::authenticity(m).unwrap();
        let c = plausibility::coherence(m).unwrap();
        assert!(
            a >= 0.95 && c >= 0.95,
            "{name}: authenticity {a}, coherence {c}"
        );
        a_sum += a * m.num_frames() as f64;
        c_sum += c * m.num_frames() as f64;
        frames += m.num_frames();
    }
    assert!(a_sum / frames as f64 > 0.995 && c_sum / frames as f64 > 0.995);
}

#[test]
fn corrupted_real_motion_is_caught() {
    let m = clip("bvh/01_01.bvh");
    // Frozen first frame: perfectly coherent and without motion beats.
    let first = m.frame(0).to_vec();
    let frozen = Motion::new(
        m.fps(),
        Skeleton::h36m(),
        (0..200).flat_map(|_| first.clone()).collect(),
    )
    .unwrap();
    assert_eq!(plausibility::coherence(&frozen).unwrap(), 1.0);
    assert!(motion_beats::motion_beats(&frozen).unwrap().is_empty());
    // Heavy jitter (a random 15 cm offset per joint and frame) on the real clip.
    let mut state = 12345u64;
    let mut rnd = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 33) as f64 / (1u64 << 31) as f64 - 0.5) as f32
    };
    let noisy: Vec<[f32; 3]> = m
        .positions()
        .iter()
        .map(|p| [p[0] + 0.3 * rnd(), p[1] + 0.3 * rnd(), p[2] + 0.3 * rnd()])
        .collect();
    let noisy = Motion::new(m.fps(), Skeleton::h36m(), noisy).unwrap();
    assert!(plausibility::coherence(&noisy).unwrap() < 0.05);
    assert!(plausibility::authenticity(&noisy).unwrap() < 0.5);
}

#[test]
fn real_clips_against_themselves_and_shifted_against_their_beats() {
    // 5 s windows of every clip, each with "music" beats at its own
    // Bailando motion beats (the only beat ground truth real mocap without music has).
    let mut samples = Vec::new();
    for (name, m) in all_clips() {
        let n = m.num_frames();
        let mut start = 0;
        while start + 120 <= n {
            let w = m.slice(start..start + 120);
            let beats: Vec<f64> = bas::bailando_motion_beats(&w)
                .unwrap()
                .iter()
                .map(|&f| f as f64 / 24.0)
                .collect();
            samples.push(Sample {
                key: format!("{name}@{start}"),
                motion: w,
                music_beats: beats,
                music_loudness: Vec::new(),
            });
            start += 120;
        }
    }
    assert!(samples.len() >= 10, "{}", samples.len());
    let r = evaluate(&samples, &samples, None, &mut |_, _, _| {}).unwrap();
    assert_eq!(r.model.beat_f, 1.0);
    assert!(
        r.model.fid_k < 1e-6 && r.model.fid_g < 1e-6,
        "{:?}",
        r.model
    );
    assert!(r.model.bas_bailando > 0.99);
    // The same dances delayed by 4 frames (≈ 0.17 s) against the same music.
    let shifted: Vec<Sample> = samples
        .iter()
        .map(|s| {
            let n = s.motion.num_frames();
            let first = s.motion.frame(0).to_vec();
            let mut p: Vec<[f32; 3]> = (0..4).flat_map(|_| first.clone()).collect();
            p.extend_from_slice(s.motion.slice(0..n - 4).positions());
            Sample {
                motion: Motion::new(s.motion.fps(), Skeleton::h36m(), p).unwrap(),
                ..s.clone()
            }
        })
        .collect();
    let r2 = evaluate(&samples, &shifted, None, &mut |_, _, _| {}).unwrap();
    assert!(
        r2.model.bas_bailando < r.model.bas_bailando - 0.3,
        "{:?}",
        r2.model
    );
    assert!(r2.model.bas_fact < r.model.bas_fact, "{:?}", r2.model);
    assert!(r2.model.beat_f < 0.6, "{:?}", r2.model);
}

#[test]
fn music_following_on_real_mocap() {
    let mut measured = 0;
    for (name, m) in all_clips() {
        let n = m.num_frames();
        let speed = music_following::speed_envelope(&m);
        // "Music" as loud as the dance is fast (frame t hears step t − 1 → t), its negation,
        // the dance's speed played backwards, and a slow real-world-like swell of 8 s.
        let own: Vec<f32> = std::iter::once(0.0)
            .chain(speed.iter().map(|&v| v as f32))
            .collect();
        let negated: Vec<f32> = own.iter().map(|v| -v).collect();
        let reversed: Vec<f32> = own.iter().rev().copied().collect();
        let swell: Vec<f32> = (0..n)
            .map(|t| (-30.0 + 10.0 * (t as f64 / 24.0 * std::f64::consts::PI / 4.0).sin()) as f32)
            .collect();
        let r = |loud: &[f32]| music_following::energy_following(&m, loud).unwrap();
        for (what, v) in [
            ("own", r(&own)),
            ("negated", r(&negated)),
            ("reversed", r(&reversed)),
            ("swell", r(&swell)),
        ] {
            assert!(
                v.is_finite() && (-1.0..=1.0).contains(&v),
                "{name} {what}: {v}"
            );
        }
        if n < 48 {
            assert_eq!(r(&own), 0.0, "{name}: under 2 s");
            continue;
        }
        measured += 1;
        assert!(r(&own) > 0.999, "{name}: {}", r(&own));
        assert!(r(&negated) < -0.999, "{name}: {}", r(&negated));

        // Groove: music beats on the clip's own pelvis minima score 1; the same beats 4 frames
        // (1/6 s) later score less; a fixed 120 bpm grid scores in [0, 1].
        let minima = music_following::pelvis_minima(&m).unwrap();
        let at = |shift: usize| -> Vec<f64> {
            minima.iter().map(|&f| (f + shift) as f64 / 24.0).collect()
        };
        let g = |beats: &[f64]| music_following::groove_alignment(&m, beats).unwrap();
        let grid: Vec<f64> = (0..n / 12).map(|k| k as f64 * 0.5).collect();
        let g_grid = g(&grid);
        assert!((0.0..=1.0).contains(&g_grid), "{name}: {g_grid}");
        if !minima.is_empty() {
            assert_eq!(g(&at(0)), 1.0, "{name}");
            assert!(g(&at(4)) < 0.1, "{name}: {}", g(&at(4)));
        }
    }
    assert!(measured >= 10, "{measured} clips of 2 s or more");
}
