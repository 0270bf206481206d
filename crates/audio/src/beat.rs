//! Dynamic-programming beat tracker (Ellis 2007, "Beat Tracking by Dynamic Programming"), a
//! line-by-line port of `librosa.beat.beat_track` (librosa 0.11, static tempo).
//!
//! Equivalent: `librosa.beat.beat_track(onset_envelope=env, sr=sr, hop_length=hop,
//! start_bpm=120, tightness=100, trim=True)`, where `env` is the median-aggregated onset
//! strength ([`crate::onset::Aggregate::Median`]). Steps:
//! 1. tempo from [`crate::tempo::tempo`]; `fpb = round(frame_rate * 60 / bpm)` frames per beat;
//! 2. normalise the envelope by its standard deviation (ddof 1) and smooth it with a Gaussian of
//!    `2 fpb + 1` taps, `exp(-0.5 (k * 32 / fpb)^2)` (librosa's same-mode convolution, which
//!    never uses the envelope's first sample);
//! 3. DP: `cum[i] = local[i] + max_{loc in [i - 2 fpb, i - round(fpb / 2)]} cum[loc] -
//!    tightness * ln((i - loc) / fpb)^2`; leading frames below 1% of the maximal local score
//!    start no chain;
//! 4. backtrack from the last local maximum of `cum` that is at least half the median of the
//!    local maxima;
//! 5. trim: drop beats in the leading and trailing stretches whose local score is at most half
//!    the RMS of the (Hann-5 smoothed) local score at the beats.

use rayon::prelude::*;

use crate::tempo::{TempoConfig, tempo};

/// Beat tracking settings (librosa defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeatConfig {
    /// How strictly the beats follow the tempo. Default 100.
    pub tightness: f64,
    /// Remove weak leading/trailing beats. Default true.
    pub trim: bool,
    /// Tempo estimation.
    pub tempo: TempoConfig,
}

impl Default for BeatConfig {
    fn default() -> Self {
        Self {
            tightness: 100.0,
            trim: true,
            tempo: TempoConfig::default(),
        }
    }
}

/// Result of [`beat_track`].
#[derive(Debug, Clone, PartialEq)]
pub struct Beats {
    /// Global tempo (BPM); 0 when the envelope has no onset at all.
    pub bpm: f64,
    /// Beat positions as frame indices of the envelope, increasing.
    pub frames: Vec<usize>,
    /// The beats that start a bar (a subset of `frames`); empty when the tracker does not
    /// find bars (librosa's does not).
    pub downbeats: Vec<usize>,
}

/// Tracks beats in an onset envelope with `hop` samples per frame at `sample_rate` Hz.
/// An all-zero (or empty) envelope gives no beats and 0 BPM, as librosa.
pub fn beat_track(env: &[f32], sample_rate: u32, hop: f64, cfg: &BeatConfig) -> Beats {
    if !env.iter().any(|&v| v != 0.0) {
        return Beats {
            bpm: 0.0,
            frames: Vec::new(),
            downbeats: Vec::new(),
        };
    }
    let bpm = tempo(env, sample_rate, hop, &cfg.tempo);
    let frame_rate = f64::from(sample_rate) / hop;
    let frames = track_with_tempo(env, frame_rate, bpm, cfg.tightness, cfg.trim);
    Beats {
        bpm,
        frames,
        downbeats: Vec::new(),
    }
}

/// The DP given a tempo (librosa's `__beat_tracker`).
pub fn track_with_tempo(
    env: &[f32],
    frame_rate: f64,
    bpm: f64,
    tightness: f64,
    trim: bool,
) -> Vec<usize> {
    let n = env.len();
    if n == 0 || bpm.is_nan() || bpm <= 0.0 || !bpm.is_finite() {
        return Vec::new();
    }
    let fpb = (frame_rate * 60.0 / bpm).round_ties_even().max(1.0);
    let local = local_score(&normalize(env), fpb);
    let (backlink, cum) = dp(&local, fpb, tightness);
    let mut is_beat = vec![false; n];
    let mut i = last_beat(&cum) as i64;
    while i >= 0 {
        let Some(flag) = is_beat.get_mut(i as usize) else {
            break;
        };
        if *flag {
            break; // a cycle would be a bug; never loop forever
        }
        *flag = true;
        i = backlink[i as usize];
    }
    trim_beats(&local, &mut is_beat, trim);
    is_beat
        .iter()
        .enumerate()
        .filter_map(|(i, &b)| b.then_some(i))
        .collect()
}

// librosa runs the tracker in the envelope's dtype (float32): the normalised envelope, the local
// score and the cumulative score are stored as f32 between f64 operations, and we do the same so
// that near-ties break the same way.
fn normalize(env: &[f32]) -> Vec<f32> {
    let n = env.len() as f64;
    let mean = env.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
    let var = env
        .iter()
        .map(|&v| (f64::from(v) - mean).powi(2))
        .sum::<f64>()
        / (n - 1.0).max(1.0);
    let denom = var.sqrt() as f32 + f32::MIN_POSITIVE;
    env.iter().map(|&v| v / denom).collect()
}

fn local_score(env: &[f32], fpb: f64) -> Vec<f32> {
    let half = fpb as i64;
    let window: Vec<f64> = (-half..=half)
        .map(|k| (-0.5 * (k as f64 * 32.0 / fpb).powi(2)).exp())
        .collect();
    let n = env.len() as i64;
    let k_len = window.len() as i64;
    let mid = k_len / 2;
    // Frames are independent (each keeps librosa's own summation order), so they run in
    // parallel.
    (0..n)
        .into_par_iter()
        .map(|i| {
            let lo = (i + mid - n + 1).max(0);
            let hi = (i + mid).min(k_len);
            (lo..hi).fold(0f32, |acc, k| {
                (f64::from(acc) + window[k as usize] * f64::from(env[(i + mid - k) as usize]))
                    as f32
            })
        })
        .collect()
}

