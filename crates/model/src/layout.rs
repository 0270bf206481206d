//! The parameter layout of TSMT: which named 2-D tensors exist for a [`TsmtConfig`], their
//! shapes, their initialisation, and typed indices that the burn forward ([`crate::tsmt`]) and the
//! fused inference engine ([`crate::engine`]) both use, so the two read the very same weights.
//!
//! Every parameter is stored as a row-major `[rows, cols]` matrix: linear weights are
//! `[d_in, d_out]` (`y = x W + b`), biases and LayerNorm vectors are `[1, d]`, the causal audio
//! convolution of kernel k is an unfolded `[k * d_in, d_out]` matrix whose row `j * d_in + c`
//! multiplies channel c of frame `t - (k - 1) + j`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::config::{HeadKind, TsmtConfig};

/// How a parameter is initialised (PyTorch's defaults for the corresponding layers).
#[derive(Clone, Copy, Debug)]
pub enum Init {
    /// U(-b, b) with b = 1/sqrt(fan_in): `nn.Linear` / `nn.Conv1d` weights and biases.
    Uniform(f32),
    /// N(0, 1): `nn.Embedding`.
    Normal,
    /// LayerNorm gain.
    Ones,
    /// LayerNorm bias.
    Zeros,
}

/// Name, shape and initialisation of one parameter.
#[derive(Clone, Debug)]
pub struct Spec {
    pub name: String,
    pub shape: [usize; 2],
    pub init: Init,
}

/// A linear map `y = x W (+ b)`.
#[derive(Clone, Copy, Debug)]
pub struct Lin {
    pub w: usize,
    pub b: Option<usize>,
    pub d_in: usize,
    pub d_out: usize,
}

/// LayerNorm gain and bias.
#[derive(Clone, Copy, Debug)]
pub struct Ln {
    pub g: usize,
    pub b: usize,
}

/// One post-LN transformer block: `x = LN(x + Attn(x)); x = LN(x + FF(x))`.
#[derive(Clone, Debug)]
pub struct Block {
    /// Fused query/key/value projection `[d_model, 3 * n_heads * d_head]` (q, then k, then v).
    pub qkv: Lin,
    pub out: Lin,
    pub ln1: Ln,
    pub ff1: Lin,
    pub ff2: Lin,
    pub ln2: Ln,
    pub n_heads: usize,
    pub d_head: usize,
}

/// A stack of blocks.
#[derive(Clone, Debug)]
pub struct Stream {
    pub blocks: Vec<Block>,
    pub d_model: usize,
}

/// Per-frame audio embedding: MFCC `Linear(26, 30) + tanh` and/or the beat embedding `[3, 30]`.
#[derive(Clone, Copy, Debug)]
pub struct AudioIn {
    pub mfcc: Option<Lin>,
    pub beat: Option<usize>,
    pub dim: usize,
}

/// Output head.
#[derive(Clone, Copy, Debug)]
pub enum Head {
    /// `W^X z^X + b (+ W^A z^A)`, each to `pose_dims * n_bins`.
    Paper { wx: Lin, wa: Option<Lin> },
    /// `concat(z^X, z^A) -> fuse -> [pose_dims, rank] -> out (shared) -> n_bins`.
    Official { fuse: Lin, out: Lin, rank: usize },
}

/// All parameters of one configuration.
#[derive(Clone, Debug)]
pub struct Layout {
    pub specs: Vec<Spec>,
    /// Shared token embedding `[n_bins, embed_dim]`.
    pub tok_emb: usize,
    pub audio_in: AudioIn,
    /// Temporal linear from `pose_dims * embed_dim` (+ audio embedding for single-stream) to D^M.
    pub pose_in: Lin,
    pub pose: Stream,
    /// Causal conv from the audio embedding to the audio D^M (two-stream with audio only).
    pub audio_conv: Option<Lin>,
    pub audio: Option<Stream>,
    pub head: Head,
}

struct Builder {
    specs: Vec<Spec>,
}

impl Builder {
    fn push(&mut self, name: String, shape: [usize; 2], init: Init) -> usize {
        self.specs.push(Spec { name, shape, init });
        self.specs.len() - 1
    }

