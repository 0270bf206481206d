//! Errors of the motion crate.

use std::path::PathBuf;

use crate::io::bvh::BvhError;

#[derive(Debug, thiserror::Error)]
pub enum MotionError {
    #[error("invalid skeleton: {0}")]
    InvalidSkeleton(String),
    #[error(
        "frame rate {0} fps is outside {min}..={max} fps",
        min = choreo_limits::MOTION_FPS.start(),
        max = choreo_limits::MOTION_FPS.end()
    )]
    InvalidFps(f64),
    #[error("{values} joint positions do not divide into frames of {joints} joints")]
    ShapeMismatch { values: usize, joints: usize },
    #[error("non-finite position at frame {frame}, joint {joint}")]
    NonFinite { frame: usize, joint: usize },
    #[error("cannot access {}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// An operation that needs the canonical 17-joint layout got another skeleton.
    #[error("{operation} needs the 17-joint H36M skeleton, got {joints} joints (retarget first)")]
    NotH36m {
        operation: &'static str,
        joints: usize,
    },
    /// Two inputs that must have the same length do not.
    #[error("{what}: lengths differ ({left} vs {right})")]
    LengthMismatch {
        what: &'static str,
        left: usize,
        right: usize,
    },
    #[error("{path}: {source}")]
    Bvh {
        path: PathBuf,
        #[source]
        source: BvhError,
    },
    #[error("invalid quantizer: {0}")]
    InvalidQuantizer(String),
    /// A file whose content does not match its format (JSON, NPY/NPZ, DeepMimic).
    #[error("{path}: {message}")]
    Format { path: PathBuf, message: String },
    #[error(
        "{path}: unsupported motion format (expected .bvh, .txt/.json DeepMimic, .json, .npy or .npz)"
    )]
    UnsupportedFormat { path: PathBuf },
    /// No retargeting table knows this skeleton.
    #[error("cannot retarget a {joints}-joint skeleton rooted at `{root}` to H36M: {reason}")]
    UnknownSkeleton {
        joints: usize,
        root: String,
        reason: String,
    },
    /// A value beyond the resource budget (see `choreo-limits`).
    #[error("{0}")]
    Limit(Box<choreo_limits::Exceeded>),
    #[error("motion has no frames")]
    Empty,
}

impl From<choreo_limits::Exceeded> for MotionError {
    fn from(e: choreo_limits::Exceeded) -> Self {
        MotionError::Limit(Box::new(e))
    }
}
