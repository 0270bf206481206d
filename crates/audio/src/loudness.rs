//! EBU R128 loudness: measure with the `ebur128` crate, apply the gain ourselves.
//!
//! The paper normalises every song with ffmpeg-normalize (EBU R128, default target -23 LUFS).
//! We measure the *mono* signal that the features see (integrated loudness, ITU-R BS.1770-4
//! gating, and 4x-oversampled true peak), then apply one linear gain:
//! `gain = min(10^((target - L) / 20), 10^(max_true_peak / 20) / true_peak)`, so a quiet song is
//! brought up only as far as its true peak allows (default ceiling -2 dBTP, ffmpeg-normalize's
//! default). Silence (no gated blocks, `L = -inf`) gets gain 1.

use ebur128::{EbuR128, Mode};

use crate::AudioError;

/// Normalisation targets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalizeConfig {
    /// Integrated loudness target (LUFS). Default -23 (EBU R128).
    pub target_lufs: f64,
    /// True-peak ceiling after the gain (dBTP). Default -2 (ffmpeg-normalize's default).
    pub max_true_peak_dbtp: f64,
}

impl Default for NormalizeConfig {
    fn default() -> Self {
        Self {
            target_lufs: -23.0,
            max_true_peak_dbtp: -2.0,
        }
    }
}

/// A loudness measurement of a mono signal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Loudness {
    /// Integrated loudness (LUFS); `-inf` for silence.
    pub integrated_lufs: f64,
    /// True peak (linear, 1.0 = full scale).
    pub true_peak: f64,
}

impl Loudness {
    /// True peak in dBTP.
    pub fn true_peak_dbtp(&self) -> f64 {
        20.0 * self.true_peak.log10()
    }

    /// The linear gain that brings this signal to `cfg` (see the module docs).
    pub fn gain(&self, cfg: &NormalizeConfig) -> f64 {
        if !self.integrated_lufs.is_finite() {
            return 1.0;
        }
        let mut gain = 10f64.powf((cfg.target_lufs - self.integrated_lufs) / 20.0);
        if self.true_peak > 0.0 {
            let ceiling = 10f64.powf(cfg.max_true_peak_dbtp / 20.0) / self.true_peak;
            gain = gain.min(ceiling);
        }
        gain
    }
}

/// A streaming loudness meter for one mono channel.
pub struct LoudnessMeter {
    inner: EbuR128,
}

impl LoudnessMeter {
    /// A meter for mono audio at `sample_rate` Hz.
    pub fn new(sample_rate: u32) -> Result<Self, AudioError> {
        let inner = EbuR128::new(1, sample_rate, Mode::I | Mode::TRUE_PEAK)
            .map_err(|e| AudioError::Loudness(format!("{e:?}")))?;
        Ok(Self { inner })
    }

    /// Adds samples.
    pub fn push(&mut self, samples: &[f32]) -> Result<(), AudioError> {
        self.inner
            .add_frames_f32(samples)
            .map_err(|e| AudioError::Loudness(format!("{e:?}")))
    }

    /// The measurement so far.
    pub fn result(&self) -> Result<Loudness, AudioError> {
        let integrated_lufs = self
            .inner
            .loudness_global()
            .map_err(|e| AudioError::Loudness(format!("{e:?}")))?;
        let true_peak = self
            .inner
            .true_peak(0)
            .map_err(|e| AudioError::Loudness(format!("{e:?}")))?;
        Ok(Loudness {
            integrated_lufs,
            true_peak,
        })
    }
}

/// Measures a whole mono buffer.
pub fn measure(samples: &[f32], sample_rate: u32) -> Result<Loudness, AudioError> {
    let mut m = LoudnessMeter::new(sample_rate)?;
    // ebur128 processes in blocks internally; large slices are fine.
    m.push(samples)?;
    m.result()
}

/// Scales `samples` in place by `gain`.
pub fn apply_gain(samples: &mut [f32], gain: f64) {
    let g = gain as f32;
    for s in samples {
        *s *= g;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sine(amp: f32, secs: f64) -> Vec<f32> {
        let n = (44_100.0 * secs) as usize;
        (0..n)
            .map(|i| amp * (2.0 * std::f32::consts::PI * 1000.0 * i as f32 / 44_100.0).sin())
            .collect()
    }

    #[test]
    fn full_scale_sine_is_minus_3_lufs_mono() {
        // BS.1770: a 0 dBFS 1 kHz sine in one channel reads -3.01 LUFS.
        let l = measure(&sine(1.0, 5.0), 44_100).unwrap();
        assert!((l.integrated_lufs + 3.01).abs() < 0.05, "{l:?}");
    }

    #[test]
    fn gain_reaches_target_and_respects_true_peak() {
        let cfg = NormalizeConfig::default();
        let mut x = sine(0.01, 5.0);
        let l = measure(&x, 44_100).unwrap();
        let g = l.gain(&cfg);
        apply_gain(&mut x, g);
        let after = measure(&x, 44_100).unwrap();
        assert!((after.integrated_lufs + 23.0).abs() < 0.05, "{after:?}");
        // A very loud target would clip: the ceiling wins.
        let loud = NormalizeConfig {
            target_lufs: 0.0,
            max_true_peak_dbtp: -2.0,
        };
        let g2 = l.gain(&loud);
        assert!((l.true_peak * g2 - 10f64.powf(-0.1)).abs() < 1e-9);
    }

    #[test]
    fn silence_keeps_unit_gain() {
        let l = measure(&vec![0.0; 44_100 * 2], 44_100).unwrap();
        assert_eq!(l.gain(&NormalizeConfig::default()), 1.0);
    }
}
