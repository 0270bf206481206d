//! How much the music tells about the next frame beyond what the pose history tells: a linear
//! probe, the data-side reference for the music gain of `choreo eval --music-gain`.
//!
//! Ridge regressions predict each frame's motion (the step `x[p] - x[p-1]` of each of the
//! model's 48 root-relative coordinates) from the pose history (the last pose and its offsets to
//! the [`HISTORY`] poses before it) and the music around the predicted frame (z-scored loudness
//! and broad timbre, MFCC 0-2 and their deltas, of frames `p-2 .. p+1`; beat flags of
//! `p-12 .. p+3`: music the model's 12-frame lookahead hears). One is fitted with each window's
//! own music, one with its [shuffled partner](choreo_eval::shuffled_partner)'s, on the training
//! split; both have the same features, so what the partner's music overfits cancels. On the
//! held-out split, each coordinate's gain is `0.5 ln(var_partner / var_own)` of the residuals,
//! the likelihood gain in nats of a Gaussian predictor: the unit and the pairing of the model's
//! music gain. A linear probe is a weak reader, so a network that gains less than it does
//! misses information the data holds.

use choreo_motion::pose::{POSE_DIMS, to_root_relative};
use nalgebra::{DMatrix, DVector};

use choreo_eval::shuffled_partner;

use crate::prep::mfcc_moments;
use crate::{DataError, Window};

/// Past poses the history features hold (besides the last one).
pub const HISTORY: usize = 4;
/// MFCC frames relative to the predicted frame.
const MFCC_OFFSETS: std::ops::RangeInclusive<isize> = -2..=1;
/// Beat-flag frames relative to the predicted frame (a beat period at 120 bpm is 12 frames).
const BEAT_OFFSETS: std::ops::RangeInclusive<isize> = -12..=3;
/// Ridge strength, relative to each feature's own sum of squares.
const RIDGE: f64 = 1e-2;
/// The MFCC rows the music features hold: loudness, broad timbre and their deltas (the cues the
/// choreography reads; the fine timbre only adds features to overfit).
const PROBE_MFCCS: [usize; 6] = [0, 1, 2, 13, 14, 15];

const COORDS: usize = POSE_DIMS;
const MFCC: usize = 26;

/// [`probe`]'s result, on the held-out windows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NextFrameProbe {
    /// Held-out frames scored.
    pub frames: usize,
    /// Mean gain over the 48 coordinates, nats.
    pub gain: f64,
    /// Mean gain over the vertical coordinates (the bounce and the knee drops live there).
    pub vertical_gain: f64,
    /// Share of the residual variance (summed over coordinates) with the partner's music that
    /// the own music removes.
    pub variance_explained: f64,
}

/// Fits on `train` and scores on `test`; None when either has no frame to predict or the
/// regression is degenerate.
pub fn probe(train: &[&Window], test: &[&Window]) -> Result<Option<NextFrameProbe>, DataError> {
    let Some((mean, sd)) = mfcc_moments(train.iter().flat_map(|w| &w.mfcc)) else {
        return Ok(None);
    };
    let z = Standardiser {
        mean,
        sd: sd.map(|s| s.max(1e-9)),
    };
    let poses = |ws: &[&Window]| -> Result<Vec<Vec<[f32; POSE_DIMS]>>, DataError> {
        ws.iter()
            .map(|w| Ok(to_root_relative(&w.motion()?)?.1))
            .collect()
    };
    let (train_poses, test_poses) = (poses(train)?, poses(test)?);
    let fit = |own: bool| -> Option<DMatrix<f64>> {
        let dims = features();
        let mut gram = DMatrix::<f64>::zeros(dims, dims);
        let mut cross = DMatrix::<f64>::zeros(dims, COORDS);
        let mut any = false;
        for (i, (w, rel)) in train.iter().zip(&train_poses).enumerate() {
            let music = if own {
                w
            } else {
                train[shuffled_partner(i, train.len())]
            };
            if let Some((f, y)) = rows(rel, music, &z) {
                gram.gemm_tr(1.0, &f, &f, 1.0);
                cross.gemm_tr(1.0, &f, &y, 1.0);
                any = true;
            }
        }
        if !any {
            return None;
        }
        // A constant feature (a joint that never moves on some axis) has no scale of its own:
        // a floor keeps the system positive definite.
        let floor = 1e-9 * gram.trace() / dims as f64;
        for i in 0..dims {
            gram[(i, i)] = gram[(i, i)] * (1.0 + RIDGE) + floor;
        }
        gram.cholesky().map(|c| c.solve(&cross))
    };
    let (Some(with_own), Some(with_partner)) = (fit(true), fit(false)) else {
        return Ok(None);
    };
    let residuals = |weights: &DMatrix<f64>, own: bool| {
        let mut sum = DVector::<f64>::zeros(COORDS);
        let mut frames = 0;
        for (i, (w, rel)) in test.iter().zip(&test_poses).enumerate() {
            let music = if own {
                w
            } else {
                test[shuffled_partner(i, test.len())]
            };
            if let Some((f, y)) = rows(rel, music, &z) {
                let r = &y - &f * weights;
                for (c, col) in r.column_iter().enumerate() {
                    sum[c] += col.norm_squared();
                }
                frames += y.nrows();
            }
        }
        (sum, frames)
    };
    let (r1, frames) = residuals(&with_own, true);
    let (r0, _) = residuals(&with_partner, false);
    if frames == 0 {
        return Ok(None);
    }
    let gains: Vec<f64> = r0
        .iter()
        .zip(r1.iter())
        .map(|(a, b)| 0.5 * (a.max(f64::MIN_POSITIVE) / b.max(f64::MIN_POSITIVE)).ln())
        .collect();
    let vertical: Vec<f64> = gains.iter().skip(1).step_by(3).copied().collect();
    Ok(Some(NextFrameProbe {
        frames,
        gain: gains.iter().sum::<f64>() / COORDS as f64,
        vertical_gain: vertical.iter().sum::<f64>() / vertical.len() as f64,
        variance_explained: 1.0 - r1.sum() / r0.sum().max(f64::MIN_POSITIVE),
    }))
}

