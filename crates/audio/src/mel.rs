//! Slaney mel filterbank and `power_to_db`.
//!
//! Equivalent: `librosa.filters.mel(sr=sr, n_fft=n_fft, n_mels=128, fmin=0, fmax=sr/2,
//! htk=False, norm='slaney')` (weights computed in f64, stored as f32 as librosa does) and
//! `librosa.power_to_db(S, ref=1.0, amin=1e-10, top_db=80.0)`.

use crate::simd::{avx2_dispatch, dot_f32, dot_f64_f32};
use crate::stft::Spectrum;

/// Hz to mel on the Slaney (Auditory Toolbox) scale: linear below 1 kHz (200/3 Hz per mel),
/// logarithmic above (`librosa.hz_to_mel(f, htk=False)`).
pub fn hz_to_mel(hz: f64) -> f64 {
    const F_SP: f64 = 200.0 / 3.0;
    const MIN_LOG_HZ: f64 = 1000.0;
    let min_log_mel = MIN_LOG_HZ / F_SP;
    let logstep = 6.4f64.ln() / 27.0;
    if hz >= MIN_LOG_HZ {
        min_log_mel + (hz / MIN_LOG_HZ).ln() / logstep
    } else {
        hz / F_SP
    }
}

/// Inverse of [`hz_to_mel`] (`librosa.mel_to_hz(m, htk=False)`).
pub fn mel_to_hz(mel: f64) -> f64 {
    const F_SP: f64 = 200.0 / 3.0;
    const MIN_LOG_HZ: f64 = 1000.0;
    let min_log_mel = MIN_LOG_HZ / F_SP;
    let logstep = 6.4f64.ln() / 27.0;
    if mel >= min_log_mel {
        MIN_LOG_HZ * (logstep * (mel - min_log_mel)).exp()
    } else {
        F_SP * mel
    }
}

/// A mel filterbank stored sparsely: each band keeps only its non-zero FFT bins.
#[derive(Debug, Clone)]
pub struct MelFilterbank {
    bands: Vec<Band>,
    n_bins: usize,
}

impl MelFilterbank {
    /// Slaney-normalised triangular filters (area-normalised: `2 / (f_{i+2} - f_i)`), `n_mels`
    /// bands between `fmin` and `fmax` Hz over the `n_fft / 2 + 1` bins of an `n_fft`-point FFT.
    pub fn slaney(sample_rate: u32, n_fft: usize, n_mels: usize, fmin: f64, fmax: f64) -> Self {
        let n_bins = n_fft / 2 + 1;
        let sr = f64::from(sample_rate);
        let fft_freqs: Vec<f64> = (0..n_bins)
            .map(|i| i as f64 * (sr / 2.0) / (n_bins - 1).max(1) as f64)
            .collect();
        let (lo, hi) = (hz_to_mel(fmin), hz_to_mel(fmax));
        let n_pts = n_mels + 2;
        let mel_f: Vec<f64> = (0..n_pts)
            .map(|i| mel_to_hz(lo + (hi - lo) * i as f64 / (n_pts - 1) as f64))
            .collect();
        let bands = (0..n_mels)
            .map(|i| {
                let (f0, f1, f2) = (mel_f[i], mel_f[i + 1], mel_f[i + 2]);
                let enorm = 2.0 / (f2 - f0);
                let w: Vec<f32> = fft_freqs
                    .iter()
                    .map(|&f| {
                        let lower = (f - f0) / (f1 - f0);
                        let upper = (f2 - f) / (f2 - f1);
                        (lower.min(upper).max(0.0) * enorm) as f32
                    })
                    .collect();
                let first = w.iter().position(|&v| v != 0.0).unwrap_or(0);
                let last = w.iter().rposition(|&v| v != 0.0).map_or(first, |p| p + 1);
                (first, w[first..last.max(first)].to_vec())
            })
            .collect();
        Self { bands, n_bins }
    }

