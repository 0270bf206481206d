//! The fused inference engine: TSMT's decode step in plain Rust over the checkpoint's weights,
//! with a KV cache per layer, no autograd and no allocation per step (every buffer lives in the
//! [`Decoder`]). It reads the same [`Layout`] as the burn model, and the tests check that its
//! logits equal the burn forward's.
//!
//! Sliding window: the model was trained on windows of `window` frames with positions from 0.
//! At frame t the context starts at [`window_start`]: 0 until the window is full, then it jumps
//! forward by `window - keep` frames, keeping the last `keep = window / 2` frames, whose keys and
//! values are recomputed at their new positions. The context therefore always holds between
//! `keep` and `window` frames (10-20 s at 24 fps), so there is no cliff at 20 s, and the cost of
//! the re-encoding is spread over `window - keep` frames. The kept frames are re-encoded in
//! batches of up to [`CHUNK`] positions per pass (one GEMM over `n * CHUNK` rows per weight
//! matrix, causal attention inside the batch) instead of one position at a time, so the weights
//! are read once per batch rather than once per position.
//!
//! The audio stream does not depend on sampled tokens, so it runs ahead: one pass encodes the
//! next [`CHUNK`] frames of the current window and the paper head's audio term `W^A z^A` of all
//! of them is one GEMM, instead of a vector-matrix product (3.7 MB of weights) per frame.

use rayon::prelude::*;

use crate::config::TsmtConfig;
use crate::cpu::{madd, multiversion};
use crate::kernels::{Lane, Mat, Packed, fast_exp, layer_norm_rows, matmul, to_f16};
use crate::layout::{Head, Layout, Stream, sinusoid_table};

/// Positions a stream encodes in one pass when several are known in advance (re-encoding after
/// the window slides, the seed frames). 32 rows per dancer make the products GEMMs that reuse
/// each weight 32 times while keeping the scratch buffers small (a few MiB for 64 dancers).
const CHUNK: usize = 32;

/// First frame of the context used to predict frame `t` (see the module docs).
pub(crate) fn window_start(t: usize, window: usize, keep: usize) -> usize {
    if t < window {
        return 0;
    }
    let stride = window - keep;
    ((t - window) / stride + 1) * stride
}

/// Frames kept when the window slides.
pub(crate) fn keep_frames(window: usize) -> usize {
    (window / 2).max(1)
}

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
    /// the logits (mean KL from f32 4e-4 nats on the default model).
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

/// A cache buffer in the engine's precision.
enum KvBuf {
    F32(Vec<f32>),
    F16(Vec<u16>),
    /// Int8 with one scale per stored row (a head's keys or values of one position).
    I8 {
        q: Vec<i8>,
        scale: Vec<f32>,
    },
}

impl KvBuf {
    /// A buffer of `len` values in `rows` rows.
    fn new(len: usize, rows: usize, precision: Precision) -> Self {
        match precision {
            Precision::F32 => KvBuf::F32(vec![0.0; len]),
            Precision::F16 => KvBuf::F16(vec![0; len]),
            Precision::Int8 => KvBuf::I8 {
                q: vec![0; len],
                scale: vec![0.0; rows],
            },
        }
    }

    /// Stores the keys (`part` 1) or values (`part` 2) of a pass: row `b * m + j` of `qkv`
    /// (`[n * m, 3 h dk]`: queries, keys, values) becomes position `len + j` of sequence b.
    /// One sequence per task when there are several.
    fn store_pass(&mut self, part: usize, qkv: &[f32], pass: PassShape) {
        let PassShape {
            n, h, dk, cap, m, ..
        } = pass;
        let per = h * cap * dk;
        let width = 3 * h * dk;
        let rows = |b: usize| &qkv[b * m * width..(b + 1) * m * width];
        let parallel = n > 1 && n * m * h * dk >= 1 << 12;
        let quantize = |v: f32, inv: f32| {
            // Round half away from zero without a libm call per value.
            let r = v * inv;
            (r + 0.5f32.copysign(r)) as i8
        };
        match self {
            KvBuf::F32(buf) => {
                let one = |(b, buf): (usize, &mut [f32])| {
                    store_sequence(buf, None, rows(b), part, pass, |v, _| v)
                };
                if parallel {
                    buf[..n * per].par_chunks_mut(per).enumerate().for_each(one);
                } else {
                    buf[..n * per].chunks_mut(per).enumerate().for_each(one);
                }
            }
            KvBuf::F16(buf) => {
                let one = |(b, buf): (usize, &mut [u16])| {
                    store_sequence(buf, None, rows(b), part, pass, |v, _| to_f16(v))
                };
                if parallel {
                    buf[..n * per].par_chunks_mut(per).enumerate().for_each(one);
                } else {
                    buf[..n * per].chunks_mut(per).enumerate().for_each(one);
                }
            }
            KvBuf::I8 { q, scale } => {
                let one = |(b, (buf, sc)): (usize, (&mut [i8], &mut [f32]))| {
                    store_sequence(buf, Some(sc), rows(b), part, pass, quantize)
                };
                let (q, scale) = (&mut q[..n * per], &mut scale[..n * h * cap]);
                if parallel {
                    q.par_chunks_mut(per)
                        .zip(scale.par_chunks_mut(h * cap))
                        .enumerate()
                        .for_each(one);
                } else {
                    q.chunks_mut(per)
                        .zip(scale.chunks_mut(h * cap))
                        .enumerate()
                        .for_each(one);
                }
            }
        }
    }
}

/// Sizes of a pass that adds `m` positions after the first `len` to `n` sequences whose
/// caches hold `cap` positions of `h` heads of width `dk`.
#[derive(Clone, Copy)]
struct PassShape {
    n: usize,
    h: usize,
    dk: usize,
    cap: usize,
    m: usize,
    len: usize,
}

