//! One transformer stream (pose or audio) grown position by position: its per-layer KV caches,
//! its scratch buffers, and the pass that runs every block over the positions being added.
//!
//! A pass adds up to [`CHUNK`] positions to `n` sequences at once (dancers decoded in
//! lockstep, [`Engine::stream_step`]) or to any of them, each after its own number of cached
//! positions (dancers of different songs, [`Engine::stream_step_seqs`]), so each weight matrix
//! is read once per pass: the products are GEMMs over all the pass's rows and only the
//! attention works sequence by sequence. Buffers are sized once for the largest pass, so
//! decoding allocates nothing per step.

use rayon::prelude::*;

use crate::kernels::layer_norm_rows;
use crate::layout::Stream;

use super::attention::attend;
use super::kv_cache::{AttnShape, KEY_BLOCK, KvBuf, KvCache, NOT_IN_PASS, PassShape};
use super::window::CHUNK;
use super::{Engine, Precision};

/// One stream's cache and scratch buffers for `n` sequences decoded in lockstep, each buffer
/// sized for [`CHUNK`] positions per sequence; row `b * m + j` holds position `len + j` of
/// sequence b in a pass of m positions.
pub(super) struct StreamState {
    pub n: usize,
    pub cap: usize,
    /// Positions cached so far (from the window start) in lockstep decoding.
    pub len: usize,
    layers: Vec<KvCache>,
    /// The sequences of the current pass and the positions each has cached, and per sequence
    /// its place among them ([`PassShape`]).
    seqs: Vec<(usize, usize)>,
    index: Vec<u32>,
    /// Input features `[n * m, d_in]` of the positions being added.
    pub inp: Vec<f32>,
    /// Hidden state `[n * m, d_model]`; after a pass, the stream outputs z of the new positions.
    pub x: Vec<f32>,
    qkv: Vec<f32>,
    att: Vec<f32>,
    tmp: Vec<f32>,
    ff: Vec<f32>,
    scores: Vec<f32>,
}

/// The widths of a stream's buffers: heads, head width, feed-forward width, model width and
/// input width.
#[derive(Clone, Copy)]
struct Widths {
    h: usize,
    dk: usize,
    di: usize,
    d: usize,
    d_in: usize,
}

impl Widths {
    fn of(s: &Stream, d_in: usize) -> Self {
        let (h, dk) = s.blocks.first().map_or((1, 1), |b| (b.n_heads, b.d_head));
        let di = s.blocks.first().map_or(1, |b| b.ff1.d_out);
        Widths {
            h,
            dk,
            di,
            d: s.d_model,
            d_in,
        }
    }
}

impl StreamState {
    /// A state for `n` sequences decoded in lockstep, each of up to `cap` positions, with
    /// room for passes of up to [`CHUNK`] positions of every sequence.
    pub(super) fn new(s: &Stream, d_in: usize, n: usize, cap: usize, precision: Precision) -> Self {
        Self::with_rows(s, d_in, n, n * CHUNK, cap, precision)
    }

    /// A state for `n` sequences whose passes hold at most `rows` rows in all.
    pub(super) fn with_rows(
        s: &Stream,
        d_in: usize,
        n: usize,
        rows: usize,
        cap: usize,
        precision: Precision,
    ) -> Self {
        let cap = cap.div_ceil(KEY_BLOCK) * KEY_BLOCK;
        let mut st = StreamState {
            n: 0,
            cap,
            len: 0,
            layers: s
                .blocks
                .iter()
                .map(|_| KvCache {
                    k: KvBuf::new(0, 0, precision),
                    v: KvBuf::new(0, 0, precision),
                })
                .collect(),
            seqs: Vec::with_capacity(n),
            index: Vec::new(),
            inp: Vec::new(),
            x: Vec::new(),
            qkv: Vec::new(),
            att: Vec::new(),
            tmp: Vec::new(),
            ff: Vec::new(),
            scores: Vec::new(),
        };
        st.grow(s, d_in, n, rows);
        st
    }

    /// Room for `n` sequences of stream `s` (input width `d_in`) and passes of `rows` rows,
    /// keeping the sequences it has (their caches and lengths): sequences are blocks in
    /// sequence order, so growing appends blocks.
    pub(super) fn grow(&mut self, s: &Stream, d_in: usize, n: usize, rows: usize) {
        let Widths { h, dk, di, d, d_in } = Widths::of(s, d_in);
        let cap = self.cap;
        if n > self.n {
            for layer in &mut self.layers {
                layer.k.grow(n * h * cap * dk, n * h * cap);
                layer.v.grow(n * h * cap * dk, n * h * cap);
            }
            self.index.resize(n, NOT_IN_PASS);
            self.n = n;
        }
        for (b, width) in [
            (&mut self.inp, d_in),
            (&mut self.x, d),
            (&mut self.qkv, 3 * h * dk),
            (&mut self.att, h * dk),
            (&mut self.tmp, d),
            (&mut self.ff, di),
            (&mut self.scores, h * cap),
        ] {
            if b.len() < rows * width {
                b.resize(rows * width, 0.0);
            }
        }
    }
}

