//! Does a dance repeat itself where its music does? **Structure following**: over the pairs of
//! bars of one dance at least [`MIN_LAG_BARS`] bars apart, the Pearson r between how alike the
//! two bars' music is and how alike the two bars' motion is. r > 0: where the music returns
//! (a chorus, a repeated riff) the dance returns to the same moves, and where it changes the
//! dance changes; r ≈ 0: the dance's repeats have nothing to do with the music's. Read it
//! against the shuffled-music control, like the other music-following scores.
//!
//! - bars: four beats each, from the music's beat frames (the first bar starts on the first
//!   beat inside the dance);
//! - music per bar: [`bar_sound`], the mean of the first [`MUSIC_DIMS`] per-frame music
//!   features (MFCC 0-12 for choreo), standardised over the dance's bars, compared by cosine
//!   similarity;
//! - motion per bar: the pose relative to the pelvis at [`POSE_SAMPLES`] evenly spaced frames of
//!   the bar, turned so the hips of the bar's first frame face +z (a move danced facing another
//!   way is the same move), compared by minus the RMS joint distance (metres);
//! - 0 with fewer than [`MIN_PAIRS`] pairs or when either similarity does not vary.

use choreo_motion::{Motion, h36m};

use crate::EvalError;
use crate::joint_angles::check_h36m;
use crate::music_following::pearson;

/// Beats per bar.
pub const BEATS_PER_BAR: usize = 4;
/// Bars two compared bars lie apart at least: sections, not neighbours.
pub const MIN_LAG_BARS: usize = 4;
/// Per-frame music features a bar's music is described by.
pub const MUSIC_DIMS: usize = 13;
/// Poses sampled per bar.
pub const POSE_SAMPLES: usize = 8;
/// Fewest bar pairs for a score.
pub const MIN_PAIRS: usize = 3;

/// Structure following of `motion` (17-joint H36M) to its music: `beat_frames` (ascending
/// motion frames) and `music` (one row of features per motion frame; choreo passes MFCC + Δ).
pub fn structure_following<R: AsRef<[f32]>>(
    motion: &Motion,
    beat_frames: &[usize],
    music: &[R],
) -> Result<f64, EvalError> {
    check_h36m(motion, "structure following", 1)?;
    let frames = motion.num_frames().min(music.len());
    let beats: Vec<usize> = beat_frames
        .iter()
        .copied()
        .filter(|&f| f < frames)
        .collect();
    let bars: Vec<(usize, usize)> = beats
        .windows(BEATS_PER_BAR + 1)
        .step_by(BEATS_PER_BAR)
        .map(|w| (w[0], w[BEATS_PER_BAR]))
        .filter(|(a, b)| b > a)
        .collect();
    if bars.len() <= MIN_LAG_BARS {
        return Ok(0.0);
    }
    let sound = bar_sound(music, &bars);
    let moves: Vec<Vec<f64>> = bars.iter().map(|&(a, b)| bar_poses(motion, a, b)).collect();
    let (mut music_sim, mut motion_sim) = (Vec::new(), Vec::new());
    for j in 0..bars.len() {
        for i in 0..j.saturating_sub(MIN_LAG_BARS - 1) {
            music_sim.push(match (&sound[i], &sound[j]) {
                (Some(x), Some(y)) => cosine(x, y),
                _ => 0.0,
            });
            let sq: f64 = moves[i]
                .iter()
                .zip(&moves[j])
                .map(|(p, q)| (p - q).powi(2))
                .sum();
            motion_sim.push(-(sq / (moves[i].len() / 3).max(1) as f64).sqrt());
        }
    }
    if music_sim.len() < MIN_PAIRS {
        return Ok(0.0);
    }
    Ok(pearson(&music_sim, &motion_sim))
}

/// Each bar's music, for comparing bars by [`cosine`]: the mean of the first [`MUSIC_DIMS`]
/// features of the bar's frames `[a, b)`, standardised over the bars that have frames (so the
/// song's constant colour drops out) and scaled to length 1. `None` for a bar without frames in
/// `music`, or one that sits at the bars' mean in every feature.
pub fn bar_sound<R: AsRef<[f32]>>(music: &[R], bars: &[(usize, usize)]) -> Vec<Option<Vec<f64>>> {
    let means: Vec<Option<Vec<f64>>> = bars
        .iter()
        .map(|&(a, b)| {
            let rows = music.get(a..b.min(music.len()))?;
            let width = rows.first()?.as_ref().len().min(MUSIC_DIMS);
            Some(
                (0..width)
                    .map(|k| {
                        rows.iter()
                            .map(|r| r.as_ref().get(k).map_or(0.0, |&v| f64::from(v)))
                            .sum::<f64>()
                            / rows.len() as f64
                    })
                    .collect(),
            )
        })
        .collect();
    let known: Vec<&Vec<f64>> = means.iter().flatten().collect();
    let dims = known.iter().map(|m| m.len()).min().unwrap_or(0);
    let n = known.len().max(1) as f64;
    let mean: Vec<f64> = (0..dims)
        .map(|k| known.iter().map(|m| m[k]).sum::<f64>() / n)
        .collect();
    let sd: Vec<f64> = (0..dims)
        .map(|k| {
            let var = known.iter().map(|m| (m[k] - mean[k]).powi(2)).sum::<f64>() / n;
            var.sqrt().max(1e-9)
        })
        .collect();
    means
        .iter()
        .map(|m| {
            let m = m.as_ref()?;
            let z: Vec<f64> = (0..dims).map(|k| (m[k] - mean[k]) / sd[k]).collect();
            let norm = z.iter().map(|v| v * v).sum::<f64>().sqrt();
            (norm > 1e-9).then(|| z.iter().map(|v| v / norm).collect())
        })
        .collect()
}