    /// Number of bands.
    pub fn n_mels(&self) -> usize {
        self.bands.len()
    }

    /// FFT bins expected by [`Self::apply`].
    pub fn n_bins(&self) -> usize {
        self.n_bins
    }

    /// Mel power of one power-spectrum frame (`mel_basis @ S[:, t]`).
    pub fn apply(&self, power: &[f64], out: &mut [f64]) {
        mel_f64(&self.bands, power, out);
    }

    /// [`Self::apply`] rounded to f32 (how the mel power is stored).
    pub fn apply_f32(&self, power: &[f64], out: &mut [f32]) {
        mel_f64_to_f32(&self.bands, power, out);
    }

    /// Mel power of a float32 power spectrum, summed in float32 (the fast beat-grid path;
    /// the relative rounding error of a band sum is about 1e-6, far below what onset detection
    /// notices).
    pub fn apply_f32_power(&self, power: &[f32], out: &mut [f32]) {
        mel_f32(&self.bands, power, out);
    }

    /// Mel power of a spectrum in either precision, stored as f32.
    pub fn apply_spectrum(&self, power: Spectrum<'_>, out: &mut [f32]) {
        match power {
            Spectrum::F64(p) => self.apply_f32(p, out),
            Spectrum::F32(p) => self.apply_f32_power(p, out),
        }
    }
}

/// One band: its first FFT bin and its non-zero weights.
type Band = (usize, Vec<f32>);

avx2_dispatch! {
    fn mel_f64(bands: &[Band], power: &[f64], out: &mut [f64]) {
        for ((start, w), o) in bands.iter().zip(out.iter_mut()) {
            *o = power.get(*start..*start + w.len()).map_or(0.0, |p| dot_f64_f32(p, w));
        }
    }
}

avx2_dispatch! {
    fn mel_f64_to_f32(bands: &[Band], power: &[f64], out: &mut [f32]) {
        for ((start, w), o) in bands.iter().zip(out.iter_mut()) {
            *o = power.get(*start..*start + w.len()).map_or(0.0, |p| dot_f64_f32(p, w)) as f32;
        }
    }
}

avx2_dispatch! {
    fn mel_f32(bands: &[Band], power: &[f32], out: &mut [f32]) {
        for ((start, w), o) in bands.iter().zip(out.iter_mut()) {
            *o = power.get(*start..*start + w.len()).map_or(0.0, |p| dot_f32(p, w));
        }
    }
}

/// librosa's `amin` for `power_to_db`.
pub const AMIN: f64 = 1e-10;
/// librosa's `top_db` for `power_to_db`.
pub const TOP_DB: f64 = 80.0;

/// `10 * log10(max(amin, x))` (`ref = 1`).
pub fn db(x: f64) -> f64 {
    10.0 * x.max(AMIN).log10()
}

/// [`db`] in float32 arithmetic, as librosa computes it on a float32 spectrogram.
pub fn db_f32(x: f32) -> f32 {
    10.0 * x.max(AMIN as f32).log10()
}

/// [`db_f32`] without libm: `ln x = e ln 2 + 2 atanh((m - 1) / (m + 1))` with `x = m 2^e`,
/// `m` in `[sqrt(1/2), sqrt(2))` and five terms of the atanh series (truncation below 4e-10),
/// written so that LLVM vectorises a loop over it. Agrees with `db_f32` to a few f32 ulps of
/// the dB value (below 5e-7 of it, i.e. 5e-5 dB at 100 dB); used on the beat grid, whose
/// 100 frames/s x 128 bands of logarithms were the largest cost after the FFTs. Infinite
/// power is clamped to `f32::MAX` (385 dB).
pub fn db_f32_fast(x: f32) -> f32 {
    const DB_PER_NEPER: f32 = 10.0 / std::f32::consts::LN_10;
    let x = x.clamp(AMIN as f32, f32::MAX);
    let bits = x.to_bits();
    let e = ((bits >> 23) & 0xff) as i32 - 127;
    let m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000); // [1, 2)
    let big = m > std::f32::consts::SQRT_2;
    let (m, e) = if big { (0.5 * m, e + 1) } else { (m, e) };
    let t = (m - 1.0) / (m + 1.0);
    let t2 = t * t;
    let series = 1.0 + t2 * (1.0 / 3.0 + t2 * (1.0 / 5.0 + t2 * (1.0 / 7.0 + t2 * (1.0 / 9.0))));
    let ln = e as f32 * std::f32::consts::LN_2 + 2.0 * t * series;
    ln * DB_PER_NEPER
}

