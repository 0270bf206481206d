//! Training of the beat and downbeat activation network: a temporal convolutional network
//! (Böck & Davies 2019, "Temporal convolutional networks for musical audio beat tracking",
//! reduced) over the beat tracker's input frames.
//!
//! Architecture, for frames of `inputs` values normalised by the training set's per-channel
//! mean and std: `conv(k=3) + ELU` to `channels`, then `blocks` residual blocks, block `i` a
//! non-causal `conv(k=kernel, dilation 2^i) + ELU` followed by a 1x1 mix added to its input,
//! then a 1x1 conv to two logits per frame: beat and downbeat. With kernel 5 and 8 blocks each
//! output frame hears 10 s around it. Loss: binary cross-entropy against targets widened to
//! the neighbouring frames at half weight (beats are scored within 70 ms, several frames).
//! Training takes random crops of the songs; Adam with global-norm clipping.
//!
//! Inference does not use burn: `choreo_audio::beat_net` runs the exported tensors
//! ([`BeatNetWeights::tensors`]) with its own kernels, and its tests check it against
//! [`BeatNetWeights::forward_reference`].

use burn::tensor::activation::{elu, log_sigmoid};
use burn::tensor::module::conv1d;
use burn::tensor::ops::ConvOptions;
use burn::tensor::{Device, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::adam::{Adam, AdamHyper};
use choreo_model::ModelError;

/// Network shape and training settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BeatNetConfig {
    /// Channels of every hidden layer.
    pub channels: usize,
    /// Taps of each dilated convolution (odd).
    pub kernel: usize,
    /// Residual blocks; block `i` has dilation `2^i`.
    pub blocks: usize,
    /// Optimiser steps.
    pub steps: usize,
    /// Crops per step.
    pub batch_size: usize,
    /// Frames per crop.
    pub crop: usize,
    /// Peak learning rate (cosine decay to a tenth over the run).
    pub lr: f32,
    /// Maximum global gradient norm.
    pub grad_clip: f32,
    /// Weight of the downbeat loss next to the beat loss.
    pub downbeat_weight: f32,
    /// Seed of initialisation and crops.
    pub seed: u64,
}

impl Default for BeatNetConfig {
    fn default() -> Self {
        Self {
            channels: 16,
            kernel: 5,
            blocks: 8,
            steps: 3000,
            batch_size: 8,
            crop: 1500,
            lr: 2e-3,
            grad_clip: 1.0,
            downbeat_weight: 0.5,
            seed: 0,
        }
    }
}

impl BeatNetConfig {
    fn validate(&self) -> Result<(), ModelError> {
        let bad = |m: String| Err(ModelError::Config(format!("beat network: {m}")));
        if self.channels == 0 || self.channels > 256 {
            return bad(format!("channels {} must be 1-256", self.channels));
        }
        if self.kernel.is_multiple_of(2) || self.kernel > 15 {
            return bad(format!("kernel {} must be odd, at most 15", self.kernel));
        }
        if self.blocks == 0 || self.blocks > 12 {
            return bad(format!("blocks {} must be 1-12", self.blocks));
        }
        if self.batch_size == 0 || self.crop < 16 {
            return bad("batch_size >= 1 and crop >= 16 frames are required".into());
        }
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return bad(format!("lr {} must be positive", self.lr));
        }
        Ok(())
    }
}

/// One training song: its input frames and per-frame targets.
#[derive(Clone, Debug, PartialEq)]
pub struct BeatExample {
    /// Frame-major input, `frames * inputs` values.
    pub input: Vec<f32>,
    /// 1 on beat frames, 0.5 beside them, 0 elsewhere (see [`widen`]).
    pub beats: Vec<f32>,
    /// The same for downbeats.
    pub downbeats: Vec<f32>,
}

impl BeatExample {
    /// Frames of the song.
    pub fn frames(&self) -> usize {
        self.beats.len()
    }
}

/// Targets for `frames` frames with events at `events` (frame indices): 1 on each, 0.5 on its
/// two neighbours (never lowering a 1).
pub fn widen(events: &[usize], frames: usize) -> Vec<f32> {
    let mut t = vec![0f32; frames];
    for &e in events {
        for (k, w) in [(e.wrapping_sub(1), 0.5f32), (e + 1, 0.5), (e, 1.0)] {
            if let Some(v) = t.get_mut(k) {
                *v = v.max(w);
            }
        }
    }
    t
}