    fn linear(&mut self, name: &str, d_in: usize, d_out: usize, bias: bool) -> Lin {
        let bound = 1.0 / (d_in as f32).sqrt();
        let w = self.push(
            format!("{name}.weight"),
            [d_in, d_out],
            Init::Uniform(bound),
        );
        let b = bias.then(|| self.push(format!("{name}.bias"), [1, d_out], Init::Uniform(bound)));
        Lin { w, b, d_in, d_out }
    }

    fn layer_norm(&mut self, name: &str, d: usize) -> Ln {
        Ln {
            g: self.push(format!("{name}.gamma"), [1, d], Init::Ones),
            b: self.push(format!("{name}.beta"), [1, d], Init::Zeros),
        }
    }

    fn stream(&mut self, name: &str, s: &crate::config::StreamConfig) -> Stream {
        let hd = s.n_heads * s.d_head;
        let blocks = (0..s.n_blocks)
            .map(|i| {
                let p = format!("{name}.blocks.{i}");
                Block {
                    qkv: self.linear(&format!("{p}.attn.qkv"), s.d_model, 3 * hd, true),
                    out: self.linear(&format!("{p}.attn.out"), hd, s.d_model, true),
                    ln1: self.layer_norm(&format!("{p}.ln1"), s.d_model),
                    ff1: self.linear(&format!("{p}.ff.conv1"), s.d_model, s.d_inner, true),
                    ff2: self.linear(&format!("{p}.ff.conv2"), s.d_inner, s.d_model, true),
                    ln2: self.layer_norm(&format!("{p}.ln2"), s.d_model),
                    n_heads: s.n_heads,
                    d_head: s.d_head,
                }
            })
            .collect();
        Stream {
            blocks,
            d_model: s.d_model,
        }
    }
}

impl Layout {
    /// Validates `cfg`, including its weight count against the resource budget, and returns
    /// its layout: what loading a model from files uses before allocating a single weight.
    pub fn checked(cfg: &TsmtConfig) -> Result<Layout, crate::ModelError> {
        cfg.validate()?;
        let layout = Layout::new(cfg);
        let params: u64 = layout
            .specs
            .iter()
            .map(|s| s.shape[0] as u64 * s.shape[1] as u64)
            .sum();
        choreo_limits::at_most(
            "the model's weight count",
            params,
            choreo_limits::MAX_MODEL_PARAMS,
        )
        .map_err(|e| crate::ModelError::Config(e.to_string()))?;
        Ok(layout)
    }

    /// The layout of `cfg` (assumed validated).
    pub fn new(cfg: &TsmtConfig) -> Layout {
        let mut b = Builder { specs: Vec::new() };
        let tok_emb = b.push(
            "pose.token_embedding".into(),
            [cfg.n_bins, cfg.embed_dim],
            Init::Normal,
        );
        let uses_audio = cfg.audio_features != crate::config::AudioFeatures::None;
        let mfcc = (uses_audio && cfg.audio_features.uses_mfcc())
            .then(|| b.linear("audio.mfcc", cfg.mfcc_dims, cfg.audio_embed, true));
        let beat = (uses_audio && cfg.audio_features.uses_beat()).then(|| {
            b.push(
                "audio.beat_embedding".into(),
                [3, cfg.audio_embed],
                Init::Normal,
            )
        });
        let audio_in = AudioIn {
            mfcc,
            beat,
            dim: cfg.audio_input_dim(),
        };
        let single_audio = if cfg.has_audio_stream() {
            0
        } else {
            audio_in.dim
        };
        let pose_in = b.linear(
            "pose.input",
            cfg.pose_dims * cfg.embed_dim + single_audio,
            cfg.pose.d_model,
            true,
        );
        let pose = b.stream("pose", &cfg.pose);
        let (audio_conv, audio) = if cfg.has_audio_stream() {
            let conv = b.linear(
                "audio.conv",
                cfg.audio_conv_kernel * audio_in.dim,
                cfg.audio.d_model,
                true,
            );
            (Some(conv), Some(b.stream("audio", &cfg.audio)))
        } else {
            (None, None)
        };
        let out = cfg.pose_dims * cfg.n_bins;
        let head = match cfg.head {
            HeadKind::Paper => Head::Paper {
                wx: b.linear("head.wx", cfg.pose.d_model, out, true),
                wa: audio
                    .as_ref()
                    .map(|a| b.linear("head.wa", a.d_model, out, false)),
            },
            HeadKind::Official { rank } => {
                let d_in = cfg.pose.d_model + audio.as_ref().map_or(0, |a| a.d_model);
                Head::Official {
                    fuse: b.linear("head.fuse", d_in, cfg.pose_dims * rank, true),
                    out: b.linear("head.out", rank, cfg.n_bins, true),
                    rank,
                }
            }
        };
        Layout {
            specs: b.specs,
            tok_emb,
            audio_in,
            pose_in,
            pose,
            audio_conv,
            audio,
            head,
        }
    }

