//! Dance style classifier (paper §5.1.3): a 2-block transformer over pose sequences whose
//! penultimate features are the perceptual embedding behind FID, A-seq-D, I-seq-D and S-music-D.
//!
//! The paper splits its videos into 5 classes by YouTube channel and reports 61.0 % top-1 and
//! 71.5 % top-2 accuracy. choreo trains on whatever style label the corpus gives each window
//! (the motion source clip family); the caller names the classes.
//!
//! Architecture, for a window of T frames of `pose_dims` (48) root-relative coordinates
//! normalised with the training set's per-dimension mean and std:
//! `Linear(48, d_model)` → + sinusoidal positions → `n_blocks` post-LN transformer blocks
//! (bidirectional multi-head attention, ReLU feed-forward) → mean over time →
//! `Linear(d_model, d_embed) + tanh` (**the embedding**) → `Linear(d_embed, classes)`.
//! Training: random `window`-frame crops of the training sequences (seeded), cross-entropy,
//! Adam (the crate's PyTorch-equivalent Adam with L2 weight decay and global-norm clipping).
//! A sequence longer than the window is embedded as the mean embedding of its consecutive
//! windows.
//!
//! ```no_run
//! use choreo_train::classifier::{ClassifierConfig, LabeledPoses, StyleClassifier};
//! # fn main() -> Result<(), choreo_model::ModelError> {
//! let train = vec![LabeledPoses { poses: vec![0.0; 240 * 48], label: 0 },
//!                  LabeledPoses { poses: vec![1.0; 240 * 48], label: 1 }];
//! let clf = StyleClassifier::train(&ClassifierConfig::default(), vec!["a".into(), "b".into()],
//!     &train, &train, &mut |_| {})?;
//! let features = clf.embed(&train[0].poses)?;
//! # Ok(()) }
//! ```

use std::collections::HashMap;
use std::path::Path;

use burn::tensor::activation::{log_softmax, relu};
use burn::tensor::module::{attention, layer_norm, linear};
use burn::tensor::ops::AttentionModuleOptions;
use burn::tensor::{Device, Int, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::adam::{Adam, AdamHyper};
use choreo_model::ModelError;
use choreo_model::layout::sinusoid_table;
use choreo_model::store::{TensorFile, to_safetensors, write_atomic};

/// Hyper-parameters of the classifier and its training, with their defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ClassifierConfig {
    /// Coordinates per frame (48: 16 non-root joints x 3).
    pub pose_dims: usize,
    /// Transformer width D^M (64).
    pub d_model: usize,
    /// Attention heads (4).
    pub n_heads: usize,
    /// Transformer blocks (2, as in the paper).
    pub n_blocks: usize,
    /// Feed-forward width (128).
    pub d_ff: usize,
    /// Width of the penultimate embedding (64).
    pub d_embed: usize,
    /// Frames per window (120 = 5 s at 24 fps).
    pub window: usize,
    /// Optimizer steps (600).
    pub steps: usize,
    /// Windows per step (16).
    pub batch_size: usize,
    /// Adam learning rate (1e-3).
    pub lr: f32,
    /// L2 weight decay (1e-4).
    pub weight_decay: f32,
    /// Global gradient-norm clip (1.0).
    pub grad_clip: f32,
    /// LayerNorm epsilon (1e-5).
    pub ln_eps: f32,
    /// Seed of initialisation and crop order.
    pub seed: u64,
}

impl Default for ClassifierConfig {
    fn default() -> Self {
        ClassifierConfig {
            pose_dims: 48,
            d_model: 64,
            n_heads: 4,
            n_blocks: 2,
            d_ff: 128,
            d_embed: 64,
            window: 120,
            steps: 600,
            batch_size: 16,
            lr: 1e-3,
            weight_decay: 1e-4,
            grad_clip: 1.0,
            ln_eps: 1e-5,
            seed: 0,
        }
    }
}

