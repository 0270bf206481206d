//! [`TrainConfig`]: the hyper-parameters of a training run. It lives beside the checkpoint,
//! which stores it so that a resumed run can refuse a different one; the training loop itself
//! is in the `choreo-train` crate.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::{ModelError, TsmtConfig};

/// Training hyper-parameters; every field has a default, so a TOML file may name only some.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Passes over the training windows.
    pub epochs: usize,
    /// Windows per optimizer step (32).
    pub batch_size: usize,
    /// Initial Adam learning rate (1e-4).
    pub lr: f32,
    /// Learning-rate factor applied every `decay_every_epochs` epochs (0.3).
    pub lr_decay: f32,
    /// Epochs between learning-rate decays (the paper: 200).
    pub decay_every_epochs: usize,
    /// L2 weight decay added to the gradient (1e-5).
    pub weight_decay: f32,
    /// Maximum global L2 norm of the gradient (0.25); 0 disables clipping.
    pub grad_clip: f32,
    /// Frames per training window (480 = 20 s at 24 fps); at most the model's window.
    pub window: usize,
    /// Frames between window starts (`None`: window / 2, i.e. 50% overlap).
    pub hop: Option<usize>,
    /// Write a checkpoint every this many optimizer steps (also at each epoch end).
    pub checkpoint_every_steps: u64,
    /// Seed of all randomness.
    pub seed: u64,
    /// Adam epsilon (PyTorch's 1e-8; burn's own default would be 1e-5).
    pub adam_eps: f32,
    /// Stop (with a checkpoint) after this many steps in total; `None`: run all epochs.
    pub max_steps: Option<u64>,
    /// Start from the weights of this model or checkpoint folder instead of a fresh
    /// initialisation (fine-tuning); `choreo_train::train::carry_over_weights` says what carries over.
    pub init_from: Option<PathBuf>,
    /// Tempo augmentation: each training window is replayed at a playback rate that drifts
    /// smoothly within `[1 / (1 + j), 1 + j]` (motion and music together, so they stay paired).
    /// A song's tempo is constant, so without it the pose history alone predicts the next
    /// motion beat; with a drifting tempo only the music can. 0 disables it.
    pub tempo_jitter: f32,
    /// Music dropout: the share of training windows whose music is replaced by "no music"
    /// (zero normalised MFCC, no beats), so the model also learns to dance without it and
    /// sampling can use classifier-free guidance (`Sampler::generate_guided`; EDGE drops 25 %).
    /// 0 disables it.
    pub music_dropout: f32,
    /// Standard deviation, in quantizer bins, of Gaussian noise added to every input pose token
    /// (the past the model reads), while the loss still predicts the clean next frame. A past
    /// known only roughly no longer tells the exact phase of a bounce or the amplitude of a
    /// move, so the music has to. 0 disables it.
    pub history_noise: f32,
    /// Amplitude augmentation of the past: in each training window, every input pose token's
    /// distance from its 0.75 s moving average is scaled by one factor drawn log-uniformly
    /// from `[1 / (1 + a), 1 + a]`, while the loss still predicts the clean next frame. The
    /// past then no longer tells how big the moves are, and the music (whose loudness set the
    /// corpus's amplitude) has to. 0 disables it.
    pub history_amplitude: f32,
    /// How much more the loss weighs the onset frames of each training window (its 5 %
    /// largest loudness rises and the 3 frames after each, where only the music announces what
    /// comes next; `choreo_train::train::onset_frames`) than the others. 1 weighs every frame
    /// the same, as the paper does.
    pub onset_weight: f32,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            epochs: 400,
            batch_size: 32,
            lr: 1e-4,
            lr_decay: 0.3,
            decay_every_epochs: 200,
            weight_decay: 1e-5,
            grad_clip: 0.25,
            window: 480,
            hop: None,
            checkpoint_every_steps: 500,
            seed: 0,
            adam_eps: 1e-8,
            max_steps: None,
            init_from: None,
            tempo_jitter: 0.0,
            music_dropout: 0.0,
            history_noise: 0.0,
            history_amplitude: 0.0,
            onset_weight: 1.0,
        }
    }
}

impl TrainConfig {
    /// Checks every field against its range and against the model it trains.
    pub fn validate(&self, model: &TsmtConfig) -> Result<(), ModelError> {
        let bad = |m: String| Err(ModelError::Config(m));
        if self.batch_size == 0 {
            return bad("batch_size must be positive".into());
        }
        if self.window < 2 || self.window > model.window {
            return bad(format!(
                "training window {} must be in 2..={} (the model window)",
                self.window, model.window
            ));
        }
        if self.hop == Some(0) {
            return bad("hop must be positive".into());
        }
        let positive = |v: f32| v > 0.0 && v.is_finite();
        if !positive(self.lr) || !positive(self.lr_decay) {
            return bad("lr and lr_decay must be positive".into());
        }
        if self.decay_every_epochs == 0 || self.checkpoint_every_steps == 0 {
            return bad("decay_every_epochs and checkpoint_every_steps must be positive".into());
        }
        if !(self.weight_decay >= 0.0 && self.grad_clip >= 0.0 && self.adam_eps > 0.0) {
            return bad("weight_decay and grad_clip must be >= 0, adam_eps > 0".into());
        }
        if !(0.0..1.0).contains(&self.music_dropout) {
            return bad(format!(
                "music_dropout {} must be in [0, 1)",
                self.music_dropout
            ));
        }
        if !(self.history_noise.is_finite() && self.history_noise >= 0.0) {
            return bad(format!(
                "history_noise {} must be a finite number of bins >= 0",
                self.history_noise
            ));
        }
        if !(self.history_amplitude.is_finite() && (0.0..=4.0).contains(&self.history_amplitude)) {
            return bad(format!(
                "history_amplitude {} must be in [0, 4] (a scale range of 1/(1+a) to 1+a)",
                self.history_amplitude
            ));
        }
        if !(self.onset_weight.is_finite() && (1.0..=1000.0).contains(&self.onset_weight)) {
            return bad(format!(
                "onset_weight {} must be in [1, 1000]",
                self.onset_weight
            ));
        }
        Ok(())
    }

    /// Learning rate during `epoch` (step decay).
    pub fn lr_at(&self, epoch: usize) -> f32 {
        self.lr * self.lr_decay.powi((epoch / self.decay_every_epochs) as i32)
    }

    /// The part of the configuration that must not change when resuming.
    pub fn resume_key(&self) -> TrainConfig {
        TrainConfig {
            epochs: 0,
            max_steps: None,
            checkpoint_every_steps: 1,
            ..self.clone()
        }
    }
}
