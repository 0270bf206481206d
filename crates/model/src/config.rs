//! [`TsmtConfig`]: every hyper-parameter of the Two-Stream Motion Transformer with its default.
//!
//! Symbols follow the paper (section 3 and table "Model details"): `embed_dim` is D^E,
//! `d_model` is D^M, `d_head` is D_i, `n_bins = 300` uniform bins per coordinate. What the paper
//! leaves out follows the authors' public code (docs/ARCHITECTURE.md §3): post-LN blocks, MFCC through
//! `Linear(26, 30) + tanh`, a 3-entry beat embedding of width 30, and for [`TsmtConfig::official`]
//! the shared low-rank head (concat -> linear -> 48 x 10 -> one `Linear(10, 300)`).

use serde::{Deserialize, Serialize};

use crate::ModelError;

/// Which audio features feed the model (the paper's ablation table rows).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AudioFeatures {
    /// No music at all: a pure motion prior.
    None,
    /// Only the binary beat signal (3-entry embedding: no beat / beat / padding).
    Beat,
    /// Only the 26-d MFCC + delta vector.
    Mfcc,
    /// Beat and MFCC concatenated (the full model).
    Both,
}

impl AudioFeatures {
    /// Whether MFCCs are used.
    pub fn uses_mfcc(self) -> bool {
        matches!(self, AudioFeatures::Mfcc | AudioFeatures::Both)
    }
    /// Whether beats are used.
    pub fn uses_beat(self) -> bool {
        matches!(self, AudioFeatures::Beat | AudioFeatures::Both)
    }
}

/// Two separate transformers fused late (TSMT) or one transformer over pose + audio input.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Streams {
    /// Pose stream and audio stream, fused at the output (the paper's TSMT).
    Two,
    /// Audio embedding of the frame being predicted concatenated to the pose input of one
    /// transformer (the paper's single-stream ablation).
    Single,
}

/// Output head mapping stream features to per-coordinate logits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum HeadKind {
    /// `W^X z^X_{t-1} + W^A z^A_t`, full-rank: each of the two matrices maps to `pose_dims * n_bins`.
    Paper,
    /// The public code's low-rank head: `concat(z^X, z^A) -> Linear -> pose_dims x rank ->`
    /// one shared `Linear(rank, n_bins)` for all coordinates.
    Official {
        /// Width of the per-coordinate bottleneck (10 in the public code).
        rank: usize,
    },
}

/// One transformer stack (pose or audio stream).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StreamConfig {
    /// D^M: feature width of the stream.
    pub d_model: usize,
    /// Number of transformer blocks.
    pub n_blocks: usize,
    /// Number of attention heads.
    pub n_heads: usize,
    /// D_i: key/query/value width of each head (the paper's table: 128 pose, 32 audio).
    pub d_head: usize,
    /// Hidden width of the position-wise feed-forward (two kernel-1 convolutions).
    pub d_inner: usize,
}

/// Every hyper-parameter of TSMT. Serialised into each checkpoint (`config.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TsmtConfig {
    /// Bins per coordinate (300 in the paper).
    pub n_bins: usize,
    /// Quantised coordinates per frame (16 non-root joints x 3 = 48).
    pub pose_dims: usize,
    /// D^E: width of the shared token embedding (paper table: 5; public code: 10).
    pub embed_dim: usize,
    /// Pose-stream transformer.
    pub pose: StreamConfig,
    /// Audio-stream transformer (unused for `audio = none` or `streams = single`).
    pub audio: StreamConfig,
    /// Which audio features are used.
    pub audio_features: AudioFeatures,
    /// Two-stream (late fusion) or single-stream.
    pub streams: Streams,
    /// Output head.
    pub head: HeadKind,
    /// Width of the music input vector: 13 MFCC + 13 deltas (26), or those and the song-level
    /// loudness, the frame's loudness ranked within the whole song (27; see the preprocessing).
    pub mfcc_dims: usize,
    /// Width of the MFCC embedding (`Linear(26, 30) + tanh`) and of the beat embedding.
    pub audio_embed: usize,
    /// Kernel of the causal 1D convolution from audio embeddings to the audio D^M (frames).
    pub audio_conv_kernel: usize,
    /// Context length in frames (480 = 20 s at 24 fps); longer songs use a sliding window.
    pub window: usize,
    /// Dropout after attention and feed-forward sub-layers and on the stream inputs (training only).
    pub dropout: f32,
    /// LayerNorm epsilon (1e-6 as in the public code).
    pub ln_eps: f32,
    /// Frames of music the audio stream hears ahead of the frame being predicted (0 in the
    /// paper). A dancer slows into a beat before it lands, so a causal stream that only hears up
    /// to the current frame has to guess when the next beat comes; with a lookahead of L the
    /// stream's output for frame t summarises the music up to t + L. Live streaming then runs
    /// L frames behind the music.
    #[serde(default)]
    pub audio_lookahead: usize,
}