impl ClassifierConfig {
    fn validate(&self) -> Result<(), ModelError> {
        let bad = |m: String| Err(ModelError::Config(format!("classifier: {m}")));
        if self.pose_dims == 0 || self.d_model == 0 || self.d_embed == 0 || self.d_ff == 0 {
            return bad("widths must be positive".into());
        }
        if self.n_heads == 0 || !self.d_model.is_multiple_of(self.n_heads) {
            return bad(format!(
                "d_model {} must be a multiple of n_heads {}",
                self.d_model, self.n_heads
            ));
        }
        if !self.d_model.is_multiple_of(2) {
            return bad("d_model must be even (sinusoidal positions)".into());
        }
        if self.window < 2 || self.batch_size == 0 || self.n_blocks == 0 {
            return bad("window >= 2, batch_size >= 1 and n_blocks >= 1 are required".into());
        }
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return bad(format!("lr {} must be positive", self.lr));
        }
        Ok(())
    }
}

/// One training or validation sequence: `T * pose_dims` root-relative coordinates (frame-major,
/// metres, 24 fps) and its class index.
#[derive(Clone, Debug, PartialEq)]
pub struct LabeledPoses {
    pub poses: Vec<f32>,
    pub label: usize,
}

/// Held-out accuracy of a trained classifier.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Accuracy {
    pub top1: f64,
    pub top2: f64,
    /// Validation windows scored.
    pub windows: usize,
}

/// Training progress: step, loss.
#[derive(Clone, Copy, Debug)]
pub struct ClassifierProgress {
    pub step: usize,
    pub steps: usize,
    pub loss: f32,
}

/// Everything stored next to the weights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClassifierMeta {
    pub config: ClassifierConfig,
    pub classes: Vec<String>,
    /// Per-coordinate mean and std of the training poses.
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
    pub accuracy: Option<Accuracy>,
}

/// A trained style classifier.
#[derive(Clone, Debug)]
pub struct StyleClassifier {
    pub meta: ClassifierMeta,
    names: Vec<(String, [usize; 2])>,
    params: Vec<Tensor<2>>,
    device: Device,
}

/// Parameter names and shapes in order, with their initialisation bound (0: LN gain, -1: zeros).
fn layout(cfg: &ClassifierConfig, classes: usize) -> Vec<(String, [usize; 2], f32)> {
    let mut v = Vec::new();
    let lin = |v: &mut Vec<_>, name: &str, i: usize, o: usize| {
        let b = 1.0 / (i as f32).sqrt();
        v.push((format!("{name}.weight"), [i, o], b));
        v.push((format!("{name}.bias"), [1, o], b));
    };
    let d = cfg.d_model;
    lin(&mut v, "input", cfg.pose_dims, d);
    for k in 0..cfg.n_blocks {
        lin(&mut v, &format!("block{k}.qkv"), d, 3 * d);
        lin(&mut v, &format!("block{k}.out"), d, d);
        v.push((format!("block{k}.ln1.gain"), [1, d], 0.0));
        v.push((format!("block{k}.ln1.bias"), [1, d], -1.0));
        lin(&mut v, &format!("block{k}.ff1"), d, cfg.d_ff);
        lin(&mut v, &format!("block{k}.ff2"), cfg.d_ff, d);
        v.push((format!("block{k}.ln2.gain"), [1, d], 0.0));
        v.push((format!("block{k}.ln2.bias"), [1, d], -1.0));
    }
    lin(&mut v, "embed", d, cfg.d_embed);
    lin(&mut v, "classify", cfg.d_embed, classes);
    v
}

fn check_sequences(
    cfg: &ClassifierConfig,
    classes: usize,
    seqs: &[LabeledPoses],
    what: &str,
) -> Result<(), ModelError> {
    for (i, s) in seqs.iter().enumerate() {
        if s.label >= classes {
            return Err(ModelError::Input(format!(
                "{what} sequence {i}: label {} but only {classes} classes",
                s.label
            )));
        }
        if !s.poses.len().is_multiple_of(cfg.pose_dims)
            || s.poses.len() / cfg.pose_dims < cfg.window
        {
            return Err(ModelError::Input(format!(
                "{what} sequence {i}: {} values is not a whole number of frames of {} \
                 coordinates, at least {} frames",
                s.poses.len(),
                cfg.pose_dims,
                cfg.window
            )));
        }
        if s.poses.iter().any(|v| !v.is_finite()) {
            return Err(ModelError::Input(format!(
                "{what} sequence {i}: NaN or infinite coordinate"
            )));
        }
    }
    Ok(())
}

