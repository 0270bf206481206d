//! What the learned beat tracker hears: the beat grid's mel spectrogram in dB, pooled to
//! [`N_BANDS`] bands, and its rise (spectral flux), 100 frames per second.
//!
//! Beats are scored within 70 ms, so the motion grid (24 fps, 42 ms a frame) is too coarse to
//! decide them on; the tracker works at [`BEAT_FPS`] and its beat times are exact to 10 ms.
//! The spectrogram is the one librosa's tracker reads too (128 Slaney mel bands of a 2048-point
//! STFT, hop 441 at 44.1 kHz, centred frames, dB with the top 80 dB kept;
//! [`crate::features::beat_grid_db`]), so [`crate::features::FeatureExtractor`] feeds the
//! network from the pass it already makes, with no second STFT; [`crate::features::beat_input`]
//! computes it for audio in memory.

use crate::AudioError;

/// Frame rate of the beat tracker (frames per second).
pub const BEAT_FPS: f64 = 100.0;

/// Mel bands of the spectrogram the input is pooled from.
pub const SOURCE_BANDS: usize = 128;

/// Bands of the input: adjacent pairs of the source bands averaged.
pub const N_BANDS: usize = SOURCE_BANDS / 2;

/// Input channels per frame: the pooled bands (in bels, dB / 10), then their positive first
/// difference (the spectral flux that marks onsets).
pub const N_INPUTS: usize = 2 * N_BANDS;

/// Beat-tracker input of a song: `num_frames` rows of [`N_INPUTS`] values, frame-major.
#[derive(Debug, Clone, PartialEq)]
pub struct BeatInput {
    /// Frame-major values, `num_frames * N_INPUTS`.
    pub values: Vec<f32>,
    /// Frames at [`BEAT_FPS`].
    pub num_frames: usize,
}

impl BeatInput {
    /// Time (s) of frame `k`.
    pub fn time(k: usize) -> f64 {
        k as f64 / BEAT_FPS
    }

    /// The row of frame `k`.
    pub fn frame(&self, k: usize) -> &[f32] {
        &self.values[k * N_INPUTS..(k + 1) * N_INPUTS]
    }
}

/// The input from a dB mel spectrogram at [`BEAT_FPS`] (frame-major, `n_mels` per frame,
/// which must be [`SOURCE_BANDS`]).
pub fn from_mel_db(mel_db: &[f32], n_mels: usize) -> Result<BeatInput, AudioError> {
    if n_mels != SOURCE_BANDS || !mel_db.len().is_multiple_of(SOURCE_BANDS) {
        return Err(AudioError::InvalidParameter(format!(
            "the learned beat tracker reads {SOURCE_BANDS} mel bands, got {n_mels} \
             ({} values)",
            mel_db.len()
        )));
    }
    let num_frames = mel_db.len() / SOURCE_BANDS;
    let mut values = vec![0f32; num_frames * N_INPUTS];
    for (row, src) in values
        .chunks_exact_mut(N_INPUTS)
        .zip(mel_db.chunks_exact(SOURCE_BANDS))
    {
        for (b, pair) in row[..N_BANDS].iter_mut().zip(src.chunks_exact(2)) {
            let v = 0.05 * (pair[0] + pair[1]);
            // A non-finite band (it cannot come from finite audio) reads as the floor.
            *b = if v.is_finite() { v } else { -10.0 };
        }
    }
    for k in 1..num_frames {
        let (before, after) = values.split_at_mut(k * N_INPUTS);
        let previous = &before[(k - 1) * N_INPUTS..(k - 1) * N_INPUTS + N_BANDS];
        let (bands, flux) = after[..N_INPUTS].split_at_mut(N_BANDS);
        for ((f, v), p) in flux.iter_mut().zip(bands.iter()).zip(previous) {
            *f = (v - p).max(0.0);
        }
    }
    Ok(BeatInput { values, num_frames })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::decode::Audio;
    use crate::features::beat_input;
    use crate::synth::click_song;

    #[test]
    fn clicks_light_up_the_flux_on_their_frames() {
        let audio = click_song(120.0, 4.0);
        let input = beat_input(&audio).unwrap();
        assert_eq!(input.num_frames, 401);
        let flux = |k: usize| input.frame(k)[N_BANDS..].iter().sum::<f32>();
        // A click every 0.5 s = every 50 frames; flux peaks within a frame of each.
        for beat in 1..7 {
            let k = beat * 50;
            let near = (k - 1..=k + 1).map(flux).fold(0.0f32, f32::max);
            let between = flux(k + 25);
            assert!(
                near > 4.0 * between.max(1e-3),
                "beat {beat}: {near} vs {between}"
            );
        }
    }

    #[test]
    fn other_rates_and_band_counts_are_refused() {
        let audio = Audio {
            samples: vec![0.0; 1000],
            sample_rate: 22_050,
        };
        assert!(beat_input(&audio).is_err());
        assert!(from_mel_db(&[0.0; 40], 40).is_err());
        assert!(from_mel_db(&[0.0; 130], 128).is_err());
    }
}
