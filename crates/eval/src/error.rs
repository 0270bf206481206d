//! Errors of the evaluation crate.

use std::path::PathBuf;

/// Why a metric could not be computed. Every variant says which input was at fault.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("{what}: expected the 17-joint Human3.6M skeleton, got {joints} joints")]
    NotH36m { what: String, joints: usize },
    #[error("{what}: needs at least {needed} frames, got {got}")]
    TooShort {
        what: String,
        needed: usize,
        got: usize,
    },
    #[error("{what}: needs at least {needed} items, got {got}")]
    TooFew {
        what: String,
        needed: usize,
        got: usize,
    },
    #[error("{what}: feature vectors differ in length ({expected} vs {found})")]
    DimensionMismatch {
        what: String,
        expected: usize,
        found: usize,
    },
    #[error("{what}: non-finite value {value}")]
    NonFinite { what: String, value: f64 },
    #[error("{what}: {message}")]
    Invalid { what: String, message: String },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: cannot serialise the report: {source}")]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
}