fn dp(local: &[f32], fpb: f64, tightness: f64) -> (Vec<i64>, Vec<f32>) {
    let n = local.len();
    let max_local = local.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let thresh = 0.01 * f64::from(max_local);
    let mut backlink = vec![-1i64; n];
    let mut cum = vec![0.0f32; n];
    let tight = f64::from(tightness as f32); // librosa passes tightness as float32
    let near = (fpb / 2.0).round_ties_even() as i64;
    let far = (2.0 * fpb) as i64;
    let ln_fpb = fpb.ln();
    // The transition penalty depends only on the distance `i - loc` (near..=far): tabulate it
    // once instead of taking a logarithm per candidate (same expression, so the same values).
    let penalty: Vec<f64> = (0..=far.max(0))
        .map(|d| tight * ((d as f64).ln() - ln_fpb).powi(2))
        .collect();
    let mut first_beat = true;
    for i in 0..n {
        let ii = i as i64;
        let mut best = f64::NEG_INFINITY;
        let mut loc_best = -1i64;
        // librosa: range(i - round(fpb/2), i - 2*fpb - 1, -1), stopping below 0.
        let mut loc = ii - near;
        while loc > ii - far - 1 {
            if loc < 0 {
                break;
            }
            let Some(&pen) = penalty.get((ii - loc) as usize) else {
                break;
            };
            let score = f64::from(cum[loc as usize]) - pen;
            if score > best {
                best = score;
                loc_best = loc;
            }
            loc -= 1;
        }
        cum[i] = if loc_best >= 0 {
            (f64::from(local[i]) + best) as f32
        } else {
            local[i]
        };
        if first_beat && f64::from(local[i]) < thresh {
            backlink[i] = -1;
        } else {
            backlink[i] = loc_best;
            first_beat = false;
        }
    }
    (backlink, cum)
}

fn last_beat(cum: &[f32]) -> usize {
    let n = cum.len();
    // util.localmax with edge padding: x[i] > x[i-1] and x[i] >= x[i+1].
    let is_max = |i: usize| {
        let prev = if i == 0 { cum[0] } else { cum[i - 1] };
        let next = if i + 1 == n { cum[i] } else { cum[i + 1] };
        cum[i] > prev && cum[i] >= next
    };
    let mut maxima: Vec<f64> = (0..n)
        .filter(|&i| is_max(i))
        .map(|i| f64::from(cum[i]))
        .collect();
    if maxima.is_empty() {
        return n - 1;
    }
    maxima.sort_unstable_by(f64::total_cmp);
    let m = maxima.len();
    let median = if m % 2 == 1 {
        maxima[m / 2]
    } else {
        0.5 * (maxima[m / 2 - 1] + maxima[m / 2])
    };
    let threshold = 0.5 * median;
    (0..n)
        .rev()
        .find(|&i| is_max(i) && f64::from(cum[i]) >= threshold)
        .unwrap_or(n - 1)
}

fn trim_beats(local: &[f32], is_beat: &mut [bool], trim: bool) {
    let n = local.len();
    let at_beats: Vec<f64> = (0..n)
        .filter(|&i| is_beat[i])
        .map(|i| f64::from(local[i]))
        .collect();
    let threshold = if trim && !at_beats.is_empty() {
        // np.convolve(local[beats], hanning(5))[2 : n + 2] (the slice can run past the "same"
        // part into the tail of the full convolution, exactly as librosa).
        let w = [0.0, 0.5, 1.0, 0.5, 0.0];
        let b = at_beats.len();
        let full: Vec<f64> = (0..b + 4)
            .map(|k| {
                (0..5)
                    .filter(|&j| k >= j && k - j < b)
                    .map(|j| w[j] * at_beats[k - j])
                    .sum()
            })
            .collect();
        let end = (n + 2).min(full.len());
        let smooth = &full[2.min(end)..end];
        let ms = smooth.iter().map(|v| v * v).sum::<f64>() / smooth.len().max(1) as f64;
        0.5 * ms.sqrt()
    } else {
        0.0
    };
    let mut i = 0;
    while i < n && f64::from(local[i]) <= threshold {
        is_beat[i] = false;
        i += 1;
    }
    let mut j = n;
    while j > 0 && f64::from(local[j - 1]) <= threshold {
        is_beat[j - 1] = false;
        j -= 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clicks(frame_rate: f64, bpm: f64, secs: f64, offset: usize) -> Vec<f32> {
        let n = (frame_rate * secs) as usize;
        let period = (frame_rate * 60.0 / bpm) as usize;
        (0..n)
            .map(|i| {
                if i >= offset && (i - offset).is_multiple_of(period) {
                    1.0
                } else {
                    0.01
                }
            })
            .collect()
    }

    #[test]
    fn locks_onto_a_click_train() {
        let env = clicks(100.0, 120.0, 30.0, 7);
        let b = beat_track(&env, 44_100, 441.0, &BeatConfig::default());
        assert!((b.bpm - 120.0).abs() < 1e-9);
        assert!(b.frames.len() >= 58, "{:?}", b.frames);
        for f in &b.frames {
            assert_eq!((f - 7) % 50, 0, "beat at {f}");
        }
    }

    #[test]
    fn no_onsets_no_beats() {
        let b = beat_track(&vec![0.0; 1000], 44_100, 441.0, &BeatConfig::default());
        assert_eq!(
            b,
            Beats {
                bpm: 0.0,
                frames: vec![],
                downbeats: vec![]
            }
        );
        assert!(
            beat_track(&[], 44_100, 441.0, &BeatConfig::default())
                .frames
                .is_empty()
        );
    }
}