impl StyleClassifier {
    /// Trains a classifier on `train` and scores it on `val` (which may be empty).
    pub fn train(
        cfg: &ClassifierConfig,
        classes: Vec<String>,
        train: &[LabeledPoses],
        val: &[LabeledPoses],
        progress: &mut dyn FnMut(&ClassifierProgress),
    ) -> Result<StyleClassifier, ModelError> {
        cfg.validate()?;
        if classes.len() < 2 {
            return Err(ModelError::Input(format!(
                "a classifier needs at least 2 classes, got {}",
                classes.len()
            )));
        }
        if train.is_empty() {
            return Err(ModelError::Input(
                "no training sequences for the classifier".into(),
            ));
        }
        check_sequences(cfg, classes.len(), train, "training")?;
        check_sequences(cfg, classes.len(), val, "validation")?;
        let p = cfg.pose_dims;
        let (mut mean, mut var, mut n) = (vec![0f64; p], vec![0f64; p], 0usize);
        for s in train {
            for f in s.poses.chunks_exact(p) {
                for (k, v) in f.iter().enumerate() {
                    mean[k] += *v as f64;
                }
                n += 1;
            }
        }
        mean.iter_mut().for_each(|m| *m /= n as f64);
        for s in train {
            for f in s.poses.chunks_exact(p) {
                for (k, v) in f.iter().enumerate() {
                    var[k] += (*v as f64 - mean[k]).powi(2);
                }
            }
        }
        let std: Vec<f32> = var
            .iter()
            .map(|v| ((v / n as f64).sqrt() as f32).max(1e-4))
            .collect();
        let mean: Vec<f32> = mean.iter().map(|m| *m as f32).collect();

        let names = layout(cfg, classes.len());
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let device = Device::flex().autodiff();
        let mut params: Vec<Tensor<2>> = names
            .iter()
            .map(|(_, shape, bound)| {
                let len = shape[0] * shape[1];
                let values: Vec<f32> = match *bound {
                    b if b > 0.0 => (0..len).map(|_| rng.random_range(-b..b)).collect(),
                    0.0 => vec![1.0; len],
                    _ => vec![0.0; len],
                };
                Tensor::<2>::from_data(TensorData::new(values, *shape), &device).require_grad()
            })
            .collect();
        let mut meta = ClassifierMeta {
            config: cfg.clone(),
            classes,
            mean,
            std,
            accuracy: None,
        };
        let hyper = AdamHyper {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: cfg.weight_decay,
            grad_clip: (cfg.grad_clip > 0.0).then_some(cfg.grad_clip),
        };
        let mut adam = Adam::new(hyper, &params);
        for step in 0..cfg.steps {
            let mut x = Vec::with_capacity(cfg.batch_size * cfg.window * p);
            let mut labels = Vec::with_capacity(cfg.batch_size);
            for _ in 0..cfg.batch_size {
                let s = &train[rng.random_range(0..train.len())];
                let frames = s.poses.len() / p;
                let start = rng.random_range(0..=frames - cfg.window);
                x.extend(normalise(
                    &meta,
                    &s.poses[start * p..(start + cfg.window) * p],
                ));
                labels.push(s.label as i64);
            }
            let logits = forward(&meta, &params, &device, x, cfg.batch_size).1;
            let targets =
                Tensor::<2, Int>::from_data(TensorData::new(labels, [cfg.batch_size, 1]), &device);
            let loss = log_softmax(logits, 1).gather(1, targets).mean().neg();
            let loss_value = loss.clone().into_scalar::<f32>();
            if !loss_value.is_finite() {
                return Err(ModelError::Diverged {
                    step: step as u64,
                    message: format!("classifier loss is {loss_value}"),
                });
            }
            let grads = loss.backward();
            let (next, _) = adam.update(std::mem::take(&mut params), &grads, cfg.lr)?;
            params = next;
            progress(&ClassifierProgress {
                step: step + 1,
                steps: cfg.steps,
                loss: loss_value,
            });
        }
        let inner = device.clone().inner();
        let mut clf = StyleClassifier {
            names: names.into_iter().map(|(n, s, _)| (n, s)).collect(),
            params: params.into_iter().map(|t| t.inner()).collect(),
            device: inner,
            meta: {
                meta.accuracy = None;
                meta
            },
        };
        if !val.is_empty() {
            clf.meta.accuracy = Some(clf.accuracy(val)?);
        }
        Ok(clf)
    }