struct Standardiser {
    mean: [f64; MFCC],
    sd: [f64; MFCC],
}

/// Feature count: last pose, history offsets, the music and a constant.
fn features() -> usize {
    COORDS * (1 + HISTORY) + MFCC_OFFSETS.count() * PROBE_MFCCS.len() + BEAT_OFFSETS.count() + 1
}

/// The regression rows (features, targets) of a window's poses `rel` heard with the music of
/// window `w`, one per predicted frame whose history and music context lie inside both; None
/// when they are too short.
fn rows(
    rel: &[[f32; POSE_DIMS]],
    w: &Window,
    z: &Standardiser,
) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
    let frames = w.num_frames().min(w.mfcc.len()).min(rel.len());
    let before = (HISTORY + 1).max(BEAT_OFFSETS.start().unsigned_abs());
    let after = (*BEAT_OFFSETS.end()).max(*MFCC_OFFSETS.end()) as usize;
    let predicted = before..frames.checked_sub(after)?;
    if predicted.is_empty() {
        return None;
    }
    let coord = |t: usize, c: usize| f64::from(rel[t][c]);
    let dims = features();
    let n = predicted.len();
    let mut f = DMatrix::<f64>::zeros(n, dims);
    let mut y = DMatrix::<f64>::zeros(n, COORDS);
    for (r, p) in predicted.enumerate() {
        let last = p - 1;
        let mut col = 0;
        for c in 0..COORDS {
            f[(r, col)] = coord(last, c);
            col += 1;
        }
        for k in 1..=HISTORY {
            for c in 0..COORDS {
                f[(r, col)] = coord(last - k, c) - coord(last, c);
                col += 1;
            }
        }
        for o in MFCC_OFFSETS {
            let t = p.checked_add_signed(o)?;
            for i in PROBE_MFCCS {
                f[(r, col)] = (f64::from(w.mfcc[t][i]) - z.mean[i]) / z.sd[i];
                col += 1;
            }
        }
        for o in BEAT_OFFSETS {
            f[(r, col)] = f64::from(u8::from(w.beats[p.checked_add_signed(o)?]));
            col += 1;
        }
        f[(r, col)] = 1.0;
        for c in 0..COORDS {
            y[(r, c)] = coord(p, c) - coord(last, c);
        }
    }
    Some((f, y))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Split;

    /// A window whose joints' height above the pelvis follows a random walk except on beats,
    /// where it drops by a fixed step: the history cannot tell when a beat comes, the beat
    /// flags can.
    fn window(seed: u64, beats_decide: bool) -> Window {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let frames = 300;
        let beats: Vec<bool> = (0..frames).map(|_| rng.random_bool(0.15)).collect();
        let mut height = 1.0f32;
        let mut positions = Vec::with_capacity(frames * 17);
        for &beat in &beats {
            height += rng.random_range(-0.01..0.01);
            if beat && beats_decide {
                height -= 0.05;
            }
            positions.push([0.0, 1.0, 0.0]);
            for j in 1..17 {
                positions.push([0.1 * j as f32, height + 0.05 * j as f32, 0.0]);
            }
        }
        Window {
            song: format!("s{seed}"),
            split: Split::Train,
            positions,
            mfcc: (0..frames)
                .map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0)))
                .collect(),
            beats,
            level: vec![0.0; frames],
            style: "dance".into(),
        }
    }

    fn gain(beats_decide: bool) -> NextFrameProbe {
        let train: Vec<Window> = (0..6).map(|s| window(s, beats_decide)).collect();
        let test: Vec<Window> = (10..13).map(|s| window(s, beats_decide)).collect();
        let (train, test): (Vec<&Window>, Vec<&Window>) =
            (train.iter().collect(), test.iter().collect());
        probe(&train, &test).unwrap().expect("enough frames")
    }

    #[test]
    fn music_that_decides_the_next_frame_shows_a_gain_and_music_that_does_not_shows_none() {
        let decides = gain(true);
        let ignored = gain(false);
        assert!(decides.gain > 0.1, "{decides:?}");
        assert!(decides.vertical_gain > decides.gain, "{decides:?}");
        assert!(decides.variance_explained > 0.5, "{decides:?}");
        assert!(ignored.gain.abs() < 0.01, "{ignored:?}");
    }
}