/// Progress of [`train_beat_net`].
#[derive(Clone, Copy, Debug)]
pub struct BeatNetProgress {
    pub step: usize,
    pub steps: usize,
    pub loss: f32,
}

/// A trained network: its shape, input normalisation and weights.
#[derive(Clone, Debug, PartialEq)]
pub struct BeatNetWeights {
    pub config: BeatNetConfig,
    /// Input values per frame.
    pub inputs: usize,
    /// `(name, [rows, cols], values)`, as `choreo_audio::beat_net` reads them: `norm.mean`,
    /// `norm.std` `[1, inputs]`; `conv0.weight` `[channels, inputs * 3]` (PyTorch's
    /// `[out, in, k]` flattened), `conv0.bias` `[1, channels]`; per block `i`,
    /// `block{i}.dilated.*` (`[channels, channels * kernel]`) and `block{i}.mix.*`
    /// (`[channels, channels]`); `out.weight` `[2, channels]`, `out.bias` `[1, 2]`.
    pub tensors: Vec<(String, [usize; 2], Vec<f32>)>,
}

/// The parameter layout: names, shapes and initialisation bounds (PyTorch's default,
/// `1 / sqrt(fan_in)`).
fn layout(cfg: &BeatNetConfig, inputs: usize) -> Vec<(String, [usize; 2], f32)> {
    let c = cfg.channels;
    let bound = |fan_in: usize| 1.0 / (fan_in as f32).sqrt();
    let mut v = vec![
        (
            "conv0.weight".to_string(),
            [c, inputs * 3],
            bound(inputs * 3),
        ),
        ("conv0.bias".to_string(), [1, c], bound(inputs * 3)),
    ];
    for i in 0..cfg.blocks {
        let fan = c * cfg.kernel;
        v.push((format!("block{i}.dilated.weight"), [c, fan], bound(fan)));
        v.push((format!("block{i}.dilated.bias"), [1, c], bound(fan)));
        v.push((format!("block{i}.mix.weight"), [c, c], bound(c)));
        v.push((format!("block{i}.mix.bias"), [1, c], bound(c)));
    }
    v.push(("out.weight".to_string(), [2, c], bound(c)));
    v.push(("out.bias".to_string(), [1, 2], bound(c)));
    v
}

/// `conv1d` with a weight stored as `[out, in * k]` and a bias `[1, out]`, "same" padding.
fn conv(x: Tensor<3>, w: &Tensor<2>, b: &Tensor<2>, kernel: usize, dilation: usize) -> Tensor<3> {
    let [out, flat] = w.dims();
    let weight = w.clone().reshape([out, flat / kernel, kernel]);
    let bias = b.clone().reshape([out]);
    let pad = (kernel - 1) / 2 * dilation;
    conv1d(
        x,
        weight,
        Some(bias),
        ConvOptions::new([1], [pad], [dilation], 1),
    )
}

/// Logits `[batch, 2, frames]` of normalised input `[batch, inputs, frames]`.
fn forward(cfg: &BeatNetConfig, params: &[Tensor<2>], x: Tensor<3>) -> Tensor<3> {
    let mut h = elu(conv(x, &params[0], &params[1], 3, 1), 1.0);
    for i in 0..cfg.blocks {
        let p = &params[2 + 4 * i..6 + 4 * i];
        let y = elu(conv(h.clone(), &p[0], &p[1], cfg.kernel, 1 << i), 1.0);
        h = h + conv(y, &p[2], &p[3], 1, 1);
    }
    let n = params.len();
    conv(h, &params[n - 2], &params[n - 1], 1, 1)
}

/// Per-channel mean and std (floored at 1e-3) of every frame of `songs`.
fn input_stats(songs: &[&BeatExample], inputs: usize) -> (Vec<f32>, Vec<f32>) {
    let (mut sum, mut sq, mut n) = (vec![0f64; inputs], vec![0f64; inputs], 0usize);
    for s in songs {
        for row in s.input.chunks_exact(inputs) {
            for (k, &v) in row.iter().enumerate() {
                sum[k] += f64::from(v);
                sq[k] += f64::from(v) * f64::from(v);
            }
            n += 1;
        }
    }
    let n = n.max(1) as f64;
    let mean: Vec<f32> = sum.iter().map(|s| (s / n) as f32).collect();
    let std: Vec<f32> = sq
        .iter()
        .zip(&sum)
        .map(|(q, s)| ((q / n - (s / n).powi(2)).max(0.0).sqrt() as f32).max(1e-3))
        .collect();
    (mean, std)
}

