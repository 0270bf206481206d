//! Plain-Rust numeric kernels of the fused inference engine: row-major matrix products (the
//! `gemm` crate for batches, a tiled vector-matrix product for one row), LayerNorm over rows and a
//! vectorisable exponential. No allocation: callers own every buffer.

use rayon::prelude::*;

#[cfg(target_arch = "x86_64")]
use crate::cpu::has_avx512;
use crate::cpu::madd;
use crate::cpu::multiversion;

/// Columns per panel of a packed weight matrix: 64 f32 accumulators fit in registers (4 AVX-512
/// or 8 AVX2 registers), so a one-row product reads each weight once and touches `y` once.
pub(crate) const PANEL: usize = 64;

/// A weight matrix `[k, n]` packed for one-row products: column panels of [`PANEL`] columns,
/// each stored as `k` contiguous rows of `PANEL` values (the last panel zero-padded), so a panel
/// streams through memory in order. Row-major f32 is kept too for the batched products.
pub(crate) enum Packed {
    F32(Vec<f32>),
    /// IEEE half precision (raw bits): half the bytes to read.
    F16(Vec<u16>),
    /// Int8 with a scale per column, in its own layout (see [`crate::int8`]); used by batched
    /// products too.
    Int8(crate::int8::QuantMat),
}

impl Packed {
    /// Packs row-major `w` (`[k, n]`), in half precision if `half`.
    pub fn new(w: &[f32], k: usize, n: usize, half: bool) -> Packed {
        let panels = n.div_ceil(PANEL);
        let mut out = vec![0.0f32; panels * k * PANEL];
        for p in 0..panels {
            let (c0, c1) = (p * PANEL, ((p + 1) * PANEL).min(n));
            for i in 0..k {
                let dst = (p * k + i) * PANEL;
                out[dst..dst + c1 - c0].copy_from_slice(&w[i * n + c0..i * n + c1]);
            }
        }
        if half {
            Packed::F16(out.iter().map(|&v| to_f16(v)).collect())
        } else {
            Packed::F32(out)
        }
    }
}

/// A weight matrix `[k, n]`, row-major, with its packed copy when the engine has one.
#[derive(Clone, Copy)]
pub(crate) struct Mat<'a> {
    pub f32: &'a [f32],
    pub packed: Option<&'a Packed>,
}

impl<'a> From<&'a [f32]> for Mat<'a> {
    fn from(w: &'a [f32]) -> Self {
        Mat {
            f32: w,
            packed: None,
        }
    }
}

/// IEEE half-precision bits of `v`, rounded to nearest (finite `v` beyond +-65504 become
/// infinite: callers check the range first).
pub(crate) fn to_f16(v: f32) -> u16 {
    half::f16::from_f32(v).to_bits()
}

/// Half-precision bits to f32, exact for finite values, without a branch so the loops that
/// call it vectorise: shifting the exponent and mantissa into f32 position and multiplying by
/// 2^112 re-biases the exponent (15 -> 127), subnormals included. Never called on inf/NaN.
#[inline(always)]
pub(crate) fn from_f16(h: u16) -> f32 {
    const REBIAS: f32 = f32::from_bits((127 + 112) << 23);
    let magnitude = f32::from_bits(((h & 0x7fff) as u32) << 13) * REBIAS;
    f32::from_bits(magnitude.to_bits() | (((h & 0x8000) as u32) << 16))
}

/// An element of a cache or weight buffer: f32, f16 stored as raw bits, or int8.
pub(crate) trait Lane: Copy + Send + Sync {
    fn get(self) -> f32;
}

impl Lane for f32 {
    #[inline(always)]
    fn get(self) -> f32 {
        self
    }
}

impl Lane for u16 {
    #[inline(always)]
    fn get(self) -> f32 {
        from_f16(self)
    }
}

impl Lane for i8 {
    /// The quantized value; its scale is applied by the caller.
    #[inline(always)]
    fn get(self) -> f32 {
        f32::from(self)
    }
}

/// Work (multiply-adds) below which splitting over threads costs more than it saves.
const PARALLEL_WORK: usize = 1 << 17;
/// Output columns per tile of the one-row product (a 4 KiB accumulator stays in L1).
const TILE: usize = 1024;