/// [`KvBuf::store_pass`] for one sequence: its `m` rows of `qkv` into `buf` (`[h, cap, dk]`,
/// keys blocked as [`KvCache`] says), with `convert(value, 127 / row max)`; int8 caches also
/// keep each row's scale in `scales` (`[h, cap]`).
fn store_sequence<T>(
    buf: &mut [T],
    mut scales: Option<&mut [f32]>,
    rows: &[f32],
    part: usize,
    pass: PassShape,
    convert: impl Fn(f32, f32) -> T,
) {
    let PassShape {
        h, dk, cap, len, ..
    } = pass;
    let hd = h * dk;
    for (j, row) in rows.chunks_exact(3 * hd).enumerate() {
        let pos = len + j;
        for hh in 0..h {
            let src = &row[part * hd + hh * dk..part * hd + (hh + 1) * dk];
            let mut inv = 0.0;
            if let Some(sc) = scales.as_deref_mut() {
                let amax = src.iter().fold(0.0f32, |m, v| m.max(v.abs()));
                sc[hh * cap + pos] = amax / 127.0;
                inv = if amax > 0.0 { 127.0 / amax } else { 0.0 };
            }
            let head = hh * cap * dk;
            if part == 1 {
                let key = head + (pos / KEY_BLOCK) * dk * KEY_BLOCK + pos % KEY_BLOCK;
                for (i, &v) in src.iter().enumerate() {
                    buf[key + i * KEY_BLOCK] = convert(v, inv);
                }
            } else {
                let dst = &mut buf[head + pos * dk..head + (pos + 1) * dk];
                for (d, &v) in dst.iter_mut().zip(src) {
                    *d = convert(v, inv);
                }
            }
        }
    }
}

/// Positions per block of the key cache. Keys are stored transposed within a block
/// (`[dk, KEY_BLOCK]`), so one query's scores for a whole block come out of `dk`
/// multiply-adds on full SIMD registers, without a horizontal sum per position.
const KEY_BLOCK: usize = 16;

/// Per-layer key/value cache: values `[n, heads, capacity, d_head]`, keys `[n, heads,
/// capacity / KEY_BLOCK, d_head, KEY_BLOCK]` (see [`KEY_BLOCK`]).
struct KvCache {
    k: KvBuf,
    v: KvBuf,
}

/// One stream's cache and scratch buffers for `n` sequences decoded in lockstep, each buffer
/// sized for [`CHUNK`] positions per sequence; row `b * m + j` holds position `len + j` of
/// sequence b in a pass of m positions.
struct StreamState {
    n: usize,
    cap: usize,
    len: usize,
    layers: Vec<KvCache>,
    /// Input features `[n * m, d_in]` of the positions being added.
    inp: Vec<f32>,
    /// Hidden state `[n * m, d_model]`; after a pass, the stream outputs z of the new positions.
    x: Vec<f32>,
    qkv: Vec<f32>,
    att: Vec<f32>,
    tmp: Vec<f32>,
    ff: Vec<f32>,
    scores: Vec<f32>,
}

impl StreamState {
    fn new(s: &Stream, d_in: usize, n: usize, cap: usize, precision: Precision) -> Self {
        let cap = cap.div_ceil(KEY_BLOCK) * KEY_BLOCK;
        let (h, dk) = s.blocks.first().map_or((1, 1), |b| (b.n_heads, b.d_head));
        let di = s.blocks.first().map_or(1, |b| b.ff1.d_out);
        StreamState {
            n,
            cap,
            len: 0,
            layers: s
                .blocks
                .iter()
                .map(|_| KvCache {
                    k: KvBuf::new(n * h * cap * dk, n * h * cap, precision),
                    v: KvBuf::new(n * h * cap * dk, n * h * cap, precision),
                })
                .collect(),
            inp: vec![0.0; n * CHUNK * d_in],
            x: vec![0.0; n * CHUNK * s.d_model],
            qkv: vec![0.0; n * CHUNK * 3 * h * dk],
            att: vec![0.0; n * CHUNK * h * dk],
            tmp: vec![0.0; n * CHUNK * s.d_model],
            ff: vec![0.0; n * CHUNK * di],
            scores: vec![0.0; n * CHUNK * h * cap],
        }
    }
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