    /// Total number of scalar parameters.
    /// Whether the pose stream's input holds the music (a single-stream model): then the pose
    /// stream depends on the song, and music guidance needs a second one.
    pub fn pose_hears_music(&self) -> bool {
        self.audio.is_none() && self.audio_in.dim > 0
    }

    pub fn num_params(&self) -> usize {
        self.specs.iter().map(|s| s.shape[0] * s.shape[1]).sum()
    }

    /// Fresh weights drawn from `seed` (one ChaCha8 stream over all parameters in layout order).
    pub fn init(&self, seed: u64) -> Vec<Vec<f32>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        self.specs
            .iter()
            .map(|s| {
                let n = s.shape[0] * s.shape[1];
                match s.init {
                    Init::Uniform(bound) => {
                        (0..n).map(|_| rng.random_range(-bound..bound)).collect()
                    }
                    Init::Normal => (0..n).map(|_| standard_normal(&mut rng)).collect(),
                    Init::Ones => vec![1.0; n],
                    Init::Zeros => vec![0.0; n],
                }
            })
            .collect()
    }
}

/// Box-Muller draw of one N(0, 1) value.
pub fn standard_normal(rng: &mut impl Rng) -> f32 {
    let u1: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
    let u2: f64 = rng.random();
    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
}

/// Sinusoidal position table `[len, d]` (Vaswani et al. 2017): `PE[p, 2i] = sin(p / 10000^(2i/d))`,
/// `PE[p, 2i+1] = cos(p / 10000^(2i/d))`.
pub fn sinusoid_table(len: usize, d: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; len * d];
    for p in 0..len {
        for i in 0..d / 2 {
            let angle = p as f64 / 10000f64.powf(2.0 * i as f64 / d as f64);
            out[p * d + 2 * i] = angle.sin() as f32;
            out[p * d + 2 * i + 1] = angle.cos() as f32;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{AudioFeatures, Streams};

    #[test]
    fn a_model_too_big_in_total_is_refused_before_any_weight_exists() {
        // Each width within its limit, the whole too big: 64 blocks of 16k x 64k weights.
        let mut c = TsmtConfig::paper();
        c.pose.n_blocks = 64;
        c.pose.d_model = 16_384;
        c.pose.d_inner = 65_536;
        c.validate().unwrap();
        let e = Layout::checked(&c).err().unwrap().to_string();
        assert!(e.contains("weight count"), "{e}");
        assert!(Layout::checked(&TsmtConfig::paper()).is_ok());
    }

    #[test]
    fn paper_config_has_the_expected_size() {
        let l = Layout::new(&TsmtConfig::paper());
        // Dominated by the two full-rank heads (256 and 64 to 48 x 300) and 4 pose blocks.
        let n = l.num_params();
        assert!((8_000_000..10_000_000).contains(&n), "{n}");
        let names: std::collections::HashSet<_> = l.specs.iter().map(|s| &s.name).collect();
        assert_eq!(names.len(), l.specs.len(), "names must be unique");
    }

    #[test]
    fn variants_change_the_layout() {
        let mut c = TsmtConfig::tiny();
        c.audio_features = AudioFeatures::None;
        let none = Layout::new(&c);
        assert!(none.audio.is_none() && none.audio_in.dim == 0);
        c.audio_features = AudioFeatures::Both;
        c.streams = Streams::Single;
        let single = Layout::new(&c);
        assert!(single.audio.is_none());
        assert_eq!(single.pose_in.d_in, 48 * 4 + 60);
        let official = Layout::new(&TsmtConfig {
            head: HeadKind::Official { rank: 10 },
            ..TsmtConfig::tiny()
        });
        assert!(matches!(official.head, Head::Official { rank: 10, .. }));
    }

    #[test]
    fn init_is_deterministic_per_seed() {
        let l = Layout::new(&TsmtConfig::tiny());
        assert_eq!(l.init(3), l.init(3));
        assert_ne!(l.init(3), l.init(4));
    }
}