/// `out[m, n] (+)= x[m, k] @ w[k, n] (+ bias[n])`, all row-major. With `accumulate` the product
/// is added to `out` (bias is then added too if given).
#[allow(clippy::too_many_arguments)]
pub(crate) fn matmul<'a>(
    x: &[f32],
    m: usize,
    k: usize,
    w: impl Into<Mat<'a>>,
    n: usize,
    bias: Option<&[f32]>,
    out: &mut [f32],
    accumulate: bool,
) {
    let Mat { f32: w, packed } = w.into();
    debug_assert!(x.len() >= m * k && w.len() >= k * n && out.len() >= m * n);
    let out = &mut out[..m * n];
    if !accumulate {
        match bias {
            Some(b) => out
                .chunks_exact_mut(n)
                .for_each(|r| r.copy_from_slice(&b[..n])),
            None => out.fill(0.0),
        }
    } else if let Some(b) = bias {
        out.chunks_exact_mut(n)
            .for_each(|r| r.iter_mut().zip(b).for_each(|(o, b)| *o += b));
    }
    if let Some(Packed::Int8(q)) = packed {
        crate::int8::matmul_int8(x, m, q, out);
        return;
    }
    if m == 1 {
        match packed {
            Some(Packed::F32(p)) => vecmat_packed(&x[..k], p, out, panel_f32),
            Some(Packed::F16(p)) => vecmat_packed(&x[..k], p, out, panel_f16),
            Some(Packed::Int8(_)) | None => vecmat(&x[..k], w, n, out),
        }
        return;
    }
    let parallelism = if m * n * k >= PARALLEL_WORK {
        gemm::Parallelism::Rayon(0)
    } else {
        gemm::Parallelism::None
    };
    // SAFETY: the slices hold at least m*k, k*n and m*n elements (checked above in debug, and
    // guaranteed by every caller's buffer sizes); strides describe dense row-major matrices.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            out.as_mut_ptr(),
            1,
            n as isize,
            true,
            x.as_ptr(),
            1,
            k as isize,
            w.as_ptr(),
            1,
            n as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        );
    }
}

/// `out[n] += x[k] @ w[k, n]`, tiled over output columns. Large products are split into one
/// balanced column block per thread: a single row is bound by reading `w`, and every core adds
/// memory bandwidth.
fn vecmat(x: &[f32], w: &[f32], n: usize, out: &mut [f32]) {
    let threads = rayon::current_num_threads();
    if x.len() * n >= PARALLEL_WORK && threads > 1 && n >= 16 * threads {
        // Blocks of a multiple of 8 columns keep SIMD lanes full.
        let block = n.div_ceil(threads).div_ceil(8) * 8;
        out.par_chunks_mut(block)
            .enumerate()
            .for_each(|(b, y)| vecmat_block(x, w, n, b * block, y));
    } else {
        vecmat_block(x, w, n, 0, out);
    }
}

/// Columns `c0 .. c0 + y.len()` of `y += x @ w`, in tiles of at most [`TILE`] columns.
fn vecmat_block(x: &[f32], w: &[f32], n: usize, c0: usize, y: &mut [f32]) {
    for (t, yt) in y.chunks_mut(TILE).enumerate() {
        vecmat_tile(x, w, n, c0 + t * TILE, yt);
    }
}

multiversion! {
    /// Columns `c0 .. c0 + y.len()` of `y += x @ w` (`w`: `[x.len(), n]`). No closures inside:
    /// they would not inherit the fast copy's target features.
    fn vecmat_tile(x: &[f32], w: &[f32], n: usize, c0: usize, y: &mut [f32]) {
        let c1 = c0 + y.len();
        for (i, &xi) in x.iter().enumerate() {
            let row = &w[i * n + c0..i * n + c1];
            for (yj, wj) in y.iter_mut().zip(row) {
                *yj = madd::<FMA>(xi, *wj, *yj);
            }
        }
    }
}

/// Work (multiply-adds) of a packed one-row product above which both cores share it. Waking a
/// pool thread costs tens of microseconds, more than most of a decode step's products take.
const PARALLEL_PACKED: usize = 1 << 21;

/// `out += x @ w` for a [`Packed`] `w` (its panels as `panels`), one panel at a time with
/// `kernel`; products above [`PARALLEL_PACKED`] split their panels over the threads.
fn vecmat_packed<T: Sync>(
    x: &[f32],
    panels: &[T],
    out: &mut [f32],
    kernel: fn(&[f32], &[T], &mut [f32]),
) {
    let span = x.len() * PANEL;
    if x.len() * out.len() >= PARALLEL_PACKED && rayon::current_num_threads() > 1 {
        out.par_chunks_mut(PANEL)
            .zip(panels.par_chunks(span))
            .for_each(|(y, p)| kernel(x, p, y));
    } else {
        for (y, p) in out.chunks_mut(PANEL).zip(panels.chunks(span)) {
            kernel(x, p, y);
        }
    }
}