impl TsmtConfig {
    /// The paper's table: pose D^E 5, D^M 256, 4 blocks, 4 heads, D_i 128; audio D^M 64,
    /// 2 blocks, 2 heads, D_i 32; full-rank late fusion; beat + MFCC; 480-frame window.
    /// Feed-forward widths (not in the paper) are 4 x D^M.
    pub fn paper() -> Self {
        TsmtConfig {
            n_bins: 300,
            pose_dims: 48,
            embed_dim: 5,
            pose: StreamConfig {
                d_model: 256,
                n_blocks: 4,
                n_heads: 4,
                d_head: 128,
                d_inner: 1024,
            },
            audio: StreamConfig {
                d_model: 64,
                n_blocks: 2,
                n_heads: 2,
                d_head: 32,
                d_inner: 256,
            },
            audio_features: AudioFeatures::Both,
            streams: Streams::Two,
            head: HeadKind::Paper,
            mfcc_dims: 26,
            audio_embed: 30,
            audio_conv_kernel: 3,
            window: 480,
            dropout: 0.1,
            ln_eps: 1e-6,
            audio_lookahead: 0,
        }
    }

    /// The public code's variant: token embedding width 10 and the shared low-rank head.
    pub fn official() -> Self {
        TsmtConfig {
            embed_dim: 10,
            head: HeadKind::Official { rank: 10 },
            ..TsmtConfig::paper()
        }
    }

    /// A preset by name: `paper`, `official` or `tiny` (None for any other name).
    pub fn preset(name: &str) -> Option<TsmtConfig> {
        match name {
            "paper" => Some(TsmtConfig::paper()),
            "official" => Some(TsmtConfig::official()),
            "tiny" => Some(TsmtConfig::tiny()),
            _ => None,
        }
    }

    /// A small model for tests: same data layout (48 x 300 tokens), narrow streams, no dropout,
    /// 64-frame window.
    pub fn tiny() -> Self {
        TsmtConfig {
            embed_dim: 4,
            pose: StreamConfig {
                d_model: 32,
                n_blocks: 2,
                n_heads: 2,
                d_head: 16,
                d_inner: 64,
            },
            audio: StreamConfig {
                d_model: 16,
                n_blocks: 1,
                n_heads: 2,
                d_head: 8,
                d_inner: 32,
            },
            window: 64,
            dropout: 0.0,
            ..TsmtConfig::paper()
        }
    }

    /// Whether a separate audio transformer exists.
    pub fn has_audio_stream(&self) -> bool {
        self.streams == Streams::Two && self.audio_features != AudioFeatures::None
    }

    /// Width of the per-frame audio embedding (MFCC embedding and/or beat embedding).
    pub fn audio_input_dim(&self) -> usize {
        let mut d = 0;
        if self.audio_features.uses_mfcc() {
            d += self.audio_embed;
        }
        if self.audio_features.uses_beat() {
            d += self.audio_embed;
        }
        d
    }