/// Trains the network on `songs` (each with `inputs` values per frame). The songs are
/// borrowed, so leave-songs-out folds pick their subsets without copying any song.
pub fn train_beat_net(
    cfg: &BeatNetConfig,
    inputs: usize,
    songs: &[&BeatExample],
    progress: &mut dyn FnMut(&BeatNetProgress),
) -> Result<BeatNetWeights, ModelError> {
    cfg.validate()?;
    if inputs == 0 {
        return Err(ModelError::Input("beat network: 0 inputs per frame".into()));
    }
    let usable: Vec<&BeatExample> = songs
        .iter()
        .copied()
        .filter(|s| s.frames() >= cfg.crop)
        .collect();
    if usable.is_empty() {
        return Err(ModelError::Input(format!(
            "beat network: no training song has {} frames",
            cfg.crop
        )));
    }
    for (i, s) in songs.iter().enumerate() {
        let frames = s.frames();
        if s.input.len() != frames * inputs || s.downbeats.len() != frames {
            return Err(ModelError::Input(format!(
                "beat song {i}: {} input values and {} downbeat targets for {frames} frames \
                 of {inputs} inputs",
                s.input.len(),
                s.downbeats.len()
            )));
        }
        if s.input.iter().any(|v| !v.is_finite()) {
            return Err(ModelError::Input(format!(
                "beat song {i}: non-finite input"
            )));
        }
    }
    let (mean, std) = input_stats(songs, inputs);
    let names = layout(cfg, inputs);
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let device = Device::flex().autodiff();
    let mut params: Vec<Tensor<2>> = names
        .iter()
        .map(|(_, shape, b)| {
            let values: Vec<f32> = (0..shape[0] * shape[1])
                .map(|_| rng.random_range(-*b..*b))
                .collect();
            Tensor::<2>::from_data(TensorData::new(values, *shape), &device).require_grad()
        })
        .collect();
    let mut adam = Adam::new(
        AdamHyper {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
            grad_clip: Some(cfg.grad_clip),
        },
        &params,
    );
    let (b, t) = (cfg.batch_size, cfg.crop);
    for step in 0..cfg.steps {
        let mut x = Vec::with_capacity(b * t * inputs);
        let mut y = Vec::with_capacity(b * 2 * t);
        for _ in 0..b {
            let s = usable[rng.random_range(0..usable.len())];
            let start = rng.random_range(0..=s.frames() - t);
            for row in s.input[start * inputs..(start + t) * inputs].chunks_exact(inputs) {
                x.extend(
                    row.iter()
                        .zip(&mean)
                        .zip(&std)
                        .map(|((v, m), d)| (v - m) / d),
                );
            }
            y.extend_from_slice(&s.beats[start..start + t]);
            y.extend_from_slice(&s.downbeats[start..start + t]);
        }
        let x = Tensor::<3>::from_data(TensorData::new(x, [b, t, inputs]), &device).swap_dims(1, 2);
        let target = Tensor::<3>::from_data(TensorData::new(y, [b, 2, t]), &device);
        let logits = forward(cfg, &params, x);
        // BCE = -(y log s(z) + (1 - y) log s(-z)), per head.
        let bce = (target.clone() * log_sigmoid(logits.clone())
            + (target.neg().add_scalar(1.0)) * log_sigmoid(logits.neg()))
        .neg();
        let beat = bce.clone().narrow(1, 0, 1).mean();
        let down = bce.narrow(1, 1, 1).mean();
        let loss = beat + down.mul_scalar(cfg.downbeat_weight);
        let value = loss.clone().into_scalar::<f32>();
        if !value.is_finite() {
            return Err(ModelError::Diverged {
                step: step as u64,
                message: format!("beat network loss is {value}"),
            });
        }
        let grads = loss.backward();
        let progress_frac = step as f32 / cfg.steps.max(1) as f32;
        let lr = cfg.lr * (0.1 + 0.9 * 0.5 * (1.0 + (std::f32::consts::PI * progress_frac).cos()));
        params = adam.update(std::mem::take(&mut params), &grads, lr)?.0;
        progress(&BeatNetProgress {
            step: step + 1,
            steps: cfg.steps,
            loss: value,
        });
    }
    let mut tensors = vec![
        ("norm.mean".to_string(), [1, inputs], mean),
        ("norm.std".to_string(), [1, inputs], std),
    ];
    for ((name, shape, _), p) in names.into_iter().zip(params) {
        let values: Vec<f32> = p
            .inner()
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| ModelError::Config(format!("beat network tensor {name}: {e:?}")))?;
        tensors.push((name, shape, values));
    }
    Ok(BeatNetWeights {
        config: cfg.clone(),
        inputs,
        tensors,
    })
}

