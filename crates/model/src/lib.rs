//! TSMT inference: the Two-Stream Motion Transformer of "Learning to Generate Diverse Dance
//! Motions with Transformer" (paper section 3) as configuration, checkpoints and a real-time
//! sampler, in plain Rust without an ML framework.
//!
//! The crate works on plain arrays: each frame is `pose_dims` (48) tokens in `0..n_bins` (300)
//! plus a 26-d normalised MFCC vector and a beat flag; it knows nothing of motion or audio files.
//! Training (the burn model, the training loop, the style classifier) is the `choreo-train`
//! crate, which builds on this one; nothing here depends on burn.
//!
//! Modules, one concept each:
//! - [`config`]: [`TsmtConfig`] and its presets (`paper`, `official`, `tiny`) and ablation variants;
//! - [`layout`]: the named parameters of a configuration, shared by training and inference;
//! - [`checkpoint`]: atomic checkpoint folders (safetensors + JSON); [`store`]: their tensor files;
//! - [`train_config`]: the training hyper-parameters a checkpoint records;
//! - `engine` (window policy, KV cache, attention per ISA, stream pass, decoder) + `kernels` +
//!   `int8`: the fused KV-cached decode step (f32, f16 or int8); `cpu`: which instruction sets
//!   this CPU runs ([`cpu_report`], capped by `CHOREO_SIMD`); `token_sampler`: per-coordinate
//!   draws;
//! - [`precision_choice`]: `--precision auto`, the fastest format whose quality gates pass;
//! - [`sample`]: [`Sampler`], N dancers per song with a sliding window (`bones`: the optional
//!   bone-length constraint);
//! - [`bench`](mod@bench): the sampling figures behind `choreo bench model`.
//!
//! ```
//! use choreo_model::{Checkpoint, GenerateRequest, Sampler, TsmtConfig, layout::Layout};
//! # fn main() -> Result<(), choreo_model::ModelError> {
//! let cfg = TsmtConfig::tiny();
//! let ck = Checkpoint::new(cfg.clone(), serde_json::json!({}), Layout::new(&cfg).init(0))?;
//! let request = GenerateRequest {
//!     seed_tokens: vec![150; cfg.pose_dims],
//!     mfcc: vec![0.0; 48 * cfg.mfcc_dims],
//!     beats: vec![false; 48],
//!     frames: 48,
//!     dancers: 2,
//!     temperature: 1.0,
//!     top_k: None,
//!     top_p: None,
//!     seed: 7,
//!     bones: None,
//! };
//! let dances = Sampler::new(&ck)?.generate(&request, &mut |_| {})?;
//! assert_eq!(dances[1].len(), 48 * cfg.pose_dims);
//! # Ok(()) }
//! ```

pub mod bench;
mod bones;
pub mod checkpoint;
pub mod config;
mod cpu;
pub mod crowd;
mod engine;
mod error;
mod int8;
mod kernels;
pub mod layout;
pub mod precision_choice;
pub mod sample;
pub mod store;
mod token_sampler;
pub mod train_config;

pub use bones::BoneConstraint;
pub use checkpoint::Checkpoint;
pub use config::{AudioFeatures, HeadKind, StreamConfig, Streams, TsmtConfig};
pub use cpu::{CpuReport, SIMD_ENV, SimdTier, cpu_report};
pub use crowd::{Crowd, DanceId};
pub use error::ModelError;
pub use precision_choice::{PrecisionChoice, PrecisionPolicy};
pub use sample::{GenerateRequest, Precision, Sampler, Stream};
pub use train_config::TrainConfig;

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
pub fn heard_audio(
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