    /// Checks ranges and consistency; every constructor of a model calls it.
    pub fn validate(&self) -> Result<(), ModelError> {
        let bad = |m: &str| Err(ModelError::Config(m.to_string()));
        self.within_budget()
            .map_err(|e| ModelError::Config(e.to_string()))?;
        if self.n_bins < 2 || self.n_bins > u16::MAX as usize {
            return bad("n_bins must be in 2..=65535");
        }
        if self.pose_dims == 0 || self.embed_dim == 0 {
            return bad("pose_dims and embed_dim must be positive");
        }
        for (name, s) in [("pose", &self.pose), ("audio", &self.audio)] {
            if s.d_model == 0
                || s.n_blocks == 0
                || s.n_heads == 0
                || s.d_head == 0
                || s.d_inner == 0
            {
                return Err(ModelError::Config(format!(
                    "{name} stream: every width and count must be positive"
                )));
            }
            if s.d_model % 2 != 0 {
                return Err(ModelError::Config(format!(
                    "{name} stream: d_model must be even (sinusoidal positions pair sin/cos)"
                )));
            }
        }
        if self.window < 2 {
            return bad("window must be at least 2 frames");
        }
        if self.audio_conv_kernel == 0 || self.audio_conv_kernel > self.window {
            return bad("audio_conv_kernel must be in 1..=window");
        }
        if self.audio_lookahead >= self.window {
            return bad("audio_lookahead must be shorter than the window");
        }
        if self.mfcc_dims == 0 || self.audio_embed == 0 {
            return bad("mfcc_dims and audio_embed must be positive");
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return bad("dropout must be in [0, 1)");
        }
        if !(self.ln_eps > 0.0 && self.ln_eps.is_finite()) {
            return bad("ln_eps must be positive");
        }
        if let HeadKind::Official { rank } = self.head
            && rank == 0
        {
            return bad("official head rank must be positive");
        }
        Ok(())
    }

    /// Every count and width within `choreo-limits`, checked before anything is sized from
    /// them (a `config.json` saying `n_blocks: 1e9` must not allocate a billion blocks).
    fn within_budget(&self) -> Result<(), choreo_limits::Exceeded> {
        use choreo_limits::{
            MAX_MODEL_BLOCKS, MAX_MODEL_HEADS, MAX_MODEL_WIDTH, MAX_MODEL_WINDOW, at_most,
        };
        at_most("n_bins", self.n_bins, MAX_MODEL_WIDTH * 4)?;
        at_most("pose_dims", self.pose_dims, MAX_MODEL_WIDTH)?;
        at_most("embed_dim", self.embed_dim, MAX_MODEL_WIDTH)?;
        at_most("mfcc_dims", self.mfcc_dims, MAX_MODEL_WIDTH)?;
        at_most("audio_embed", self.audio_embed, MAX_MODEL_WIDTH)?;
        at_most("window", self.window, MAX_MODEL_WINDOW)?;
        for (name, s) in [("pose", &self.pose), ("audio", &self.audio)] {
            at_most(&format!("{name}.n_blocks"), s.n_blocks, MAX_MODEL_BLOCKS)?;
            at_most(&format!("{name}.n_heads"), s.n_heads, MAX_MODEL_HEADS)?;
            at_most(&format!("{name}.d_model"), s.d_model, MAX_MODEL_WIDTH)?;
            at_most(&format!("{name}.d_head"), s.d_head, MAX_MODEL_WIDTH)?;
            at_most(&format!("{name}.d_inner"), s.d_inner, MAX_MODEL_WIDTH * 4)?;
            at_most(
                &format!("{name}.n_heads x d_head"),
                s.n_heads * s.d_head,
                MAX_MODEL_WIDTH,
            )?;
        }
        if let HeadKind::Official { rank } = self.head {
            at_most("head rank", rank, MAX_MODEL_WIDTH)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_validate_and_round_trip_json() {
        for c in [
            TsmtConfig::paper(),
            TsmtConfig::official(),
            TsmtConfig::tiny(),
        ] {
            c.validate().unwrap();
            let s = serde_json::to_string(&c).unwrap();
            let back: TsmtConfig = serde_json::from_str(&s).unwrap();
            assert_eq!(back, c);
        }
    }

    #[test]
    fn invalid_values_are_rejected() {
        let mut c = TsmtConfig::tiny();
        c.pose.d_model = 31;
        assert!(c.validate().is_err());
        let mut c = TsmtConfig::tiny();
        c.dropout = 1.0;
        assert!(c.validate().is_err());
        let mut c = TsmtConfig::tiny();
        c.window = 1;
        assert!(c.validate().is_err());
    }

    #[test]
    fn sizes_beyond_the_budget_are_refused_before_anything_is_built() {
        let mut c = TsmtConfig::tiny();
        c.pose.n_blocks = 1_000_000_000;
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("pose.n_blocks is 1000000000"), "{e}");
        let mut c = TsmtConfig::tiny();
        c.window = 1_000_000_000_000;
        assert!(c.validate().unwrap_err().to_string().contains("window"));
        TsmtConfig::paper().validate().unwrap();
    }
}