    /// Weight matrix `i` for a matrix product (with its half copy at half precision).
    fn mat(&self, i: usize) -> Mat<'_> {
        Mat {
            f32: &self.w[i],
            packed: self.packed.get(i).and_then(Option::as_ref),
        }
    }

    fn w(&self, i: usize) -> &[f32] {
        &self.w[i]
    }

    fn wb(&self, b: Option<usize>) -> Option<&[f32]> {
        b.map(|b| self.w[b].as_slice())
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
            matmul(
                &mfcc[..frames * md],
                frames,
                md,
                self.mat(m.w),
                e,
                self.wb(m.b),
                &mut tmp,
                false,
            );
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

    /// Adds `m <= CHUNK` positions to every sequence of `st` (inputs already in `st.x`, rows
    /// `b * m + j`), leaving the stream outputs in `st.x`. Each new position attends causally to
    /// the cache and to the earlier positions of the same pass.
    fn stream_step(&self, s: &Stream, pos: &[f32], st: &mut StreamState, m: usize) {
        debug_assert!((1..=CHUNK).contains(&m) && st.len + m <= st.cap);
        let (n, d, len, cap) = (st.n, s.d_model, st.len, st.cap);
        let rows = n * m;
        for (r, row) in st.x[..rows * d].chunks_exact_mut(d).enumerate() {
            let p = len + r % m;
            let prow = &pos[p * d..(p + 1) * d];
            row.iter_mut().zip(prow).for_each(|(x, p)| *x += p);
        }
        let eps = self.cfg.ln_eps;
        for (li, blk) in s.blocks.iter().enumerate() {
            let (h, dk) = (blk.n_heads, blk.d_head);
            let hd = h * dk;
            matmul(
                &st.x,
                rows,
                d,
                self.mat(blk.qkv.w),
                3 * hd,
                self.wb(blk.qkv.b),
                &mut st.qkv,
                false,
            );
            let cache = &mut st.layers[li];
            let pass = PassShape {
                n,
                h,
                dk,
                cap,
                m,
                len,
            };
            cache.k.store_pass(1, &st.qkv, pass);
            cache.v.store_pass(2, &st.qkv, pass);
            let scale = 1.0 / (dk as f32).sqrt();
            let (qkv, kc, vc) = (&st.qkv, &cache.k, &cache.v);
            let attend = |r: usize, out: &mut [f32], scores: &mut [f32]| {
                let (b, j) = (r / m, r % m);
                let q = &qkv[r * 3 * hd..r * 3 * hd + hd];
                let span = b * h * cap * dk..(b + 1) * h * cap * dk;
                let rows = b * h * cap..(b + 1) * h * cap;
                let l = len + j + 1;
                let shape = AttnShape {
                    h,
                    dk,
                    cap,
                    l,
                    scale,
                };
                match (kc, vc) {
                    (KvBuf::F32(k), KvBuf::F32(v)) => {
                        attend_row(q, &k[span.clone()], &v[span], shape, out, scores)
                    }
                    (KvBuf::F16(k), KvBuf::F16(v)) => {
                        attend_row_f16(q, &k[span.clone()], &v[span], shape, out, scores)
                    }
                    (KvBuf::I8 { q: k, scale: ks }, KvBuf::I8 { q: v, scale: vs }) => {
                        let (k, v) = (&k[span.clone()], &v[span]);
                        let scales = RowScales {
                            k: &ks[rows.clone()],
                            v: &vs[rows],
                        };
                        attend_row_i8(q, k, v, scales, shape, out, scores)
                    }
                    _ => unreachable!("keys and values share one precision"),
                }
            };
            let (att, scores) = (&mut st.att[..rows * hd], &mut st.scores[..rows * h * cap]);
            if rows > 1 && rows * h * (len + 1) * dk >= 1 << 16 {
                att.par_chunks_mut(hd)
                    .zip(scores.par_chunks_mut(h * cap))
                    .enumerate()
                    .for_each(|(r, (o, s))| attend(r, o, s));
            } else {
                att.chunks_mut(hd)
                    .zip(scores.chunks_mut(h * cap))
                    .enumerate()
                    .for_each(|(r, (o, s))| attend(r, o, s));
            }
            matmul(
                &st.att,
                rows,
                hd,
                self.mat(blk.out.w),
                d,
                self.wb(blk.out.b),
                &mut st.tmp,
                false,
            );
            add_and_norm(
                &mut st.x[..rows * d],
                &st.tmp,
                d,
                self.w(blk.ln1.g),
                self.w(blk.ln1.b),
                eps,
            );
            let di = blk.ff1.d_out;
            matmul(
                &st.x,
                rows,
                d,
                self.mat(blk.ff1.w),
                di,
                self.wb(blk.ff1.b),
                &mut st.ff,
                false,
            );
            st.ff[..rows * di].iter_mut().for_each(|v| *v = v.max(0.0));
            matmul(
                &st.ff,
                rows,
                di,
                self.mat(blk.ff2.w),
                d,
                self.wb(blk.ff2.b),
                &mut st.tmp,
                false,
            );
            add_and_norm(
                &mut st.x[..rows * d],
                &st.tmp,
                d,
                self.w(blk.ln2.g),
                self.w(blk.ln2.b),
                eps,
            );
        }
        st.len += m;
    }
}

/// Per-row scales of an int8 cache, `[h, cap]` for one sequence: a cached key or value is
/// its stored int8 row times its scale.
#[derive(Clone, Copy)]
struct RowScales<'a> {
    k: &'a [f32],
    v: &'a [f32],
}

/// Sizes of one sequence's attention: `h` heads of width `dk`, a cache of `cap` positions of
/// which the first `l` are attended, scores scaled by `scale`.
#[derive(Clone, Copy)]
struct AttnShape {
    h: usize,
    dk: usize,
    cap: usize,
    l: usize,
    scale: f32,
}

/// Causal attention of one sequence's new query (`q`: `[h * dk]`) over its `l` cached keys
/// and values (see [`KvCache`]; `cap` a multiple of [`KEY_BLOCK`]), softmax(q k / sqrt(dk)) v
/// per head, into `out` (`[h * dk]`).
#[inline(always)]
fn attend_row_impl<const FMA: bool, T: Lane>(
    q: &[f32],
    kc: &[T],
    vc: &[T],
    scales: Option<RowScales>,
    shape: AttnShape,
    out: &mut [f32],
    scores: &mut [f32],
) {
    let AttnShape {
        h,
        dk,
        cap,
        l,
        scale,
    } = shape;
    for hh in 0..h {
        let q = &q[hh * dk..(hh + 1) * dk];
        let base = hh * cap * dk;
        let head_scores = &mut scores[hh * cap..(hh + 1) * cap];
        for (blk, sc) in head_scores[..l].chunks_mut(KEY_BLOCK).enumerate() {
            let keys = &kc[base + blk * dk * KEY_BLOCK..base + (blk + 1) * dk * KEY_BLOCK];
            // Four partial sums (by d mod 4) so the multiply-add chains overlap.
            let mut acc = [[0.0f32; KEY_BLOCK]; 4];
            let (q4, k4) = (q.chunks_exact(4), keys.chunks_exact(4 * KEY_BLOCK));
            let (q_rest, k_rest) = (q4.remainder(), k4.remainder());
            for (qs, rows) in q4.zip(k4) {
                for (u, (a, row)) in acc.iter_mut().zip(rows.chunks_exact(KEY_BLOCK)).enumerate() {
                    for (a, k) in a.iter_mut().zip(row) {
                        *a = madd::<FMA>(qs[u], k.get(), *a);
                    }
                }
            }
            for ((a, &qd), row) in acc
                .iter_mut()
                .zip(q_rest)
                .zip(k_rest.chunks_exact(KEY_BLOCK))
            {
                for (a, k) in a.iter_mut().zip(row) {
                    *a = madd::<FMA>(qd, k.get(), *a);
                }
            }
            for (i, s) in sc.iter_mut().enumerate() {
                *s = ((acc[0][i] + acc[1][i]) + (acc[2][i] + acc[3][i])) * scale;
                if let Some(rs) = scales {
                    *s *= rs.k[hh * cap + blk * KEY_BLOCK + i];
                }
            }
        }
        let sc = &mut head_scores[..l];
        let inv = exp_shifted(sc);
        let o = &mut out[hh * dk..(hh + 1) * dk];
        o.fill(0.0);
        for (j, &p) in sc.iter().enumerate() {
            let p = p * inv * scales.map_or(1.0, |rs| rs.v[hh * cap + j]);
            let v = &vc[base + j * dk..base + (j + 1) * dk];
            for (o, v) in o.iter_mut().zip(v) {
                *o = madd::<FMA>(p, v.get(), *o);
            }
        }
    }
}

