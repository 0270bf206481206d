//! The learned beat tracker: a small temporal convolutional network turns the beat input
//! ([`crate::beat_input`]) into beat and downbeat probabilities per frame, and the dynamic
//! Bayesian network ([`crate::beat_dbn`]) turns those into beat times.
//!
//! The network is trained by `choreo-train` (`beat_net`, with burn); this module runs the
//! exported weights with plain loops, no burn. Weight file (safetensors, f32, every tensor
//! 2-D): `norm.mean`, `norm.std` `[1, inputs]`; `conv0.weight` `[C, inputs * 3]` (the
//! `[out, in, k]` kernel flattened), `conv0.bias` `[1, C]`; for each block `i`
//! `block{i}.dilated.weight` `[C, C * K]`, `block{i}.dilated.bias`, `block{i}.mix.weight`
//! `[C, C]`, `block{i}.mix.bias`; `out.weight` `[2, C]`, `out.bias` `[1, 2]`. Metadata `kernel`
//! gives `K`; the number of blocks is read from the names; block `i` has dilation `2^i`.

use std::collections::HashMap;

use safetensors::{Dtype, SafeTensors};

use crate::AudioError;
use crate::beat_dbn::{self, DbnConfig};
use crate::beat_input::{BEAT_FPS, BeatInput, N_INPUTS};
use crate::simd::avx2_dispatch;

/// Beat probability below which a frame at the start or end of a song counts as no music.
const ACTIVE: f32 = 0.1;

/// How far above the spectrogram's floor (in bels) some band of a frame must reach for the
/// frame to count as sound.
const SOUND_BELS: f32 = 2.0;

/// Largest network accepted from a file (weights are in memory anyway; this bounds the work
/// per frame a file can ask for).
const MAX_CHANNELS: usize = 256;
const MAX_BLOCKS: usize = 12;
const MAX_KERNEL: usize = 15;

/// One "same"-padded 1-D convolution, weights stored tap-major for the inner loop:
/// `w[(tap * inputs + i) * outputs + o]`.
#[derive(Debug, Clone)]
struct Conv {
    w: Vec<f32>,
    bias: Vec<f32>,
    inputs: usize,
    outputs: usize,
    kernel: usize,
    dilation: usize,
}

impl Conv {
    /// From `[out, in * k]` (PyTorch order) weights.
    fn new(weight: &[f32], bias: Vec<f32>, inputs: usize, kernel: usize, dilation: usize) -> Self {
        let outputs = bias.len();
        let mut w = vec![0f32; kernel * inputs * outputs];
        for o in 0..outputs {
            for i in 0..inputs {
                for k in 0..kernel {
                    w[(k * inputs + i) * outputs + o] = weight[(o * inputs + i) * kernel + k];
                }
            }
        }
        Self {
            w,
            bias,
            inputs,
            outputs,
            kernel,
            dilation,
        }
    }

    /// `y = conv(x)` for frame-major `x` (`frames * inputs`) into `y` (`frames * outputs`),
    /// in blocks of frames across threads (each output frame reads only `x`).
    fn apply(&self, x: &[f32], frames: usize, y: &mut Vec<f32>) {
        use rayon::prelude::*;
        y.clear();
        y.resize(frames * self.outputs, 0.0);
        y.par_chunks_mut(PARALLEL_FRAMES * self.outputs)
            .enumerate()
            .for_each(|(b, block)| conv_kernel(self, x, frames, b * PARALLEL_FRAMES, block));
    }
}

/// Frames per parallel block of a convolution.
const PARALLEL_FRAMES: usize = 2048;

/// Output channels of the register-blocked kernel (the shipped network's width).
const BLOCKED_OUTPUTS: usize = 16;

/// Frames the blocked kernel computes at once: 4 x 16 sums fill 8 AVX registers.
const BLOCKED_FRAMES: usize = 4;