    /// Class names in label order.
    pub fn classes(&self) -> &[String] {
        &self.meta.classes
    }

    /// Frames per window.
    pub fn window(&self) -> usize {
        self.meta.config.window
    }

    /// Width of [`StyleClassifier::embed`]'s output.
    pub fn embed_dim(&self) -> usize {
        self.meta.config.d_embed
    }

    /// Top-1 / top-2 accuracy over the consecutive windows of `seqs`.
    pub fn accuracy(&self, seqs: &[LabeledPoses]) -> Result<Accuracy, ModelError> {
        check_sequences(&self.meta.config, self.meta.classes.len(), seqs, "scored")?;
        let (mut top1, mut top2, mut n) = (0usize, 0usize, 0usize);
        for s in seqs {
            let (_, logits) = self.windows_forward(&s.poses)?;
            let c = self.meta.classes.len();
            for row in logits.chunks_exact(c) {
                let mut order: Vec<usize> = (0..c).collect();
                order.sort_by(|&a, &b| row[b].total_cmp(&row[a]));
                top1 += usize::from(order.first() == Some(&s.label));
                top2 += usize::from(order.iter().take(2).any(|&k| k == s.label));
                n += 1;
            }
        }
        Ok(Accuracy {
            top1: top1 as f64 / n.max(1) as f64,
            top2: top2 as f64 / n.max(1) as f64,
            windows: n,
        })
    }

    /// Penultimate features of a pose sequence (`T * pose_dims`, T ≥ window): the mean over its
    /// consecutive windows.
    pub fn embed(&self, poses: &[f32]) -> Result<Vec<f32>, ModelError> {
        let windows = self.embed_windows(poses)?;
        let d = self.embed_dim();
        let mut out = vec![0f32; d];
        for row in &windows {
            for (o, v) in out.iter_mut().zip(row) {
                *o += v / windows.len() as f32;
            }
        }
        Ok(out)
    }

    /// Penultimate features of each consecutive `window`-frame window of `poses` (a trailing
    /// partial window is dropped); [`StyleClassifier::embed`] is their mean.
    pub fn embed_windows(&self, poses: &[f32]) -> Result<Vec<Vec<f32>>, ModelError> {
        let (emb, _) = self.windows_forward(poses)?;
        Ok(emb
            .chunks_exact(self.embed_dim())
            .map(<[f32]>::to_vec)
            .collect())
    }

    /// Embeddings and logits (flattened, one row per window) of the consecutive windows of `poses`.
    fn windows_forward(&self, poses: &[f32]) -> Result<(Vec<f32>, Vec<f32>), ModelError> {
        let cfg = &self.meta.config;
        let p = cfg.pose_dims;
        let frames = poses.len() / p;
        if !poses.len().is_multiple_of(p) || frames < cfg.window {
            return Err(ModelError::Input(format!(
                "classifier input of {} values: need whole frames of {p} coordinates and at \
                 least {} frames",
                poses.len(),
                cfg.window
            )));
        }
        if poses.iter().any(|v| !v.is_finite()) {
            return Err(ModelError::Input(
                "classifier input has NaN or infinite coordinates".into(),
            ));
        }
        let windows = frames / cfg.window;
        let x = normalise(&self.meta, &poses[..windows * cfg.window * p]);
        let (emb, logits) = forward(&self.meta, &self.params, &self.device, x, windows);
        let read = |t: Tensor<2>| {
            t.to_data()
                .try_to_vec::<f32>()
                .map_err(|e| ModelError::Input(format!("reading classifier output: {e:?}")))
        };
        Ok((read(emb)?, read(logits)?))
    }

    /// Saves `classifier.safetensors` and `classifier.json` into `dir` (created), atomically.
    pub fn save(&self, dir: &Path) -> Result<(), ModelError> {
        std::fs::create_dir_all(dir).map_err(|e| ModelError::io(dir, e))?;
        let weights: Vec<Vec<f32>> = self
            .params
            .iter()
            .map(|t| {
                t.to_data()
                    .try_to_vec::<f32>()
                    .map_err(|e| ModelError::Input(format!("reading weights: {e:?}")))
            })
            .collect::<Result<_, _>>()?;
        let tensors: Vec<(String, [usize; 2], &[f32])> = self
            .names
            .iter()
            .zip(&weights)
            .map(|((n, s), w)| (n.clone(), *s, w.as_slice()))
            .collect();
        let wpath = dir.join(WEIGHTS);
        let bytes = to_safetensors(&tensors, HashMap::new(), &wpath)?;
        write_atomic(&wpath, &bytes)?;
        let mpath = dir.join(META);
        let json = serde_json::to_vec_pretty(&self.meta).map_err(|e| ModelError::Format {
            path: mpath.clone(),
            message: e.to_string(),
        })?;
        write_atomic(&mpath, &json)
    }

