//! Errors of the motion crate.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum MotionError {
    #[error("invalid skeleton: {0}")]
    InvalidSkeleton(String),
    #[error("invalid frame rate {0} (must be positive and finite)")]
    InvalidFps(f64),
    #[error("{values} joint positions do not divide into frames of {joints} joints")]
    ShapeMismatch { values: usize, joints: usize },
    #[error("non-finite position at frame {frame}, joint {joint}")]
    NonFinite { frame: usize, joint: usize },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}
