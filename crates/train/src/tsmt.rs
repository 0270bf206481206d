//! The Two-Stream Motion Transformer as a burn model (paper section 3), used for training and as
//! the reference forward that the fused engine is tested against.
//!
//! For a window of T frames `x_0 .. x_{T-1}` with audio `a_0 .. a_{T-1}`:
//! - pose stream: tokens of `x_0 .. x_{T-2}` -> shared embedding `[300, D^E]` -> merge the
//!   `48 x D^E` axes -> temporal linear to D^M -> + sinusoidal positions -> causal post-LN blocks
//!   -> `z^X_0 .. z^X_{T-2}`;
//! - audio stream: MFCC `Linear(26, 30) + tanh` and/or beat embedding -> causal 1D conv to its
//!   D^M -> + positions -> causal blocks -> `z^A_0 .. z^A_{T-1}`;
//! - late fusion: `log p(x_t) = log_softmax(W^X z^X_{t-1} + W^A z^A_t)` per coordinate,
//!   t = 1 .. T-1, so step t sees poses before t and audio up to and including t.
//!
//! The loss is the cross-entropy averaged over coordinates, frames and the batch.

use burn::tensor::activation::{log_softmax, relu};
use burn::tensor::module::{attention, embedding, layer_norm, linear};
use burn::tensor::ops::AttentionModuleOptions;
use burn::tensor::{Device, Int, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use choreo_model::config::TsmtConfig;
use choreo_model::layout::{Block, Head, Layout, Lin, Ln, Stream, sinusoid_table};
use choreo_model::{ModelError, Sequence, heard_audio};

/// A batch of equally long windows, frame-major, ready for [`Tsmt::loss`].
#[derive(Clone, Debug)]
pub struct Batch {
    /// Windows in the batch.
    pub batch: usize,
    /// Frames per window (the model predicts frames 1 .. frames-1).
    pub frames: usize,
    /// `batch * frames * pose_dims` tokens.
    pub tokens: Vec<u16>,
    /// `batch * frames * mfcc_dims` normalised MFCC features.
    pub mfcc: Vec<f32>,
    /// `batch * frames` beat flags.
    pub beats: Vec<bool>,
    /// What the loss predicts when it differs from the input `tokens` (`history_noise`: the
    /// model reads a noisy past and predicts the clean next frame); `None`: `tokens`.
    pub targets: Option<Vec<u16>>,
    /// Weight of each predicted frame in the loss, `batch * (frames - 1)` window-major (the
    /// onset weighting of training); `None`: every frame weighs the same.
    pub frame_weights: Option<Vec<f32>>,
}

impl Batch {
    /// Stacks windows `[start, start + frames)` of the given sequences (the music as the model
    /// hears it: `audio_lookahead` frames ahead, from the whole sequence).
    pub fn from_windows(
        cfg: &TsmtConfig,
        parts: &[(&Sequence, usize)],
        frames: usize,
    ) -> Result<Batch, ModelError> {
        let p = cfg.pose_dims;
        let m = cfg.mfcc_dims;
        let mut b = Batch {
            batch: parts.len(),
            frames,
            tokens: Vec::with_capacity(parts.len() * frames * p),
            mfcc: Vec::with_capacity(parts.len() * frames * m),
            beats: Vec::with_capacity(parts.len() * frames),
            targets: None,
            frame_weights: None,
        };
        for (seq, start) in parts {
            let end = start + frames;
            if end > seq.frames() {
                return Err(ModelError::Input(format!(
                    "window {start}..{end} exceeds a sequence of {} frames",
                    seq.frames()
                )));
            }
            b.tokens.extend_from_slice(&seq.tokens[start * p..end * p]);
            let (mfcc, beats) = heard_audio(cfg, &seq.mfcc, &seq.beats, *start, frames);
            b.mfcc.extend_from_slice(&mfcc);
            b.beats.extend_from_slice(&beats);
        }
        Ok(b)
    }
}

impl Batch {
    /// Random tokens, MFCCs in `[-mfcc_range, mfcc_range)` and beats with probability
    /// `beat_p`: a batch of the right shapes for benchmarks and gradient checks.
    pub(crate) fn random(
        cfg: &TsmtConfig,
        batch: usize,
        frames: usize,
        mfcc_range: f32,
        beat_p: f64,
        rng: &mut impl Rng,
    ) -> Batch {
        Batch {
            batch,
            frames,
            tokens: (0..batch * frames * cfg.pose_dims)
                .map(|_| rng.random_range(0..cfg.n_bins as u16))
                .collect(),
            mfcc: (0..batch * frames * cfg.mfcc_dims)
                .map(|_| rng.random_range(-mfcc_range..mfcc_range))
                .collect(),
            beats: (0..batch * frames)
                .map(|_| rng.random_bool(beat_p))
                .collect(),
            targets: None,
            frame_weights: None,
        }
    }
}

/// Dropout masks drawn from a seeded ChaCha stream, so training is reproducible and resumable
/// (burn's own dropout draws from a process-global generator).
pub(crate) struct DropoutRng {
    rng: ChaCha8Rng,
    p: f32,
}

impl DropoutRng {
    pub fn new(seed: u64, p: f32) -> Self {
        DropoutRng {
            rng: ChaCha8Rng::seed_from_u64(seed),
            p,
        }
    }

    fn apply<const D: usize>(&mut self, x: Tensor<D>) -> Tensor<D> {
        if self.p <= 0.0 {
            return x;
        }
        let dims = x.dims();
        let n: usize = dims.iter().product();
        let keep = 1.0 / (1.0 - self.p);
        let mask: Vec<f32> = (0..n)
            .map(|_| {
                if self.rng.random::<f32>() < self.p {
                    0.0
                } else {
                    keep
                }
            })
            .collect();
        let mask = Tensor::<D>::from_data(TensorData::new(mask, dims), &x.device());
        x * mask
    }
}

/// TSMT parameters on a burn device plus the layout that names them.
#[derive(Clone, Debug)]
pub struct Tsmt {
    cfg: TsmtConfig,
    pub(crate) layout: Layout,
    pub(crate) params: Vec<Tensor<2>>,
    device: Device,
}

impl Tsmt {
    /// Fresh model with weights drawn from `seed`. On an autodiff device the parameters require
    /// gradients.
    pub fn new(cfg: &TsmtConfig, seed: u64, device: &Device) -> Result<Tsmt, ModelError> {
        cfg.validate()?;
        let layout = Layout::new(cfg);
        let weights = layout.init(seed);
        Tsmt::from_weights(cfg, &weights, device)
    }

    /// Model from plain weights in layout order (as stored in a checkpoint).
    pub fn from_weights(
        cfg: &TsmtConfig,
        weights: &[Vec<f32>],
        device: &Device,
    ) -> Result<Tsmt, ModelError> {
        cfg.validate()?;
        let layout = Layout::new(cfg);
        if weights.len() != layout.specs.len() {
            return Err(ModelError::Config(format!(
                "expected {} weight tensors, got {}",
                layout.specs.len(),
                weights.len()
            )));
        }
        let mut params = Vec::with_capacity(weights.len());
        for (spec, w) in layout.specs.iter().zip(weights) {
            if w.len() != spec.shape[0] * spec.shape[1] {
                return Err(ModelError::Config(format!(
                    "{}: expected {:?}, got {} values",
                    spec.name,
                    spec.shape,
                    w.len()
                )));
            }
            let t = Tensor::<2>::from_data(TensorData::new(w.clone(), spec.shape), device);
            params.push(if device.is_autodiff() {
                t.require_grad()
            } else {
                t
            });
        }
        Ok(Tsmt {
            cfg: cfg.clone(),
            layout,
            params,
            device: device.clone(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &TsmtConfig {
        &self.cfg
    }

    /// The device the parameters live on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Number of scalar parameters.
    pub fn num_params(&self) -> usize {
        self.layout.num_params()
    }

    /// Copies the weights to plain vectors (layout order).
    pub fn weights(&self) -> Result<Vec<Vec<f32>>, ModelError> {
        self.params
            .iter()
            .map(|p| {
                p.to_data()
                    .try_to_vec::<f32>()
                    .map_err(|e| ModelError::Config(format!("reading weights: {e:?}")))
            })
            .collect()
    }

    fn lin<const D: usize>(&self, x: Tensor<D>, l: &Lin) -> Tensor<D> {
        let w = self.params[l.w].clone();
        let b = l.b.map(|b| self.params[b].clone().reshape([l.d_out]));
        linear(x, w, b)
    }

    fn ln(&self, x: Tensor<3>, l: &Ln, d: usize) -> Tensor<3> {
        let g = self.params[l.g].clone().reshape([d]);
        let b = self.params[l.b].clone().reshape([d]);
        layer_norm(x, g, Some(b), self.cfg.ln_eps as f64)
    }

    fn block(
        &self,
        x: Tensor<3>,
        blk: &Block,
        d: usize,
        drop: &mut Option<&mut DropoutRng>,
    ) -> Tensor<3> {
        let [b, l, _] = x.dims();
        let (h, dk) = (blk.n_heads, blk.d_head);
        let qkv = self.lin(x.clone(), &blk.qkv);
        let split = |i: usize| {
            qkv.clone()
                .narrow(2, i * h * dk, h * dk)
                .reshape([b, l, h, dk])
                .swap_dims(1, 2)
        };
        let opts = AttentionModuleOptions {
            scale: None,
            softcap: None,
            is_causal: true,
        };
        let att = attention(split(0), split(1), split(2), None, None, opts);
        let att = att.swap_dims(1, 2).reshape([b, l, h * dk]);
        let mut a = self.lin(att, &blk.out);
        if let Some(r) = drop.as_deref_mut() {
            a = r.apply(a);
        }
        let x = self.ln(x + a, &blk.ln1, d);
        let mut f = self.lin(relu(self.lin(x.clone(), &blk.ff1)), &blk.ff2);
        if let Some(r) = drop.as_deref_mut() {
            f = r.apply(f);
        }
        self.ln(x + f, &blk.ln2, d)
    }

    fn stream(&self, x: Tensor<3>, s: &Stream, drop: &mut Option<&mut DropoutRng>) -> Tensor<3> {
        let [_, l, d] = x.dims();
        let pos =
            Tensor::<2>::from_data(TensorData::new(sinusoid_table(l, d), [l, d]), &self.device);
        let mut x = x + pos.unsqueeze::<3>();
        if let Some(r) = drop.as_deref_mut() {
            x = r.apply(x);
        }
        for blk in &s.blocks {
            x = self.block(x, blk, s.d_model, drop);
        }
        x
    }

    /// Per-frame audio embedding `[B, T, A]` (MFCC embedding then beat embedding), or `None`.
    fn audio_embedding(&self, batch: &Batch) -> Option<Tensor<3>> {
        let (bsz, t) = (batch.batch, batch.frames);
        let ai = &self.layout.audio_in;
        let mut parts = Vec::new();
        if let Some(m) = &ai.mfcc {
            let x = Tensor::<3>::from_data(
                TensorData::new(batch.mfcc.clone(), [bsz, t, self.cfg.mfcc_dims]),
                &self.device,
            );
            parts.push(self.lin(x, m).tanh());
        }
        if let Some(e) = ai.beat {
            let ids: Vec<i64> = batch.beats.iter().map(|&b| b as i64).collect();
            let ids = Tensor::<2, Int>::from_data(TensorData::new(ids, [bsz, t]), &self.device);
            parts.push(embedding(self.params[e].clone(), ids));
        }
        (!parts.is_empty()).then(|| Tensor::cat(parts, 2))
    }

    /// Logits `[B, T-1, pose_dims, n_bins]`: entry t predicts frame t+1 of each window.
    /// The tokens of the last frame are only targets and never read.
    pub fn logits(&self, batch: &Batch) -> Result<Tensor<4>, ModelError> {
        self.logits_inner(batch, None)
    }

    pub(crate) fn logits_inner(
        &self,
        batch: &Batch,
        mut drop: Option<&mut DropoutRng>,
    ) -> Result<Tensor<4>, ModelError> {
        self.check_batch(batch)?;
        let cfg = &self.cfg;
        let (bsz, t) = (batch.batch, batch.frames);
        let (p, nb) = (cfg.pose_dims, cfg.n_bins);
        let l = t - 1;
        // Pose stream over frames 0 .. T-2.
        let mut ids = Vec::with_capacity(bsz * l * p);
        for w in 0..bsz {
            let base = w * t * p;
            ids.extend(batch.tokens[base..base + l * p].iter().map(|&v| v as i64));
        }
        let ids = Tensor::<2, Int>::from_data(TensorData::new(ids, [bsz * l, p]), &self.device);
        let emb = embedding(self.params[self.layout.tok_emb].clone(), ids).reshape([
            bsz,
            l,
            p * cfg.embed_dim,
        ]);
        let audio = self.audio_embedding(batch);
        let pose_in = match (&audio, self.layout.audio.is_some()) {
            // Single-stream: the audio of the frame being predicted joins the pose input.
            (Some(a), false) => Tensor::cat(vec![emb, a.clone().narrow(1, 1, l)], 2),
            _ => emb,
        };
        let zx = self.stream(
            self.lin(pose_in, &self.layout.pose_in),
            &self.layout.pose,
            &mut drop,
        );
        let za = match (&audio, &self.layout.audio, &self.layout.audio_conv) {
            (Some(a), Some(s), Some(conv)) => {
                let k = cfg.audio_conv_kernel;
                let ad = self.layout.audio_in.dim;
                let padded = if k > 1 {
                    Tensor::cat(
                        vec![
                            Tensor::<3>::zeros([bsz, k - 1, ad], &self.device),
                            a.clone(),
                        ],
                        1,
                    )
                } else {
                    a.clone()
                };
                let unfolded =
                    Tensor::cat((0..k).map(|j| padded.clone().narrow(1, j, t)).collect(), 2);
                let z = self.stream(self.lin(unfolded, conv), s, &mut drop);
                Some(z.narrow(1, 1, l))
            }
            _ => None,
        };
        let logits = match &self.layout.head {
            Head::Paper { wx, wa } => {
                let mut y = self.lin(zx, wx);
                if let (Some(wa), Some(za)) = (wa, za) {
                    y = y + self.lin(za, wa);
                }
                y.reshape([bsz, l, p, nb])
            }
            Head::Official { fuse, out, rank } => {
                let z = match za {
                    Some(za) => Tensor::cat(vec![zx, za], 2),
                    None => zx,
                };
                let r = self.lin(z, fuse).reshape([bsz, l, p, *rank]);
                self.lin(r, out)
            }
        };
        Ok(logits)
    }

    /// Mean cross-entropy over coordinates, predicted frames and windows (a `[1]` tensor).
    pub fn loss(&self, batch: &Batch) -> Result<Tensor<1>, ModelError> {
        self.loss_inner(batch, None)
    }

    /// Cross-entropy of every predicted frame, the mean over its coordinates: `batch * (frames -
    /// 1)` values, window-major (frame 1 of window 0 first).
    pub fn frame_losses(&self, batch: &Batch) -> Result<Vec<f32>, ModelError> {
        let logp = self.target_log_probs(batch, None)?;
        let (bsz, t) = (batch.batch, batch.frames);
        logp.mean_dim(2)
            .reshape([bsz * (t - 1)])
            .neg()
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| ModelError::Input(format!("frame losses: {e:?}")))
    }

    pub(crate) fn loss_inner(
        &self,
        batch: &Batch,
        drop: Option<&mut DropoutRng>,
    ) -> Result<Tensor<1>, ModelError> {
        let logp = self.target_log_probs(batch, drop)?;
        match &batch.frame_weights {
            None => Ok(logp.mean().neg()),
            Some(w) => {
                let (bsz, t) = (batch.batch, batch.frames);
                let total: f32 = w.iter().sum();
                let w = Tensor::<4>::from_data(
                    TensorData::new(w.clone(), [bsz, t - 1, 1, 1]),
                    &self.device,
                );
                // The mean over coordinates, then the weighted mean over frames.
                Ok((logp.mean_dim(2) * w)
                    .sum()
                    .div_scalar(total.max(1e-12))
                    .neg())
            }
        }
    }

    /// Log-probability of each target token, `[batch, frames - 1, pose_dims, 1]`.
    fn target_log_probs(
        &self,
        batch: &Batch,
        drop: Option<&mut DropoutRng>,
    ) -> Result<Tensor<4>, ModelError> {
        let logits = self.logits_inner(batch, drop)?;
        let (bsz, t, p) = (batch.batch, batch.frames, self.cfg.pose_dims);
        let mut targets = Vec::with_capacity(bsz * (t - 1) * p);
        let clean = batch.targets.as_deref().unwrap_or(&batch.tokens);
        for w in 0..bsz {
            let base = w * t * p;
            targets.extend(clean[base + p..base + t * p].iter().map(|&v| v as i64));
        }
        let targets =
            Tensor::<4, Int>::from_data(TensorData::new(targets, [bsz, t - 1, p, 1]), &self.device);
        Ok(log_softmax(logits, 3).gather(3, targets))
    }

    fn check_batch(&self, b: &Batch) -> Result<(), ModelError> {
        let c = &self.cfg;
        if b.batch == 0 || b.frames < 2 {
            return Err(ModelError::Input(format!(
                "a batch needs at least one window of at least 2 frames (got {} x {})",
                b.batch, b.frames
            )));
        }
        if b.frames > c.window {
            return Err(ModelError::Input(format!(
                "windows of {} frames exceed the model window of {}",
                b.frames, c.window
            )));
        }
        let n = b.batch * b.frames;
        if b.tokens.len() != n * c.pose_dims
            || b.mfcc.len() != n * c.mfcc_dims
            || b.beats.len() != n
        {
            return Err(ModelError::Input(format!(
                "batch arrays do not match {} x {} frames",
                b.batch, b.frames
            )));
        }
        if b.targets
            .as_ref()
            .is_some_and(|t| t.len() != b.tokens.len())
        {
            return Err(ModelError::Input(
                "batch targets do not match its tokens".into(),
            ));
        }
        let targets = b.targets.iter().flatten();
        if let Some(bad) = b
            .tokens
            .iter()
            .chain(targets)
            .find(|&&v| v as usize >= c.n_bins)
        {
            return Err(ModelError::Input(format!(
                "token {bad} is out of range for {} bins",
                c.n_bins
            )));
        }
        if b.mfcc.iter().any(|v| !v.is_finite()) {
            return Err(ModelError::Input(
                "MFCC features contain NaN or infinity".into(),
            ));
        }
        Ok(())
    }
}

impl Tsmt {
    /// The same weights on the inner (non-autodiff) device: for validation and inference.
    pub fn detached(&self) -> Tsmt {
        Tsmt {
            cfg: self.cfg.clone(),
            layout: self.layout.clone(),
            params: self.params.iter().map(|p| p.clone().inner()).collect(),
            device: self.device.clone().inner(),
        }
    }
}