    /// Loads a classifier saved by [`StyleClassifier::save`].
    pub fn load(dir: &Path) -> Result<StyleClassifier, ModelError> {
        let mpath = dir.join(META);
        let text = std::fs::read(&mpath).map_err(|e| ModelError::io(&mpath, e))?;
        let meta: ClassifierMeta =
            serde_json::from_slice(&text).map_err(|e| ModelError::Format {
                path: mpath.clone(),
                message: e.to_string(),
            })?;
        meta.config.validate()?;
        let p = meta.config.pose_dims;
        if meta.mean.len() != p || meta.std.len() != p || meta.classes.len() < 2 {
            return Err(ModelError::Format {
                path: mpath,
                message: "normalisation or classes do not match the configuration".into(),
            });
        }
        let file = TensorFile::read(&dir.join(WEIGHTS))?;
        let device = Device::flex();
        let names: Vec<(String, [usize; 2])> = layout(&meta.config, meta.classes.len())
            .into_iter()
            .map(|(n, s, _)| (n, s))
            .collect();
        let params = names
            .iter()
            .map(|(n, s)| {
                file.get(n, *s)
                    .map(|v| Tensor::<2>::from_data(TensorData::new(v, *s), &device))
            })
            .collect::<Result<_, _>>()?;
        Ok(StyleClassifier {
            meta,
            names,
            params,
            device,
        })
    }
}

const WEIGHTS: &str = "classifier.safetensors";
const META: &str = "classifier.json";

fn normalise(meta: &ClassifierMeta, poses: &[f32]) -> Vec<f32> {
    let p = meta.config.pose_dims;
    poses
        .chunks_exact(p)
        .flat_map(|f| {
            f.iter()
                .zip(meta.mean.iter().zip(&meta.std))
                .map(|(v, (m, s))| (v - m) / s)
        })
        .collect()
}