/// `librosa.power_to_db(S, ref=1.0, amin=1e-10, top_db)` in place on dB values that were
/// already converted with [`db`]: clamps everything to at least `max - top_db`, the maximum being
/// taken over the whole array (the whole song), as librosa does. Runs in parallel; the maximum
/// and the clamp are exact, so the result does not depend on the split.
pub fn apply_top_db(values_db: &mut [f32], top_db: f64) {
    use rayon::prelude::*;
    const CHUNK: usize = 1 << 14;
    let max = values_db
        .par_chunks(CHUNK)
        .map(|c| c.iter().copied().fold(f32::NEG_INFINITY, f32::max))
        .reduce(|| f32::NEG_INFINITY, f32::max);
    if !max.is_finite() {
        return;
    }
    let floor = (f64::from(max) - top_db) as f32;
    values_db.par_chunks_mut(CHUNK).for_each(|c| {
        for v in c {
            if *v < floor {
                *v = floor;
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slaney_scale_round_trips_and_has_its_knee_at_1khz() {
        assert!((hz_to_mel(1000.0) - 15.0).abs() < 1e-12);
        for hz in [0.0, 200.0, 999.0, 1000.0, 4000.0, 22_050.0] {
            assert!((mel_to_hz(hz_to_mel(hz)) - hz).abs() < 1e-9 * hz.max(1.0));
        }
    }

    #[test]
    fn filters_are_area_normalised_triangles() {
        let fb = MelFilterbank::slaney(44_100, 2048, 128, 0.0, 22_050.0);
        assert_eq!(fb.n_mels(), 128);
        // A flat spectrum of 1 gives each band roughly its area times bins per Hz: 2/(f2-f0) *
        // (f2-f0)/2 * bins/Hz = bins per Hz.
        let ones = vec![1.0; 1025];
        let mut out = vec![0.0; 128];
        fb.apply(&ones, &mut out);
        let bins_per_hz = 2048.0 / 44_100.0;
        for (i, v) in out.iter().enumerate().skip(40) {
            assert!((v / bins_per_hz - 1.0).abs() < 0.05, "band {i}: {v}");
        }
    }

    #[test]
    fn fast_db_matches_libm_over_the_whole_range() {
        let mut worst = 0f32;
        // Every 997th f32 bit pattern from below amin to f32::MAX, plus the edges.
        let mut bits = 0x2000_0000u32;
        while bits < 0x7f80_0000 {
            let x = f32::from_bits(bits);
            // Relative to the value (f32 ulps); at least 10 dB so values near 0 dB count too.
            let rel = (db_f32_fast(x) - db_f32(x)).abs() / db_f32(x).abs().max(10.0);
            worst = worst.max(rel);
            bits += 997;
        }
        assert!(worst < 5e-7, "{worst}");
        assert_eq!(db_f32_fast(0.0), db_f32(0.0));
        assert!((db_f32_fast(1.0)).abs() < 1e-6);
        assert!((db_f32_fast(f32::INFINITY) - 385.3).abs() < 0.1);
    }

    #[test]
    fn top_db_clamps_relative_to_the_global_max() {
        let mut v = vec![db(1.0) as f32, db(1e-12) as f32, db(1e-5) as f32];
        apply_top_db(&mut v, 80.0);
        assert_eq!(v, vec![0.0, -80.0, -50.0]);
    }
}