impl Engine {
    /// Adds `m <= CHUNK` positions to every sequence of `st` (inputs already in `st.x`, rows
    /// `b * m + j`), leaving the stream outputs in `st.x`. Each new position attends causally to
    /// the cache and to the earlier positions of the same pass.
    pub(super) fn stream_step(&self, s: &Stream, pos: &[f32], st: &mut StreamState, m: usize) {
        st.seqs.clear();
        st.seqs.extend((0..st.n).map(|b| (b, st.len)));
        for (b, i) in st.index.iter_mut().enumerate() {
            *i = b as u32;
        }
        self.pass(s, pos, st, m);
        st.len += m;
    }

    /// Adds `m <= CHUNK` positions to the sequences `seqs` of `st`, each `(b, len)` after the
    /// `len` positions sequence b has cached (its rows `i * m + j` of `st.x` for `seqs[i]`;
    /// each b at most once). The caller keeps the lengths; `st.len` is not used.
    pub(super) fn stream_step_seqs(
        &self,
        s: &Stream,
        pos: &[f32],
        st: &mut StreamState,
        seqs: &[(usize, usize)],
        m: usize,
    ) {
        for &(b, _) in &st.seqs {
            st.index[b] = NOT_IN_PASS;
        }
        st.seqs.clear();
        st.seqs.extend_from_slice(seqs);
        for (i, &(b, _)) in seqs.iter().enumerate() {
            debug_assert_eq!(st.index[b], NOT_IN_PASS, "sequence {b} twice in a pass");
            st.index[b] = i as u32;
        }
        self.pass(s, pos, st, m);
    }

    /// The pass of [`Engine::stream_step_seqs`] over `st.seqs`.
    fn pass(&self, s: &Stream, pos: &[f32], st: &mut StreamState, m: usize) {
        let (d, cap) = (s.d_model, st.cap);
        debug_assert!((1..=CHUNK).contains(&m));
        debug_assert!(st.seqs.iter().all(|&(b, len)| b < st.n && len + m <= cap));
        let seqs = &st.seqs;
        let rows = seqs.len() * m;
        for (r, row) in st.x[..rows * d].chunks_exact_mut(d).enumerate() {
            let p = seqs[r / m].1 + r % m;
            let prow = &pos[p * d..(p + 1) * d];
            row.iter_mut().zip(prow).for_each(|(x, p)| *x += p);
        }
        // Positions the pass's attention reads, for the choice to run it in parallel.
        let attended: usize = seqs.iter().map(|&(_, len)| (len + 1) * m).sum();
        let eps = self.cfg.ln_eps;
        for (li, blk) in s.blocks.iter().enumerate() {
            let (h, dk) = (blk.n_heads, blk.d_head);
            let hd = h * dk;
            self.linear(&st.x, rows, blk.qkv, &mut st.qkv);
            let cache = &mut st.layers[li];
            let pass = PassShape {
                n: st.n,
                h,
                dk,
                cap,
                m,
                seqs,
                index: &st.index,
            };
            cache.k.store_pass(1, &st.qkv, pass);
            cache.v.store_pass(2, &st.qkv, pass);
            let scale = 1.0 / (dk as f32).sqrt();
            let (qkv, cache) = (&st.qkv, &*cache);
            let attend_row = |r: usize, out: &mut [f32], scores: &mut [f32]| {
                let ((b, len), j) = (seqs[r / m], r % m);
                let q = &qkv[r * 3 * hd..r * 3 * hd + hd];
                let l = len + j + 1;
                let shape = AttnShape {
                    h,
                    dk,
                    cap,
                    l,
                    scale,
                };
                attend(q, cache, b, shape, out, scores)
            };
            let (att, scores) = (&mut st.att[..rows * hd], &mut st.scores[..rows * h * cap]);
            if rows > 1 && attended * h * dk >= 1 << 16 {
                att.par_chunks_mut(hd)
                    .zip(scores.par_chunks_mut(h * cap))
                    .enumerate()
                    .for_each(|(r, (o, s))| attend_row(r, o, s));
            } else {
                att.chunks_mut(hd)
                    .zip(scores.chunks_mut(h * cap))
                    .enumerate()
                    .for_each(|(r, (o, s))| attend_row(r, o, s));
            }
            self.linear(&st.att, rows, blk.out, &mut st.tmp);
            add_and_norm(
                &mut st.x[..rows * d],
                &st.tmp,
                d,
                self.w(blk.ln1.g),
                self.w(blk.ln1.b),
                eps,
            );
            let di = blk.ff1.d_out;
            self.linear(&st.x, rows, blk.ff1, &mut st.ff);
            st.ff[..rows * di].iter_mut().for_each(|v| *v = v.max(0.0));
            self.linear(&st.ff, rows, blk.ff2, &mut st.tmp);
            add_and_norm(
                &mut st.x[..rows * d],
                &st.tmp,
                d,
                self.w(blk.ln2.g),
                self.w(blk.ln2.b),
                eps,
            );
        }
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