multiversion! {
    /// [`attend_row_impl`] over an f32 cache.
    fn attend_row(
        q: &[f32],
        kc: &[f32],
        vc: &[f32],
        shape: AttnShape,
        out: &mut [f32],
        scores: &mut [f32],
    ) {
        attend_row_impl::<FMA, f32>(q, kc, vc, None, shape, out, scores)
    }
}

/// Replaces scores by `exp(score - max)` and returns `1 / sum` of them: softmax = each times it.
#[inline(always)]
fn exp_shifted(sc: &mut [f32]) -> f32 {
    let max = sc.iter().fold(f32::NEG_INFINITY, |m, &s| m.max(s));
    let mut sum = 0.0;
    for s in sc.iter_mut() {
        *s = fast_exp(*s - max);
        sum += *s;
    }
    1.0 / sum
}

/// [`attend_row_impl`] over a half-precision cache, with the CPU's conversion instruction where
/// it has AVX-512 and the head width is a multiple of 16.
fn attend_row_f16(
    q: &[f32],
    kc: &[u16],
    vc: &[u16],
    shape: AttnShape,
    out: &mut [f32],
    scores: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    {
        if crate::cpu::has_avx512() && shape.dk.is_multiple_of(16) {
            // SAFETY: the CPU has AVX-512F; the kernel checks every length it reads.
            unsafe { attend_row_avx512(q, kc, vc, None, shape, out, scores) };
            return;
        }
    }
    attend_row_f16_portable(q, kc, vc, shape, out, scores)
}

/// [`attend_row_impl`] over an int8 cache, in AVX-512 where the CPU has it and the head width
/// is a multiple of 16.
fn attend_row_i8(
    q: &[f32],
    kc: &[i8],
    vc: &[i8],
    scales: RowScales,
    shape: AttnShape,
    out: &mut [f32],
    scores: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    {
        if crate::cpu::has_avx512() && shape.dk.is_multiple_of(16) {
            // SAFETY: the CPU has AVX-512F; the kernel checks every length it reads.
            unsafe { attend_row_avx512(q, kc, vc, Some(scales), shape, out, scores) };
            return;
        }
    }
    attend_row_i8_portable(q, kc, vc, scales, shape, out, scores)
}

/// A cache element type that AVX-512 widens to f32, 16 at a time.
#[cfg(target_arch = "x86_64")]
trait Widen: Copy {
    /// The 16 values at `p` as f32.
    ///
    /// # Safety
    /// AVX-512F, and 16 values readable at `p`.
    unsafe fn widen16(p: *const Self) -> std::arch::x86_64::__m512;
}

#[cfg(target_arch = "x86_64")]
impl Widen for u16 {
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn widen16(p: *const u16) -> std::arch::x86_64::__m512 {
        use std::arch::x86_64::*;
        // SAFETY: the caller guarantees 16 readable values.
        unsafe { _mm512_cvtph_ps(_mm256_loadu_si256(p.cast())) }
    }
}

#[cfg(target_arch = "x86_64")]
impl Widen for i8 {
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn widen16(p: *const i8) -> std::arch::x86_64::__m512 {
        use std::arch::x86_64::*;
        // SAFETY: the caller guarantees 16 readable values.
        unsafe { _mm512_cvtepi32_ps(_mm512_cvtepi8_epi32(_mm_loadu_si128(p.cast()))) }
    }
}

