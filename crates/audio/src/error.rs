//! The one error type of the audio crate: every variant names the file (when there is one) and
//! says what was wrong, so a CLI user can act on the message alone.

use std::path::PathBuf;

/// Everything that can go wrong between a file on disk and its features.
#[derive(Debug, thiserror::Error)]
pub enum AudioError {
    /// The file could not be opened or read.
    #[error("{path}: cannot read file: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The path names a folder, device or pipe: songs are read from regular files.
    #[error("{path}: is {what}, not an audio file")]
    NotAFile { path: PathBuf, what: &'static str },
    /// The file has zero bytes.
    #[error("{path}: file is empty")]
    Empty { path: PathBuf },
    /// No container format recognised (wrong extension, not audio, or damaged header).
    #[error("{path}: not a recognised audio file ({reason})")]
    UnknownFormat { path: PathBuf, reason: String },
    /// The container has no audio track symphonia can decode.
    #[error("{path}: no decodable audio track ({reason})")]
    NoAudioTrack { path: PathBuf, reason: String },
    /// The stream is damaged beyond what the decoder can skip over.
    #[error("{path}: corrupt or truncated audio stream: {reason}")]
    Corrupt { path: PathBuf, reason: String },
    /// Decoding produced no samples at all.
    #[error("{path}: the audio track contains no samples")]
    NoSamples { path: PathBuf },
    /// A non-finite sample (NaN or infinity) reached the analysis.
    #[error("{what}: sample {index} is not finite ({value})")]
    NonFinite {
        what: String,
        index: usize,
        value: f32,
    },
    /// An argument is out of its valid range (frame rate, sample rate, ...).
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),
    /// The signal is too short for an analysis step (e.g. fewer frames than the delta width).
    #[error("{what}: too short: {reason}")]
    TooShort { what: String, reason: String },
    /// The resampler refused the rates or buffers.
    #[error("resampling {from} Hz -> {to} Hz failed: {reason}")]
    Resample { from: u32, to: u32, reason: String },
    /// The loudness meter failed.
    #[error("loudness measurement failed: {0}")]
    Loudness(String),
    /// A MIDI file or soundfont could not be parsed or rendered.
    #[error("{path}: {reason}")]
    Midi { path: PathBuf, reason: String },
    /// A header declares a value beyond the resource budget (see `choreo-limits`).
    #[error("{path}: {source}")]
    Limit {
        path: PathBuf,
        #[source]
        source: Box<choreo_limits::Exceeded>,
    },
    /// Writing an output file failed.
    #[error("{path}: cannot write: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}
