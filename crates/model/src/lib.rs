//! TSMT, the Two-Stream Motion Transformer of "Learning to Generate Diverse Dance Motions with
//! Transformer" (paper section 3): model, training loop, checkpoints and a real-time sampler.
//!
//! The crate works on plain arrays: each frame is `pose_dims` (48) tokens in `0..n_bins` (300)
//! plus a 26-d normalised MFCC vector and a beat flag; it knows nothing of motion or audio files.
//! burn (the `flex` CPU backend by default, `cuda`/`wgpu` behind features) trains the model; a
//! fused plain-Rust engine with a KV cache samples from it.
//!
//! Modules, one concept each:
//! - [`config`]: [`TsmtConfig`] and its presets (`paper`, `official`, `tiny`) and ablation variants;
//! - `layout`: the named parameters of a configuration, shared by training and inference;
//! - [`tsmt`]: the burn model (forward, loss) used for training and as the reference forward;
//! - [`train`]: the resumable training loop (`adam`: its optimiser);
//! - [`checkpoint`]: atomic checkpoint folders (safetensors + JSON);
//! - `engine` + `kernels` + `int8`: the fused KV-cached decode step (f32, f16 or int8);
//!   `token_sampler`: per-coordinate draws;
//! - [`sample`]: [`Sampler`], N dancers per song with a sliding window (`bones`: the optional
//!   bone-length constraint);
//! - [`bench`](mod@bench): the figures behind `choreo bench model`.
//!
//! ```no_run
//! use choreo_model::{Sequence, TsmtConfig, train::{train, TrainConfig}};
//! # fn main() -> Result<(), choreo_model::ModelError> {
//! let seq = Sequence { tokens: vec![150; 100 * 48], mfcc: vec![0.0; 100 * 26], beats: vec![false; 100] };
//! let cfg = TrainConfig { epochs: 1, window: 64, ..TrainConfig::default() };
//! let summary = train(&TsmtConfig::tiny(), &cfg, &[seq.clone()], &[seq], "run".as_ref(),
//!     serde_json::json!({}), false, &mut |_| {})?;
//! println!("final validation loss {:?}", summary.final_val_loss);
//! # Ok(()) }
//! ```

mod adam;
pub mod bench;
mod bones;
pub mod checkpoint;
pub mod classifier;
pub mod config;
mod cpu;
mod engine;
mod error;
#[cfg(test)]
mod gradcheck;
mod int8;
mod kernels;
pub(crate) mod layout;
pub mod sample;
mod store;
mod token_sampler;
pub mod train;
pub mod tsmt;

pub use bones::BoneConstraint;
pub use checkpoint::Checkpoint;
pub use config::{AudioFeatures, HeadKind, StreamConfig, Streams, TsmtConfig};
pub use error::ModelError;
pub use sample::{GenerateRequest, Precision, Sampler};
pub use tsmt::{Batch, Tsmt};

/// One training or conditioning sequence on the model's 24 fps frame grid.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Sequence {
    /// `T * pose_dims` tokens, frame-major, each `< n_bins`.
    pub tokens: Vec<u16>,
    /// `T * 26` normalised MFCC + delta features.
    pub mfcc: Vec<f32>,
    /// `T` beat flags.
    pub beats: Vec<bool>,
}

/// The music the model hears at frames `start .. start + frames`: MFCC rows and beat flags taken
/// `cfg.audio_lookahead` frames later, with zero MFCC (the feature mean) and no beat past the end
/// of the song. Training batches and the sampler both read music through this, so the two agree.
pub(crate) fn heard_audio(
    cfg: &TsmtConfig,
    mfcc: &[f32],
    beats: &[bool],
    start: usize,
    frames: usize,
) -> (Vec<f32>, Vec<bool>) {
    let m = cfg.mfcc_dims;
    let avail = beats.len().min(mfcc.len() / m);
    let from = (start + cfg.audio_lookahead).min(avail);
    let to = (start + cfg.audio_lookahead + frames).min(avail);
    let mut heard_mfcc = Vec::with_capacity(frames * m);
    heard_mfcc.extend_from_slice(&mfcc[from * m..to * m]);
    heard_mfcc.resize(frames * m, 0.0);
    let mut heard_beats = Vec::with_capacity(frames);
    heard_beats.extend_from_slice(&beats[from..to]);
    heard_beats.resize(frames, false);
    (heard_mfcc, heard_beats)
}

impl Sequence {
    /// Number of frames (`beats.len()`).
    pub fn frames(&self) -> usize {
        self.beats.len()
    }

    /// Checks that the arrays agree with `cfg` and hold finite, in-range values.
    pub fn validate(&self, cfg: &TsmtConfig) -> Result<(), ModelError> {
        let t = self.frames();
        if self.tokens.len() != t * cfg.pose_dims || self.mfcc.len() != t * cfg.mfcc_dims {
            return Err(ModelError::Input(format!(
                "sequence arrays disagree: {} beats, {} tokens (expected {}), {} MFCC values (expected {})",
                t,
                self.tokens.len(),
                t * cfg.pose_dims,
                self.mfcc.len(),
                t * cfg.mfcc_dims
            )));
        }
        if let Some(v) = self.tokens.iter().find(|&&v| v as usize >= cfg.n_bins) {
            return Err(ModelError::Input(format!(
                "token {v} >= n_bins {}",
                cfg.n_bins
            )));
        }
        if self.mfcc.iter().any(|v| !v.is_finite()) {
            return Err(ModelError::Input(
                "MFCC features contain NaN or infinity".into(),
            ));
        }
        Ok(())
    }
}
