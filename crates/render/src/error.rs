//! Errors of the render crate.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// A dance or song that cannot be drawn as asked.
    #[error("{}: {message}", path.display())]
    Input { path: PathBuf, message: String },
    /// Render settings out of range.
    #[error("{0}")]
    Settings(String),
    /// The output cannot be written.
    #[error("cannot write {}", path.display())]
    Output {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// ffmpeg is missing or failed.
    #[error("ffmpeg: {0}")]
    Ffmpeg(String),
}
