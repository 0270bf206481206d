//! Writing mono WAV files (16-bit PCM, the most portable choice) atomically, and the click
//! track used to listen to beats.

use std::path::Path;

use crate::AudioError;
use crate::decode::Audio;

/// Writes `audio` as 16-bit mono WAV through a temporary file in the same folder and a rename,
/// so readers never see a half-written file. Samples are clipped to [-1, 1].
pub fn write_wav(path: &Path, audio: &Audio) -> Result<(), AudioError> {
    let werr = |source| AudioError::Write {
        path: path.to_path_buf(),
        source,
    };
    let n = audio.samples.len();
    let data_len = u32::try_from(n * 2)
        .ok()
        .filter(|l| *l <= u32::MAX - 36)
        .ok_or_else(|| werr(std::io::Error::other("too long for a WAV file (4 GiB)")))?;
    let mut bytes = Vec::with_capacity(44 + n * 2);
    bytes.extend_from_slice(b"RIFF");
    bytes.extend_from_slice(&(36 + data_len).to_le_bytes());
    bytes.extend_from_slice(b"WAVEfmt ");
    bytes.extend_from_slice(&16u32.to_le_bytes());
    bytes.extend_from_slice(&1u16.to_le_bytes()); // PCM
    bytes.extend_from_slice(&1u16.to_le_bytes()); // mono
    bytes.extend_from_slice(&audio.sample_rate.to_le_bytes());
    bytes.extend_from_slice(&(audio.sample_rate * 2).to_le_bytes());
    bytes.extend_from_slice(&2u16.to_le_bytes());
    bytes.extend_from_slice(&16u16.to_le_bytes());
    bytes.extend_from_slice(b"data");
    bytes.extend_from_slice(&data_len.to_le_bytes());
    for s in &audio.samples {
        let v = (s.clamp(-1.0, 1.0) * 32767.0).round() as i16;
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    write_atomic(path, &bytes)
}

/// Writes `bytes` to `path` via a temporary sibling file and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), AudioError> {
    choreo_atomic::write(path, bytes).map_err(|source| AudioError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// Peak level (linear) of the clicks of [`write_click_track`]: audible over a song normalised to
/// -23 LUFS without drowning it.
pub const CLICK_LEVEL: f32 = 0.3;

/// Writes `song`, prepared like every analysed song ([`crate::prepare`]: mono, 44.1 kHz,
/// -23 LUFS), with a click ([`add_clicks`] at [`CLICK_LEVEL`]) at every time in `beat_times_s`
/// (seconds), as a WAV file at `out`: listening to it tells whether the beats follow the music.
pub fn write_click_track(song: &Path, beat_times_s: &[f64], out: &Path) -> Result<(), AudioError> {
    let mut audio = crate::prepare(song)?;
    add_clicks(&mut audio, beat_times_s, CLICK_LEVEL);
    write_wav(out, &audio)
}

/// Adds a short click (a 1 kHz tone burst of 30 ms with a 5 ms fade-out... a "tick") at every
/// time in `times_s`, with peak `level` (linear).
pub fn add_clicks(audio: &mut Audio, times_s: &[f64], level: f32) {
    let sr = f64::from(audio.sample_rate);
    let len = (0.03 * sr) as usize;
    for &t in times_s {
        let start = (t * sr).round();
        if start.is_nan() || start < 0.0 {
            continue;
        }
        let start = start as usize;
        for i in 0..len {
            let Some(s) = audio.samples.get_mut(start + i) else {
                break;
            };
            let env = (-(i as f64) / (0.006 * sr)).exp();
            let tone = (2.0 * std::f64::consts::PI * 1000.0 * i as f64 / sr).sin();
            *s += (f64::from(level) * env * tone) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wav_round_trips_through_the_decoder() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.wav");
        let mut a = Audio {
            samples: vec![0.0; 8_000],
            sample_rate: 8_000,
        };
        add_clicks(&mut a, &[0.25, 0.75], 0.5);
        write_wav(&path, &a).unwrap();
        let b = crate::decode::load(&path).unwrap();
        assert_eq!(b.sample_rate, 8_000);
        assert_eq!(b.samples.len(), 8_000);
        let err = a
            .samples
            .iter()
            .zip(&b.samples)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max);
        assert!(err < 1e-4, "{err}");
        assert!(b.samples[2_000..2_240].iter().any(|s| s.abs() > 0.3));
    }
}