avx2_dispatch! {
    /// Output frames `first..` of the convolution into `y`. Every output is summed in the
    /// same order (bias, then taps, then inputs) on every path, so the blocked kernel agrees
    /// bit for bit with the frame-by-frame one.
    fn conv_kernel(c: &Conv, x: &[f32], frames: usize, first: usize, y: &mut [f32]) {
        let no = c.outputs;
        let reach = (c.kernel / 2) * c.dilation;
        let count = y.len() / no;
        let mut t = 0;
        while t < count {
            let at = first + t;
            // A block whose every tap reads inside the song: no bounds to check per frame.
            if no == BLOCKED_OUTPUTS
                && t + BLOCKED_FRAMES <= count
                && at >= reach
                && at + BLOCKED_FRAMES + reach <= frames
            {
                conv_block(c, x, at, &mut y[t * no..(t + BLOCKED_FRAMES) * no]);
                t += BLOCKED_FRAMES;
            } else {
                conv_frame(c, x, frames, at, &mut y[t * no..(t + 1) * no]);
                t += 1;
            }
        }
    }
}

/// One output frame `t`, taps outside the song skipped ("same" zero padding).
#[inline(always)]
fn conv_frame(c: &Conv, x: &[f32], frames: usize, t: usize, out: &mut [f32]) {
    let (ni, no) = (c.inputs, c.outputs);
    let half = (c.kernel / 2) as i64;
    out.copy_from_slice(&c.bias);
    for k in 0..c.kernel {
        let src = t as i64 + (k as i64 - half) * c.dilation as i64;
        if src < 0 || src >= frames as i64 {
            continue;
        }
        let row = &x[src as usize * ni..(src as usize + 1) * ni];
        let taps = &c.w[k * ni * no..(k + 1) * ni * no];
        for (&v, w) in row.iter().zip(taps.chunks_exact(no)) {
            for (o, w) in out.iter_mut().zip(w) {
                *o += v * w;
            }
        }
    }
}

/// [`BLOCKED_FRAMES`] consecutive output frames from `t` of a 16-output convolution, all of
/// whose taps lie inside the song; the sums stay in registers across the inputs.
#[inline(always)]
fn conv_block(c: &Conv, x: &[f32], t: usize, out: &mut [f32]) {
    const NO: usize = BLOCKED_OUTPUTS;
    let ni = c.inputs;
    let mut acc = [[0f32; NO]; BLOCKED_FRAMES];
    for a in &mut acc {
        a.copy_from_slice(&c.bias);
    }
    for k in 0..c.kernel {
        // The block's frames read consecutive rows, starting at this tap's offset.
        let src = t + k * c.dilation - (c.kernel / 2) * c.dilation;
        let rows = &x[src * ni..(src + BLOCKED_FRAMES) * ni];
        let taps = &c.w[k * ni * NO..(k + 1) * ni * NO];
        for (i, w) in taps.chunks_exact(NO).enumerate() {
            let w: &[f32; NO] = w.try_into().expect("chunks of NO");
            for (b, a) in acc.iter_mut().enumerate() {
                let v = rows[b * ni + i];
                for (o, w) in a.iter_mut().zip(w) {
                    *o += v * w;
                }
            }
        }
    }
    for (dst, a) in out.chunks_exact_mut(NO).zip(&acc) {
        dst.copy_from_slice(a);
    }
}

avx2_dispatch! {
    /// ELU in place: `exp(x) - 1` below zero, by [`expm1_neg`] (vectorised; the same
    /// arithmetic on every CPU).
    fn elu(v: &mut [f32]) {
        for x in v {
            let e = expm1_neg(x.min(0.0));
            *x = if *x < 0.0 { e } else { *x };
        }
    }
}