/// [`attend_row_impl`] for an f16 or int8 cache in AVX-512: a block of 16 scores per register,
/// the weighted sum of values held in registers across all positions (two interleaved sets,
/// so the chains overlap). Needs `dk` to be a multiple of 16.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn attend_row_avx512<T: Widen>(
    q: &[f32],
    kc: &[T],
    vc: &[T],
    scales: Option<RowScales>,
    shape: AttnShape,
    out: &mut [f32],
    scores: &mut [f32],
) {
    use std::arch::x86_64::*;
    let AttnShape {
        h,
        dk,
        cap,
        l,
        scale,
    } = shape;
    assert!(
        dk.is_multiple_of(16)
            && cap.is_multiple_of(KEY_BLOCK)
            && l <= cap
            && kc.len() >= h * cap * dk
            && vc.len() >= h * cap * dk
            && q.len() >= h * dk
            && out.len() >= h * dk
            && scores.len() >= h * cap
            && scales.is_none_or(|s| s.k.len() >= h * cap && s.v.len() >= h * cap)
    );
    for hh in 0..h {
        let qh = &q[hh * dk..(hh + 1) * dk];
        let base = hh * cap * dk;
        let head_scores = &mut scores[hh * cap..(hh + 1) * cap];
        for blk in 0..l.div_ceil(KEY_BLOCK) {
            let mut acc = [_mm512_setzero_ps(); 4];
            // SAFETY: block blk holds dk rows of 16 keys inside the head's cap * dk values
            // (l <= cap, checked), q has dk values, and a whole block of scores (and of key
            // scales) fits in the head's cap.
            unsafe {
                let keys = kc.as_ptr().add(base + blk * dk * KEY_BLOCK);
                for d in (0..dk).step_by(4) {
                    for (u, a) in acc.iter_mut().enumerate() {
                        let k = T::widen16(keys.add((d + u) * KEY_BLOCK));
                        *a = _mm512_fmadd_ps(_mm512_set1_ps(*qh.get_unchecked(d + u)), k, *a);
                    }
                }
                let sum =
                    _mm512_add_ps(_mm512_add_ps(acc[0], acc[1]), _mm512_add_ps(acc[2], acc[3]));
                let mut mul = _mm512_set1_ps(scale);
                if let Some(rs) = scales {
                    let ks = _mm512_loadu_ps(rs.k.as_ptr().add(hh * cap + blk * KEY_BLOCK));
                    mul = _mm512_mul_ps(mul, ks);
                }
                _mm512_storeu_ps(
                    head_scores.as_mut_ptr().add(blk * KEY_BLOCK),
                    _mm512_mul_ps(sum, mul),
                );
            }
        }
        let sc = &mut head_scores[..l];
        let inv = exp_shifted(sc);
        if let Some(rs) = scales {
            // An int8 value row's scale joins its attention weight.
            sc.iter_mut()
                .zip(&rs.v[hh * cap..hh * cap + l])
                .for_each(|(p, s)| *p *= s);
        }
        let o = &mut out[hh * dk..(hh + 1) * dk];
        let values = &vc[base..base + cap * dk];
        let lanes = dk / 16;
        for c in (0..lanes).step_by(4) {
            // SAFETY: lanes c .. c + w of every row are within the dk-wide rows and within o.
            unsafe {
                match (lanes - c).min(4) {
                    1 => weighted_values::<T, 1>(sc, inv, values, dk, 16 * c, o),
                    2 => weighted_values::<T, 2>(sc, inv, values, dk, 16 * c, o),
                    3 => weighted_values::<T, 3>(sc, inv, values, dk, 16 * c, o),
                    _ => weighted_values::<T, 4>(sc, inv, values, dk, 16 * c, o),
                }
            }
        }
    }
}

/// `o[c0 .. c0 + 16 L] = inv * sum_j p[j] v[j][c0 ..]` over value rows of width `dk`, with
/// 2 L accumulators in registers (even and odd positions).
///
/// # Safety
/// AVX-512F; `c0 + 16 L <= dk`, `o.len() >= c0 + 16 L`, `values.len() >= p.len() * dk`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn weighted_values<T: Widen, const L: usize>(
    p: &[f32],
    inv: f32,
    values: &[T],
    dk: usize,
    c0: usize,
    o: &mut [f32],
) {
    use std::arch::x86_64::*;
    let mut even = [_mm512_setzero_ps(); L];
    let mut odd = [_mm512_setzero_ps(); L];
    // SAFETY (both loops): the caller guarantees the rows and lanes exist.
    let row = |j: usize, u: usize| unsafe { T::widen16(values.as_ptr().add(j * dk + c0 + 16 * u)) };
    let pairs = p.len() / 2;
    for i in 0..pairs {
        let (pe, po) = (_mm512_set1_ps(p[2 * i]), _mm512_set1_ps(p[2 * i + 1]));
        for u in 0..L {
            even[u] = _mm512_fmadd_ps(pe, row(2 * i, u), even[u]);
            odd[u] = _mm512_fmadd_ps(po, row(2 * i + 1, u), odd[u]);
        }
    }
    if p.len() % 2 == 1 {
        let j = p.len() - 1;
        let pj = _mm512_set1_ps(p[j]);
        for (u, e) in even.iter_mut().enumerate() {
            *e = _mm512_fmadd_ps(pj, row(j, u), *e);
        }
    }
    let scale = _mm512_set1_ps(inv);
    for (u, (e, o2)) in even.iter().zip(&odd).enumerate() {
        let sum = _mm512_mul_ps(_mm512_add_ps(*e, *o2), scale);
        // SAFETY: the caller guarantees o holds these lanes.
        unsafe { _mm512_storeu_ps(o.as_mut_ptr().add(c0 + 16 * u), sum) };
    }
}

multiversion! {
    /// [`attend_row_impl`] over a half-precision cache.
    fn attend_row_f16_portable(
        q: &[f32],
        kc: &[u16],
        vc: &[u16],
        shape: AttnShape,
        out: &mut [f32],
        scores: &mut [f32],
    ) {
        attend_row_impl::<FMA, u16>(q, kc, vc, None, shape, out, scores)
    }
}

multiversion! {
    /// [`attend_row_impl`] over an int8 cache.
    fn attend_row_i8_portable(
        q: &[f32],
        kc: &[i8],
        vc: &[i8],
        scales: RowScales,
        shape: AttnShape,
        out: &mut [f32],
        scores: &mut [f32],
    ) {
        attend_row_impl::<FMA, i8>(q, kc, vc, Some(scales), shape, out, scores)
    }
}

/// Incremental decoder for `n` dancers sharing one song.
pub(crate) struct Decoder<'e> {
    e: &'e Engine,
    n: usize,
    frames: usize,
    pose: StreamState,
    audio: Option<StreamState>,
    /// Audio embeddings of the whole song `[frames, A]`.
    aemb: Vec<f32>,
    start: usize,
    keep: usize,
    /// Logits `[n, pose_dims * n_bins]` of the last [`Decoder::step`].
    pub logits: Vec<f32>,
    /// First frame whose audio output is held in `za` (and `head_a`), and how many are.
    za0: usize,
    za_len: usize,
    /// Audio stream outputs z^A `[CHUNK, audio d_model]` of frames `za0 ..`.
    za: Vec<f32>,
    /// Paper head's audio term `W^A z^A` `[CHUNK, pose_dims * n_bins]` of the same frames.
    head_a: Vec<f32>,
    head_in: Vec<f32>,
    head_r: Vec<f32>,
}