/// `y += x @ panel`: [`PANEL`] accumulators held in registers over the whole panel.
#[inline(always)]
fn panel_impl<const FMA: bool, T: Lane>(x: &[f32], panel: &[T], y: &mut [f32]) {
    let mut acc = [0.0f32; PANEL];
    for (&xi, row) in x.iter().zip(panel.chunks_exact(PANEL)) {
        for l in 0..PANEL {
            acc[l] = madd::<FMA>(xi, row[l].get(), acc[l]);
        }
    }
    for (o, a) in y.iter_mut().zip(acc) {
        *o += a;
    }
}

multiversion! {
    /// [`panel_impl`] over f32 weights.
    fn panel_f32(x: &[f32], panel: &[f32], y: &mut [f32]) {
        panel_impl::<FMA, f32>(x, panel, y)
    }
}

/// The kernel of one-row f16 panel products: the one choice both [`panel_f16`] and `choreo
/// bench` read. The portable bit-twiddling conversion costs more than the bytes it saves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum F16Kernel {
    /// AVX-512F `vcvtph2ps`.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    Avx512,
    /// AVX2 + FMA + F16C `vcvtph2ps`.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    F16c,
    Portable,
}

impl F16Kernel {
    #[inline]
    pub(crate) fn select() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if has_avx512() {
                return Self::Avx512;
            }
            if crate::cpu::has_avx2_f16c() {
                return Self::F16c;
            }
        }
        Self::Portable
    }
}

/// [`panel_impl`] over half-precision weights, in the [`F16Kernel`] the CPU has (full panels).
fn panel_f16(x: &[f32], panel: &[u16], y: &mut [f32]) {
    // The fast kernels read whole panels.
    #[cfg(target_arch = "x86_64")]
    let full = y.len() == PANEL && panel.len() >= x.len() * PANEL;
    match F16Kernel::select() {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has AVX-512F, and the lengths were checked for the raw loads.
        F16Kernel::Avx512 if full => unsafe { panel_f16_avx512(x, panel, y) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has AVX2, FMA and F16C, and the lengths were checked.
        F16Kernel::F16c if full => unsafe { panel_f16_avx2(x, panel, y) },
        _ => panel_f16_portable(x, panel, y),
    }
}

multiversion! {
    fn panel_f16_portable(x: &[f32], panel: &[u16], y: &mut [f32]) {
        panel_impl::<FMA, u16>(x, panel, y)
    }
}

/// `y += x @ panel` for a full half-precision panel: four 16-lane accumulators, weights
/// widened by `vcvtph2ps`.
///
/// # Safety
/// The CPU must support AVX-512F ([`has_avx512`]); `y.len() == PANEL` and
/// `panel.len() >= x.len() * PANEL`, since every load and store is unchecked.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn panel_f16_avx512(x: &[f32], panel: &[u16], y: &mut [f32]) {
    use std::arch::x86_64::*;
    let mut acc = [_mm512_setzero_ps(); PANEL / 16];
    for (i, &xi) in x.iter().enumerate() {
        let xv = _mm512_set1_ps(xi);
        // SAFETY: row i spans panel[i * PANEL .. (i + 1) * PANEL], within the checked length.
        let row = unsafe { panel.as_ptr().add(i * PANEL) };
        for (j, a) in acc.iter_mut().enumerate() {
            // SAFETY: the 16 values from j * 16 lie inside row i (PANEL = 4 x 16 values).
            let h = unsafe { _mm256_loadu_si256(row.add(j * 16).cast()) };
            *a = _mm512_fmadd_ps(xv, _mm512_cvtph_ps(h), *a);
        }
    }
    for (j, a) in acc.iter().enumerate() {
        // SAFETY: y holds PANEL = 4 x 16 values.
        unsafe {
            let out = y.as_mut_ptr().add(j * 16);
            _mm512_storeu_ps(out, _mm512_add_ps(_mm512_loadu_ps(out), *a));
        }
    }
}

