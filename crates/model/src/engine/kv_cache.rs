//! The key/value cache of one attention layer, in the engine's number format.
//!
//! Values are stored `[n, heads, capacity, d_head]`, one contiguous row per position, because
//! the attention's weighted sum reads a position's whole row. Keys are stored transposed in
//! blocks of [`KEY_BLOCK`] positions (`[n, heads, capacity / KEY_BLOCK, d_head, KEY_BLOCK]`),
//! because the scores read one dimension of many positions at a time: a query's scores for a
//! whole block come out of `d_head` multiply-adds on full SIMD registers, without a horizontal
//! sum per position. Both are written once per pass by [`KvBuf::store_pass`] and read by
//! [`super::attention`].
//!
//! An f16 cache stores raw half-precision bits; an int8 cache stores one scale per cached row
//! (one head's key or value of one position), since rows differ widely in magnitude.
//! [`AttnShape`] and [`RowScales`] describe one sequence's part of a cache as the attention
//! kernels read it; they live here so the portable and the AVX-512 kernels share them without
//! depending on each other.

use rayon::prelude::*;

use crate::kernels::to_f16;

use super::Precision;

/// A cache buffer in the engine's precision.
pub(super) enum KvBuf {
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
    pub(super) fn new(len: usize, rows: usize, precision: Precision) -> Self {
        match precision {
            Precision::F32 => KvBuf::F32(vec![0.0; len]),
            Precision::F16 => KvBuf::F16(vec![0; len]),
            Precision::Int8 => KvBuf::I8 {
                q: vec![0; len],
                scale: vec![0.0; rows],
            },
        }
    }

    /// Stores the keys (`part` 1) or values (`part` 2) of a pass: row `i * m + j` of `qkv`
    /// (`[seqs * m, 3 h dk]`: queries, keys, values) becomes position `len + j` of sequence
    /// b, where `(b, len)` is `pass.seqs[i]` and `pass.index[b] == i`. One sequence per task
    /// when there are several.
    pub(super) fn store_pass(&mut self, part: usize, qkv: &[f32], pass: PassShape) {
        let PassShape {
            n,
            h,
            dk,
            cap,
            m,
            seqs,
            index,
        } = pass;
        let per = h * cap * dk;
        let width = 3 * h * dk;
        // The pass's rows and cached length for sequence b, None when b is not in the pass.
        let rows = |b: usize| {
            let i = *index.get(b)? as usize;
            let &(_, len) = seqs.get(i)?;
            Some((&qkv[i * m * width..(i + 1) * m * width], len))
        };
        let parallel = seqs.len() > 1 && seqs.len() * m * h * dk >= 1 << 12;
        let quantize = |v: f32, inv: f32| {
            // Round half away from zero without a libm call per value.
            let r = v * inv;
            (r + 0.5f32.copysign(r)) as i8
        };
        let shape = (h, dk, cap, part);
        match self {
            KvBuf::F32(buf) => {
                let one = |(b, buf): (usize, &mut [f32])| {
                    if let Some((rows, len)) = rows(b) {
                        store_sequence(buf, None, rows, shape, len, |v, _| v)
                    }
                };
                if parallel {
                    buf[..n * per].par_chunks_mut(per).enumerate().for_each(one);
                } else {
                    buf[..n * per].chunks_mut(per).enumerate().for_each(one);
                }
            }
            KvBuf::F16(buf) => {
                let one = |(b, buf): (usize, &mut [u16])| {
                    if let Some((rows, len)) = rows(b) {
                        store_sequence(buf, None, rows, shape, len, |v, _| to_f16(v))
                    }
                };
                if parallel {
                    buf[..n * per].par_chunks_mut(per).enumerate().for_each(one);
                } else {
                    buf[..n * per].chunks_mut(per).enumerate().for_each(one);
                }
            }
            KvBuf::I8 { q, scale } => {
                let one = |(b, (buf, sc)): (usize, (&mut [i8], &mut [f32]))| {
                    if let Some((rows, len)) = rows(b) {
                        store_sequence(buf, Some(sc), rows, shape, len, quantize)
                    }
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

    /// Grows the buffer to `len` values in `rows` rows (more sequences), keeping what it holds.
    pub(super) fn grow(&mut self, len: usize, rows: usize) {
        match self {
            KvBuf::F32(b) => b.resize(len, 0.0),
            KvBuf::F16(b) => b.resize(len, 0),
            KvBuf::I8 { q, scale } => {
                q.resize(len, 0);
                scale.resize(rows, 0.0);
            }
        }
    }
}

/// Marks a sequence that is not in a pass in [`PassShape::index`].
pub(super) const NOT_IN_PASS: u32 = u32::MAX;

/// A pass that adds `m` positions to some of the `n` sequences whose caches hold `cap`
/// positions of `h` heads of width `dk`: `seqs[i] = (b, len)` puts the pass's rows
/// `i * m ..` after the first `len` positions of sequence b, and `index[b]` is that i (or
/// [`NOT_IN_PASS`]).
#[derive(Clone, Copy)]
pub(super) struct PassShape<'a> {
    pub n: usize,
    pub h: usize,
    pub dk: usize,
    pub cap: usize,
    pub m: usize,
    pub seqs: &'a [(usize, usize)],
    pub index: &'a [u32],
}

/// [`KvBuf::store_pass`] for one sequence: its rows of `qkv` into `buf` (`[h, cap, dk]`,
/// keys blocked as [`KvCache`] says) after its first `len` positions, with `convert(value, 127 / row max)`; int8 caches also
/// keep each row's scale in `scales` (`[h, cap]`).
fn store_sequence<T>(
    buf: &mut [T],
    mut scales: Option<&mut [f32]>,
    rows: &[f32],
    (h, dk, cap, part): (usize, usize, usize, usize),
    len: usize,
    convert: impl Fn(f32, f32) -> T,
) {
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
pub(super) const KEY_BLOCK: usize = 16;

/// Per-layer key/value cache: values `[n, heads, capacity, d_head]`, keys `[n, heads,
/// capacity / KEY_BLOCK, d_head, KEY_BLOCK]` (see [`KEY_BLOCK`]).
pub(super) struct KvCache {
    pub k: KvBuf,
    pub v: KvBuf,
}

/// Per-row scales of an int8 cache, `[h, cap]` for one sequence: a cached key or value is
/// its stored int8 row times its scale.
#[derive(Clone, Copy)]
pub(super) struct RowScales<'a> {
    pub k: &'a [f32],
    pub v: &'a [f32],
}

/// Sizes of one sequence's attention: `h` heads of width `dk`, a cache of `cap` positions of
/// which the first `l` are attended, scores scaled by `scale`.
#[derive(Clone, Copy)]
pub(super) struct AttnShape {
    pub h: usize,
    pub dk: usize,
    pub cap: usize,
    pub l: usize,
    pub scale: f32,
}