impl<'e> Decoder<'e> {
    /// A decoder for `n` dancers over a song of `frames` frames (`mfcc`: `frames * 26`,
    /// `beats`: `frames`; lengths checked by the caller).
    pub fn new(e: &'e Engine, n: usize, mfcc: &[f32], beats: &[bool], frames: usize) -> Self {
        let c = &e.cfg;
        let l = &e.layout;
        let pose = StreamState::new(&l.pose, l.pose_in.d_in, n, c.window, e.precision);
        let audio = l
            .audio
            .as_ref()
            .zip(l.audio_conv.as_ref())
            .map(|(s, conv)| StreamState::new(s, conv.d_in, 1, c.window, e.precision));
        let out = c.pose_dims * c.n_bins;
        let (head_in, head_r) = match l.head {
            Head::Paper { .. } => (Vec::new(), Vec::new()),
            Head::Official { fuse, rank, .. } => {
                (vec![0.0; n * fuse.d_in], vec![0.0; n * c.pose_dims * rank])
            }
        };
        Decoder {
            e,
            n,
            frames,
            pose,
            audio,
            aemb: e.audio_embeddings(mfcc, beats, frames),
            start: 0,
            keep: keep_frames(c.window),
            logits: vec![0.0; n * out],
            za0: 0,
            za_len: 0,
            za: vec![0.0; CHUNK * l.audio.as_ref().map_or(0, |a| a.d_model)],
            head_a: match l.head {
                Head::Paper { wa: Some(_), .. } => vec![0.0; CHUNK * out],
                _ => Vec::new(),
            },
            head_in,
            head_r,
        }
    }

    /// Logits of frame `t >= 1` for every dancer, given `history` holding the tokens of frames
    /// `0 .. t` frame-major as `[frame][dancer][pose_dims]`.
    pub fn step(&mut self, t: usize, history: &[u16]) -> &[f32] {
        let c = &self.e.cfg;
        debug_assert!(t >= 1 && t < self.frames && history.len() >= t * self.n * c.pose_dims);
        let s = window_start(t, c.window, self.keep);
        if s != self.start {
            self.start = s;
            self.pose.len = 0;
            self.za_len = 0;
            if let Some(a) = &mut self.audio {
                a.len = 0;
            }
        }
        // Pose stream must hold frames s .. t-1, the audio stream frames s .. t. Known frames go
        // in passes of up to CHUNK positions; the newest one alone, so its output (the head's
        // input) is row b of `x` for every dancer.
        while self.pose.len < t - s {
            let f = s + self.pose.len;
            let m = pass_len(t - f);
            self.pose_input(f, m, history);
            self.e
                .stream_step(&self.e.layout.pose, &self.e.pos_pose, &mut self.pose, m);
        }
        if self.audio.is_some() && !(self.za0..self.za0 + self.za_len).contains(&t) {
            self.audio_ahead(t, s);
        }
        self.head(t);
        &self.logits
    }

    /// Brings the audio stream (window starting at `s`) up to frame `t`, then encodes frames
    /// `t ..` up to [`CHUNK`] at once, without leaving the window or the song, keeping their
    /// outputs in `za` and the paper head's audio term of each in `head_a`.
    fn audio_ahead(&mut self, t: usize, s: usize) {
        let e = self.e;
        let (Some(st), Some(stream)) = (&mut self.audio, &e.layout.audio) else {
            return;
        };
        let da = stream.d_model;
        // Frames of the window before t whose outputs are not needed (after a slide).
        while s + st.len < t {
            let f = s + st.len;
            let m = (t - f).min(CHUNK);
            audio_input(e, &self.aemb, f, m, s, st);
            e.stream_step(stream, &e.pos_audio, st, m);
        }
        let end = (s + e.cfg.window).min(self.frames);
        let m = (end - t).clamp(1, CHUNK);
        audio_input(e, &self.aemb, t, m, s, st);
        e.stream_step(stream, &e.pos_audio, st, m);
        self.za[..m * da].copy_from_slice(&st.x[..m * da]);
        (self.za0, self.za_len) = (t, m);
        if let Head::Paper { wa: Some(wa), .. } = e.layout.head {
            let out = e.cfg.pose_dims * e.cfg.n_bins;
            matmul(
                &self.za,
                m,
                da,
                e.mat(wa.w),
                out,
                None,
                &mut self.head_a,
                false,
            );
        }
    }

    /// Embeds frames `f0 .. f0 + m` of every dancer into the pose stream's input (row
    /// `b * m + j` for frame `f0 + j` of dancer b) and projects them to D^M.
    fn pose_input(&mut self, f0: usize, m: usize, history: &[u16]) {
        let e = self.e;
        let (c, l) = (&e.cfg, &e.layout);
        let (p, de, n) = (c.pose_dims, c.embed_dim, self.n);
        let d_in = l.pose_in.d_in;
        let emb = e.w(l.tok_emb);
        let a = l.audio_in.dim;
        let single = l.audio.is_none() && a > 0;
        let (frames, aemb) = (self.frames, &self.aemb);
        let embed = |(r, row): (usize, &mut [f32])| {
            let (b, f) = (r / m, f0 + r % m);
            let toks = &history[(f * n + b) * p..(f * n + b + 1) * p];
            for (ci, &tok) in toks.iter().enumerate() {
                let tok = (tok as usize).min(c.n_bins - 1);
                row[ci * de..(ci + 1) * de].copy_from_slice(&emb[tok * de..(tok + 1) * de]);
            }
            if single {
                // Single-stream: the audio of the frame being predicted (f + 1) joins the input.
                let g = (f + 1).min(frames - 1);
                row[p * de..p * de + a].copy_from_slice(&aemb[g * a..(g + 1) * a]);
            }
        };
        let rows = &mut self.pose.inp[..n * m * d_in];
        if n * m >= 256 {
            rows.par_chunks_mut(d_in).enumerate().for_each(embed);
        } else {
            rows.chunks_mut(d_in).enumerate().for_each(embed);
        }
        let pi = &l.pose_in;
        matmul(
            &self.pose.inp,
            n * m,
            d_in,
            e.mat(pi.w),
            pi.d_out,
            e.wb(pi.b),
            &mut self.pose.x,
            false,
        );
    }