/// `exp(x) - 1` for `x <= 0` in branch-free f32 arithmetic that vectorises (libm's `expm1f`
/// is a call per value): a degree-7 Taylor series near zero, where `exp(x) - 1` would lose
/// digits, and `2^n exp(r) - 1` with a degree-6 series for `exp(r)`, `|r| <= ln 2 / 2`,
/// further out. Within 4e-7 (relative) of `expm1f` everywhere.
#[inline(always)]
fn expm1_neg(x: f32) -> f32 {
    // Below -87 exp(x) is under f32's normal range: the answer is -1 to the last bit.
    let x = x.max(-87.0);
    // Near zero: x + x^2/2! + ... + x^7/7! (the next term is below 2e-9 for |x| <= 0.35).
    let near = x
        * (1.0
            + x * (1.0 / 2.0
                + x * (1.0 / 6.0
                    + x * (1.0 / 24.0
                        + x * (1.0 / 120.0 + x * (1.0 / 720.0 + x * (1.0 / 5040.0)))))));
    // Further out: x = n ln 2 + r; the round-to-nearest by adding and removing 1.5 * 2^23
    // stays exact and vectorises without SSE4.1's round instruction.
    const MAGIC: f32 = 12_582_912.0;
    let n = (x * std::f32::consts::LOG2_E + MAGIC) - MAGIC;
    // ln 2 in two parts, so n * LN2_HI is exact.
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    let exp_r = 1.0
        + r * (1.0
            + r * (1.0 / 2.0
                + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0))))));
    let scale = f32::from_bits(((n as i32 + 127) as u32) << 23);
    let far = exp_r * scale - 1.0;
    if x > -0.35 { near } else { far }
}

/// A loaded beat network.
#[derive(Debug, Clone)]
pub struct BeatNet {
    mean: Vec<f32>,
    std: Vec<f32>,
    conv0: Conv,
    blocks: Vec<(Conv, Conv)>,
    out: Conv,
}

/// Beat and downbeat probabilities per frame at [`BEAT_FPS`].
#[derive(Debug, Clone, PartialEq)]
pub struct BeatActivation {
    pub beat: Vec<f32>,
    pub downbeat: Vec<f32>,
}

/// Beats found by the learned tracker.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnedBeats {
    /// Beat times (s).
    pub beats: Vec<f64>,
    /// The beats that start a bar (s): those with the highest mean downbeat probability
    /// among the bar's possible phases.
    pub downbeats: Vec<f64>,
    /// Median tempo of the beats (BPM); 0 with fewer than two beats.
    pub tempo_bpm: f64,
}

