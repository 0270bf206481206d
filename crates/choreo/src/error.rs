//! Errors of the pipeline: each variant says which file or which option is at fault and keeps
//! the library error underneath as its source.

use std::path::PathBuf;

use choreo_audio::AudioError;
use choreo_data::DataError;
use choreo_eval::EvalError;
use choreo_model::ModelError;
use choreo_motion::MotionError;

/// Everything that can go wrong between a song (or a corpus) and the files written from it.
#[derive(Debug, thiserror::Error)]
pub enum ChoreoError {
    /// The model folder could not be read.
    #[error("loading the model {path}")]
    LoadModel {
        /// The model folder.
        path: PathBuf,
        /// What went wrong.
        source: ModelError,
    },
    /// The model's `preprocessing.json` is not the one `choreo train` writes.
    #[error("{path} was not trained by `choreo train`")]
    Preprocessing {
        /// The model folder.
        path: PathBuf,
        /// What went wrong.
        source: DataError,
    },
    /// The embedded default model could not be unpacked.
    #[error("unpacking the default model into {path}: {source}")]
    Unpack {
        /// The folder it was unpacked into.
        path: PathBuf,
        /// What went wrong.
        source: std::io::Error,
    },
    /// The song could not be decoded or analysed.
    #[error("reading the song {path}")]
    Song {
        /// The song.
        path: PathBuf,
        /// What went wrong.
        source: AudioError,
    },
    /// The song is shorter than two model frames.
    #[error("too short to dance to ({frames} frames at {fps} fps; at least 2 are needed)")]
    TooShort {
        /// Frames available.
        frames: usize,
        /// The model's frame rate.
        fps: f64,
    },
    /// An option is out of its range.
    #[error("{option} {message}")]
    Option {
        /// The option (a field of the options struct).
        option: &'static str,
        /// What is wrong with its value.
        message: String,
    },
    /// An output path cannot be written as asked.
    #[error("{path}: {message}")]
    Output {
        /// The output path.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// Writing a dance failed (nothing half-written is left: writes are atomic).
    #[error("writing {path}")]
    Write {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        source: MotionError,
    },
    /// Retiming a dance onto the beats failed.
    #[error("retiming dancer {dancer} to the beat")]
    Retime {
        /// 1-based dancer number.
        dancer: usize,
        /// What went wrong.
        source: DataError,
    },
    /// A corpus could not be loaded.
    #[error("loading the corpus {path}")]
    Corpus {
        /// The corpus folder.
        path: PathBuf,
        /// What went wrong.
        source: DataError,
    },
    /// A corpus split holds too few windows to evaluate on.
    #[error(
        "the corpus {path} has {windows} window(s) in the {split} split; evaluation needs at least 2"
    )]
    TooFewWindows {
        /// The corpus folder.
        path: PathBuf,
        /// The split.
        split: &'static str,
        /// Windows it holds.
        windows: usize,
    },
    /// A model folder's settings file could not be read or written, or holds a bad value.
    #[error("{path}: {message}")]
    ModelFile {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A training recipe (TOML) could not be read or does not describe a run.
    #[error("{path}: {message}")]
    Recipe {
        /// The recipe file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// Sampling, training or checkpointing failed.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// Encoding or decoding corpus data failed.
    #[error(transparent)]
    Data(#[from] DataError),
    /// A motion could not be built or converted.
    #[error(transparent)]
    Motion(#[from] MotionError),
    /// A metric could not be computed.
    #[error(transparent)]
    Eval(#[from] EvalError),
    /// A preview could not be drawn or encoded.
    #[error(transparent)]
    Render(#[from] choreo_render::RenderError),
    /// A dance file could not be read.
    #[error("reading the dance {path}")]
    Dance {
        path: PathBuf,
        #[source]
        source: MotionError,
    },
}

impl ChoreoError {
    pub(crate) fn option(option: &'static str, message: impl Into<String>) -> Self {
        ChoreoError::Option {
            option,
            message: message.into(),
        }
    }
}

/// An error and its causes on one line, each cause once: many errors already quote their
/// source in their own message ("x.bvh: line 3: ..."), and repeating it would say it twice.
pub fn one_line(error: &(dyn std::error::Error + 'static)) -> String {
    let mut line = error.to_string();
    let mut cause = error.source();
    while let Some(c) = cause {
        let text = c.to_string();
        if !line.contains(&text) {
            line.push_str(": ");
            line.push_str(&text);
        }
        cause = c.source();
    }
    line
}
