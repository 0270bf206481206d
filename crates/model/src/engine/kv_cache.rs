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

    /// Stores the keys (`part` 1) or values (`part` 2) of a pass: row `b * m + j` of `qkv`
    /// (`[n * m, 3 h dk]`: queries, keys, values) becomes position `len + j` of sequence b.
    /// One sequence per task when there are several.
    pub(super) fn store_pass(&mut self, part: usize, qkv: &[f32], pass: PassShape) {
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
pub(super) struct PassShape {
    pub n: usize,
    pub h: usize,
    pub dk: usize,
    pub cap: usize,
    pub m: usize,
    pub len: usize,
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
