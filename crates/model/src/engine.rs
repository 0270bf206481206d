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
use crate::kernels::{
    Lane, Mat, Packed, dot, fast_exp, layer_norm_rows, madd, matmul, multiversion, to_f16,
};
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
}

/// Weights plus position tables, ready for decoding.
pub(crate) struct Engine {
    pub cfg: TsmtConfig,
    pub layout: Layout,
    w: Vec<Vec<f32>>,
    /// `w`'s matrices packed for one-row products (in half precision for `Precision::F16`);
    /// `None` for vectors.
    packed: Vec<Option<Packed>>,
    precision: Precision,
    pos_pose: Vec<f32>,
    pos_audio: Vec<f32>,
}

/// A cache buffer in the engine's precision.
enum KvBuf {
    F32(Vec<f32>),
    F16(Vec<u16>),
}

impl KvBuf {
    fn new(len: usize, precision: Precision) -> Self {
        match precision {
            Precision::F32 => KvBuf::F32(vec![0.0; len]),
            Precision::F16 => KvBuf::F16(vec![0; len]),
        }
    }

    fn store(&mut self, off: usize, src: &[f32]) {
        match self {
            KvBuf::F32(b) => b[off..off + src.len()].copy_from_slice(src),
            KvBuf::F16(b) => b[off..off + src.len()]
                .iter_mut()
                .zip(src)
                .for_each(|(d, &v)| *d = to_f16(v)),
        }
    }
}