/// Embeddings `[B, d_embed]` and logits `[B, classes]` of `batch` normalised windows.
fn forward(
    meta: &ClassifierMeta,
    params: &[Tensor<2>],
    device: &Device,
    x: Vec<f32>,
    batch: usize,
) -> (Tensor<2>, Tensor<2>) {
    let cfg = &meta.config;
    let (t, d, h) = (cfg.window, cfg.d_model, cfg.n_heads);
    let dk = d / h;
    let mut i = 0usize;
    let mut next = || {
        let p = params[i].clone();
        i += 1;
        p
    };
    let lin = |x: Tensor<3>, w: Tensor<2>, b: Tensor<2>| {
        let n = b.dims()[1];
        linear(x, w, Some(b.reshape([n])))
    };
    let ln = |x: Tensor<3>, g: Tensor<2>, b: Tensor<2>| {
        layer_norm(x, g.reshape([d]), Some(b.reshape([d])), cfg.ln_eps as f64)
    };
    let x = Tensor::<3>::from_data(TensorData::new(x, [batch, t, cfg.pose_dims]), device);
    let (w, b) = (next(), next());
    let pos = Tensor::<2>::from_data(TensorData::new(sinusoid_table(t, d), [t, d]), device);
    let mut x = lin(x, w, b) + pos.unsqueeze::<3>();
    for _ in 0..cfg.n_blocks {
        let (wqkv, bqkv, wo, bo) = (next(), next(), next(), next());
        let (g1, b1) = (next(), next());
        let (w1, bf1, w2, bf2) = (next(), next(), next(), next());
        let (g2, b2) = (next(), next());
        let qkv = lin(x.clone(), wqkv, bqkv);
        let split = |k: usize| {
            qkv.clone()
                .narrow(2, k * d, d)
                .reshape([batch, t, h, dk])
                .swap_dims(1, 2)
        };
        let opts = AttentionModuleOptions {
            scale: None,
            softcap: None,
            is_causal: false,
        };
        let att = attention(split(0), split(1), split(2), None, None, opts)
            .swap_dims(1, 2)
            .reshape([batch, t, d]);
        x = ln(x + lin(att, wo, bo), g1, b1);
        let f = lin(relu(lin(x.clone(), w1, bf1)), w2, bf2);
        x = ln(x + f, g2, b2);
    }
    let pooled = x.mean_dim(1);
    let (we, be, wc, bc) = (next(), next(), next(), next());
    let emb = lin(pooled, we, be).tanh();
    let logits = lin(emb.clone(), wc, bc);
    let c = meta.classes.len();
    (
        emb.reshape([batch, cfg.d_embed]),
        logits.reshape([batch, c]),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two "styles": a slow large sway and a fast small jitter of the same pose, with noise.
    fn style(label: usize, seed: u64, frames: usize) -> LabeledPoses {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let phase: f32 = rng.random_range(0.0..6.0);
        let poses = (0..frames)
            .flat_map(|t| {
                let t = t as f32 / 24.0;
                let s = if label == 0 {
                    0.3 * (1.5 * t + phase).sin()
                } else {
                    0.05 * (12.0 * t + phase).sin()
                };
                (0..48)
                    .map(|k| s * ((k % 7) as f32 - 3.0) * 0.3 + 0.01 * (k as f32).sin())
                    .collect::<Vec<_>>()
            })
            .collect();
        LabeledPoses { poses, label }
    }

    fn tiny() -> ClassifierConfig {
        ClassifierConfig {
            d_model: 16,
            n_heads: 2,
            d_ff: 32,
            d_embed: 8,
            window: 24,
            steps: 60,
            batch_size: 8,
            lr: 3e-3,
            ..ClassifierConfig::default()
        }
    }

    #[test]
    fn learns_two_styles_and_round_trips() {
        let train: Vec<_> = (0..8).map(|i| style(i % 2, i as u64, 96)).collect();
        let val: Vec<_> = (0..4).map(|i| style(i % 2, 100 + i as u64, 96)).collect();
        let mut losses = Vec::new();
        let clf = StyleClassifier::train(
            &tiny(),
            vec!["sway".into(), "jitter".into()],
            &train,
            &val,
            &mut |p| losses.push(p.loss),
        )
        .unwrap();
        let acc = clf.meta.accuracy.clone().unwrap();
        assert!(acc.top1 >= 0.9, "{acc:?}, losses {losses:?}");
        assert_eq!(acc.top2, 1.0, "two classes: top-2 is always right");
        assert_eq!(acc.windows, 16);
        let e = clf.embed(&val[0].poses).unwrap();
        assert_eq!(e.len(), 8);
        let w = clf.embed_windows(&val[0].poses).unwrap();
        assert_eq!(w.len(), 4);
        for k in 0..8 {
            let mean = w.iter().map(|r| r[k]).sum::<f32>() / 4.0;
            assert!((mean - e[k]).abs() < 1e-6);
        }

        let dir = std::env::temp_dir().join(format!("choreo-classifier-{}", std::process::id()));
        clf.save(&dir).unwrap();
        let back = StyleClassifier::load(&dir).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(back.embed(&val[0].poses).unwrap(), e);
        assert_eq!(back.classes(), clf.classes());
    }

    #[test]
    fn bad_input_is_an_error() {
        let ok = style(0, 1, 48);
        let cfg = tiny();
        let names = vec!["a".to_string(), "b".to_string()];
        let short = LabeledPoses {
            poses: vec![0.0; 10 * 48],
            label: 0,
        };
        assert!(StyleClassifier::train(&cfg, names.clone(), &[short], &[], &mut |_| {}).is_err());
        let bad_label = LabeledPoses {
            label: 5,
            ..ok.clone()
        };
        assert!(
            StyleClassifier::train(&cfg, names.clone(), &[bad_label], &[], &mut |_| {}).is_err()
        );
        assert!(StyleClassifier::train(&cfg, vec!["a".into()], &[ok], &[], &mut |_| {}).is_err());
        assert!(StyleClassifier::load(Path::new("/nonexistent/classifier")).is_err());
    }
}
