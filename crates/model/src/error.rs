//! Errors of the model crate: every variant names the file or the field at fault.

use std::path::PathBuf;

/// Everything that can go wrong while building, training, saving or sampling a model.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A configuration value is out of range or inconsistent with another.
    #[error("invalid model configuration: {0}")]
    Config(String),
    /// A training or sampling input (tokens, features, request) is malformed.
    #[error("invalid input: {0}")]
    Input(String),
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// File or folder involved.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// A JSON/TOML side file of a checkpoint could not be parsed or written.
    #[error("{path}: {message}")]
    Format {
        /// File involved.
        path: PathBuf,
        /// What was wrong with it.
        message: String,
    },
    /// A weight file is missing a tensor, has a wrong shape or non-finite values.
    #[error("{path}: {message}")]
    Weights {
        /// Weight file involved.
        path: PathBuf,
        /// What was wrong with it.
        message: String,
    },
    /// Training diverged (non-finite loss or gradients).
    #[error("training diverged at step {step}: {message}")]
    Diverged {
        /// Optimizer step (0-based) at which it happened.
        step: u64,
        /// What was non-finite.
        message: String,
    },
    /// Sampling was stopped by its caller before the dance was complete.
    #[error("sampling cancelled after {frames_done} of {frames} frames")]
    Cancelled {
        /// Frames sampled when it stopped (seed frames included).
        frames_done: usize,
        /// Frames asked for.
        frames: usize,
    },
}

impl ModelError {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        ModelError::Io {
            path: path.into(),
            source,
        }
    }
}