/// [`panel_f16_avx512`] in AVX2: eight 8-lane accumulators, weights widened by F16C's
/// `vcvtph2ps`. The same multiply-adds in the same order, so it equals the AVX-512 kernel.
///
/// # Safety
/// The CPU must support AVX2, FMA and F16C ([`crate::cpu::has_avx2_f16c`]); `y.len() == PANEL`
/// and `panel.len() >= x.len() * PANEL`, since every load and store is unchecked.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,f16c")]
unsafe fn panel_f16_avx2(x: &[f32], panel: &[u16], y: &mut [f32]) {
    use std::arch::x86_64::*;
    let mut acc = [_mm256_setzero_ps(); PANEL / 8];
    for (i, &xi) in x.iter().enumerate() {
        let xv = _mm256_set1_ps(xi);
        // SAFETY: row i spans panel[i * PANEL .. (i + 1) * PANEL], within the checked length.
        let row = unsafe { panel.as_ptr().add(i * PANEL) };
        for (j, a) in acc.iter_mut().enumerate() {
            // SAFETY: the 8 values from j * 8 lie inside row i (PANEL = 8 x 8 values).
            let h = unsafe { _mm_loadu_si128(row.add(j * 8).cast()) };
            *a = _mm256_fmadd_ps(xv, _mm256_cvtph_ps(h), *a);
        }
    }
    for (j, a) in acc.iter().enumerate() {
        // SAFETY: y holds PANEL = 8 x 8 values.
        unsafe {
            let out = y.as_mut_ptr().add(j * 8);
            _mm256_storeu_ps(out, _mm256_add_ps(_mm256_loadu_ps(out), *a));
        }
    }
}

multiversion! {
    /// In-place LayerNorm of each `d`-wide row: `(x - mean) / sqrt(var + eps) * g + b`
    /// (biased variance, as `torch.nn.LayerNorm`).
    pub(crate) fn layer_norm_rows(x: &mut [f32], d: usize, g: &[f32], b: &[f32], eps: f32) {
        for row in x.chunks_exact_mut(d) {
            let mean = row.iter().sum::<f32>() / d as f32;
            let var = row.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / d as f32;
            let inv = 1.0 / (var + eps).sqrt();
            for ((v, g), b) in row.iter_mut().zip(g).zip(b) {
                *v = madd::<FMA>((*v - mean) * inv, *g, *b);
            }
        }
    }
}

/// `e^x` for `x <= 0` (clamped below at -87), relative error below 3e-7: Cody-Waite reduction
/// `x = n ln2 + r` with |r| <= ln2 / 2 (ln2 split in two parts so `r` stays exact), a degree-7
/// Taylor polynomial for `e^r`, and `2^n` built from exponent bits. Branch-free so loops over it
/// vectorise.
#[inline(always)]
pub(crate) fn fast_exp(x: f32) -> f32 {
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    let x = x.max(-87.0);
    let n = (x * std::f32::consts::LOG2_E + 0.5).floor();
    let r = x - n * LN2_HI - n * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0
                    + r * (1.0 / 24.0
                        + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r * (1.0 / 5040.0)))))));
    // 2^n from exponent bits. n + 127 is a whole number in 1..=128, so adding 1.5 * 2^23 puts
    // it in the low mantissa bits exactly; reading them off with integer operations keeps the
    // loop vectorised, where `as i32` (saturating, NaN to 0) compiles to a scalar
    // conversion per lane.
    const MAGIC: f32 = 12_582_912.0;
    let biased = (n + 127.0 + MAGIC).to_bits().wrapping_sub(MAGIC.to_bits());
    p * f32::from_bits(biased << 23)
}

