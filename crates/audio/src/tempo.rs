//! Global tempo from an onset envelope: autocorrelation tempogram + log-normal tempo prior.
//!
//! Equivalent: `librosa.feature.tempo(onset_envelope=env, sr=sr, hop_length=hop,
//! start_bpm=120, std_bpm=1, ac_size=8, max_tempo=320, aggregate=np.mean)`, which is what
//! `librosa.beat.beat_track` calls. Steps, exactly as librosa 0.11:
//! 1. `win = floor(floor(ac_size * sr) / hop)` frames (8 s);
//! 2. pad the envelope by `win / 2` on each side with a linear ramp from 0 (`np.pad(...,
//!    mode='linear_ramp')`), take every length-`win` window (hop 1) centred on each frame,
//!    multiply by a periodic Hann window, autocorrelate (lags `0..win`), divide each frame by its
//!    maximum (`norm=np.inf`; all-zero frames stay zero), average over frames;
//! 3. `bpm[l] = 60 * frame_rate / l`; score `log1p(1e6 * ac[l]) - 0.5 * (log2(bpm[l]) -
//!    log2(start_bpm))^2 / std_bpm^2`, lags with `bpm >= max_tempo` excluded; the best lag wins
//!    (first on ties).

use std::sync::Arc;

use rayon::prelude::*;
use realfft::num_complex::Complex;
use realfft::{ComplexToReal, RealFftPlanner};

use crate::simd::avx2_dispatch;
use crate::sliding_dft::{RESEED_EVERY, SlidingHann};

/// Tempo estimation settings (librosa defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TempoConfig {
    /// Centre of the log-normal prior (BPM). Default 120.
    pub start_bpm: f64,
    /// Width of the prior in octaves. Default 1.
    pub std_bpm: f64,
    /// Autocorrelation window (s). Default 8.
    pub ac_size: f64,
    /// Tempi at or above this are never chosen (BPM). Default 320.
    pub max_tempo: f64,
}

impl Default for TempoConfig {
    fn default() -> Self {
        Self {
            start_bpm: 120.0,
            std_bpm: 1.0,
            ac_size: 8.0,
            max_tempo: 320.0,
        }
    }
}