impl BeatNetWeights {
    /// Beat and downbeat probabilities (`[frames]` each) of a frame-major input, computed by
    /// burn: the reference the burn-free inference is tested against.
    pub fn forward_reference(&self, input: &[f32]) -> Result<(Vec<f32>, Vec<f32>), ModelError> {
        let frames = input.len() / self.inputs.max(1);
        let (mean, std) = (&self.tensors[0].2, &self.tensors[1].2);
        let x: Vec<f32> = input
            .chunks_exact(self.inputs)
            .flat_map(|row| row.iter().zip(mean).zip(std).map(|((v, m), d)| (v - m) / d))
            .collect();
        let device = Device::flex();
        let params: Vec<Tensor<2>> = self.tensors[2..]
            .iter()
            .map(|(_, shape, v)| {
                Tensor::<2>::from_data(TensorData::new(v.clone(), *shape), &device)
            })
            .collect();
        let x = Tensor::<3>::from_data(TensorData::new(x, [1, frames, self.inputs]), &device)
            .swap_dims(1, 2);
        let p = burn::tensor::activation::sigmoid(forward(&self.config, &params, x));
        let values: Vec<f32> = p
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| ModelError::Config(format!("beat network output: {e:?}")))?;
        Ok((values[..frames].to_vec(), values[frames..].to_vec()))
    }

    /// The weight file `choreo_audio::beat_net` loads (safetensors; `path` names it in errors).
    pub fn to_safetensors(&self, path: &std::path::Path) -> Result<Vec<u8>, ModelError> {
        let views: Vec<(String, [usize; 2], &[f32])> = self
            .tensors
            .iter()
            .map(|(n, s, v)| (n.clone(), *s, v.as_slice()))
            .collect();
        let mut meta = std::collections::HashMap::new();
        meta.insert("kernel".to_string(), self.config.kernel.to_string());
        meta.insert("blocks".to_string(), self.config.blocks.to_string());
        meta.insert("channels".to_string(), self.config.channels.to_string());
        meta.insert("inputs".to_string(), self.inputs.to_string());
        meta.insert(
            "config".to_string(),
            serde_json::to_string(&self.config).unwrap_or_default(),
        );
        choreo_model::store::to_safetensors(&views, meta, path)
    }

    /// Number of trained parameters.
    pub fn parameters(&self) -> usize {
        self.tensors[2..].iter().map(|(_, s, _)| s[0] * s[1]).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn widened_targets_keep_the_peak() {
        assert_eq!(widen(&[0, 3, 4], 6), vec![1.0, 0.5, 0.5, 1.0, 1.0, 0.5]);
        assert_eq!(widen(&[9], 3), vec![0.0; 3]);
    }

    #[test]
    fn a_pulse_is_learned_from_a_click_feature() {
        // One input channel that clicks every 40 frames, with off-beat clicks half as loud:
        // the network must mark the loud ones.
        let frames = 800;
        let mut input = vec![0f32; frames];
        let beats: Vec<usize> = (5..frames).step_by(40).collect();
        for &k in &beats {
            input[k] = 1.0;
            if k + 20 < frames {
                input[k + 20] = 0.5;
            }
        }
        let song = BeatExample {
            input,
            beats: widen(&beats, frames),
            downbeats: widen(
                &beats.iter().copied().step_by(4).collect::<Vec<_>>(),
                frames,
            ),
        };
        let cfg = BeatNetConfig {
            channels: 8,
            blocks: 3,
            steps: 150,
            batch_size: 4,
            crop: 200,
            lr: 1e-2,
            ..BeatNetConfig::default()
        };
        let w = train_beat_net(&cfg, 1, &[&song], &mut |_| {}).unwrap();
        let (beat, _) = w.forward_reference(&song.input).unwrap();
        let on: f32 = beats.iter().map(|&k| beat[k]).sum::<f32>() / beats.len() as f32;
        let off: f32 = beats
            .iter()
            .filter(|&&k| k + 20 < frames)
            .map(|&k| beat[k + 20])
            .sum::<f32>()
            / beats.len() as f32;
        assert!(on > 0.5 && off < 0.2, "on {on} off {off}");
        assert_eq!(
            w.parameters(),
            8 * 3 + 8 + 3 * (8 * 8 * 5 + 8 + 8 * 8 + 8) + 2 * 8 + 2
        );
    }
}