    /// Logits of frame `t` from the pose stream's newest output and the audio of frame t.
    fn head(&mut self, t: usize) {
        let e = self.e;
        let (c, l) = (&e.cfg, &e.layout);
        let n = self.n;
        let dm = c.pose.d_model;
        let out = c.pose_dims * c.n_bins;
        // The audio stream's output z^A_t and the head's audio term, computed ahead.
        // Row of frame t among them (0 without an audio stream).
        let j = t.saturating_sub(self.za0);
        let za = l
            .audio
            .as_ref()
            .map(|a| &self.za[j * a.d_model..(j + 1) * a.d_model]);
        match l.head {
            Head::Paper { wx, wa } => {
                matmul(
                    &self.pose.x,
                    n,
                    dm,
                    e.mat(wx.w),
                    out,
                    e.wb(wx.b),
                    &mut self.logits,
                    false,
                );
                if wa.is_some() && za.is_some() {
                    // The audio term is shared by all dancers and was computed ahead.
                    let ha = &self.head_a[j * out..(j + 1) * out];
                    for row in self.logits.chunks_exact_mut(out) {
                        row.iter_mut().zip(ha).for_each(|(o, a)| *o += a);
                    }
                }
            }
            Head::Official { fuse, out: o, rank } => {
                let d_in = fuse.d_in;
                for b in 0..n {
                    let row = &mut self.head_in[b * d_in..(b + 1) * d_in];
                    row[..dm].copy_from_slice(&self.pose.x[b * dm..(b + 1) * dm]);
                    if let Some(za) = za {
                        row[dm..].copy_from_slice(za);
                    }
                }
                let pr = c.pose_dims * rank;
                matmul(
                    &self.head_in,
                    n,
                    d_in,
                    e.mat(fuse.w),
                    pr,
                    e.wb(fuse.b),
                    &mut self.head_r,
                    false,
                );
                matmul(
                    &self.head_r,
                    n * c.pose_dims,
                    rank,
                    e.mat(o.w),
                    c.n_bins,
                    e.wb(o.b),
                    &mut self.logits,
                    false,
                );
            }
        }
    }
}

/// Positions to encode in the next pass when `remaining` are due: up to [`CHUNK`] at once,
/// but the last one alone (see [`Decoder::step`]).
fn pass_len(remaining: usize) -> usize {
    if remaining <= 1 {
        1
    } else {
        (remaining - 1).min(CHUNK)
    }
}

/// Causal-conv inputs of audio frames `f0 .. f0 + m` in a window starting at `s` (row j for
/// frame `f = f0 + j`): the embeddings of frames `f - (k - 1) .. f`, zero before the window
/// start (as the burn forward pads each window).
fn audio_input(e: &Engine, aemb: &[f32], f0: usize, m: usize, s: usize, st: &mut StreamState) {
    let a = e.layout.audio_in.dim;
    let k = e.cfg.audio_conv_kernel;
    for r in 0..m {
        let f = f0 + r;
        for j in 0..k {
            let o = (r * k + j) * a;
            let dst = &mut st.inp[o..o + a];
            match (f + j).checked_sub(k - 1) {
                Some(g) if g >= s => dst.copy_from_slice(&aemb[g * a..(g + 1) * a]),
                _ => dst.fill(0.0),
            }
        }
    }
    if let Some(conv) = &e.layout.audio_conv {
        matmul(
            &st.inp,
            m,
            conv.d_in,
            e.mat(conv.w),
            conv.d_out,
            e.wb(conv.b),
            &mut st.x,
            false,
        );
    }
}

