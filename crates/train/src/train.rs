//! The training loop (paper section 3.4 + the public code's optimiser settings): windows of 480
//! frames with 50% overlap, mini-batches of 32, Adam (lr 1e-4, weight decay 1e-5) with the
//! gradient's global norm clipped to 0.25, the learning rate multiplied by 0.3 every
//! `decay_every_epochs` epochs (the paper: after 200), validation loss after every epoch, and a
//! checkpoint every `checkpoint_every_steps` steps and at each epoch end.
//!
//! Every random choice derives from `seed`: initial weights, the per-epoch window order
//! (a ChaCha8 permutation keyed by `(seed, epoch)`) and dropout masks (keyed by
//! `(seed, step)`). A checkpoint therefore only needs the position `(epoch, batch)` besides the
//! weights and Adam moments, and resuming reproduces the uninterrupted loss curve exactly.

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::tensor::Device;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::adam::{Adam, AdamHyper};
use crate::tsmt::{Batch, DropoutRng, Tsmt};
use choreo_model::checkpoint::{Checkpoint, TrainState};
pub use choreo_model::train_config::TrainConfig;
use choreo_model::{ModelError, Sequence, TsmtConfig};

/// Reported after every optimizer step (and with `val_loss` after each epoch).
#[derive(Clone, Debug)]
pub struct TrainProgress {
    /// Epoch in progress (0-based).
    pub epoch: usize,
    /// Total epochs.
    pub epochs: usize,
    /// Batch within the epoch just taken (1-based).
    pub batch: usize,
    /// Batches per epoch.
    pub batches_per_epoch: usize,
    /// Optimizer steps taken in total.
    pub global_step: u64,
    /// Training loss of the step (mean cross-entropy, nats per coordinate).
    pub loss: f32,
    /// Learning rate of the step.
    pub lr: f32,
    /// Global gradient norm before clipping.
    pub grad_norm: f32,
    /// Predicted frames per second of wall time in this step.
    pub frames_per_s: f64,
    /// Validation loss, set on the report that closes an epoch.
    pub val_loss: Option<f32>,
}

/// What a finished (or stopped) run did.
#[derive(Clone, Debug)]
pub struct TrainSummary {
    /// Optimizer steps taken in total (including those before a resume).
    pub steps: u64,
    /// Training loss of every step (including those before a resume).
    pub losses: Vec<f32>,
    /// Validation loss after every finished epoch.
    pub val_losses: Vec<f32>,
    /// Last training loss.
    pub final_train_loss: Option<f32>,
    /// Last validation loss.
    pub final_val_loss: Option<f32>,
    /// The checkpoint folder (`run_dir/checkpoint`).
    pub checkpoint: PathBuf,
    /// Whether `max_steps` stopped the run before all epochs were done.
    pub stopped_early: bool,
}

/// One training window: sequence index, first frame, length.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Win {
    seq: usize,
    start: usize,
    len: usize,
}

/// Windows of `window` frames every `hop` frames; a sequence shorter than `window` (but with at
/// least 2 frames) gives one window of its own length.
fn windows(seqs: &[Sequence], window: usize, hop: usize) -> Vec<Win> {
    let mut out = Vec::new();
    for (i, s) in seqs.iter().enumerate() {
        let n = s.frames();
        if n < 2 {
            continue;
        }
        if n <= window {
            out.push(Win {
                seq: i,
                start: 0,
                len: n,
            });
            continue;
        }
        let mut start = 0;
        while start + window <= n {
            out.push(Win {
                seq: i,
                start,
                len: window,
            });
            start += hop;
        }
    }
    out
}