/// Mean normalised autocorrelation tempogram over the whole envelope (`win` lags).
///
/// Each frame's autocorrelation is `r_t = IFFT(|FFT(frame_t)|^2)` (FFT size `2 win`, enough
/// for the linear autocorrelation of `win` samples), normalised by its maximum, which for an
/// autocorrelation is `r_t(0)`, the frame's energy. The inverse FFT is linear, so the mean of
/// the normalised autocorrelations is the inverse FFT of the mean of `|FFT(frame_t)|^2 /
/// r_t(0)`: the spectra are summed (in f64) and only one inverse FFT runs for the whole song
/// instead of one per frame. The frames' spectra come from a float32 sliding DFT
/// ([`crate::sliding_dft`]; librosa runs its float32 envelope through the FFT too, and the
/// result only feeds an argmax), in parallel.
pub fn mean_tempogram(env: &[f32], win: usize) -> Vec<f64> {
    let n = env.len();
    if win == 0 || n == 0 {
        return vec![0.0; win];
    }
    let half = win / 2;
    let padded: Vec<f32> = {
        let mut p = Vec::with_capacity(n + 2 * half);
        let first = f64::from(env[0]);
        let last = f64::from(env[n - 1]);
        p.extend((0..half).map(|i| (first * i as f64 / half as f64) as f32));
        p.extend_from_slice(env);
        p.extend((0..half).map(|j| (last * (half - 1 - j) as f64 / half as f64) as f32));
        p
    };
    // Each frame is zero-padded to twice its length (enough for the linear autocorrelation);
    // its spectrum comes from a sliding DFT, re-seeded by an FFT every few frames.
    let nfft = 2 * win;
    // Sum over `frames` of each frame's power spectrum divided by its energy.
    let part = |frames: std::ops::Range<usize>| -> Vec<f64> {
        let mut sliding = SlidingHann::new(win);
        let mut power = vec![0.0f32; win + 1];
        let mut acc = vec![0.0f64; win + 1];
        let first = frames.start;
        // Non-zero samples where the window is not zero (all but the first), kept exactly: a
        // frame that windows to zero contributes nothing (as in librosa), where the sliding
        // state would hold rounding residue instead of 0.
        let mut nonzero = 0usize;
        for t in frames {
            let Some(x) = padded.get(t..t + win) else {
                break;
            };
            if (t - first).is_multiple_of(RESEED_EVERY) {
                sliding.seed(x);
                nonzero = x[1..].iter().filter(|&&v| v != 0.0).count();
            } else {
                sliding.slide(padded[t - 1], x[win - 1]);
                // x[1..] lost x[0] (was x[1] of the previous frame) and gained x[win - 1].
                nonzero = nonzero + usize::from(x[win - 1] != 0.0) - usize::from(x[0] != 0.0);
            }
            if nonzero == 0 {
                continue;
            }
            sliding.power(&mut power);
            // The frame's energy r(0) by Parseval, from the same spectrum (bins 1 .. win - 1
            // stand for two each in the full 2 win-point DFT).
            let energy = parseval_energy(&power, nfft);
            if energy <= 0.0 {
                continue;
            }
            accumulate(&mut acc, &power, 1.0 / energy);
        }
        acc
    };
    // Fixed parts summed in a fixed order: the result does not depend on the thread count.
    const PARTS: usize = 8;
    let step = n.div_ceil(PARTS);
    let parts: Vec<Vec<f64>> = (0..PARTS)
        .into_par_iter()
        .map(|i| part(i * step..((i + 1) * step).min(n)))
        .collect();
    let inv: Arc<dyn ComplexToReal<f64>> = RealFftPlanner::<f64>::new().plan_fft_inverse(nfft);
    let mut sum: Vec<Complex<f64>> = (0..parts[0].len())
        .map(|j| Complex::new(parts.iter().map(|p| p[j]).sum(), 0.0))
        .collect();
    let mut ac = inv.make_output_vec();
    if inv.process(&mut sum, &mut ac).is_err() {
        return vec![0.0; win];
    }
    // realfft's inverse is unnormalised (a factor nfft); then the mean over the n frames.
    let scale = 1.0 / (nfft as f64 * n as f64);
    ac[..win].iter().map(|v| v * scale).collect()
}

avx2_dispatch! {
    /// `acc += power * scale`, widened to f64.
    fn accumulate(acc: &mut [f64], power: &[f32], scale: f64) {
        for (a, p) in acc.iter_mut().zip(power) {
            *a += f64::from(*p) * scale;
        }
    }
}

avx2_dispatch! {
    /// `sum_k |X(k)|^2 / n` over the whole `n`-point DFT of a real frame, from its
    /// `n / 2 + 1` non-negative bins, in f64 with four partial sums (fixed order).
    fn parseval_energy(power: &[f32], n: usize) -> f64 {
        let (Some(&first), Some(&last)) = (power.first(), power.last()) else {
            return 0.0;
        };
        let inner = &power[1..power.len().saturating_sub(1).max(1)];
        let mut lanes = [0f64; 4];
        let chunks = inner.chunks_exact(4);
        let tail: f64 = chunks.remainder().iter().map(|&v| f64::from(v)).sum();
        for c in chunks {
            for (l, v) in lanes.iter_mut().zip(c) {
                *l += f64::from(*v);
            }
        }
        let inner_sum = lanes.iter().sum::<f64>() + tail;
        (f64::from(first) + f64::from(last) + 2.0 * inner_sum) / n as f64
    }
}

/// Window length in frames for `ac_size` seconds: `floor(floor(ac_size * sr) / hop)`.
pub fn window_frames(ac_size: f64, sample_rate: u32, hop: f64) -> usize {
    ((ac_size * f64::from(sample_rate)).floor() / hop)
        .floor()
        .max(1.0) as usize
}

