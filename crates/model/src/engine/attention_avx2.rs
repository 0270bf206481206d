//! The AVX2 attention kernels for f16 and int8 caches ([`attend_row`]), chosen by
//! [`super::attention::attend`] where the CPU has AVX2 + FMA + F16C but not AVX-512, and the
//! head width is a multiple of 8. The same operations in the same order as
//! [`super::attention_avx512`], eight lanes per register instead of sixteen, so both kernels give
//! the same bits.
//!
//! Compiled on x86-64 only. Every function here is `unsafe` with `#[target_feature]`: the
//! caller has checked the CPU, and each `# Safety` section says which lengths the raw loads rely
//! on.

use std::arch::x86_64::__m256;

use crate::kernels::exp_shifted;

use super::kv_cache::{AttnShape, KEY_BLOCK, RowScales};

/// Registers per block of [`KEY_BLOCK`] scores.
const HALVES: usize = KEY_BLOCK / 8;

/// A cache element type that AVX2 widens to f32, 8 at a time.
pub(super) trait Widen8: Copy {
    /// The 8 values at `p` as f32.
    ///
    /// # Safety
    /// AVX2 + F16C, and 8 values readable at `p`.
    unsafe fn widen8(p: *const Self) -> __m256;
}

impl Widen8 for u16 {
    /// # Safety
    /// As [`Widen8::widen8`]: AVX2 + F16C, and 8 values readable at `p`.
    #[target_feature(enable = "avx2,f16c")]
    #[inline]
    unsafe fn widen8(p: *const u16) -> __m256 {
        use std::arch::x86_64::*;
        // SAFETY: the caller guarantees 8 readable values.
        unsafe { _mm256_cvtph_ps(_mm_loadu_si128(p.cast())) }
    }
}

impl Widen8 for i8 {
    /// # Safety
    /// As [`Widen8::widen8`]: AVX2, and 8 values readable at `p`.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn widen8(p: *const i8) -> __m256 {
        use std::arch::x86_64::*;
        // SAFETY: the caller guarantees 8 readable values.
        unsafe { _mm256_cvtepi32_ps(_mm256_cvtepi8_epi32(_mm_loadl_epi64(p.cast()))) }
    }
}

/// Attention of one query over an f16 or int8 cache, in AVX2 (see the module docs).
///
/// # Safety
/// The CPU must support AVX2, FMA and F16C ([`crate::cpu::has_avx2_f16c`]). The shapes the
/// raw loads rely on (`dk` a multiple of 8, `cap` of [`KEY_BLOCK`], `l <= cap`, and the slice
/// lengths) are asserted on entry.
#[target_feature(enable = "avx2,fma,f16c")]
pub(super) unsafe fn attend_row<T: Widen8>(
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
        dk.is_multiple_of(8)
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
            // Four partial sums (by d mod 4) for each half of the block, as in AVX-512.
            let mut acc = [[_mm256_setzero_ps(); HALVES]; 4];
            // SAFETY: block blk holds dk rows of 16 keys inside the head's cap * dk values
            // (l <= cap, checked), q has dk values (a multiple of 4), and a whole block of
            // scores (and of key scales) fits in the head's cap.
            unsafe {
                let keys = kc.as_ptr().add(base + blk * dk * KEY_BLOCK);
                for d in (0..dk).step_by(4) {
                    for (u, a) in acc.iter_mut().enumerate() {
                        let qd = _mm256_set1_ps(*qh.get_unchecked(d + u));
                        let row = keys.add((d + u) * KEY_BLOCK);
                        for (half, a) in a.iter_mut().enumerate() {
                            *a = _mm256_fmadd_ps(qd, T::widen8(row.add(8 * half)), *a);
                        }
                    }
                }
                // The half indexes all four partial sums; an iterator over one would hide that.
                #[allow(clippy::needless_range_loop)]
                for half in 0..HALVES {
                    let sum = _mm256_add_ps(
                        _mm256_add_ps(acc[0][half], acc[1][half]),
                        _mm256_add_ps(acc[2][half], acc[3][half]),
                    );
                    let at = blk * KEY_BLOCK + 8 * half;
                    let mut mul = _mm256_set1_ps(scale);
                    if let Some(rs) = scales {
                        let ks = _mm256_loadu_ps(rs.k.as_ptr().add(hh * cap + at));
                        mul = _mm256_mul_ps(mul, ks);
                    }
                    _mm256_storeu_ps(head_scores.as_mut_ptr().add(at), _mm256_mul_ps(sum, mul));
                }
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
        let lanes = dk / 8;
        for c in (0..lanes).step_by(4) {
            // SAFETY: lanes c .. c + w of every row are within the dk-wide rows and within o.
            unsafe {
                match (lanes - c).min(4) {
                    1 => weighted_values::<T, 1>(sc, inv, values, dk, 8 * c, o),
                    2 => weighted_values::<T, 2>(sc, inv, values, dk, 8 * c, o),
                    3 => weighted_values::<T, 3>(sc, inv, values, dk, 8 * c, o),
                    _ => weighted_values::<T, 4>(sc, inv, values, dk, 8 * c, o),
                }
            }
        }
    }
}

/// `o[c0 .. c0 + 8 L] = inv * sum_j p[j] v[j][c0 ..]` over value rows of width `dk`, with
/// 2 L accumulators in registers (even and odd positions).
///
/// # Safety
/// AVX2 + FMA + F16C; `c0 + 8 L <= dk`, `o.len() >= c0 + 8 L`, `values.len() >= p.len() * dk`.
#[target_feature(enable = "avx2,fma,f16c")]
#[inline]
unsafe fn weighted_values<T: Widen8, const L: usize>(
    p: &[f32],
    inv: f32,
    values: &[T],
    dk: usize,
    c0: usize,
    o: &mut [f32],
) {
    use std::arch::x86_64::*;
    let mut even = [_mm256_setzero_ps(); L];
    let mut odd = [_mm256_setzero_ps(); L];
    // SAFETY (both loops): the caller guarantees the rows and lanes exist.
    let row = |j: usize, u: usize| unsafe { T::widen8(values.as_ptr().add(j * dk + c0 + 8 * u)) };
    let pairs = p.len() / 2;
    for i in 0..pairs {
        let (pe, po) = (_mm256_set1_ps(p[2 * i]), _mm256_set1_ps(p[2 * i + 1]));
        for u in 0..L {
            even[u] = _mm256_fmadd_ps(pe, row(2 * i, u), even[u]);
            odd[u] = _mm256_fmadd_ps(po, row(2 * i + 1, u), odd[u]);
        }
    }
    if p.len() % 2 == 1 {
        let j = p.len() - 1;
        let pj = _mm256_set1_ps(p[j]);
        for (u, e) in even.iter_mut().enumerate() {
            *e = _mm256_fmadd_ps(pj, row(j, u), *e);
        }
    }
    let scale = _mm256_set1_ps(inv);
    for (u, (e, o2)) in even.iter().zip(&odd).enumerate() {
        let sum = _mm256_mul_ps(_mm256_add_ps(*e, *o2), scale);
        // SAFETY: the caller guarantees o holds these lanes.
        unsafe { _mm256_storeu_ps(o.as_mut_ptr().add(c0 + 8 * u), sum) };
    }
}
