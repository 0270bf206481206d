//! Plain-Rust numeric kernels of the fused inference engine: row-major matrix products (the
//! `gemm` crate for batches, a tiled vector-matrix product for one row), LayerNorm over rows and a
//! vectorisable exponential. No allocation: callers own every buffer.

use rayon::prelude::*;

/// Whether this CPU runs AVX2 + FMA code (checked once).
#[cfg(target_arch = "x86_64")]
pub(crate) fn has_avx2_fma() -> bool {
    use std::sync::OnceLock;
    static HAS: OnceLock<bool> = OnceLock::new();
    *HAS.get_or_init(|| is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"))
}

/// Defines `fn name(args) -> ret` whose body is compiled twice: once for AVX2 + FMA (chosen at
/// run time when the CPU has them) and once for the baseline target. The body sees a const
/// `FMA: bool` and uses [`madd`] so the fast copy fuses multiply-adds. Everything the body calls
/// must be `#[inline(always)]` to be compiled for the same features.
macro_rules! multiversion {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            #[allow(clippy::too_many_arguments)]
            fn inner<const FMA: bool>($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,fma")]
                #[allow(clippy::too_many_arguments)]
                unsafe fn fast($($arg: $ty),*) $(-> $ret)? {
                    inner::<true>($($arg),*)
                }
                if $crate::kernels::has_avx2_fma() {
                    // SAFETY: the CPU supports the features `fast` is compiled for.
                    return unsafe { fast($($arg),*) };
                }
            }
            inner::<false>($($arg),*)
        }
    };
}
pub(crate) use multiversion;

/// `a * b + c`, fused into one instruction in the AVX2 + FMA copy of a kernel.
#[inline(always)]
pub(crate) fn madd<const FMA: bool>(a: f32, b: f32, c: f32) -> f32 {
    if FMA { a.mul_add(b, c) } else { a * b + c }
}

/// Work (multiply-adds) below which splitting over threads costs more than it saves.
const PARALLEL_WORK: usize = 1 << 17;
/// Output columns per tile of the one-row product (a 4 KiB accumulator stays in L1).
const TILE: usize = 1024;

/// `out[m, n] (+)= x[m, k] @ w[k, n] (+ bias[n])`, all row-major. With `accumulate` the product
/// is added to `out` (bias is then added too if given).
#[allow(clippy::too_many_arguments)]
pub(crate) fn matmul(
    x: &[f32],
    m: usize,
    k: usize,
    w: &[f32],
    n: usize,
    bias: Option<&[f32]>,
    out: &mut [f32],
    accumulate: bool,
) {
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
    if m == 1 {
        vecmat(&x[..k], w, n, out);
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

/// Dot product.
#[inline(always)]
pub(crate) fn dot<const FMA: bool>(a: &[f32], b: &[f32]) -> f32 {
    // 32 independent accumulators: the compiler keeps them in four SIMD registers, so four
    // multiply-add chains run at once instead of one chain waiting on each add's latency (the
    // attention scores are dot products of 128-wide rows, where one chain was 4x slower).
    // `chunks_exact` removes the bounds checks that would block vectorisation.
    const W: usize = 32;
    let mut acc = [0.0f32; W];
    let (ca, cb) = (a.chunks_exact(W), b.chunks_exact(W));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..W {
            acc[l] = madd::<FMA>(x[l], y[l], acc[l]);
        }
    }
    for (i, (x, y)) in ra.iter().zip(rb).enumerate() {
        acc[i] = madd::<FMA>(*x, *y, acc[i]);
    }
    // Pairwise reduction of the lanes, also vectorisable.
    let mut half = W / 2;
    while half > 0 {
        for l in 0..half {
            acc[l] += acc[l + half];
        }
        half /= 2;
    }
    acc[0]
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
    let bits = ((n as i32 + 127) as u32) << 23;
    p * f32::from_bits(bits)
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
            matmul(&x, m, k, &w, n, Some(&bias), &mut out, false);
            let r = naive(&x, m, k, &w, n);
            for i in 0..m * n {
                let want = r[i] + bias[i % n];
                assert!(
                    (out[i] - want).abs() < 1e-3 * (1.0 + want.abs()),
                    "{m}x{k}x{n} at {i}"
                );
            }
            matmul(&x, m, k, &w, n, None, &mut out, true);
            for i in 0..m * n {
                let want = 2.0 * r[i] + bias[i % n];
                assert!((out[i] - want).abs() < 1e-3 * (1.0 + want.abs()));
            }
        }
    }

    #[test]
    fn dot_matches_naive_sum_for_every_remainder() {
        for len in [0, 1, 7, 31, 32, 33, 128, 131] {
            let a: Vec<f32> = (0..len).map(|i| (i as f32 * 0.7).sin()).collect();
            let b: Vec<f32> = (0..len).map(|i| (i as f32 * 1.3).cos()).collect();
            let want: f64 = a.iter().zip(&b).map(|(x, y)| *x as f64 * *y as f64).sum();
            for got in [dot::<false>(&a, &b), dot::<true>(&a, &b)] {
                assert!(
                    (got as f64 - want).abs() < 1e-5,
                    "len {len}: {got} vs {want}"
                );
            }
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