/// Estimated tempo (BPM) of an onset envelope with `hop` samples per frame at `sample_rate` Hz
/// (frame rate `sample_rate / hop`). An all-zero envelope gives the prior's favourite lag, as
/// librosa; [`crate::beat::beat_track`] reports 0 BPM for it instead.
pub fn tempo(env: &[f32], sample_rate: u32, hop: f64, cfg: &TempoConfig) -> f64 {
    let frame_rate = f64::from(sample_rate) / hop;
    let win = window_frames(cfg.ac_size, sample_rate, hop);
    let tg = mean_tempogram(env, win);
    let mut best = (f64::NEG_INFINITY, 0.0);
    let mut allowed = false;
    for (lag, &v) in tg.iter().enumerate().skip(1) {
        let bpm = 60.0 * frame_rate / lag as f64;
        allowed |= bpm < cfg.max_tempo;
        if !allowed {
            continue;
        }
        let prior = -0.5 * ((bpm.log2() - cfg.start_bpm.log2()) / cfg.std_bpm).powi(2);
        let score = (1e6 * v).ln_1p() + prior;
        if score > best.0 {
            best = (score, bpm);
        }
    }
    best.1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stft::hann_periodic;

    fn pulses(frame_rate: f64, bpm: f64, secs: f64) -> Vec<f32> {
        let n = (frame_rate * secs) as usize;
        let period = frame_rate * 60.0 / bpm;
        (0..n)
            .map(|i| {
                let ph = (i as f64 / period).fract();
                if ph < 1.0 / period { 1.0 } else { 0.0 }
            })
            .collect()
    }

    #[test]
    fn finds_the_pulse_rate() {
        for bpm in [100.0, 120.0, 150.0] {
            let env = pulses(100.0, bpm, 30.0);
            let t = tempo(&env, 44_100, 441.0, &TempoConfig::default());
            let lag = (6000.0 / bpm).round();
            assert!((t - 6000.0 / lag).abs() < 1e-9, "{bpm}: {t}");
        }
    }

    /// librosa's steps written out directly: every frame's autocorrelation by a sum over lags
    /// (f64), normalised by its lag-0 value, averaged.
    fn direct_tempogram(env: &[f32], win: usize) -> Vec<f64> {
        let (n, half) = (env.len(), win / 2);
        let mut p: Vec<f64> = (0..half)
            .map(|i| f64::from(env[0]) * i as f64 / half as f64)
            .collect();
        p.extend(env.iter().map(|&v| f64::from(v)));
        p.extend((0..half).map(|j| f64::from(env[n - 1]) * (half - 1 - j) as f64 / half as f64));
        let w = hann_periodic(win);
        let mut mean = vec![0.0; win];
        for t in 0..n {
            let x: Vec<f64> = (0..win).map(|i| p[t + i] * w[i]).collect();
            let r0: f64 = x.iter().map(|v| v * v).sum();
            if r0 <= 0.0 {
                continue;
            }
            for (lag, m) in mean.iter_mut().enumerate() {
                let r: f64 = (0..win - lag).map(|i| x[i] * x[i + lag]).sum();
                *m += r / r0 / n as f64;
            }
        }
        mean
    }

    #[test]
    fn tempogram_equals_the_direct_computation_across_silence() {
        // Pulses, then a stretch of exact silence longer than the window, then pulses again.
        let win = 64;
        let env: Vec<f32> = (0..600)
            .map(|i| match i {
                200..=400 => 0.0,
                _ if i % 13 == 0 => 3.0 + (i % 7) as f32,
                _ => 0.1 * (i % 3) as f32,
            })
            .collect();
        let fast = mean_tempogram(&env, win);
        let slow = direct_tempogram(&env, win);
        for (lag, (a, b)) in fast.iter().zip(&slow).enumerate() {
            assert!((a - b).abs() < 2e-5, "lag {lag}: {a} vs {b}");
        }
    }

    #[test]
    fn silence_has_no_tempo_preference_beyond_the_prior() {
        let env = vec![0f32; 3000];
        let tg = mean_tempogram(&env, 800);
        assert!(tg.iter().all(|&v| v == 0.0));
    }

    #[test]
    fn window_matches_librosa_time_to_frames() {
        assert_eq!(window_frames(8.0, 44_100, 441.0), 800);
        assert_eq!(window_frames(8.0, 44_100, 1837.5), 192);
        assert_eq!(window_frames(8.0, 22_050, 512.0), 344);
    }
}
