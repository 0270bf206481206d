//! choreo's pipeline as a library: song in, dances out; a model scored on a corpus; a training
//! recipe run. The `choreo` binary parses arguments, calls this crate and prints; servers,
//! exporters and notebooks call the same functions.
//!
//! - [`Dancer`] ([`dancer`]): a trained model loaded once ([`ModelSource::Default`] is the
//!   model compiled into the crate), [`Dancer::analyze`] for a song, [`Dancer::dance`] for
//!   [`Dances`] (sampling, decoding, floor placement, smoothing, retiming onto the beat);
//! - [`live`](mod@live): a dance made frame by frame, for sending while it is made;
//! - [`output`]: one file per dancer, format by name;
//! - [`preview`](mod@preview): dance files drawn as an MP4/GIF with the song, or a PNG sheet;
//! - [`sequences`](fn@sequences): corpus windows as the model reads them;
//! - with the `train` feature (it pulls in burn; inference never does): [`evaluate`](mod@evaluate)
//!   (every metric on a corpus's held-out songs), [`style`] (the style classifier as the
//!   metrics' feature extractor) and [`recipe`] (training recipes: TOML, presets, resume, export).
//!
//! ```no_run
//! use choreo::{DanceOptions, Dancer, ModelSource, Precision};
//! # fn main() -> Result<(), choreo::ChoreoError> {
//! let dancer = Dancer::load(&ModelSource::Default, Precision::F32)?;
//! let song = dancer.analyze("song.mp3".as_ref(), &mut |_| {})?;
//! let opts = DanceOptions { dancers: 4, seed: 7, ..DanceOptions::default() };
//! let dances = dancer.dance(&song.features, &opts, &mut |_, _| {})?;
//! let paths = choreo::output::dancer_paths("dance.bvh".as_ref(), None, opts.dancers)?;
//! dances.write(&paths)?;
//! # Ok(()) }
//! ```

#![forbid(unsafe_code)]

#[cfg(feature = "train")]
pub mod beat_training;
pub mod dancer;
mod default_model;
mod error;
#[cfg(feature = "train")]
pub mod evaluate;
pub mod formation;
pub mod live;
pub mod output;
pub mod preview;
#[cfg(feature = "train")]
pub mod recipe;
pub mod sampling;
mod sequences;
#[cfg(feature = "train")]
pub mod style;

pub use choreo_model::{Precision, PrecisionChoice, PrecisionPolicy};
pub use dancer::{BoneOptions, DanceOptions, Dancer, Dances, PathMode};
pub use default_model::ModelSource;
pub use error::{ChoreoError, one_line};
pub use live::{LiveCrowd, LiveDance, LiveId};
pub use sequences::sequences;

/// What a SIGINT/SIGTERM handler calls before exiting: stops running video encoders, then
/// removes every temporary output of this process (no destructor runs on such an exit, and an
/// orphaned encoder would go on writing its file).
pub fn clean_up_after_interrupt() {
    choreo_render::stop_encoders();
    choreo_atomic::remove_temporaries();
}