/// The post-LN residual step of a block: `x = LayerNorm(x + delta)` row by row.
fn add_and_norm(x: &mut [f32], delta: &[f32], d: usize, g: &[f32], b: &[f32], eps: f32) {
    let rows = |(x, delta): (&mut [f32], &[f32])| {
        x.iter_mut().zip(delta).for_each(|(x, t)| *x += t);
        layer_norm_rows(x, d, g, b, eps);
    };
    // Big batches (many dancers, re-encoding) in one chunk of rows per thread.
    let threads = rayon::current_num_threads();
    if x.len() >= 1 << 14 && threads > 1 {
        let chunk = (x.len() / d).div_ceil(threads) * d;
        x.par_chunks_mut(chunk)
            .zip(delta.par_chunks(chunk))
            .for_each(rows);
    } else {
        rows((x, delta));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::Layout;

    #[test]
    fn dancers_decoded_together_match_each_decoded_alone() {
        // In int8 a batch goes through other kernels (AMX tiles) than one row (VNNI), which
        // must give the same sums.
        for precision in [Precision::F32, Precision::Int8] {
            decode_together_and_alone(precision);
        }
    }

    fn decode_together_and_alone(precision: Precision) {
        // Window 16 slides every 8 frames, so the kept frames are re-encoded in multi-position
        // passes whose rows interleave the dancers.
        let cfg = TsmtConfig {
            window: 16,
            ..TsmtConfig::tiny()
        };
        let e = Engine::new(&cfg, Layout::new(&cfg).init(2), precision);
        let (n, frames, p) = (3, 40, cfg.pose_dims);
        let mfcc: Vec<f32> = (0..frames * cfg.mfcc_dims)
            .map(|i| (i as f32 * 0.37).sin())
            .collect();
        let beats: Vec<bool> = (0..frames).map(|f| f % 5 == 0).collect();
        let tok = |f: usize, b: usize, c: usize| ((f * 31 + b * 97 + c * 13) % cfg.n_bins) as u16;
        let together: Vec<u16> = (0..frames * n * p)
            .map(|i| tok(i / (n * p), i / p % n, i % p))
            .collect();
        let mut dec = Decoder::new(&e, n, &mfcc, &beats, frames);
        let mut alone: Vec<Decoder> = (0..n)
            .map(|_| Decoder::new(&e, 1, &mfcc, &beats, frames))
            .collect();
        let row = p * cfg.n_bins;
        for t in 1..frames {
            let all = dec.step(t, &together).to_vec();
            for (b, d) in alone.iter_mut().enumerate() {
                let hist: Vec<u16> = (0..frames * p).map(|i| tok(i / p, b, i % p)).collect();
                let one = d.step(t, &hist);
                let worst = one
                    .iter()
                    .zip(&all[b * row..(b + 1) * row])
                    .map(|(a, c)| (a - c).abs())
                    .fold(0.0f32, f32::max);
                assert!(worst <= 1e-4, "{precision:?} frame {t} dancer {b}: {worst}");
            }
        }
    }

    /// Decodes 40 frames of a tiny model in f32 and in `precision`; returns the largest
    /// logit difference, the largest |logit| and the share (%) of equal argmaxes.
    fn compare_with_f32(precision: Precision) -> (f32, f32, f64) {
        let cfg = TsmtConfig {
            window: 16,
            ..TsmtConfig::tiny()
        };
        let weights = Layout::new(&cfg).init(4);
        let full = Engine::new(&cfg, weights.clone(), Precision::F32);
        let other = Engine::new(&cfg, weights, precision);
        let (frames, p) = (40, cfg.pose_dims);
        let mfcc: Vec<f32> = (0..frames * cfg.mfcc_dims)
            .map(|i| (i as f32 * 0.21).cos())
            .collect();
        let beats: Vec<bool> = (0..frames).map(|f| f % 6 == 0).collect();
        let hist: Vec<u16> = (0..frames * p)
            .map(|i| ((i * 17 + 5) % cfg.n_bins) as u16)
            .collect();
        let mut a = Decoder::new(&full, 1, &mfcc, &beats, frames);
        let mut b = Decoder::new(&other, 1, &mfcc, &beats, frames);
        let (mut worst, mut scale, mut same_argmax, mut rows) = (0.0f32, 0.0f32, 0, 0);
        for t in 1..frames {
            let la = a.step(t, &hist).to_vec();
            let lb = b.step(t, &hist);
            for (ra, rb) in la.chunks_exact(cfg.n_bins).zip(lb.chunks_exact(cfg.n_bins)) {
                for (x, y) in ra.iter().zip(rb) {
                    worst = worst.max((x - y).abs());
                    scale = scale.max(x.abs());
                }
                let arg = |r: &[f32]| (0..r.len()).max_by(|&i, &j| r[i].total_cmp(&r[j]));
                same_argmax += usize::from(arg(ra) == arg(rb));
                rows += 1;
            }
        }
        (worst, scale, same_argmax as f64 * 100.0 / rows as f64)
    }

    #[test]
    fn half_precision_logits_stay_close_to_f32() {
        let (worst, scale, same) = compare_with_f32(Precision::F16);
        eprintln!(
            "f16 against f32: max |diff| {worst} (logits up to {scale}), {same:.1} % same argmax"
        );
        // Half precision rounds each weight and cached key/value by at most 2^-11 relative.
        assert!(
            worst > 0.0,
            "the half-precision engine read no half-precision data"
        );
        assert!(
            worst <= 5e-3 * scale.max(1.0),
            "max |f16 - f32| {worst} (logits up to {scale})"
        );
        assert!(same >= 98.0, "{same:.1} % of argmaxes agree");
    }

    #[test]
    fn int8_logits_stay_close_to_f32() {
        let (worst, scale, same) = compare_with_f32(Precision::Int8);
        eprintln!(
            "int8 against f32: max |diff| {worst} (logits up to {scale}), {same:.1} % same argmax"
        );
        // Each weight and activation rounds by up to 1/254 of its column's or row's largest
        // magnitude; the errors of a sum of many terms mostly cancel.
        assert!(worst > 0.0, "the int8 engine read no int8 data");
        assert!(
            worst <= 3e-2 * scale.max(1.0),
            "max |int8 - f32| {worst} (logits up to {scale})"
        );
        assert!(same >= 95.0, "{same:.1} % of argmaxes agree");
    }

    #[test]
    fn pass_len_encodes_the_newest_position_alone() {
        assert_eq!(pass_len(1), 1);
        assert_eq!(pass_len(2), 1);
        assert_eq!(pass_len(8), 7);
        assert_eq!(pass_len(1000), CHUNK);
    }

    #[test]
    fn window_start_keeps_between_keep_and_window_frames() {
        let (w, keep) = (8, 4);
        let mut prev = 0;
        for t in 0..100 {
            let s = window_start(t, w, keep);
            assert!(
                t - s < w,
                "audio position {} out of the window at t={t}",
                t - s
            );
            if t >= w {
                assert!(t - s >= keep, "t={t} s={s}");
            }
            assert!(s >= prev);
            prev = s;
        }
        assert_eq!(window_start(7, w, keep), 0);
        assert_eq!(window_start(8, w, keep), 4);
        assert_eq!(window_start(11, w, keep), 4);
        assert_eq!(window_start(12, w, keep), 8);
    }
}
