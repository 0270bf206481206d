//! The audio front end of choreo: any song in, the paper's music features out.
//!
//! Pipeline (paper section 4.6): decode (symphonia, any format, mono) -> resample to 44.1 kHz
//! (rubato) -> EBU R128 normalisation to -23 LUFS with true-peak protection (ebur128) ->
//! MFCC 13 + delta, onset strength, tempo and beats on the motion frame grid (24 fps by
//! default; frame `k` centred at `k / fps` s, fractional hop, no drift). Every feature function
//! is a port of its librosa 0.11 counterpart and names the equivalent call; the test suite checks
//! them against librosa itself (`tools/oracles/audio_*.py`).
//!
//! ```no_run
//! use std::path::Path;
//! let feats = choreo_audio::analyze_file(Path::new("song.ogg"), 24.0)?;
//! println!("{} frames, {:.1} BPM, {} beats", feats.num_frames, feats.tempo_bpm, feats.beat_times.len());
//! let x: [f32; 26] = feats.mfcc26(0); // the model's audio input for frame 0
//! # Ok::<(), choreo_audio::AudioError>(())
//! ```
//!
//! [`analyze_file`] streams: it never holds the decoded samples or the STFT, only mel power per
//! frame (see [`features`]), so a 2-hour file stays within a few hundred MB.

pub mod beat;
pub mod beat_continuity;
pub mod beat_dbn;
pub mod beat_eval;
pub mod beat_input;
pub mod beat_net;
pub mod bench;
pub mod decode;
mod error;
pub mod export;
pub mod features;
pub mod loudness;
pub mod mel;
pub mod mfcc;
pub mod midi;
pub mod onset;
mod opus;
pub mod power_fft;
mod report;
pub mod resample;
mod simd;
pub mod sliding_dft;
pub mod stft;
pub mod synth;
pub mod tempo;
pub mod wav;

use std::path::Path;

pub use decode::{Audio, StreamInfo};
pub use error::AudioError;
pub use features::{BeatTracker, FeatureConfig, SongFeatures};
pub use loudness::{Loudness, NormalizeConfig};
pub use report::{BeatTable, SongSummary};

use decode::AudioStream;
use features::FeatureExtractor;
use loudness::LoudnessMeter;
use resample::{StreamResampler, TARGET_RATE};

/// The paper's preprocessing: decode, mono, resample to 44.1 kHz, normalise to -23 LUFS
/// (true peak at most -2 dBTP). Equivalent: `ffmpeg-normalize` (EBU R128) then
/// `librosa.load(path, sr=44100)`.
pub fn prepare(path: &Path) -> Result<Audio, AudioError> {
    prepare_with(path, &NormalizeConfig::default()).map(|(a, _)| a)
}

/// [`prepare`] with explicit targets; also returns the loudness measured before the gain.
pub fn prepare_with(path: &Path, cfg: &NormalizeConfig) -> Result<(Audio, Loudness), AudioError> {
    let audio = decode::load(path)?;
    let mut audio = resample::resample(&audio, TARGET_RATE)?;
    let loud = loudness::measure(&audio.samples, audio.sample_rate)?;
    loudness::apply_gain(&mut audio.samples, loud.gain(cfg));
    Ok((audio, loud))
}

/// Beats and downbeats of the song at `path` by the shipped beat network ([`beat_net`]):
/// decoded, resampled and normalised as [`prepare`] does, then tracked.
pub fn track_beats_file(path: &Path) -> Result<beat_net::LearnedBeats, AudioError> {
    let audio = prepare(path)?;
    let input = features::beat_input(&audio)?;
    beat_net::shipped()?.track(&input, &beat_net::dbn_config())
}