/// The window order of `epoch`: a Fisher-Yates permutation from `(seed, epoch)`.
fn epoch_order(n: usize, seed: u64, epoch: usize) -> Vec<usize> {
    let mut rng =
        ChaCha8Rng::seed_from_u64(seed ^ (epoch as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let mut idx: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        let j = rng.random_range(0..=i);
        idx.swap(i, j);
    }
    idx
}

/// Stacks windows, cropped to the shortest of them.
fn make_batch(cfg: &TsmtConfig, seqs: &[Sequence], wins: &[Win]) -> Result<Batch, ModelError> {
    let len = wins.iter().map(|w| w.len).min().unwrap_or(2);
    let parts: Vec<(&Sequence, usize)> = wins.iter().map(|w| (&seqs[w.seq], w.start)).collect();
    Batch::from_windows(cfg, &parts, len)
}

/// Music dropout: each window of `batch` loses its music with probability `p`, replaced by
/// "no music" (zero normalised MFCC, i.e. the feature mean, and no beats), the input
/// [`choreo_model::Sampler::generate_guided`] feeds for the unconditional logits.
fn drop_music(batch: &mut Batch, mfcc_dims: usize, p: f32, rng: &mut impl Rng) {
    let frames = batch.frames;
    for b in 0..batch.batch {
        if rng.random::<f32>() < p {
            batch.mfcc[b * frames * mfcc_dims..(b + 1) * frames * mfcc_dims].fill(0.0);
            batch.beats[b * frames..(b + 1) * frames].fill(false);
        }
    }
}

/// History noise: every input token of `batch` moves by a Gaussian number of bins with
/// standard deviation `sd` (rounded, clamped to the bins), and the clean tokens become the
/// targets.
fn noisy_history(batch: &mut Batch, n_bins: usize, sd: f32, rng: &mut impl Rng) {
    let top = (n_bins - 1) as f32;
    let clean = batch.tokens.clone();
    for t in batch.tokens.iter_mut() {
        // Box-Muller: one standard normal from two uniforms.
        let (u1, u2) = (
            rng.random::<f32>().max(f32::MIN_POSITIVE),
            rng.random::<f32>(),
        );
        let z = (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos();
        *t = (f32::from(*t) + sd * z).round().clamp(0.0, top) as u16;
    }
    batch.targets = Some(clean);
}

/// Frames of the moving average that [`scaled_history`] scales around (0.75 s at 24 fps).
const AMPLITUDE_BASE_FRAMES: usize = 18;

/// Amplitude augmentation (`history_amplitude`): in each window, every input token's distance
/// from its centred moving average over `2 * AMPLITUDE_BASE_FRAMES + 1` frames (per
/// coordinate, clipped at the window's edges) is scaled by one factor drawn log-uniformly from
/// `[1 / (1 + a), 1 + a]`, rounded and clamped to the bins; the clean tokens become the targets.
/// Tokens are uniform bins, so scaling bins scales positions.
fn scaled_history(batch: &mut Batch, pose_dims: usize, n_bins: usize, a: f32, rng: &mut impl Rng) {
    let top = (n_bins - 1) as f32;
    let frames = batch.frames;
    let clean = batch.targets.take().unwrap_or_else(|| batch.tokens.clone());
    let span = ((1.0 + a).ln()).max(0.0);
    let mut prefix = vec![0.0f64; frames + 1];
    for w in 0..batch.batch {
        let scale = (span * rng.random_range(-1.0f32..=1.0)).exp();
        let base = w * frames * pose_dims;
        for c in 0..pose_dims {
            let at = |t: usize| base + t * pose_dims + c;
            // Averages of the (possibly noisy) input, from prefix sums.
            for t in 0..frames {
                prefix[t + 1] = prefix[t] + f64::from(batch.tokens[at(t)]);
            }
            let smooth: Vec<f32> = (0..frames)
                .map(|t| {
                    let lo = t.saturating_sub(AMPLITUDE_BASE_FRAMES);
                    let hi = (t + AMPLITUDE_BASE_FRAMES + 1).min(frames);
                    ((prefix[hi] - prefix[lo]) / (hi - lo) as f64) as f32
                })
                .collect();
            for (t, m) in smooth.iter().enumerate() {
                let v = &mut batch.tokens[at(t)];
                *v = (m + scale * (f32::from(*v) - m)).round().clamp(0.0, top) as u16;
            }
        }
    }
    batch.targets = Some(clean);
}

/// Copies the weights of `old` into `weights` (a fresh initialisation of `model`) parameter by
/// parameter, matched by name. A parameter whose shape differs but whose width (columns) agrees
/// takes the old leading rows and keeps its fresh remainder: the head's fusion layer reads
/// `concat(pose, audio)`, so its pose rows carry over when the audio stream is resized or
/// removed. The audio conv is the exception: its rows are the taps of frames `t - (k - 1) .. t`,
/// oldest first, so a kernel of another length keeps the old taps at its newest end, where they
/// read the frames they were trained on. A wider music input (the song-level loudness after the
/// MFCC) keeps the old rows and zeroes the new ones, so the fine-tune starts from the old
/// model's function and learns what the new input adds. Returns how many parameters were
/// copied whole and in part.
pub fn carry_over_weights(
    old: &Checkpoint,
    model: &TsmtConfig,
    weights: &mut [Vec<f32>],
) -> (usize, usize) {
    let old_layout = choreo_model::layout::Layout::new(&old.config);
    let new_layout = choreo_model::layout::Layout::new(model);
    let conv = new_layout.audio_conv.as_ref().map(|c| c.w);
    let music_in = new_layout.audio_in.mfcc.as_ref().map(|m| m.w);
    let (mut whole, mut part) = (0, 0);
    for (i, (spec, w)) in new_layout.specs.iter().zip(weights.iter_mut()).enumerate() {
        let Some((o, ow)) = old_layout
            .specs
            .iter()
            .zip(&old.weights)
            .find(|(o, _)| o.name == spec.name)
        else {
            continue;
        };
        if o.shape == spec.shape {
            w.copy_from_slice(ow);
            whole += 1;
        } else if o.shape[1] == spec.shape[1] {
            let n = o.shape[0].min(spec.shape[0]) * spec.shape[1];
            if conv == Some(i) {
                let (ol, nl) = (ow.len(), w.len());
                w[nl - n..].copy_from_slice(&ow[ol - n..]);
            } else {
                w[..n].copy_from_slice(&ow[..n]);
                if music_in == Some(i) {
                    w[n..].fill(0.0);
                }
            }
            part += 1;
        }
    }
    (whole, part)
}

/// `window` replayed at a smoothly drifting rate: output frame t shows source frame
/// `start + s(t)` with `s' = exp(a sin(2 pi t / period + phase))`, `|a| <= ln(1 + jitter)`, so the
/// tempo changes within the window. Tokens (uniform bins) and MFCCs are interpolated linearly,
/// beats move to the nearest output frame, and the music runs on past the window for the audio
/// lookahead. Source frames past the sequence end repeat its last frame.
fn tempo_warped(
    seq: &Sequence,
    cfg: &TsmtConfig,
    w: Win,
    jitter: f32,
    rng: &mut ChaCha8Rng,
) -> Sequence {
    let (p, m) = (cfg.pose_dims, cfg.mfcc_dims);
    let last = seq.frames() - 1;
    let amp = (1.0 + f64::from(jitter)).ln() * rng.random_range(-1.0..1.0);
    let period = rng.random_range(48.0..240.0);
    let phase = rng.random_range(0.0..std::f64::consts::TAU);
    let heard = w.len + cfg.audio_lookahead;
    let mut src = Vec::with_capacity(heard);
    let mut pos = w.start as f64;
    for t in 0..heard {
        src.push(pos.min(last as f64));
        pos += (amp * (std::f64::consts::TAU * t as f64 / period + phase).sin()).exp();
    }
    let mut out = Sequence {
        tokens: Vec::with_capacity(w.len * p),
        mfcc: Vec::with_capacity(heard * m),
        beats: vec![false; heard],
    };
    let lerp = |a: f32, b: f32, f: f32| a + (b - a) * f;
    for (t, &s) in src.iter().enumerate() {
        let (i, f) = (s.floor() as usize, (s - s.floor()) as f32);
        let j = (i + 1).min(last);
        if t < w.len {
            for c in 0..p {
                let (a, b) = (seq.tokens[i * p + c] as f32, seq.tokens[j * p + c] as f32);
                out.tokens.push(lerp(a, b, f).round() as u16);
            }
        }
        for c in 0..m {
            out.mfcc
                .push(lerp(seq.mfcc[i * m + c], seq.mfcc[j * m + c], f));
        }
    }
    for (k, _) in seq.beats.iter().enumerate().filter(|(_, b)| **b) {
        let k = k as f64;
        // The output frame whose source time is nearest to beat k.
        let t = src.partition_point(|&s| s < k);
        let t = if t > 0 && (t == src.len() || k - src[t - 1] < src[t] - k) {
            t - 1
        } else {
            t
        };
        if t < heard && (src[t] - k).abs() <= 1.0 {
            out.beats[t] = true;
        }
    }
    out
}

/// Mean validation loss (weighted by predicted frames) of `model` without dropout.
pub fn validation_loss(
    model: &Tsmt,
    val: &[Sequence],
    window: usize,
    batch_size: usize,
) -> Result<Option<f32>, ModelError> {
    let wins = windows(val, window, window);
    if wins.is_empty() {
        return Ok(None);
    }
    let (mut total, mut weight) = (0.0f64, 0.0f64);
    for chunk in wins.chunks(batch_size.max(1)) {
        let batch = make_batch(model.config(), val, chunk)?;
        let loss = model.loss(&batch)?.into_scalar::<f32>();
        let w = (batch.batch * (batch.frames - 1)) as f64;
        total += loss as f64 * w;
        weight += w;
    }
    Ok(Some((total / weight) as f32))
}

/// `seqs[i]`'s motion with `partners[i]`'s music (MFCC and beats), cut to the shorter.
fn with_partner_music(ck: &Checkpoint, seqs: &[Sequence], partners: &[&Sequence]) -> Vec<Sequence> {
    let p = ck.config.pose_dims;
    let m = ck.config.mfcc_dims;
    seqs.iter()
        .zip(partners)
        .map(|(own, heard)| {
            let t = own.frames().min(heard.frames());
            Sequence {
                tokens: own.tokens[..t * p].to_vec(),
                mfcc: heard.mfcc[..t * m].to_vec(),
                beats: heard.beats[..t].to_vec(),
            }
        })
        .collect()
}

/// Share of a sequence's frames that are the strongest onsets of [`onset_frames`].
pub const ONSET_SHARE: f64 = 0.05;
/// Frames after an onset that [`onset_frames`] marks too (the onset frame and three more).
pub const ONSET_SPAN: usize = 4;

/// The frames where the music says most about what comes next: each of the [`ONSET_SHARE`]
/// largest rises of MFCC 0 (the loudness) from one frame to the next, and the
/// [`ONSET_SPAN`]` - 1` frames after it. A motion that reacts to onsets (an accent, a hit)
/// does so there, and only the music announces them.
pub fn onset_frames(seq: &Sequence, mfcc_dims: usize) -> Vec<bool> {
    onset_mask(&seq.mfcc, seq.frames(), mfcc_dims)
}

/// [`onset_frames`] of `frames` frames of MFCC features (`frames * mfcc_dims`).
fn onset_mask(mfcc: &[f32], frames: usize, mfcc_dims: usize) -> Vec<bool> {
    let n = frames.min(mfcc.len() / mfcc_dims.max(1));
    let mut marked = vec![false; frames];
    if n < 2 || mfcc_dims == 0 {
        return marked;
    }
    let loudness = |t: usize| mfcc[t * mfcc_dims];
    let mut rises: Vec<(f32, usize)> = (1..n)
        .map(|t| (loudness(t) - loudness(t - 1), t))
        .filter(|(r, _)| *r > 0.0)
        .collect();
    rises.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let count = ((n as f64 * ONSET_SHARE).ceil() as usize).min(rises.len());
    for &(_, t) in &rises[..count] {
        for f in marked.iter_mut().skip(t).take(ONSET_SPAN) {
            *f = true;
        }
    }
    marked
}

/// Onset weighting: each predicted frame of `batch` weighs `weight` at the onsets of its
/// window's own music ([`onset_frames`]) and 1 elsewhere.
fn weigh_onsets(batch: &mut Batch, mfcc_dims: usize, weight: f32) {
    let (t, m) = (batch.frames, mfcc_dims);
    let mut weights = Vec::with_capacity(batch.batch * (t - 1));
    for w in 0..batch.batch {
        let mask = onset_mask(&batch.mfcc[w * t * m..(w + 1) * t * m], t, m);
        weights.extend(mask[1..].iter().map(|&on| if on { weight } else { 1.0 }));
    }
    batch.frame_weights = Some(weights);
}

/// Mean teacher-forced loss (nats per coordinate) of `net` over all predicted frames of `seqs`
/// and over those `select[i]` marks, windows as in [`validation_loss`]; `None` where there is
/// no such frame.
fn frame_loss_means(
    net: &Tsmt,
    seqs: &[Sequence],
    select: &[Vec<bool>],
    window: usize,
    batch_size: usize,
) -> Result<(Option<f32>, Option<f32>), ModelError> {
    let wins = windows(seqs, window, window);
    let (mut total, mut count) = (0.0f64, 0usize);
    let (mut picked, mut picked_count) = (0.0f64, 0usize);
    for chunk in wins.chunks(batch_size.max(1)) {
        let batch = make_batch(net.config(), seqs, chunk)?;
        let losses = net.frame_losses(&batch)?;
        let per = batch.frames - 1;
        for (w, win) in chunk.iter().enumerate() {
            for k in 1..batch.frames {
                let loss = f64::from(losses[w * per + k - 1]);
                total += loss;
                count += 1;
                if select[win.seq].get(win.start + k).copied().unwrap_or(false) {
                    picked += loss;
                    picked_count += 1;
                }
            }
        }
    }
    let mean = |sum: f64, n: usize| (n > 0).then(|| (sum / n as f64) as f32);
    Ok((mean(total, count), mean(picked, picked_count)))
}

/// How much a model listens ([`listening`]): teacher-forced losses (nats per coordinate).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Listening {
    /// Over all predicted frames, with each sequence's own music.
    pub own: f32,
    /// The same with its partner's music.
    pub other: f32,
    /// `(own, other)` on the [`onset_frames`] of each sequence's own music only, where a model
    /// that listens has the most to gain (the whole-sequence loss averages over frames the pose
    /// history predicts anyway); `None` when no frame is an onset.
    pub at_onsets: Option<(f32, f32)>,
}

/// How much a model listens: its teacher-forced loss on `seqs` with their own music and with
/// the music of `partners` (`partners[i]`'s MFCC and beats replace those of `seqs[i]`, e.g. the
/// shuffled-music control's pairing), over all frames and at the onsets. Near-equal losses mean
/// the music does not change the model's next-frame predictions. Windows of at most `window`
/// frames, `batch_size` at a time; `None` for fewer than two sequences.
pub fn listening(
    ck: &Checkpoint,
    seqs: &[Sequence],
    partners: &[&Sequence],
    window: usize,
    batch_size: usize,
) -> Result<Option<Listening>, ModelError> {
    let n = seqs.len();
    if n < 2 {
        return Ok(None);
    }
    if partners.len() != n {
        return Err(ModelError::Input(format!(
            "{} partner sequences for {n} sequences",
            partners.len()
        )));
    }
    let select: Vec<Vec<bool>> = seqs
        .iter()
        .map(|s| onset_frames(s, ck.config.mfcc_dims))
        .collect();
    let other = with_partner_music(ck, seqs, partners);
    let net = Tsmt::from_weights(&ck.config, &ck.weights, &training_device())?.detached();
    let window = window.min(ck.config.window);
    let (own, own_onsets) = frame_loss_means(&net, seqs, &select, window, batch_size)?;
    let (heard, heard_onsets) = frame_loss_means(&net, &other, &select, window, batch_size)?;
    Ok(own.zip(heard).map(|(own, other)| Listening {
        own,
        other,
        at_onsets: own_onsets.zip(heard_onsets),
    }))
}

/// The device training runs on: burn's pure-Rust `flex` CPU backend with autodiff.
pub fn training_device() -> Device {
    Device::flex().autodiff()
}

/// Trains `model` on `train` windows, validating on `val` after each epoch, checkpointing into
/// `run_dir/checkpoint/` (with `preprocessing` stored inside). With `resume`, continues from that
/// checkpoint exactly (same data order, optimizer state and dropout masks) if it exists.
#[allow(clippy::too_many_arguments)]
pub fn train(
    model: &TsmtConfig,
    cfg: &TrainConfig,
    train: &[Sequence],
    val: &[Sequence],
    run_dir: &Path,
    preprocessing: serde_json::Value,
    resume: bool,
    progress: &mut dyn FnMut(&TrainProgress),
) -> Result<TrainSummary, ModelError> {
    model.validate()?;
    cfg.validate(model)?;
    for (i, s) in train.iter().chain(val).enumerate() {
        s.validate(model)
            .map_err(|e| ModelError::Input(format!("sequence {i}: {e}")))?;
    }
    let hop = cfg.hop.unwrap_or((cfg.window / 2).max(1));
    let wins = windows(train, cfg.window, hop);
    if wins.is_empty() {
        return Err(ModelError::Input(
            "no training window: every training sequence has fewer than 2 frames".into(),
        ));
    }
    let ckpt_dir = run_dir.join("checkpoint");
    let device = training_device();
    let hyper = AdamHyper {
        beta1: 0.9,
        beta2: 0.999,
        eps: cfg.adam_eps,
        weight_decay: cfg.weight_decay,
        grad_clip: (cfg.grad_clip > 0.0).then_some(cfg.grad_clip),
    };

    let has_ckpt = resume && (ckpt_dir.exists() || run_dir.join("checkpoint.old").exists());
    let (mut net, mut adam, mut state) = if has_ckpt {
        let ck = Checkpoint::load(&ckpt_dir)?;
        if &ck.config != model {
            return Err(ModelError::Config(format!(
                "{}: the checkpoint's model configuration differs from the requested one",
                ckpt_dir.display()
            )));
        }
        let (Some(state), Some((m, v, step))) = (ck.train_state, ck.optimizer) else {
            return Err(ModelError::Config(format!(
                "{}: not a training checkpoint (no train_state.json)",
                ckpt_dir.display()
            )));
        };
        if state.train_config.resume_key() != cfg.resume_key() {
            return Err(ModelError::Config(format!(
                "{}: the checkpoint was trained with different settings (only epochs, max_steps and checkpoint_every_steps may change on resume)",
                ckpt_dir.display()
            )));
        }
        let net = Tsmt::from_weights(model, &ck.weights, &device)?;
        let mut adam = Adam::new(hyper, &net.params);
        let inner = device.clone().inner();
        let to_t = |w: &Vec<f32>, s: &choreo_model::layout::Spec| {
            burn::tensor::Tensor::<2>::from_data(
                burn::tensor::TensorData::new(w.clone(), s.shape),
                &inner,
            )
        };
        adam.m = m
            .iter()
            .zip(&net.layout.specs)
            .map(|(w, s)| to_t(w, s))
            .collect();
        adam.v = v
            .iter()
            .zip(&net.layout.specs)
            .map(|(w, s)| to_t(w, s))
            .collect();
        adam.step = step;
        let state = TrainState {
            train_config: cfg.clone(),
            ..state
        };
        (net, adam, state)
    } else {
        let mut net = Tsmt::new(model, cfg.seed, &device)?;
        if let Some(from) = &cfg.init_from {
            let old = Checkpoint::load(from)?;
            let mut weights = net.weights()?;
            carry_over_weights(&old, model, &mut weights);
            net = Tsmt::from_weights(model, &weights, &device)?;
        }
        let adam = Adam::new(hyper, &net.params);
        let state = TrainState {
            train_config: cfg.clone(),
            epoch: 0,
            batch_in_epoch: 0,
            global_step: 0,
            losses: Vec::new(),
            val_losses: Vec::new(),
        };
        (net, adam, state)
    };

    let batches_per_epoch = wins.len().div_ceil(cfg.batch_size);
    let save = |net: &Tsmt, adam: &Adam, state: &TrainState| -> Result<(), ModelError> {
        let to_vec = |ts: &[burn::tensor::Tensor<2>]| -> Result<Vec<Vec<f32>>, ModelError> {
            ts.iter()
                .map(|t| {
                    t.to_data()
                        .try_to_vec::<f32>()
                        .map_err(|e| ModelError::Config(format!("reading optimizer state: {e:?}")))
                })
                .collect()
        };
        let ck = Checkpoint {
            config: model.clone(),
            preprocessing: preprocessing.clone(),
            weights: net.weights()?,
            train_state: Some(state.clone()),
            optimizer: Some((to_vec(&adam.m)?, to_vec(&adam.v)?, adam.step)),
        };
        ck.save(&ckpt_dir)
    };

    let mut stopped_early = false;
    'epochs: while state.epoch < cfg.epochs {
        let order = epoch_order(wins.len(), cfg.seed, state.epoch);
        let lr = cfg.lr_at(state.epoch);
        while state.batch_in_epoch < batches_per_epoch {
            if cfg.max_steps.is_some_and(|m| state.global_step >= m) {
                stopped_early = true;
                break 'epochs;
            }
            let t0 = Instant::now();
            let lo = state.batch_in_epoch * cfg.batch_size;
            let hi = (lo + cfg.batch_size).min(wins.len());
            let chosen: Vec<Win> = order[lo..hi].iter().map(|&i| wins[i]).collect();
            let batch = if cfg.tempo_jitter > 0.0 {
                let mut rng = ChaCha8Rng::seed_from_u64(
                    cfg.seed.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ state.global_step,
                );
                let warped: Vec<Sequence> = chosen
                    .iter()
                    .map(|&w| tempo_warped(&train[w.seq], model, w, cfg.tempo_jitter, &mut rng))
                    .collect();
                let wins: Vec<Win> = (0..warped.len())
                    .map(|i| Win {
                        seq: i,
                        start: 0,
                        len: chosen[i].len,
                    })
                    .collect();
                make_batch(model, &warped, &wins)?
            } else {
                make_batch(model, train, &chosen)?
            };
            let mut batch = batch;
            // Weighed by the music as it is, before dropout silences some windows.
            if cfg.onset_weight != 1.0 {
                weigh_onsets(&mut batch, model.mfcc_dims, cfg.onset_weight);
            }
            if cfg.music_dropout > 0.0 {
                let mut rng = ChaCha8Rng::seed_from_u64(
                    cfg.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ state.global_step,
                );
                drop_music(&mut batch, model.mfcc_dims, cfg.music_dropout, &mut rng);
            }
            if cfg.history_noise > 0.0 {
                let mut rng = ChaCha8Rng::seed_from_u64(
                    cfg.seed.wrapping_mul(0x94D0_49BB_1331_11EB) ^ state.global_step,
                );
                noisy_history(&mut batch, model.n_bins, cfg.history_noise, &mut rng);
            }
            if cfg.history_amplitude > 0.0 {
                let mut rng = ChaCha8Rng::seed_from_u64(
                    cfg.seed.wrapping_mul(0xBF58_476D_1CE4_E5B9) ^ state.global_step,
                );
                scaled_history(
                    &mut batch,
                    model.pose_dims,
                    model.n_bins,
                    cfg.history_amplitude,
                    &mut rng,
                );
            }
            let mut drop = DropoutRng::new(
                cfg.seed.wrapping_mul(0xD1B5_4A32_D192_ED03) ^ state.global_step,
                model.dropout,
            );
            let loss = net.loss_inner(&batch, Some(&mut drop))?;
            let loss_value = loss.clone().into_scalar::<f32>();
            if !loss_value.is_finite() {
                return Err(ModelError::Diverged {
                    step: state.global_step,
                    message: format!("loss is {loss_value}"),
                });
            }
            let grads = loss.backward();
            let params = std::mem::take(&mut net.params);
            let (params, grad_norm) = adam.update(params, &grads, lr)?;
            net.params = params;
            state.global_step += 1;
            state.batch_in_epoch += 1;
            state.losses.push(loss_value);
            let frames = (batch.batch * (batch.frames - 1)) as f64;
            let mut report = TrainProgress {
                epoch: state.epoch,
                epochs: cfg.epochs,
                batch: state.batch_in_epoch,
                batches_per_epoch,
                global_step: state.global_step,
                loss: loss_value,
                lr,
                grad_norm,
                frames_per_s: frames / t0.elapsed().as_secs_f64().max(1e-9),
                val_loss: None,
            };
            let epoch_done = state.batch_in_epoch == batches_per_epoch;
            if epoch_done {
                if let Some(v) = validation_loss(&net.detached(), val, cfg.window, cfg.batch_size)?
                {
                    state.val_losses.push(v);
                    report.val_loss = Some(v);
                }
                state.epoch += 1;
                state.batch_in_epoch = 0;
            }
            progress(&report);
            if epoch_done || state.global_step % cfg.checkpoint_every_steps == 0 {
                save(&net, &adam, &state)?;
            }
            if epoch_done {
                continue 'epochs;
            }
        }
    }
    save(&net, &adam, &state)?;
    Ok(TrainSummary {
        steps: state.global_step,
        final_train_loss: state.losses.last().copied(),
        final_val_loss: state.val_losses.last().copied(),
        losses: state.losses,
        val_losses: state.val_losses,
        checkpoint: ckpt_dir,
        stopped_early,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn music_dropout_silences_whole_windows_at_its_rate() {
        let cfg = TsmtConfig::tiny();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut batch = Batch::random(&cfg, 400, 12, 1.0, 0.5, &mut rng);
        let before = batch.clone();
        drop_music(&mut batch, cfg.mfcc_dims, 0.25, &mut rng);
        let m = cfg.mfcc_dims * 12;
        let silent: Vec<bool> = (0..400)
            .map(|b| batch.mfcc[b * m..(b + 1) * m].iter().all(|&v| v == 0.0))
            .collect();
        let share = silent.iter().filter(|&&s| s).count() as f64 / 400.0;
        assert!((0.18..0.32).contains(&share), "{share}");
        for (b, &s) in silent.iter().enumerate() {
            let beats = &batch.beats[b * 12..(b + 1) * 12];
            if s {
                assert!(beats.iter().all(|&x| !x));
            } else {
                assert_eq!(
                    batch.mfcc[b * m..(b + 1) * m],
                    before.mfcc[b * m..(b + 1) * m]
                );
                assert_eq!(beats, &before.beats[b * 12..(b + 1) * 12]);
            }
        }
        assert_eq!(batch.tokens, before.tokens, "the dance itself is kept");
    }

    /// The past is noisy at the asked spread, the targets are the clean tokens.
    #[test]
    fn history_noise_blurs_the_input_and_keeps_clean_targets() {
        let cfg = TsmtConfig::tiny();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut batch = Batch::random(&cfg, 4, 32, 1.0, 0.2, &mut rng);
        for t in batch.tokens.iter_mut() {
            *t = (cfg.n_bins / 2) as u16;
        }
        let clean = batch.tokens.clone();
        noisy_history(&mut batch, cfg.n_bins, 4.0, &mut rng);
        assert_eq!(batch.targets.as_deref(), Some(&clean[..]));
        let diffs: Vec<f64> = batch
            .tokens
            .iter()
            .zip(&clean)
            .map(|(&a, &b)| f64::from(a) - f64::from(b))
            .collect();
        let n = diffs.len() as f64;
        let mean = diffs.iter().sum::<f64>() / n;
        let sd = (diffs.iter().map(|d| (d - mean) * (d - mean)).sum::<f64>() / n).sqrt();
        assert!(mean.abs() < 0.3, "mean shift {mean}");
        assert!((sd - 4.0).abs() < 0.4, "sd {sd} bins");
        assert!(batch.tokens.iter().all(|&t| (t as usize) < cfg.n_bins));
    }

    /// Each window's swing around its moving average grows or shrinks by one factor within the
    /// asked range; the average, the targets and the bins are kept.
    #[test]
    fn history_amplitude_scales_each_window_around_its_moving_average() {
        let cfg = TsmtConfig::tiny();
        let (p, frames) = (cfg.pose_dims, 96);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut batch = Batch::random(&cfg, 6, frames, 1.0, 0.2, &mut rng);
        // A slow sine per coordinate (period 24 frames, 20 bins around the middle).
        for w in 0..6 {
            for t in 0..frames {
                for c in 0..p {
                    let phase = std::f32::consts::TAU * (t as f32 / 24.0 + c as f32 / p as f32);
                    batch.tokens[(w * frames + t) * p + c] =
                        (150.0 + 20.0 * phase.sin()).round() as u16;
                }
            }
        }
        let clean = batch.tokens.clone();
        scaled_history(&mut batch, p, cfg.n_bins, 0.5, &mut rng);
        assert_eq!(batch.targets.as_deref(), Some(&clean[..]));
        let swing = |tokens: &[u16], w: usize| -> f64 {
            // Mean absolute distance from the middle away from the window edges.
            let (lo, hi) = (24, frames - 24);
            let mut sum = 0.0;
            for t in lo..hi {
                for c in 0..p {
                    sum += (f64::from(tokens[(w * frames + t) * p + c]) - 150.0).abs();
                }
            }
            sum / ((hi - lo) * p) as f64
        };
        let ratios: Vec<f64> = (0..6)
            .map(|w| swing(&batch.tokens, w) / swing(&clean, w))
            .collect();
        for r in &ratios {
            assert!(
                (1.0 / 1.5 - 0.05..=1.5 + 0.05).contains(r),
                "ratios {ratios:?}"
            );
        }
        assert!(
            ratios.iter().any(|r| *r > 1.1) && ratios.iter().any(|r| *r < 0.9),
            "{ratios:?}"
        );
        assert!(batch.tokens.iter().all(|&t| (t as usize) < cfg.n_bins));
    }

    #[test]
    fn onsets_are_the_largest_loudness_rises_and_the_frames_after_them() {
        // 40 frames of flat loudness with a step up at frame 10 and a smaller one at 30.
        let mut mfcc = vec![0.0f32; 40 * 26];
        for t in 0..40 {
            mfcc[t * 26] = if t >= 30 {
                1.5
            } else if t >= 10 {
                1.0
            } else {
                0.0
            };
        }
        let seq = Sequence {
            tokens: vec![0; 40 * 48],
            mfcc,
            beats: vec![false; 40],
        };
        // 5 % of 40 frames: the two rises, each with three frames after it.
        let marked: Vec<usize> = (0..40).filter(|&t| onset_frames(&seq, 26)[t]).collect();
        assert_eq!(marked, [10, 11, 12, 13, 30, 31, 32, 33]);
        // In training, those frames weigh more in the loss (predicted frames start at 1).
        let mut batch = make_batch(
            &TsmtConfig::tiny(),
            std::slice::from_ref(&seq),
            &[Win {
                seq: 0,
                start: 0,
                len: 40,
            }],
        )
        .unwrap();
        weigh_onsets(&mut batch, 26, 5.0);
        let heavy: Vec<usize> = (0..39)
            .filter(|&k| batch.frame_weights.as_ref().unwrap()[k] == 5.0)
            .map(|k| k + 1)
            .collect();
        assert_eq!(heavy, marked);
        let flat = Sequence {
            mfcc: vec![0.0; 40 * 26],
            ..seq
        };
        assert!(!onset_frames(&flat, 26).contains(&true));
    }

    #[test]
    fn frame_losses_average_to_the_loss() {
        let cfg = TsmtConfig::tiny();
        let net = Tsmt::new(&cfg, 3, &training_device()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (windows, frames) = (2, 12);
        let p = cfg.pose_dims;
        let batch = Batch {
            batch: windows,
            frames,
            tokens: (0..windows * frames * p)
                .map(|_| rng.random_range(0..cfg.n_bins as u16))
                .collect(),
            mfcc: (0..windows * frames * cfg.mfcc_dims)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect(),
            beats: (0..windows * frames)
                .map(|_| rng.random_bool(0.2))
                .collect(),
            targets: None,
            frame_weights: None,
        };
        let per_frame = net.frame_losses(&batch).unwrap();
        assert_eq!(per_frame.len(), windows * (frames - 1));
        let mean = per_frame.iter().sum::<f32>() / per_frame.len() as f32;
        let loss = net.loss(&batch).unwrap().into_scalar::<f32>();
        assert!((mean - loss).abs() < 1e-4, "{mean} vs {loss}");
        // Frame weights give the weighted mean of the same frame losses.
        let weights: Vec<f32> = (0..per_frame.len())
            .map(|i| 1.0 + (i % 3) as f32 * 4.0)
            .collect();
        let expected = per_frame
            .iter()
            .zip(&weights)
            .map(|(l, w)| l * w)
            .sum::<f32>()
            / weights.iter().sum::<f32>();
        let weighted = Batch {
            frame_weights: Some(weights),
            ..batch
        };
        let loss = net.loss(&weighted).unwrap().into_scalar::<f32>();
        assert!((expected - loss).abs() < 1e-4, "{expected} vs {loss}");
    }

    #[test]
    fn windows_overlap_by_half_and_keep_short_sequences() {
        let seq = |n: usize| Sequence {
            tokens: vec![0; n * 48],
            mfcc: vec![0.0; n * 26],
            beats: vec![false; n],
        };
        let w = windows(&[seq(10), seq(3), seq(1)], 4, 2);
        let starts: Vec<_> = w.iter().map(|w| (w.seq, w.start, w.len)).collect();
        assert_eq!(
            starts,
            vec![(0, 0, 4), (0, 2, 4), (0, 4, 4), (0, 6, 4), (1, 0, 3)]
        );
    }

    #[test]
    fn epoch_order_is_a_seeded_permutation() {
        let a = epoch_order(50, 7, 3);
        let mut sorted = a.clone();
        sorted.sort();
        assert_eq!(sorted, (0..50).collect::<Vec<_>>());
        assert_eq!(a, epoch_order(50, 7, 3));
        assert_ne!(a, epoch_order(50, 7, 4));
    }

    #[test]
    fn fine_tuning_carries_the_pose_rows_of_the_fusion_layer() {
        let with_audio = TsmtConfig {
            head: choreo_model::HeadKind::Official { rank: 4 },
            ..TsmtConfig::tiny()
        };
        let old = Checkpoint::new(
            with_audio.clone(),
            serde_json::json!({}),
            choreo_model::layout::Layout::new(&with_audio).init(1),
        )
        .unwrap();
        let silent = TsmtConfig {
            audio_features: choreo_model::AudioFeatures::None,
            ..with_audio.clone()
        };
        let layout = choreo_model::layout::Layout::new(&silent);
        let mut w = layout.init(2);
        let (whole, part) = carry_over_weights(&old, &silent, &mut w);
        // Everything but the fusion layer's weight exists with the same shape in both.
        assert_eq!((whole, part), (layout.specs.len() - 1, 1));
        let old_layout = choreo_model::layout::Layout::new(&with_audio);
        for (spec, w) in layout.specs.iter().zip(&w) {
            let i = old_layout
                .specs
                .iter()
                .position(|o| o.name == spec.name)
                .unwrap();
            assert_eq!(&old.weights[i][..w.len()], &w[..], "{}", spec.name);
        }
    }

    #[test]
    fn a_longer_audio_conv_keeps_the_old_taps_on_the_newest_frames() {
        let short = TsmtConfig::tiny();
        let long = TsmtConfig {
            audio_conv_kernel: short.audio_conv_kernel + 5,
            ..short.clone()
        };
        let old = Checkpoint::new(
            short.clone(),
            serde_json::json!({}),
            choreo_model::layout::Layout::new(&short).init(1),
        )
        .unwrap();
        let layout = choreo_model::layout::Layout::new(&long);
        let mut w = layout.init(2);
        let fresh = w.clone();
        carry_over_weights(&old, &long, &mut w);
        let conv = |l: &choreo_model::layout::Layout| {
            l.specs
                .iter()
                .position(|s| s.name == "audio.conv.weight")
                .unwrap()
        };
        let old_layout = choreo_model::layout::Layout::new(&short);
        let (old_w, new_w) = (&old.weights[conv(&old_layout)], &w[conv(&layout)]);
        // Rows are taps, oldest first: the five new taps (the oldest frames) stay fresh, and the
        // old taps read the same frames relative to the predicted one as before.
        let cut = 5 * short.audio_input_dim() * short.audio.d_model;
        assert_eq!(new_w.len() - old_w.len(), cut);
        assert_eq!(&new_w[cut..], &old_w[..]);
        assert_eq!(&new_w[..cut], &fresh[conv(&layout)][..cut]);
    }

    #[test]
    fn a_wider_music_input_starts_silent() {
        let narrow = TsmtConfig::tiny();
        let wide = TsmtConfig {
            mfcc_dims: narrow.mfcc_dims + 1,
            ..narrow.clone()
        };
        let old = Checkpoint::new(
            narrow.clone(),
            serde_json::json!({}),
            choreo_model::layout::Layout::new(&narrow).init(1),
        )
        .unwrap();
        let layout = choreo_model::layout::Layout::new(&wide);
        let mut w = layout.init(2);
        let (whole, part) = carry_over_weights(&old, &wide, &mut w);
        assert_eq!((whole, part), (layout.specs.len() - 1, 1));
        let i = layout.audio_in.mfcc.as_ref().unwrap().w;
        let old_i = choreo_model::layout::Layout::new(&narrow)
            .audio_in
            .mfcc
            .unwrap()
            .w;
        // Rows are inputs: the 26 old ones carry over, the new one reads nothing yet.
        let n = old.weights[old_i].len();
        assert_eq!(&w[i][..n], &old.weights[old_i][..]);
        assert_eq!(w[i].len() - n, narrow.audio_embed);
        assert!(w[i][n..].iter().all(|&v| v == 0.0));
    }

    #[test]
    fn tempo_warping_keeps_motion_and_music_paired() {
        let cfg = TsmtConfig {
            audio_lookahead: 4,
            ..TsmtConfig::tiny()
        };
        let n = 200;
        // Every coordinate ramps with time and the MFCCs follow the same clock, so a pair stays
        // a pair exactly when token value and MFCC value agree; a beat every 10 frames.
        let seq = Sequence {
            tokens: (0..n * 48).map(|i| (i / 48) as u16).collect(),
            mfcc: (0..n * 26).map(|i| (i / 26) as f32).collect(),
            beats: (0..n).map(|t| t % 10 == 0).collect(),
        };
        let w = Win {
            seq: 0,
            start: 20,
            len: 100,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let same = tempo_warped(&seq, &cfg, w, 0.0, &mut rng);
        assert_eq!(same.tokens, seq.tokens[20 * 48..120 * 48]);
        assert_eq!(same.mfcc, seq.mfcc[20 * 26..124 * 26]);
        assert_eq!(same.beats, seq.beats[20..124]);
        let warped = tempo_warped(&seq, &cfg, w, 0.25, &mut rng);
        assert_eq!(warped.tokens.len(), 100 * 48);
        assert_eq!((warped.mfcc.len(), warped.beats.len()), (104 * 26, 104));
        for t in 0..100 {
            let (tok, mf) = (warped.tokens[t * 48] as f32, warped.mfcc[t * 26]);
            assert!((tok - mf).abs() <= 0.5, "frame {t}: token {tok}, mfcc {mf}");
        }
        // Beats sit where the source clock passes a multiple of 10, and the rate changed.
        for (t, _) in warped.beats.iter().enumerate().filter(|(_, b)| **b) {
            let clock = warped.mfcc[t * 26];
            let off = (clock / 10.0).round() * 10.0 - clock;
            assert!(off.abs() <= 1.0, "beat at frame {t}, source {clock}");
        }
        let steps: Vec<f32> = (1..100)
            .map(|t| warped.mfcc[t * 26] - warped.mfcc[(t - 1) * 26])
            .collect();
        let (lo, hi) = steps
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
        assert!(
            hi - lo > 0.05,
            "the playback rate never changed ({lo}..{hi})"
        );
    }

    #[test]
    fn lr_decays_stepwise() {
        let c = TrainConfig {
            decay_every_epochs: 2,
            ..TrainConfig::default()
        };
        assert_eq!(c.lr_at(1), 1e-4);
        assert!((c.lr_at(2) - 3e-5).abs() < 1e-9);
        assert!((c.lr_at(5) - 9e-6).abs() < 1e-9);
    }
}