/// Per-layer key/value cache, `[n, heads, capacity, d_head]`.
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
                    k: KvBuf::new(n * h * cap * dk, precision),
                    v: KvBuf::new(n * h * cap * dk, precision),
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
                (k > 1 && n >= 16 && w.len() == k * n)
                    .then(|| Packed::new(w, k, n, precision == Precision::F16))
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
            for r in 0..rows {
                let (b, j) = (r / m, r % m);
                let row = &st.qkv[r * 3 * hd..(r + 1) * 3 * hd];
                for hh in 0..h {
                    let off = ((b * h + hh) * cap + len + j) * dk;
                    cache.k.store(off, &row[hd + hh * dk..hd + (hh + 1) * dk]);
                    cache
                        .v
                        .store(off, &row[2 * hd + hh * dk..2 * hd + (hh + 1) * dk]);
                }
            }
            let scale = 1.0 / (dk as f32).sqrt();
            let (qkv, kc, vc) = (&st.qkv, &cache.k, &cache.v);
            let attend = |r: usize, out: &mut [f32], scores: &mut [f32]| {
                let (b, j) = (r / m, r % m);
                let q = &qkv[r * 3 * hd..r * 3 * hd + hd];
                let span = b * h * cap * dk..(b + 1) * h * cap * dk;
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
/// and values (`[h, cap, dk]`), softmax(q k / sqrt(dk)) v per head, into `out` (`[h * dk]`).
#[inline(always)]
fn attend_row_impl<const FMA: bool, T: Lane>(
    q: &[f32],
    kc: &[T],
    vc: &[T],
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
        let sc = &mut scores[hh * cap..hh * cap + l];
        for (j, s) in sc.iter_mut().enumerate() {
            *s = dot::<FMA, T>(q, &kc[base + j * dk..base + (j + 1) * dk]) * scale;
        }
        let inv = exp_shifted(sc);
        let o = &mut out[hh * dk..(hh + 1) * dk];
        o.fill(0.0);
        for (j, &p) in sc.iter().enumerate() {
            let p = p * inv;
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
        attend_row_impl::<FMA, f32>(q, kc, vc, shape, out, scores)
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
        if crate::kernels::has_avx512() && shape.dk.is_multiple_of(16) {
            // SAFETY: the CPU has AVX-512F; the kernel's raw loads stay inside rows it slices
            // (with bounds checks) to `dk`, a multiple of 16, values.
            unsafe { attend_row_f16_avx512(q, kc, vc, shape, out, scores) };
            return;
        }
    }
    attend_row_f16_portable(q, kc, vc, shape, out, scores)
}

/// [`attend_row_impl`] for an f16 cache in AVX-512: 16 lanes per step, keys and values
/// widened by `vcvtph2ps`. Needs `dk` to be a multiple of 16.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn attend_row_f16_avx512(
    q: &[f32],
    kc: &[u16],
    vc: &[u16],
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
    let lanes = dk / 16;
    for hh in 0..h {
        let qh = &q[hh * dk..(hh + 1) * dk];
        let base = hh * cap * dk;
        let sc = &mut scores[hh * cap..hh * cap + l];
        for (j, s) in sc.iter_mut().enumerate() {
            let key = &kc[base + j * dk..base + (j + 1) * dk];
            let mut acc = _mm512_setzero_ps();
            for c in 0..lanes {
                // SAFETY: 16 values at 16 c are within the dk-long rows.
                unsafe {
                    let k = _mm512_cvtph_ps(_mm256_loadu_si256(key.as_ptr().add(16 * c).cast()));
                    acc = _mm512_fmadd_ps(_mm512_loadu_ps(qh.as_ptr().add(16 * c)), k, acc);
                }
            }
            *s = _mm512_reduce_add_ps(acc) * scale;
        }
        let inv = exp_shifted(sc);
        let o = &mut out[hh * dk..(hh + 1) * dk];
        o.fill(0.0);
        for (j, &p) in sc.iter().enumerate() {
            let pv = _mm512_set1_ps(p * inv);
            let val = &vc[base + j * dk..base + (j + 1) * dk];
            for c in 0..lanes {
                // SAFETY: as above, within the dk-long rows.
                unsafe {
                    let v = _mm512_cvtph_ps(_mm256_loadu_si256(val.as_ptr().add(16 * c).cast()));
                    let dst = o.as_mut_ptr().add(16 * c);
                    _mm512_storeu_ps(dst, _mm512_fmadd_ps(pv, v, _mm512_loadu_ps(dst)));
                }
            }
        }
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
        attend_row_impl::<FMA, u16>(q, kc, vc, shape, out, scores)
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
        for r in 0..n * m {
            let (b, f) = (r / m, f0 + r % m);
            let toks = &history[(f * n + b) * p..(f * n + b + 1) * p];
            let row = &mut self.pose.inp[r * d_in..(r + 1) * d_in];
            for (ci, &tok) in toks.iter().enumerate() {
                let tok = (tok as usize).min(c.n_bins - 1);
                row[ci * de..(ci + 1) * de].copy_from_slice(&emb[tok * de..(tok + 1) * de]);
            }
            if single {
                // Single-stream: the audio of the frame being predicted (f + 1) joins the input.
                let g = (f + 1).min(self.frames - 1);
                row[p * de..p * de + a].copy_from_slice(&self.aemb[g * a..(g + 1) * a]);
            }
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
    x.iter_mut().zip(delta).for_each(|(x, t)| *x += t);
    layer_norm_rows(x, d, g, b, eps);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::Layout;

    #[test]
    fn dancers_decoded_together_match_each_decoded_alone() {
        // Window 16 slides every 8 frames, so the kept frames are re-encoded in multi-position
        // passes whose rows interleave the dancers.
        let cfg = TsmtConfig {
            window: 16,
            ..TsmtConfig::tiny()
        };
        let e = Engine::new(&cfg, Layout::new(&cfg).init(2), Precision::F32);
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
                assert!(worst <= 1e-4, "frame {t} dancer {b}: {worst}");
            }
        }
    }

    #[test]
    fn half_precision_logits_stay_close_to_f32() {
        let cfg = TsmtConfig {
            window: 16,
            ..TsmtConfig::tiny()
        };
        let weights = Layout::new(&cfg).init(4);
        let full = Engine::new(&cfg, weights.clone(), Precision::F32);
        let half = Engine::new(&cfg, weights, Precision::F16);
        let (frames, p) = (40, cfg.pose_dims);
        let mfcc: Vec<f32> = (0..frames * cfg.mfcc_dims)
            .map(|i| (i as f32 * 0.21).cos())
            .collect();
        let beats: Vec<bool> = (0..frames).map(|f| f % 6 == 0).collect();
        let hist: Vec<u16> = (0..frames * p)
            .map(|i| ((i * 17 + 5) % cfg.n_bins) as u16)
            .collect();
        let mut a = Decoder::new(&full, 1, &mfcc, &beats, frames);
        let mut b = Decoder::new(&half, 1, &mfcc, &beats, frames);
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
        // Half precision rounds each weight and cached key/value by at most 2^-11 relative.
        assert!(
            worst > 0.0,
            "the half-precision engine read no half-precision data"
        );
        assert!(
            worst <= 5e-3 * scale.max(1.0),
            "max |f16 - f32| {worst} (logits up to {scale})"
        );
        assert!(
            same_argmax * 100 >= rows * 98,
            "{same_argmax} of {rows} argmaxes agree"
        );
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