impl BeatNet {
    /// Parses a weight file (`name` labels errors).
    pub fn from_safetensors(name: &str, bytes: &[u8]) -> Result<Self, AudioError> {
        let err = |reason: String| AudioError::InvalidParameter(format!("{name}: {reason}"));
        let st =
            SafeTensors::deserialize(bytes).map_err(|e| err(format!("not safetensors: {e}")))?;
        let (_, meta) =
            SafeTensors::read_metadata(bytes).map_err(|e| err(format!("not safetensors: {e}")))?;
        let meta: HashMap<String, String> = meta.metadata().clone().unwrap_or_default();
        let kernel: usize = meta
            .get("kernel")
            .and_then(|k| k.parse().ok())
            .ok_or_else(|| err("metadata `kernel` missing or not a number".into()))?;
        if kernel.is_multiple_of(2) || kernel > MAX_KERNEL {
            return Err(err(format!(
                "kernel {kernel}: expected odd, at most {MAX_KERNEL}"
            )));
        }
        let get = |tensor: &str, rows: usize, cols: usize| -> Result<Vec<f32>, AudioError> {
            let t = st
                .tensor(tensor)
                .map_err(|_| err(format!("tensor {tensor} missing")))?;
            if t.dtype() != Dtype::F32 || t.shape() != [rows, cols] {
                return Err(err(format!(
                    "tensor {tensor}: {:?} {:?}, expected F32 [{rows}, {cols}]",
                    t.dtype(),
                    t.shape()
                )));
            }
            let v: Vec<f32> = t
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            if v.iter().any(|x| !x.is_finite()) {
                return Err(err(format!("tensor {tensor}: NaN or infinity")));
            }
            Ok(v)
        };
        let channels = st
            .tensor("conv0.bias")
            .map_err(|_| err("tensor conv0.bias missing".into()))?
            .shape()
            .last()
            .copied()
            .unwrap_or(0);
        if channels == 0 || channels > MAX_CHANNELS {
            return Err(err(format!(
                "{channels} channels: expected 1-{MAX_CHANNELS}"
            )));
        }
        let c = channels;
        let mean = get("norm.mean", 1, N_INPUTS)?;
        let std = get("norm.std", 1, N_INPUTS)?;
        if std.iter().any(|&s| s <= 0.0) {
            return Err(err("tensor norm.std: not all positive".into()));
        }
        let conv0 = Conv::new(
            &get("conv0.weight", c, N_INPUTS * 3)?,
            get("conv0.bias", 1, c)?,
            N_INPUTS,
            3,
            1,
        );
        let mut blocks = Vec::new();
        while st
            .tensor(&format!("block{}.dilated.weight", blocks.len()))
            .is_ok()
        {
            let i = blocks.len();
            if i >= MAX_BLOCKS {
                return Err(err(format!("more than {MAX_BLOCKS} blocks")));
            }
            let dilated = Conv::new(
                &get(&format!("block{i}.dilated.weight"), c, c * kernel)?,
                get(&format!("block{i}.dilated.bias"), 1, c)?,
                c,
                kernel,
                1 << i,
            );
            let mix = Conv::new(
                &get(&format!("block{i}.mix.weight"), c, c)?,
                get(&format!("block{i}.mix.bias"), 1, c)?,
                c,
                1,
                1,
            );
            blocks.push((dilated, mix));
        }
        let out = Conv::new(&get("out.weight", 2, c)?, get("out.bias", 1, 2)?, c, 1, 1);
        Ok(Self {
            mean,
            std,
            conv0,
            blocks,
            out,
        })
    }

    /// Trained parameters.
    pub fn parameters(&self) -> usize {
        let n = |c: &Conv| c.w.len() + c.bias.len();
        n(&self.conv0) + n(&self.out) + self.blocks.iter().map(|(a, b)| n(a) + n(b)).sum::<usize>()
    }

    /// Beat and downbeat probabilities of every frame of `input`.
    pub fn activation(&self, input: &BeatInput) -> BeatActivation {
        let frames = input.num_frames;
        let x: Vec<f32> = input
            .values
            .chunks_exact(N_INPUTS)
            .flat_map(|row| {
                row.iter()
                    .zip(&self.mean)
                    .zip(&self.std)
                    .map(|((v, m), s)| (v - m) / s)
            })
            .collect();
        let mut h = Vec::new();
        self.conv0.apply(&x, frames, &mut h);
        elu(&mut h);
        let (mut y, mut z) = (Vec::new(), Vec::new());
        for (dilated, mix) in &self.blocks {
            dilated.apply(&h, frames, &mut y);
            elu(&mut y);
            mix.apply(&y, frames, &mut z);
            for (a, b) in h.iter_mut().zip(&z) {
                *a += b;
            }
        }
        self.out.apply(&h, frames, &mut y);
        let sigmoid = |v: f32| 1.0 / (1.0 + (-v).exp());
        BeatActivation {
            beat: y.chunks_exact(2).map(|p| sigmoid(p[0])).collect(),
            downbeat: y.chunks_exact(2).map(|p| sigmoid(p[1])).collect(),
        }
    }