/// Summary of a streamed analysis.
#[derive(Debug, Clone, PartialEq)]
pub struct FileAnalysis {
    /// The features.
    pub features: SongFeatures,
    /// Container and codec facts.
    pub info: StreamInfo,
    /// Loudness of the 44.1 kHz mono signal before normalisation.
    pub loudness: Loudness,
    /// The gain that was applied (linear).
    pub gain: f64,
    /// Duration decoded and analysed (s, at the native rate); at most
    /// [`FeatureConfig::max_seconds`].
    pub duration_s: f64,
    /// The file ended mid-stream (truncated); features cover what was there.
    pub truncated: bool,
}

/// [`prepare`] + [`features::analyze`] in one streaming pass.
pub fn analyze_file(path: &Path, fps: f64) -> Result<SongFeatures, AudioError> {
    analyze_file_with(
        path,
        &FeatureConfig::new(fps),
        &NormalizeConfig::default(),
        &mut |_| {},
    )
    .map(|a| a.features)
}

/// [`analyze_file`] with explicit settings; `progress(fraction)` is called as decoding advances
/// (when the container announces a duration).
pub fn analyze_file_with(
    path: &Path,
    cfg: &FeatureConfig,
    norm: &NormalizeConfig,
    progress: &mut dyn FnMut(f64),
) -> Result<FileAnalysis, AudioError> {
    let mut stream = AudioStream::open(path)?;
    let info = stream.info().clone();
    let mut rs = StreamResampler::new(info.sample_rate, TARGET_RATE)?;
    let mut meter = LoudnessMeter::new(TARGET_RATE)?;
    let mut fx = FeatureExtractor::new(*cfg, TARGET_RATE)?;
    let (mut chunk, mut out) = (Vec::new(), Vec::new());
    let mut feed = |out: &mut Vec<f32>| -> Result<(), AudioError> {
        meter.push(out)?;
        fx.push(out)?;
        out.clear();
        Ok(())
    };
    // Decoding stops at the analysed part's end, so `--seconds 10` on a 3-hour file reads
    // only its start; the cut is at an exact sample, whatever the packet size.
    let limit = cfg.max_samples(info.sample_rate);
    let total = info
        .duration_s
        .map(|d| d * f64::from(info.sample_rate))
        .map(|t| limit.map_or(t, |l| t.min(l as f64)));
    let mut cut = false;
    while !cut && stream.next_chunk(&mut chunk)? {
        if let Some(l) = limit
            && stream.decoded_frames() >= l
        {
            let over = usize::try_from(stream.decoded_frames() - l).unwrap_or(usize::MAX);
            chunk.truncate(chunk.len().saturating_sub(over));
            cut = true;
        }
        rs.push(&chunk, &mut out)?;
        chunk.clear();
        // Keep batches modest: the meter and STFT prefer a few thousand samples at a time.
        if out.len() >= 1 << 14 {
            feed(&mut out)?;
            if let Some(t) = total.filter(|t| *t > 0.0) {
                progress((stream.decoded_frames() as f64 / t).min(1.0));
            }
        }
    }
    rs.finish(&mut out)?;
    feed(&mut out)?;
    if stream.decoded_frames() == 0 {
        return Err(AudioError::NoSamples {
            path: path.to_path_buf(),
        });
    }
    let loudness = meter.result()?;
    let gain = loudness.gain(norm);
    let features = fx.finish(gain).map_err(|e| match e {
        AudioError::TooShort { reason, .. } => AudioError::TooShort {
            what: path.display().to_string(),
            reason,
        },
        other => other,
    })?;
    progress(1.0);
    Ok(FileAnalysis {
        features,
        duration_s: limit.map_or(stream.decoded_frames(), |l| stream.decoded_frames().min(l))
            as f64
            / f64::from(info.sample_rate),
        truncated: stream.truncated(),
        info,
        loudness,
        gain,
    })
}

/// Options of an `.npz` entry: a fixed entry time (the zip epoch, 1980-01-01) instead of the
/// clock's, so the same input gives the same bytes.
pub(crate) fn npz_entry() -> zip::write::FileOptions {
    zip::write::FileOptions::default().last_modified_time(zip::DateTime::default())
}