/// Cosine similarity of two unit vectors (their dot product).
pub fn cosine(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| p * q).sum()
}

/// The bar `[a, b)` as [`POSE_SAMPLES`] pelvis-relative poses facing +z, flattened.
fn bar_poses(motion: &Motion, a: usize, b: usize) -> Vec<f64> {
    let first = motion.frame(a);
    let across = [
        f64::from(first[h36m::LHIP][0] - first[h36m::RHIP][0]),
        f64::from(first[h36m::LHIP][2] - first[h36m::RHIP][2]),
    ];
    // The hips' left-right axis turned onto +x, so the body faces +z.
    let angle = -across[1].atan2(across[0]);
    let (sin, cos) = angle.sin_cos();
    let mut out = Vec::with_capacity(POSE_SAMPLES * h36m::NUM_JOINTS * 3);
    for s in 0..POSE_SAMPLES {
        let f = a + s * (b - a) / POSE_SAMPLES;
        let pose = motion.frame(f);
        let root = pose[h36m::HIP];
        for p in pose {
            let (x, y, z) = (
                f64::from(p[0] - root[0]),
                f64::from(p[1] - root[1]),
                f64::from(p[2] - root[2]),
            );
            out.extend([cos * x - sin * z, y, sin * x + cos * z]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{motion_from, rest_pose};
    use glam::DVec3;

    /// 12 bars of 8 frames (a beat every 2 frames); bar `k` plays section `form[k]`, whose
    /// music is its own 13-d colour and whose move is a wrist wave of its own speed.
    fn dance(form: &[usize], music_form: &[usize]) -> (Motion, Vec<usize>, Vec<[f32; MUSIC_DIMS]>) {
        let rest = rest_pose();
        let mut frames = Vec::new();
        let mut music = Vec::new();
        for (k, (&s, &m)) in form.iter().zip(music_form).enumerate() {
            for t in 0..8 {
                let phase = (t as f64 / 8.0) * std::f64::consts::TAU * (s as f64 + 1.0);
                let mut pose = rest;
                pose[h36m::RWRIST] += DVec3::new(0.0, 0.3 * phase.sin(), 0.1 * phase.cos());
                // Turn every other bar half way round: the same move facing the other way.
                if k % 2 == 1 {
                    pose = pose.map(|p| DVec3::new(-p.x, p.y, -p.z));
                }
                frames.push(pose);
                music.push(std::array::from_fn(|d| {
                    ((m + 1) as f32 * (d as f32 + 1.0)).sin()
                }));
            }
        }
        let beats = (0..form.len() * 4).map(|b| b * 2).collect();
        (motion_from(&frames, 24.0), beats, music)
    }

    #[test]
    fn a_dance_that_repeats_with_its_music_scores_high_and_one_that_does_not_near_zero() {
        let form = [0, 1, 2, 0, 1, 2, 3, 0, 1, 2, 3, 0];
        let (m, beats, music) = dance(&form, &form);
        let r = structure_following(&m, &beats, &music).unwrap();
        assert!(r > 0.9, "{r}");
        // The same dance against music whose sections fall elsewhere.
        let other = [3, 3, 0, 1, 0, 2, 1, 3, 2, 0, 1, 1];
        let (_, _, shuffled) = dance(&form, &other);
        let s = structure_following(&m, &beats, &shuffled).unwrap();
        assert!(s < 0.5 && s < r - 0.4, "{s} vs {r}");
    }

    #[test]
    fn too_few_bars_or_no_music_score_zero() {
        let form = [0, 1, 0];
        let (m, beats, music) = dance(&form, &form);
        assert_eq!(structure_following(&m, &beats, &music).unwrap(), 0.0);
        let (m, beats, _) = dance(&[0; 12], &[0; 12]);
        assert_eq!(
            structure_following::<[f32; MUSIC_DIMS]>(&m, &beats, &[]).unwrap(),
            0.0
        );
        let featureless = vec![Vec::<f32>::new(); 96];
        assert_eq!(structure_following(&m, &beats, &featureless).unwrap(), 0.0);
    }
}