    /// Beats, downbeats and tempo of `input`: the activation decoded by the DBN in
    /// `min_bpm`-`max_bpm`.
    pub fn track(&self, input: &BeatInput, cfg: &DbnConfig) -> Result<LearnedBeats, AudioError> {
        let act = self.activation(input);
        // Only the stretch between the first and the last frame that both sounds (some band
        // 20 dB above the spectrogram's floor, where digital silence sits) and is confident is
        // decoded, so silence before, after or instead of the music gets no beats (madmom
        // trims by confidence alone).
        let loudest: Vec<f32> = input
            .values
            .chunks_exact(N_INPUTS)
            .map(|row| row[..N_INPUTS / 2].iter().copied().fold(f32::MIN, f32::max))
            .collect();
        let floor = input
            .values
            .chunks_exact(N_INPUTS)
            .flat_map(|row| row[..N_INPUTS / 2].iter().copied())
            .fold(f32::MAX, f32::min);
        let confident = |k: &usize| act.beat[*k] >= ACTIVE && loudest[*k] > floor + SOUND_BELS;
        let frames = match (
            (0..input.num_frames).find(confident),
            (0..input.num_frames).rev().find(confident),
        ) {
            (Some(first), Some(last)) => beat_dbn::decode(&act.beat[first..=last], cfg)?
                .into_iter()
                .map(|k| k + first)
                .collect(),
            _ => Vec::new(),
        };
        let beats: Vec<f64> = frames.iter().map(|&k| BeatInput::time(k)).collect();
        let downbeats = pick_downbeats(&frames, &act.downbeat)
            .into_iter()
            .map(BeatInput::time)
            .collect();
        Ok(LearnedBeats {
            tempo_bpm: median_tempo(&beats),
            beats,
            downbeats,
        })
    }
}

/// The weights shipped with choreo (`models/beats/`, trained by `choreo audio beat-train`).
const SHIPPED: &[u8] = include_bytes!("../../../models/beats/weights.safetensors");

/// The shipped network, parsed on first use.
pub fn shipped() -> Result<&'static BeatNet, AudioError> {
    static NET: std::sync::OnceLock<Result<BeatNet, String>> = std::sync::OnceLock::new();
    NET.get_or_init(|| {
        BeatNet::from_safetensors("the shipped beat network", SHIPPED).map_err(|e| e.to_string())
    })
    .as_ref()
    .map_err(|e| AudioError::InvalidParameter(e.clone()))
}

impl LearnedBeats {
    /// A table for people: tempo, then one line per beat (time, frame at `fps`, and whether
    /// it starts a bar).
    pub fn table(&self, fps: f64) -> String {
        use std::fmt::Write;
        let mut out = format!(
            "# tempo {:.2} BPM, {} beats, {} downbeats (learned tracker)\n# time_s\tframe@{fps}fps\tdownbeat\n",
            self.tempo_bpm,
            self.beats.len(),
            self.downbeats.len()
        );
        let mut downs = self.downbeats.iter().peekable();
        for &t in &self.beats {
            let down = downs.peek().is_some_and(|&&d| d == t);
            if down {
                downs.next();
            }
            let _ = writeln!(
                out,
                "{t:.3}\t{}\t{}",
                (t * fps).round() as i64,
                u8::from(down)
            );
        }
        out
    }
}

/// The default decoder settings for the learned activation.
///
/// madmom's settings plus a log-normal tempo prior of librosa's width (centre 120 BPM, one
/// octave), paid per beat. Measured with the first recipe's fold networks
/// (`models/beats/README.md`): held-out MIDI F 0.810 with and without it; on the 97 BPM
/// sonic-pi loops it turned one double-tempo answer into the right one.
pub fn dbn_config() -> DbnConfig {
    DbnConfig {
        tempo_prior: Some((120.0, 1.0)),
        ..DbnConfig::new(BEAT_FPS)
    }
}

/// Downbeats among `beats` (frames): the meter (3 or 4 beats a bar) and phase whose beats have
/// the highest mean downbeat probability.
fn pick_downbeats(beats: &[usize], downbeat: &[f32]) -> Vec<usize> {
    let p = |k: usize| f64::from(downbeat.get(k).copied().unwrap_or(0.0));
    let mut best = (f64::NEG_INFINITY, 4usize, 0usize);
    for meter in [3usize, 4] {
        for phase in 0..meter {
            let picked: Vec<f64> = beats
                .iter()
                .skip(phase)
                .step_by(meter)
                .map(|&k| p(k))
                .collect();
            if picked.is_empty() {
                continue;
            }
            let mean = picked.iter().sum::<f64>() / picked.len() as f64;
            // A 3/4 reading must clearly win: 4/4 is far more common.
            let score = if meter == 3 { mean - 0.05 } else { mean };
            if score > best.0 {
                best = (score, meter, phase);
            }
        }
    }
    beats.iter().copied().skip(best.2).step_by(best.1).collect()
}

