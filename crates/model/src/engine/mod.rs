//! The fused inference engine: TSMT's decode step in plain Rust over the checkpoint's weights,
//! with a KV cache per layer, no autograd and no allocation per step (every buffer lives in the
//! [`Decoder`](decoder::Decoder)). It reads the same [`Layout`] as the burn model, and the tests
//! (here and in `tests/decoding.rs`) check that its logits equal the burn forward's.
//!
//! This module holds the [`Engine`]: the weights, packed once for the chosen [`Precision`], and
//! the one way the decoder multiplies by them ([`Engine::linear`]). The rest, one concept a file:
//! - [`window`]: which frames the context holds at frame t (the sliding-window policy);
//! - [`kv_cache`]: per-layer keys and values in f32, f16 or int8, and how a pass stores them;
//! - [`attention`]: one query against a cached sequence, portable, and `attention_avx512` /
//!   `attention_avx2` for f16 and int8 caches on CPUs with AVX-512 / AVX2;
//! - [`stream`]: one transformer stream grown by passes of up to [`window::CHUNK`] positions;
//! - [`decoder`]: the [`Decoder`](decoder::Decoder) that steps pose and audio streams frame by
//!   frame and applies the output head.

mod attention;
pub(crate) use attention::CacheKernel;
#[cfg(target_arch = "x86_64")]
mod attention_avx2;
#[cfg(target_arch = "x86_64")]
mod attention_avx512;
mod crowd;
pub(crate) use crowd::{CrowdDecoder, SongStep};
pub(crate) mod decoder;
mod kv_cache;
mod stream;
pub(crate) mod window;

use crate::config::TsmtConfig;
use crate::kernels::{Mat, Packed, matmul};
use crate::layout::{Layout, Lin, sinusoid_table};

/// Number format of the weights one-row products read and of the KV cache.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Precision {
    /// f32 throughout: the logits equal the burn forward's (to 1e-4).
    #[default]
    F32,
    /// IEEE half precision for the weights of one-row products and for the KV cache, f32
    /// arithmetic: half the memory traffic, which bounds decoding, at about 1e-3 relative error
    /// in the logits.
    F16,
    /// Int8 weights (a scale per output column) and int8 activations (a scale per row) in
    /// the matrix products, summed exactly in i32 (AMX tiles for batches and AVX-512 VNNI for
    /// one row where the CPU has them, a portable loop with the same sums elsewhere); products
    /// with an inner dimension under 64 stay f32. Int8 KV cache with a scale per cached row.
    /// A quarter of f32's bytes and far fewer instructions, at about 1e-2 relative error in
    /// the logits. What that costs on the default model (mean KL from f32, argmax agreement)
    /// is measured by choreo-cli's `precision` test, not quoted here, since it moves with
    /// every retrained model.
    Int8,
}

/// Weights plus position tables, ready for decoding.
pub(crate) struct Engine {
    pub cfg: TsmtConfig,
    pub layout: Layout,
    w: Vec<Vec<f32>>,
    /// `w`'s matrices packed for one-row products (in half precision for `Precision::F16`;
    /// for `Precision::Int8`, quantized for all products where the inner dimension is at least
    /// `int8::MIN_INNER`); `None` for vectors.
    packed: Vec<Option<Packed>>,
    precision: Precision,
    pos_pose: Vec<f32>,
    pos_audio: Vec<f32>,
}

impl Engine {
    /// Engine over `weights` in layout order (checked by the caller, e.g. [`crate::Checkpoint`];
    /// for `Precision::F16` every weight must be within the half-precision range).
    pub fn new(cfg: &TsmtConfig, weights: Vec<Vec<f32>>, precision: Precision) -> Engine {
        let layout = Layout::new(cfg);
        let pos_audio = layout
            .audio
            .as_ref()
            .map_or(Vec::new(), |a| sinusoid_table(cfg.window, a.d_model));
        let packed = layout
            .specs
            .iter()
            .zip(&weights)
            .map(|(spec, w)| {
                let [k, n] = spec.shape;
                (k > 1 && n >= 16 && w.len() == k * n).then(|| match precision {
                    Precision::F32 => Packed::new(w, k, n, false),
                    Precision::F16 => Packed::new(w, k, n, true),
                    Precision::Int8 if k >= crate::int8::MIN_INNER => {
                        Packed::Int8(crate::int8::QuantMat::new(w, k, n))
                    }
                    // A short inner dimension has too few terms for the rounding errors to
                    // average out (the official head's rank-10 product flipped a fifth of the
                    // most likely bins); those products are cheap, so they stay in f32.
                    Precision::Int8 => Packed::new(w, k, n, false),
                })
            })
            .collect();
        Engine {
            pos_pose: sinusoid_table(cfg.window, cfg.pose.d_model),
            pos_audio,
            cfg: cfg.clone(),
            layout,
            packed,
            w: weights,
            precision,
        }
    }

    /// `out[rows, d_out] = x[rows, d_in] @ W + b` for the layout's linear map `lin`, through the
    /// copy of `W` packed for the engine's precision where there is one: the one product the
    /// decoder needs, so it reads as the model's equations.
    fn linear(&self, x: &[f32], rows: usize, lin: Lin, out: &mut [f32]) {
        let w = Mat {
            f32: &self.w[lin.w],
            packed: self.packed.get(lin.w).and_then(Option::as_ref),
        };
        let bias = lin.b.map(|b| self.w[b].as_slice());
        matmul(x, rows, lin.d_in, w, lin.d_out, bias, out, false);
    }

    /// Parameter `i` as stored (LayerNorm gains and biases, embedding tables).
    fn w(&self, i: usize) -> &[f32] {
        &self.w[i]
    }

    /// Per-frame audio embeddings `[frames, A]` of a song (MFCC `tanh(Linear)`, then beat rows).
    fn audio_embeddings(&self, mfcc: &[f32], beats: &[bool], frames: usize) -> Vec<f32> {
        let ai = &self.layout.audio_in;
        let a = ai.dim;
        let mut out = vec![0.0f32; frames * a];
        if a == 0 {
            return out;
        }
        let md = self.cfg.mfcc_dims;
        let e = self.cfg.audio_embed;
        let mut off = 0;
        if let Some(m) = &ai.mfcc {
            let mut tmp = vec![0.0f32; frames * e];
            self.linear(&mfcc[..frames * md], frames, *m, &mut tmp);
            for f in 0..frames {
                for (o, v) in out[f * a..f * a + e]
                    .iter_mut()
                    .zip(&tmp[f * e..(f + 1) * e])
                {
                    *o = v.tanh();
                }
            }
            off = e;
        }
        if let Some(table) = ai.beat {
            let t = self.w(table);
            for (f, &b) in beats.iter().take(frames).enumerate() {
                let row = b as usize;
                out[f * a + off..f * a + off + e].copy_from_slice(&t[row * e..(row + 1) * e]);
            }
        }
        out
    }
}