/// Replaces scores by `exp(score - max)` and returns `1 / sum` of them: softmax = each times it.
#[inline(always)]
pub(crate) fn exp_shifted(sc: &mut [f32]) -> f32 {
    let max = sc.iter().fold(f32::NEG_INFINITY, |m, &s| m.max(s));
    let mut sum = 0.0;
    for s in sc.iter_mut() {
        *s = fast_exp(*s - max);
        sum += *s;
    }
    1.0 / sum
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(x: &[f32], m: usize, k: usize, w: &[f32], n: usize) -> Vec<f32> {
        let mut out = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                out[i * n + j] = (0..k).map(|l| x[i * k + l] * w[l * n + j]).sum();
            }
        }
        out
    }

    #[test]
    fn matmul_matches_naive_for_one_and_many_rows() {
        for (m, k, n) in [(1, 300, 2500), (7, 33, 65), (64, 256, 300)] {
            let x: Vec<f32> = (0..m * k)
                .map(|i| ((i * 37 % 101) as f32 - 50.0) / 50.0)
                .collect();
            let w: Vec<f32> = (0..k * n)
                .map(|i| ((i * 53 % 97) as f32 - 48.0) / 48.0)
                .collect();
            let bias: Vec<f32> = (0..n).map(|j| j as f32 * 0.01).collect();
            let mut out = vec![9.0; m * n];
            matmul(&x, m, k, &w[..], n, Some(&bias), &mut out, false);
            let r = naive(&x, m, k, &w, n);
            for i in 0..m * n {
                let want = r[i] + bias[i % n];
                assert!(
                    (out[i] - want).abs() < 1e-3 * (1.0 + want.abs()),
                    "{m}x{k}x{n} at {i}"
                );
            }
            matmul(&x, m, k, &w[..], n, None, &mut out, true);
            for i in 0..m * n {
                let want = 2.0 * r[i] + bias[i % n];
                assert!((out[i] - want).abs() < 1e-3 * (1.0 + want.abs()));
            }
        }
    }

    #[test]
    fn f16_bits_decode_exactly() {
        // Every finite half-precision value, subnormals and both zeros included.
        for h in 0..=u16::MAX {
            let want = half::f16::from_bits(h);
            if !want.is_finite() {
                continue;
            }
            let got = from_f16(h);
            assert_eq!(got.to_bits(), want.to_f32().to_bits(), "bits {h:#06x}");
        }
        assert_eq!(to_f16(1.0), 0x3c00);
        assert_eq!(from_f16(to_f16(-2.5)), -2.5);
    }

    #[test]
    fn packed_one_row_products_match_naive() {
        // 2500 columns: 39 full panels and a partial one.
        let (k, n) = (300, 2500);
        let x: Vec<f32> = (0..k).map(|i| (i as f32 * 0.31).sin()).collect();
        let w: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.017).cos() * 0.1).collect();
        let bias: Vec<f32> = (0..n).map(|j| j as f32 * 0.01).collect();
        let rounded: Vec<f32> = w.iter().map(|&v| from_f16(to_f16(v))).collect();
        let exact = naive(&x, 1, k, &w, n);
        for (half, want) in [(false, exact.clone()), (true, naive(&x, 1, k, &rounded, n))] {
            let packed = Packed::new(&w, k, n, half);
            let mat = Mat {
                f32: &w,
                packed: Some(&packed),
            };
            let mut out = vec![9.0; n];
            matmul(&x, 1, k, mat, n, Some(&bias), &mut out, false);
            for j in 0..n {
                let want = want[j] + bias[j];
                assert!(
                    (out[j] - want).abs() < 1e-4 * (1.0 + want.abs()),
                    "half {half}, column {j}"
                );
            }
            if half {
                // The half copy is really what was read.
                assert!(out.iter().zip(&exact).any(|(a, b)| (a - b).abs() > 1e-5));
            }
        }
    }

    #[test]
    fn half_precision_kernels_agree_bit_for_bit() {
        // The conversions are exact and every kernel fuses the same multiply-adds in the same
        // order, so the F16C and AVX-512 kernels equal the FMA copy of the portable one.
        let k = 200;
        let x: Vec<f32> = (0..k).map(|i| (i as f32 * 0.43).sin()).collect();
        let w: Vec<f32> = (0..k * PANEL).map(|i| (i as f32 * 0.029).cos()).collect();
        let panel: Vec<u16> = w.iter().map(|&v| to_f16(v)).collect();
        let mut dispatched = vec![0.5f32; PANEL];
        panel_f16(&x, &panel, &mut dispatched);
        let mut portable = vec![0.5f32; PANEL];
        panel_f16_portable(&x, &panel, &mut portable);
        #[cfg(target_arch = "x86_64")]
        if crate::cpu::has_avx2_fma() {
            assert_eq!(dispatched, portable);
            if is_x86_feature_detected!("f16c") {
                let mut f16c = vec![0.5f32; PANEL];
                // SAFETY: the CPU has AVX2, FMA and F16C; the buffers are whole panels.
                unsafe { panel_f16_avx2(&x, &panel, &mut f16c) };
                assert_eq!(f16c, portable);
            }
        }
        for (a, b) in dispatched.iter().zip(&portable) {
            assert!((a - b).abs() <= 1e-4 * (1.0 + b.abs()));
        }
    }

    #[test]
    fn fast_exp_is_accurate() {
        let mut worst = 0.0f32;
        for i in 0..=100_000 {
            let x = -80.0 * i as f32 / 100_000.0;
            let rel = (fast_exp(x) - x.exp()).abs() / x.exp();
            worst = worst.max(rel);
        }
        assert!(worst < 5e-7, "{worst}");
        assert!(fast_exp(-1000.0) >= 0.0 && fast_exp(-1000.0) < 1e-37);
    }

    #[test]
    fn layer_norm_normalises() {
        let mut x = vec![1.0, 2.0, 3.0, 4.0, 10.0, 10.0, 10.0, 14.0];
        layer_norm_rows(&mut x, 4, &[1.0; 4], &[0.5; 4], 1e-6);
        for row in x.chunks(4) {
            let mean: f32 = row.iter().sum::<f32>() / 4.0;
            let var: f32 = row.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / 4.0;
            assert!((mean - 0.5).abs() < 1e-5 && (var - 1.0).abs() < 1e-3);
        }
    }
}