/// Median inter-beat tempo (BPM); 0 with fewer than two beats.
pub fn median_tempo(beats: &[f64]) -> f64 {
    let mut gaps: Vec<f64> = beats
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|g| *g > 0.0)
        .collect();
    if gaps.is_empty() {
        return 0.0;
    }
    gaps.sort_by(f64::total_cmp);
    60.0 / gaps[gaps.len() / 2]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn downbeats_follow_the_strongest_phase() {
        let beats: Vec<usize> = (0..16).map(|k| 10 + 50 * k).collect();
        let mut down = vec![0.1f32; 900];
        for &b in beats.iter().skip(1).step_by(4) {
            down[b] = 0.9;
        }
        assert_eq!(pick_downbeats(&beats, &down), vec![60, 260, 460, 660]);
        assert_eq!(median_tempo(&[0.0, 0.5, 1.0, 1.6]), 120.0);
        assert_eq!(median_tempo(&[1.0]), 0.0);
    }

    #[test]
    fn fast_expm1_agrees_with_libm() {
        let mut worst = 0f32;
        for k in 0..=200_000 {
            let x = -100.0 * (k as f32 / 200_000.0).powi(3);
            let (ours, libm) = (expm1_neg(x), x.exp_m1());
            worst = worst.max((ours - libm).abs() / libm.abs().clamp(1e-30, 1.0));
        }
        assert!(worst < 4e-7, "worst error {worst}");
        let mut v = vec![-3.0, -0.1, 0.0, 2.5, -1e-30, -200.0, f32::MIN];
        elu(&mut v);
        assert_eq!(v[2..4], [0.0, 2.5]);
        assert_eq!(v[5..], [-1.0, -1.0]);
        assert!((v[0] - (-3f32).exp_m1()).abs() < 1e-7 && (v[4] + 1e-30).abs() < 1e-36);
    }

    /// The register-blocked kernel gives the frame-by-frame kernel's bits, at the edges (zero
    /// padding) and in the middle, for every width and dilation the network uses.
    #[test]
    fn blocked_convolution_matches_frame_by_frame_exactly() {
        let mut seed = 0x9E37_79B9u32;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            seed as f32 / u32::MAX as f32 - 0.5
        };
        for (inputs, kernel, dilation) in [(128, 3, 1), (16, 5, 1), (16, 5, 32), (16, 1, 1)] {
            let weight: Vec<f32> = (0..16 * inputs * kernel).map(|_| next()).collect();
            let bias: Vec<f32> = (0..16).map(|_| next()).collect();
            let conv = Conv::new(&weight, bias, inputs, kernel, dilation);
            for frames in [1, 7, 203, 2 * PARALLEL_FRAMES + 5] {
                let x: Vec<f32> = (0..frames * inputs).map(|_| next()).collect();
                let mut fast = Vec::new();
                conv.apply(&x, frames, &mut fast);
                let mut slow = vec![0f32; frames * 16];
                for (t, out) in slow.chunks_exact_mut(16).enumerate() {
                    conv_frame(&conv, &x, frames, t, out);
                }
                assert!(
                    fast.iter()
                        .zip(&slow)
                        .all(|(a, b)| a.to_bits() == b.to_bits()),
                    "inputs {inputs}, kernel {kernel}, dilation {dilation}, {frames} frames"
                );
            }
        }
    }

    #[test]
    fn corrupt_weight_files_are_refused_by_name() {
        let e = BeatNet::from_safetensors("beats.safetensors", b"nonsense").unwrap_err();
        assert!(e.to_string().contains("beats.safetensors"), "{e}");
    }
}
