//! The AVX-512 attention kernels for f16 and int8 caches ([`attend_row`]), chosen by
//! [`super::attention::attend`] where the CPU has AVX-512F and the head width is a multiple of
//! 16. The operations are those of the portable row, with the cache widened 16 values per
//! instruction and the weighted sum of values kept in registers.
//!
//! Compiled on x86-64 only. Every function here is `unsafe` with `#[target_feature]`: the
//! caller has checked the CPU, and each `# Safety` section says which lengths the raw loads rely
//! on.

use std::arch::x86_64::__m512;

use crate::kernels::exp_shifted;

use super::kv_cache::{AttnShape, KEY_BLOCK, RowScales};

/// A cache element type that AVX-512 widens to f32, 16 at a time.
pub(super) trait Widen: Copy {
    /// The 16 values at `p` as f32.
    ///
    /// # Safety
    /// AVX-512F, and 16 values readable at `p`.
    unsafe fn widen16(p: *const Self) -> __m512;
}

impl Widen for u16 {
    /// # Safety
    /// As [`Widen::widen16`]: AVX-512F, and 16 values readable at `p`.
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn widen16(p: *const u16) -> __m512 {
        use std::arch::x86_64::*;
        // SAFETY: the caller guarantees 16 readable values.
        unsafe { _mm512_cvtph_ps(_mm256_loadu_si256(p.cast())) }
    }
}

impl Widen for i8 {
    /// # Safety
    /// As [`Widen::widen16`]: AVX-512F, and 16 values readable at `p`.
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn widen16(p: *const i8) -> __m512 {
        use std::arch::x86_64::*;
        // SAFETY: the caller guarantees 16 readable values.
        unsafe { _mm512_cvtepi32_ps(_mm512_cvtepi8_epi32(_mm_loadu_si128(p.cast()))) }
    }
}

/// The portable `attend_row_impl` for an f16 or int8 cache in AVX-512: a block of 16 scores
/// per register, the weighted sum of values held in registers across all positions (two
/// interleaved sets, so the chains overlap).
///
/// # Safety
/// The CPU must support AVX-512F ([`crate::cpu::has_avx512`]). The shapes the raw loads rely on
/// (`dk` a multiple of 16, `cap` of [`KEY_BLOCK`], `l <= cap`, and the slice lengths) are
/// asserted on entry.
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn attend_row<T: Widen>(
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
