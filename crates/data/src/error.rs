//! Errors of the data crate: every variant names the file or the input that is wrong.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum DataError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: invalid JSON: {source}")]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error("{path}: {problem}")]
    Corrupt { path: PathBuf, problem: String },
    #[error("motion clip `{clip}`: {problem}")]
    Clip { clip: String, problem: String },
    #[error("song `{song}`: {problem}")]
    Song { song: String, problem: String },
    #[error("no usable motion: {0}")]
    NoMoves(String),
    #[error("retiming a dance to the beat: {0}")]
    Retime(String),
    #[error(transparent)]
    Audio(#[from] choreo_audio::AudioError),
    #[error(transparent)]
    Motion(#[from] choreo_motion::MotionError),
    /// A metric of the corpus ceiling (names the window at fault).
    #[error("window {window} of `{song}`: {source}")]
    Metric {
        window: usize,
        song: String,
        #[source]
        source: choreo_eval::EvalError,
    },
}

impl DataError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }

    pub(crate) fn corrupt(path: impl Into<PathBuf>, problem: impl Into<String>) -> Self {
        Self::Corrupt {
            path: path.into(),
            problem: problem.into(),
        }
    }
}
