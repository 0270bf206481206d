//! TSMT training: the Two-Stream Motion Transformer as a burn model, its resumable training loop,
//! the style classifier of the evaluation (paper §5.1.3), and the training benchmark.
//!
//! Inference needs none of this: `choreo-model` loads the checkpoints written here and samples
//! them with its own fused engine, which the tests of this crate check against the burn forward.
//! burn runs on its `flex` CPU backend by default (`cuda`/`wgpu` behind features).
//!
//! Modules, one concept each:
//! - [`tsmt`]: the burn model (forward, loss), also the reference forward of the sampler;
//! - [`train`](mod@train): the resumable training loop, fine-tuning and the music-gain measurement
//!   (`adam`: its optimiser);
//! - [`classifier`]: the style classifier whose features FID and the diversity metrics use;
//! - [`bench`](mod@bench): the training-step figure behind `choreo bench model`.
//!
//! ```no_run
//! use choreo_model::{Sequence, TsmtConfig};
//! use choreo_train::train::{TrainConfig, train};
//! # fn main() -> Result<(), choreo_model::ModelError> {
//! let seq = Sequence { tokens: vec![150; 100 * 48], mfcc: vec![0.0; 100 * 26], beats: vec![false; 100] };
//! let cfg = TrainConfig { epochs: 1, window: 64, ..TrainConfig::default() };
//! let summary = train(&TsmtConfig::tiny(), &cfg, &[seq.clone()], &[seq], "run".as_ref(),
//!     serde_json::json!({}), false, &mut |_| {})?;
//! println!("final validation loss {:?}", summary.final_val_loss);
//! # Ok(()) }
//! ```

#![forbid(unsafe_code)]

mod adam;
pub mod beat_net;
pub mod bench;
pub mod classifier;
#[cfg(test)]
mod gradcheck;
pub mod train;
pub mod tsmt;

pub use tsmt::{Batch, Tsmt};
