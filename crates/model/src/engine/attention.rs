//! Attention of one new query over a sequence's cached keys and values:
//! `softmax(q k / sqrt(d_head)) v` per head, written once for every cache format.
//!
//! One generic row ([`attend_row_impl`]) serves f32, f16 and int8 caches through [`Lane`] and is
//! compiled per instruction set by [`multiversion!`]; it is the reference. Where the CPU has
//! AVX-512 and the head width is a multiple of 16, f16 and int8 caches go to the hand-written
//! kernels of [`super::attention_avx512`] instead (on AVX2 + F16C with a multiple of 8, to
//! [`super::attention_avx2`]), because the compiler does not turn the portable code's
//! conversions into `vcvtph2ps` / `vpmovsxbd`. [`attend`] is the one place that
//! picks the kernel for a cache, so the decoder never names an ISA.

use crate::cpu::{madd, multiversion};
use crate::kernels::{Lane, exp_shifted};

use super::kv_cache::{AttnShape, KEY_BLOCK, KvBuf, KvCache, RowScales};

/// Attention of sequence `b`'s new query `q` (`[h * dk]`) over its first `shape.l` cached
/// positions in `cache`, into `out` (`[h * dk]`), with `scores` (`[h * cap]`) as scratch.
pub(super) fn attend(
    q: &[f32],
    cache: &KvCache,
    b: usize,
    shape: AttnShape,
    out: &mut [f32],
    scores: &mut [f32],
) {
    let AttnShape { h, dk, cap, .. } = shape;
    let span = b * h * cap * dk..(b + 1) * h * cap * dk;
    let rows = b * h * cap..(b + 1) * h * cap;
    match (&cache.k, &cache.v) {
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

/// The kernel that attends over a half-precision or int8 cache with heads `dk` wide: the
/// one choice both the dispatch below and `choreo bench` read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum CacheKernel {
    /// AVX-512F, for head widths that are a multiple of 16.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    Avx512,
    /// AVX2 + FMA + F16C, for head widths that are a multiple of 8.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    Avx2,
    Portable,
}

impl CacheKernel {
    #[inline]
    pub(crate) fn select(dk: usize) -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if crate::cpu::has_avx512() && dk.is_multiple_of(16) {
                return Self::Avx512;
            }
            if crate::cpu::has_avx2_f16c() && dk.is_multiple_of(8) {
                return Self::Avx2;
            }
        }
        let _ = dk;
        Self::Portable
    }
}

/// [`attend_row_impl`] over a half-precision cache, with the CPU's conversion instruction
/// ([`CacheKernel`]).
fn attend_row_f16(
    q: &[f32],
    kc: &[u16],
    vc: &[u16],
    shape: AttnShape,
    out: &mut [f32],
    scores: &mut [f32],
) {
    match CacheKernel::select(shape.dk) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has AVX-512F; the kernel checks every length it reads.
        CacheKernel::Avx512 => unsafe {
            super::attention_avx512::attend_row(q, kc, vc, None, shape, out, scores)
        },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has AVX2, FMA and F16C; the kernel checks every length it reads.
        CacheKernel::Avx2 => unsafe {
            super::attention_avx2::attend_row(q, kc, vc, None, shape, out, scores)
        },
        _ => attend_row_f16_portable(q, kc, vc, shape, out, scores),
    }
}

/// [`attend_row_impl`] over an int8 cache, in the [`CacheKernel`] the CPU and head width allow.
fn attend_row_i8(
    q: &[f32],
    kc: &[i8],
    vc: &[i8],
    scales: RowScales,
    shape: AttnShape,
    out: &mut [f32],
    scores: &mut [f32],
) {
    match CacheKernel::select(shape.dk) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has AVX-512F; the kernel checks every length it reads.
        CacheKernel::Avx512 => unsafe {
            super::attention_avx512::attend_row(q, kc, vc, Some(scales), shape, out, scores)
        },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has AVX2, FMA and F16C; the kernel checks every length it reads.
        CacheKernel::Avx2 => unsafe {
            super::attention_avx2::attend_row(q, kc, vc, Some(scales), shape, out, scores)
        },
        _ => attend_row_i8_portable(q, kc, vc, scales, shape, out, scores),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::to_f16;

    /// A deterministic cache of `len` values in [-1, 1).
    fn values(len: usize, seed: u64) -> Vec<f32> {
        let mut s = seed;
        (0..len)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
            })
            .collect()
    }

    #[test]
    fn fast_kernels_match_the_portable_row() {
        // Head widths of 8 (AVX2 only), 16 and 40 (AVX2, with a partial group of lanes);
        // lengths that end inside a key block and on one.
        for (h, dk, cap, l) in [(2, 8, 32, 19), (3, 16, 48, 48), (1, 40, 64, 33)] {
            let shape = AttnShape {
                h,
                dk,
                cap,
                l,
                scale: 1.0 / (dk as f32).sqrt(),
            };
            let q: Vec<f32> = values(h * dk, 1).iter().map(|v| v * 2.0).collect();
            let (k, v) = (values(h * cap * dk, 2), values(h * cap * dk, 3));
            let close = |a: &[f32], b: &[f32], what: &str| {
                for (i, (x, y)) in a.iter().zip(b).enumerate() {
                    assert!(
                        (x - y).abs() <= 1e-5,
                        "{what} ({h},{dk},{l}) [{i}]: {x} vs {y}"
                    );
                }
            };
            let (k16, v16): (Vec<u16>, Vec<u16>) = (
                k.iter().map(|&x| to_f16(x)).collect(),
                v.iter().map(|&x| to_f16(x)).collect(),
            );
            let mut sc = vec![0.0; h * cap];
            let (mut want, mut got) = (vec![0.0; h * dk], vec![0.0; h * dk]);
            attend_row_f16_portable(&q, &k16, &v16, shape, &mut want, &mut sc);
            attend_row_f16(&q, &k16, &v16, shape, &mut got, &mut sc);
            close(&got, &want, "f16 dispatched");
            let k8: Vec<i8> = k.iter().map(|&x| (x * 127.0).round() as i8).collect();
            let v8: Vec<i8> = v.iter().map(|&x| (x * 127.0).round() as i8).collect();
            let (ks, vs) = (values(h * cap, 4), values(h * cap, 5));
            let ks: Vec<f32> = ks.iter().map(|s| (s.abs() + 0.5) / 127.0).collect();
            let vs: Vec<f32> = vs.iter().map(|s| (s.abs() + 0.5) / 127.0).collect();
            let scales = RowScales { k: &ks, v: &vs };
            attend_row_i8_portable(&q, &k8, &v8, scales, shape, &mut want, &mut sc);
            attend_row_i8(&q, &k8, &v8, scales, shape, &mut got, &mut sc);
            close(&got, &want, "int8 dispatched");
            #[cfg(target_arch = "x86_64")]
            if crate::cpu::has_avx2_f16c() {
                // SAFETY: the CPU has AVX2, FMA and F16C; dk is a multiple of 8.
                unsafe {
                    super::super::attention_avx2::attend_row(
                        &q, &k16, &v16, None, shape, &mut got, &mut sc,
                    );
                    attend_row_f16_portable(&q, &k16, &v16, shape, &mut want, &mut sc);
                    close(&got, &want, "f16 AVX2");
                    super::super::attention_avx2::attend_row(
                        &q,
                        &k8,
                        &v8,
                        Some(scales),
                        shape,
                        &mut got,
                        &mut sc,
                    );
                    attend_row_i8_portable(&q, &k8, &v8, scales, shape, &mut want, &mut sc);
                    close(&got, &want, "int8 AVX2");
                }
            }
        }
    }
}
