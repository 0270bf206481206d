//! Int8 matrix products of the fused engine ([`crate::Precision::Int8`]).
//!
//! Weights are quantized once, symmetrically, with one scale per output column. Activations are
//! quantized at each product, one scale per row, and stored as `u8` (value + 128) because the
//! CPU's byte dot products multiply unsigned by signed bytes; the offset is removed afterwards
//! with each column's weight sum. The products themselves are sums of integers in i32, so they
//! are exact: AMX tiles, AVX-512 VNNI and the portable loop give bit-identical results, and the
//! only error is the rounding to 8 bits.
//!
//! Layout: columns in panels of [`PANEL`]; inside a panel, rows in groups of 4, each group 64
//! columns x 4 bytes (the 4 rows of a column side by side). That is the operand layout of both
//! `vpdpbusd` (a 64-byte load is 16 columns x 4 rows) and an AMX `tdpbusd` B tile (16 rows of
//! 64 bytes at a stride of one group), so one copy of the weights serves every kernel. The
//! inner dimension is padded with zero weights to a multiple of [`KBLOCK`].

use std::cell::RefCell;

use rayon::prelude::*;

use crate::cpu::madd;

/// Columns per panel: 64 columns of i32 sums are four AVX-512 registers (one `vpdpbusd` load
/// covers 16 columns), and four AMX result tiles of 16 columns (two per half panel). Equal to the f32 panels'
/// width in [`crate::kernels`] by the same register arithmetic, but the layouts are separate.
const PANEL: usize = 64;
/// Smallest inner dimension the engine quantizes (see `Engine::new`): with fewer terms the
/// rounding errors of a sum do not average out.
pub(crate) const MIN_INNER: usize = 64;
/// Inner-dimension block of one AMX tile row (64 bytes), and the padding unit of `k`.
const KBLOCK: usize = 64;
/// Bytes of one group of 4 rows of a panel.
const GROUP: usize = 4 * PANEL;
/// Rows of one AMX tile; the batched kernel works on two of them at once.
const TILE_ROWS: usize = 16;
/// Work (multiply-adds) above which a product is split over the threads.
const PARALLEL_WORK: usize = 1 << 21;
/// Activations above which their quantization is split over the threads.
const PARALLEL_QUANTIZE: usize = 1 << 14;

/// A weight matrix `[k, n]` quantized to int8 and packed (see the module docs).
pub(crate) struct QuantMat {
    k: usize,
    n: usize,
    /// `k` rounded up to a multiple of [`KBLOCK`].
    kp: usize,
    /// `n.div_ceil(PANEL)` panels of `kp * PANEL` bytes.
    data: Vec<i8>,
    /// Dequantization scale of each column (padded to whole panels).
    scale: Vec<f32>,
    /// Sum of each column's quantized weights, to remove the activations' +128 offset.
    colsum: Vec<i32>,
}

impl QuantMat {
    /// Quantizes row-major `w` (`[k, n]`, finite).
    pub fn new(w: &[f32], k: usize, n: usize) -> QuantMat {
        let kp = k.div_ceil(KBLOCK) * KBLOCK;
        let panels = n.div_ceil(PANEL);
        let mut data = vec![0i8; panels * kp * PANEL];
        let mut scale = vec![0.0f32; panels * PANEL];
        let mut colsum = vec![0i32; panels * PANEL];
        for c in 0..n {
            let amax = (0..k).fold(0.0f32, |m, i| m.max(w[i * n + c].abs()));
            let s = if amax > 0.0 { amax / 127.0 } else { 1.0 };
            scale[c] = s;
            let (p, cc) = (c / PANEL, c % PANEL);
            for i in 0..k {
                let q = (w[i * n + c] / s).round().clamp(-127.0, 127.0) as i8;
                colsum[c] += i32::from(q);
                data[p * kp * PANEL + (i / 4) * GROUP + cc * 4 + i % 4] = q;
            }
        }
        QuantMat {
            k,
            n,
            kp,
            data,
            scale,
            colsum,
        }
    }

    fn panel(&self, p: usize) -> &[i8] {
        &self.data[p * self.kp * PANEL..(p + 1) * self.kp * PANEL]
    }

    /// The column sums of panel `p` (zero past `n`).
    fn panel_colsum(&self, p: usize) -> &[i32; PANEL] {
        self.colsum[p * PANEL..(p + 1) * PANEL]
            .try_into()
            .expect("colsum holds whole panels")
    }

    /// Adds `row_scale * scale[c] * (acc[i] - 128 colsum[c])`, `c = c0 + i`, to `out[i]` (the
    /// slice of one output row from column `c0`).
    fn dequantize_into(&self, c0: usize, acc: &[i32], row_scale: f32, out: &mut [f32]) {
        let cols = out.len();
        let (s, cs) = (&self.scale[c0..c0 + cols], &self.colsum[c0..c0 + cols]);
        for (((o, &a), &s), &cs) in out.iter_mut().zip(acc).zip(s).zip(cs) {
            *o += row_scale * s * (a - 128 * cs) as f32;
        }
    }
}

thread_local! {
    /// Quantized activations and their row scales, reused across products (no allocation per
    /// decode step once they have grown).
    static SCRATCH: RefCell<(Vec<u8>, Vec<f32>)> = const { RefCell::new((Vec::new(), Vec::new())) };
}

/// `out[m, n] += x[m, k] @ w`, with `w` quantized.
pub(crate) fn matmul_int8(x: &[f32], m: usize, q: &QuantMat, out: &mut [f32]) {
    debug_assert!(x.len() >= m * q.k && out.len() >= m * q.n);
    let batched = amx_batched(m);
    // AMX works on pairs of 16-row tiles, so a batch is read as a multiple of 32 rows. The
    // bytes past each row's k values and the rows past m are never cleared: they meet zero
    // weights or give outputs nobody reads.
    let rows = if batched {
        m.div_ceil(2 * TILE_ROWS) * 2 * TILE_ROWS
    } else {
        m
    };
    SCRATCH.with_borrow_mut(|(xq, scales)| {
        if xq.len() < rows * q.kp {
            xq.resize(rows * q.kp, 128);
        }
        if scales.len() < rows {
            scales.resize(rows, 0.0);
        }
        let (xq, scales) = (&mut xq[..rows * q.kp], &mut scales[..rows]);
        let quantize = |((row, dst), s): ((&[f32], &mut [u8]), &mut f32)| {
            *s = quantize_row(row, dst);
        };
        let x = &x[..m * q.k];
        if m >= 8 && m * q.k >= PARALLEL_QUANTIZE && rayon::current_num_threads() > 1 {
            x.par_chunks_exact(q.k)
                .zip(xq.par_chunks_exact_mut(q.kp))
                .zip(scales.par_iter_mut())
                .for_each(quantize);
        } else {
            x.chunks_exact(q.k)
                .zip(xq.chunks_exact_mut(q.kp))
                .zip(scales.iter_mut())
                .for_each(quantize);
        }
        let out = &mut out[..m * q.n];
        if batched {
            amx::matmul(xq, scales, m, q, out);
        } else {
            rows_matmul(xq, scales, m, q, out);
        }
    });
}

crate::cpu::multiversion! {
    /// Quantizes one row to `u8` (value / scale + 128, in 1..=255, ties rounded up) and
    /// returns the scale.
    fn quantize_row(x: &[f32], dst: &mut [u8]) -> f32 {
        let amax = x.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        if amax == 0.0 || !amax.is_finite() {
            dst[..x.len()].fill(128);
            return if amax == 0.0 { 0.0 } else { f32::NAN };
        }
        let inv = 127.0 / amax;
        // v * inv + 128.5 lies in [1.5, 255.5]: truncating it rounds to nearest, in one
        // vectorised conversion (a rounding call per value cost more than the product).
        for (d, &v) in dst.iter_mut().zip(x) {
            *d = madd::<FMA>(v, inv, 128.5) as u8;
        }
        amax / 127.0
    }
}

/// The product row by row with the one-row kernel, panel-major so a panel is read from memory
/// once for all rows; big products split their panels over the threads.
fn rows_matmul(xq: &[u8], scales: &[f32], m: usize, q: &QuantMat, out: &mut [f32]) {
    let (kp, n) = (q.kp, q.n);
    if m == 1 {
        // One row: output panels are disjoint slices.
        let work = |(p, y): (usize, &mut [f32])| {
            let mut acc = [0i32; PANEL];
            panel_dot(&xq[..kp], q.panel(p), q.panel_colsum(p), &mut acc);
            q.dequantize_into(p * PANEL, &acc, scales[0], y);
        };
        if q.k * n >= PARALLEL_WORK && rayon::current_num_threads() > 1 {
            out.par_chunks_mut(PANEL).enumerate().for_each(work);
        } else {
            out.chunks_mut(PANEL).enumerate().for_each(work);
        }
        return;
    }
    // Several rows: each thread takes a block of rows through every panel.
    let block = |(xq, (scales, out)): (&[u8], (&[f32], &mut [f32]))| {
        let mut acc = [0i32; PANEL];
        for p in 0..n.div_ceil(PANEL) {
            let (c0, c1) = (p * PANEL, ((p + 1) * PANEL).min(n));
            for (r, &s) in scales.iter().enumerate() {
                panel_dot(
                    &xq[r * kp..(r + 1) * kp],
                    q.panel(p),
                    q.panel_colsum(p),
                    &mut acc,
                );
                q.dequantize_into(c0, &acc, s, &mut out[r * n + c0..r * n + c1]);
            }
        }
    };
    let threads = rayon::current_num_threads();
    let (xq, scales) = (&xq[..m * kp], &scales[..m]);
    if m * q.k * n >= PARALLEL_WORK && threads > 1 {
        let rows = m.div_ceil(threads);
        xq.par_chunks(rows * kp)
            .zip(scales.par_chunks(rows).zip(out.par_chunks_mut(rows * n)))
            .for_each(block);
    } else {
        block((xq, (scales, out)));
    }
}

/// The kernel of one-row int8 panel products: the one choice both [`panel_dot`] and
/// `choreo bench` read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum DotKernel {
    /// AVX-512 VNNI `vpdpbusd`.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    Vnni,
    /// AVX2 `vpmaddubsw` + `vpmaddwd` on the signed form.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    Avx2,
    /// NEON `sdot` on the signed form.
    #[cfg_attr(not(target_arch = "aarch64"), allow(dead_code))]
    NeonSdot,
    Portable,
}

impl DotKernel {
    #[inline]
    pub(crate) fn select() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if crate::cpu::has_avx512_vnni() {
                return Self::Vnni;
            }
            if crate::cpu::has_avx2_fma() {
                return Self::Avx2;
            }
        }
        #[cfg(target_arch = "aarch64")]
        if crate::cpu::has_neon_dotprod() {
            return Self::NeonSdot;
        }
        Self::Portable
    }
}

/// Whether a product of `m` rows runs on AMX tiles (else row by row on [`DotKernel`]).
#[inline]
pub(crate) fn amx_batched(m: usize) -> bool {
    m > 1 && crate::cpu::has_amx()
}

/// `acc[c] = sum_i x[i] * panel[i][c]` over one panel (`x`: `kp` offset bytes; `colsum`: the
/// panel's column sums, which the AVX2 and NEON kernels need to undo their signed form).
fn panel_dot(x: &[u8], panel: &[i8], colsum: &[i32; PANEL], acc: &mut [i32; PANEL]) {
    match DotKernel::select() {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has AVX-512F + VNNI; the kernel checks the lengths it reads.
        DotKernel::Vnni => unsafe { panel_dot_vnni(x, panel, acc) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has AVX2; the kernel checks the lengths it reads.
        DotKernel::Avx2 => unsafe { panel_dot_avx2(x, panel, colsum, acc) },
        #[cfg(target_arch = "aarch64")]
        // SAFETY: the CPU has the dot-product extension; the kernel checks the lengths.
        DotKernel::NeonSdot => unsafe { panel_dot_neon(x, panel, colsum, acc) },
        _ => panel_dot_portable(x, panel, acc),
    }
}

/// [`panel_dot`] in plain Rust: the reference the fast kernels must equal bit for bit.
fn panel_dot_portable(x: &[u8], panel: &[i8], acc: &mut [i32; PANEL]) {
    acc.fill(0);
    for (xs, grp) in x.chunks_exact(4).zip(panel.chunks_exact(GROUP)) {
        for (c, w) in grp.chunks_exact(4).enumerate() {
            acc[c] += (0..4)
                .map(|r| i32::from(xs[r]) * i32::from(w[r]))
                .sum::<i32>();
        }
    }
}

/// [`panel_dot`] with `vpdpbusd`: each instruction adds 4 rows x 16 columns; two groups of
/// rows at a time into separate accumulators, so the dependency chains overlap.
///
/// # Safety
/// The CPU must support AVX-512F and AVX-512 VNNI ([`crate::cpu::has_avx512_vnni`]). The
/// lengths are checked here (`x.len() / 4` groups, an even number, all inside `panel`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vnni")]
unsafe fn panel_dot_vnni(x: &[u8], panel: &[i8], acc: &mut [i32; PANEL]) {
    use std::arch::x86_64::*;
    let groups = x.len() / 4;
    assert!(groups.is_multiple_of(2) && panel.len() >= groups * GROUP);
    let mut a = [_mm512_setzero_si512(); 8];
    for g in (0..groups).step_by(2) {
        // SAFETY: groups g and g + 1 are within x (4 bytes each) and within the panel (checked).
        unsafe {
            let x0 = _mm512_set1_epi32(x.as_ptr().add(4 * g).cast::<i32>().read_unaligned());
            let x1 = _mm512_set1_epi32(x.as_ptr().add(4 * g + 4).cast::<i32>().read_unaligned());
            let w0 = panel.as_ptr().add(g * GROUP);
            let w1 = w0.add(GROUP);
            for j in 0..4 {
                a[j] = _mm512_dpbusd_epi32(a[j], x0, _mm512_loadu_si512(w0.add(64 * j).cast()));
                a[4 + j] =
                    _mm512_dpbusd_epi32(a[4 + j], x1, _mm512_loadu_si512(w1.add(64 * j).cast()));
            }
        }
    }
    for j in 0..4 {
        // SAFETY: acc holds 4 x 16 lanes.
        unsafe {
            let sum = _mm512_add_epi32(a[j], a[4 + j]);
            _mm512_storeu_si512(acc.as_mut_ptr().add(16 * j).cast(), sum);
        }
    }
}

/// [`panel_dot`] in AVX2, exact like the others. `vpmaddubsw` multiplies unsigned by signed
/// bytes and saturates its 16-bit pair sums, which `u8` activations up to 255 would overflow.
/// So the kernel works on the signed activations `s = x - 128` (in -127..=127, as the
/// quantizer makes them): `|s|` times the weight with `s`'s sign keeps every pair sum within
/// 2 x 127 x 127, `vpmaddwd` adds the pairs into i32 and `128 colsum` restores `sum x w`.
///
/// # Safety
/// The CPU must support AVX2 ([`crate::cpu::has_avx2_fma`]). The lengths are checked here
/// (`x.len() / 4` groups, all inside `panel`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn panel_dot_avx2(x: &[u8], panel: &[i8], colsum: &[i32; PANEL], acc: &mut [i32; PANEL]) {
    use std::arch::x86_64::*;
    let groups = x.len() / 4;
    assert!(panel.len() >= groups * GROUP);
    let mut a = [_mm256_setzero_si256(); PANEL / 8];
    let (flip, ones) = (_mm256_set1_epi8(-128), _mm256_set1_epi16(1));
    for g in 0..groups {
        // SAFETY: group g's 4 bytes are within x, and its GROUP bytes within the panel.
        unsafe {
            let xb = _mm256_set1_epi32(x.as_ptr().add(4 * g).cast::<i32>().read_unaligned());
            let signed = _mm256_xor_si256(xb, flip);
            let magnitude = _mm256_abs_epi8(signed);
            let w = panel.as_ptr().add(g * GROUP);
            for (j, a) in a.iter_mut().enumerate() {
                let wj = _mm256_loadu_si256(w.add(32 * j).cast());
                let pairs = _mm256_maddubs_epi16(magnitude, _mm256_sign_epi8(wj, signed));
                *a = _mm256_add_epi32(*a, _mm256_madd_epi16(pairs, ones));
            }
        }
    }
    for (j, a) in a.iter().enumerate() {
        // SAFETY: acc and colsum hold 8 x 8 lanes.
        unsafe {
            let cs = _mm256_loadu_si256(colsum.as_ptr().add(8 * j).cast());
            let sum = _mm256_add_epi32(*a, _mm256_slli_epi32::<7>(cs));
            _mm256_storeu_si256(acc.as_mut_ptr().add(8 * j).cast(), sum);
        }
    }
}

/// [`panel_dot`] with the Arm dot-product extension (`sdot`, Apple silicon, Graviton 2 and
/// later): signed by signed bytes, so like the AVX2 kernel it works on `s = x - 128` and adds
/// `128 colsum` back. Each `sdot` adds 4 rows x 4 columns; 16 accumulators hold the panel.
///
/// # Safety
/// The CPU must support `dotprod` ([`crate::cpu::has_neon_dotprod`]). The lengths are checked
/// here (`x.len() / 4` groups, all inside `panel`).
#[cfg(target_arch = "aarch64")]
#[target_feature(enable = "neon,dotprod")]
unsafe fn panel_dot_neon(x: &[u8], panel: &[i8], colsum: &[i32; PANEL], acc: &mut [i32; PANEL]) {
    use std::arch::aarch64::*;
    let groups = x.len() / 4;
    assert!(panel.len() >= groups * GROUP);
    let mut a = [vdupq_n_s32(0); PANEL / 4];
    for g in 0..groups {
        // SAFETY: group g's 4 bytes are within x, and its GROUP bytes within the panel.
        unsafe {
            let x4 = x.as_ptr().add(4 * g).cast::<u32>().read_unaligned() ^ 0x8080_8080;
            let signed = vreinterpretq_s8_u32(vdupq_n_u32(x4));
            let w = panel.as_ptr().add(g * GROUP);
            for (j, a) in a.iter_mut().enumerate() {
                *a = sdot(*a, vld1q_s8(w.add(16 * j)), signed);
            }
        }
    }
    for (j, a) in a.iter().enumerate() {
        // SAFETY: acc and colsum hold 16 x 4 lanes.
        unsafe {
            let cs = vld1q_s32(colsum.as_ptr().add(4 * j));
            vst1q_s32(
                acc.as_mut_ptr().add(4 * j),
                vaddq_s32(*a, vshlq_n_s32::<7>(cs)),
            );
        }
    }
}

/// `acc[i] += sum_j a[4 i + j] b[4 i + j]`: one `sdot` (its intrinsic is not stable in Rust
/// yet, so the instruction is written as inline assembly).
///
/// # Safety
/// The CPU must support `dotprod`.
#[cfg(target_arch = "aarch64")]
#[inline(always)]
unsafe fn sdot(
    acc: std::arch::aarch64::int32x4_t,
    a: std::arch::aarch64::int8x16_t,
    b: std::arch::aarch64::int8x16_t,
) -> std::arch::aarch64::int32x4_t {
    let mut acc = acc;
    // SAFETY: register-only arithmetic; the caller guarantees the extension.
    unsafe {
        std::arch::asm!(
            ".arch_extension dotprod",
            "sdot {acc:v}.4s, {a:v}.16b, {b:v}.16b",
            acc = inout(vreg) acc,
            a = in(vreg) a,
            b = in(vreg) b,
            options(pure, nomem, nostack),
        );
    }
    acc
}

/// Batched products on Intel AMX tiles (`tdpbusd`: a 16 x 64 byte tile times a 64 x 16 byte
/// tile, 16,384 multiply-adds per instruction). Rust has no stable AMX intrinsics, so the
/// instructions are written as inline assembly.
#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
mod amx {
    use std::arch::asm;

    use rayon::prelude::*;

    use super::{GROUP, KBLOCK, PANEL, PARALLEL_WORK, QuantMat, TILE_ROWS};

    /// Tile configuration (palette 1): eight tiles of 16 rows x 64 bytes. Tiles 0-3 accumulate
    /// a 2 x 2 block of i32 results, 4-5 hold activation rows, 6-7 weight columns.
    #[repr(C, align(64))]
    struct Config([u8; 64]);

    fn config() -> Config {
        let mut c = [0u8; 64];
        c[0] = 1;
        for t in 0..8 {
            c[16 + 2 * t] = 64;
            c[48 + t] = TILE_ROWS as u8;
        }
        Config(c)
    }

    /// `out[m, n] += dequantized(xq @ q)`; `xq` holds `m` rounded up to 32 rows of `q.kp`
    /// bytes, `scales` the same number of row scales.
    pub fn matmul(xq: &[u8], scales: &[f32], m: usize, q: &QuantMat, out: &mut [f32]) {
        let block_rows = 2 * TILE_ROWS;
        let blocks = m.div_ceil(block_rows);
        assert!(xq.len() >= blocks * block_rows * q.kp && scales.len() >= blocks * block_rows);
        let n = q.n;
        let run = |(b, out): (usize, &mut [f32])| {
            let r0 = b * block_rows;
            // SAFETY: AMX is available (the caller checked); `block` reads 32 rows of xq from
            // r0 (checked above) and whole panels of q.
            unsafe {
                block(
                    &xq[r0 * q.kp..],
                    &scales[r0..],
                    q,
                    out,
                    (m - r0).min(block_rows),
                )
            };
        };
        let chunk = block_rows * n;
        if blocks > 1 && m * n * q.k >= PARALLEL_WORK && rayon::current_num_threads() > 1 {
            out.par_chunks_mut(chunk).enumerate().for_each(run);
        } else {
            out.chunks_mut(chunk).enumerate().for_each(run);
        }
    }

    /// One block of 32 activation rows (`rows` of them real) against every panel of `q`,
    /// added to `out` (`rows` output rows).
    ///
    /// # Safety
    /// [`crate::cpu::amx_granted`] must have returned true in this process (AMX present and
    /// the tile state granted), and `xq` must hold 32 rows of `q.kp` bytes: the tile loads
    /// read them through raw pointers. `scales` and `out` are indexed with bounds checks.
    unsafe fn block(xq: &[u8], scales: &[f32], q: &QuantMat, out: &mut [f32], rows: usize) {
        let (kp, n) = (q.kp, q.n);
        let cfg = config();
        let mut tile = [[0i32; TILE_ROWS * TILE_ROWS]; 4];
        // SAFETY: the configuration is valid for palette 1; AMX state was granted.
        unsafe { asm!("ldtilecfg [{}]", in(reg) cfg.0.as_ptr(), options(nostack, readonly)) };
        let a0 = xq.as_ptr();
        // SAFETY: the caller guarantees 32 rows of kp bytes.
        let a1 = unsafe { a0.add(TILE_ROWS * kp) };
        for p in 0..n.div_ceil(PANEL) {
            let panel = q.panel(p).as_ptr();
            for half in 0..2 {
                // SAFETY (whole block): every tile load reads 16 rows of 64 bytes: activation
                // rows r0..r0+16 at kb*64 (kp bytes per row), weight groups kb*16..kb*16+16 of
                // the panel at byte 64 * (2 half + j), all inside the buffers; the stores write
                // 16 x 16 i32 into `tile`.
                unsafe {
                    asm!(
                        "tilezero tmm0",
                        "tilezero tmm1",
                        "tilezero tmm2",
                        "tilezero tmm3",
                        options(nomem, nostack)
                    );
                    for kb in 0..kp / KBLOCK {
                        let b0 = panel.add(kb * 16 * GROUP + 64 * 2 * half);
                        asm!(
                            "tileloadd tmm4, [{a0} + {sa}*1]",
                            "tileloadd tmm5, [{a1} + {sa}*1]",
                            "tileloadd tmm6, [{b0} + {sb}*1]",
                            "tileloadd tmm7, [{b1} + {sb}*1]",
                            "tdpbusd tmm0, tmm4, tmm6",
                            "tdpbusd tmm1, tmm4, tmm7",
                            "tdpbusd tmm2, tmm5, tmm6",
                            "tdpbusd tmm3, tmm5, tmm7",
                            a0 = in(reg) a0.add(kb * KBLOCK),
                            a1 = in(reg) a1.add(kb * KBLOCK),
                            b0 = in(reg) b0,
                            b1 = in(reg) b0.add(64),
                            sa = in(reg) kp,
                            sb = in(reg) GROUP,
                            options(nostack, readonly),
                        );
                    }
                    asm!(
                        "tilestored [{t0} + {s}*1], tmm0",
                        "tilestored [{t1} + {s}*1], tmm1",
                        "tilestored [{t2} + {s}*1], tmm2",
                        "tilestored [{t3} + {s}*1], tmm3",
                        t0 = in(reg) tile[0].as_mut_ptr(),
                        t1 = in(reg) tile[1].as_mut_ptr(),
                        t2 = in(reg) tile[2].as_mut_ptr(),
                        t3 = in(reg) tile[3].as_mut_ptr(),
                        s = in(reg) 4 * TILE_ROWS,
                        options(nostack),
                    );
                }
                // Tile 2 i + j: rows 16 i.., columns 16 (2 half + j).. of the panel.
                for (t, res) in tile.iter().enumerate() {
                    let (i, j) = (t / 2, t % 2);
                    let c0 = p * PANEL + TILE_ROWS * (2 * half + j);
                    if c0 >= n {
                        continue;
                    }
                    let cols = (n - c0).min(TILE_ROWS);
                    for r in 0..TILE_ROWS.min(rows.saturating_sub(i * TILE_ROWS)) {
                        let row = i * TILE_ROWS + r;
                        let acc = &res[r * TILE_ROWS..r * TILE_ROWS + cols];
                        let o = &mut out[row * n + c0..row * n + c0 + cols];
                        q.dequantize_into(c0, acc, scales[row], o);
                    }
                }
            }
        }
        // SAFETY: releases this thread's tile state (configured above).
        unsafe { asm!("tilerelease", options(nomem, nostack)) };
    }

    /// The i32 sums of `xq` (32 rows) against panel `p`, by AMX: for the tests.
    #[cfg(test)]
    pub fn panel_sums(xq: &[u8], q: &QuantMat, p: usize) -> Vec<[i32; PANEL]> {
        // Scale 1 and a zero offset make `block`'s output the raw sums (as f32, exact below
        // 2^24), through the same code path.
        let ones = QuantMat {
            k: q.k,
            n: PANEL,
            kp: q.kp,
            data: q.panel(p).to_vec(),
            scale: vec![1.0; PANEL],
            colsum: vec![0; PANEL],
        };
        let mut out = vec![0.0f32; 2 * TILE_ROWS * PANEL];
        // SAFETY: tests call this only where `cpu::amx_granted()`; xq holds 32 rows of kp bytes.
        unsafe { block(xq, &[1.0; 2 * TILE_ROWS], &ones, &mut out, 2 * TILE_ROWS) };
        out.chunks_exact(PANEL)
            .map(|r| std::array::from_fn(|c| r[c] as i32))
            .collect()
    }
}

#[cfg(not(all(target_arch = "x86_64", target_os = "linux")))]
mod amx {
    use super::QuantMat;

    pub fn matmul(_: &[u8], _: &[f32], _: usize, _: &QuantMat, _: &mut [f32]) {
        unreachable!("AMX is never reported available here")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: u64) -> impl FnMut() -> f32 {
        let mut s = seed;
        move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        }
    }

    #[test]
    fn quantized_product_is_close_to_f32() {
        let mut r = lcg(3);
        for &(m, k, n) in &[
            (1, 256, 300),
            (1, 10, 300),
            (3, 100, 70),
            (40, 256, 200),
            (64, 1024, 256),
        ] {
            let w: Vec<f32> = (0..k * n).map(|_| r()).collect();
            let x: Vec<f32> = (0..m * k).map(|_| r() * 3.0).collect();
            let q = QuantMat::new(&w, k, n);
            let mut out = vec![0.5f32; m * n];
            matmul_int8(&x, m, &q, &mut out);
            for i in 0..m {
                for c in 0..n {
                    let exact: f32 = (0..k).map(|j| x[i * k + j] * w[j * n + c]).sum::<f32>() + 0.5;
                    // Both operands round by half a step of 1/127 of their row's or column's
                    // largest value; over k terms the errors average out.
                    let tol = 3.0 * 3.0 * (k as f32).sqrt() / 127.0;
                    let got = out[i * n + c];
                    assert!(
                        (got - exact).abs() <= tol,
                        "({m},{k},{n}) [{i},{c}]: {got} vs {exact}"
                    );
                }
            }
        }
    }

    #[test]
    fn batched_products_equal_row_by_row_products() {
        // With AMX the batch goes through tiles; without it, through the one-row kernel.
        let mut r = lcg(5);
        let (k, n) = (96, 130);
        let w: Vec<f32> = (0..k * n).map(|_| r()).collect();
        let q = QuantMat::new(&w, k, n);
        for m in [2, 31, 33] {
            let x: Vec<f32> = (0..m * k).map(|_| r() * 2.0).collect();
            let mut batched = vec![0.25f32; m * n];
            matmul_int8(&x, m, &q, &mut batched);
            let mut by_rows = vec![0.25f32; m * n];
            let mut xq = vec![128u8; m * q.kp];
            let scales: Vec<f32> = x
                .chunks_exact(k)
                .zip(xq.chunks_exact_mut(q.kp))
                .map(|(row, dst)| quantize_row(row, dst))
                .collect();
            rows_matmul(&xq, &scales, m, &q, &mut by_rows);
            assert_eq!(batched, by_rows, "m = {m}");
        }
    }

    #[test]
    fn zero_rows_give_exactly_the_bias() {
        let w: Vec<f32> = (0..64 * 80).map(|i| (i as f32 * 0.37).sin()).collect();
        let q = QuantMat::new(&w, 64, 80);
        for m in [1, 5] {
            let mut out = vec![2.0f32; m * 80];
            matmul_int8(&vec![0.0; m * 64], m, &q, &mut out);
            assert!(out.iter().all(|&v| v == 2.0));
        }
    }

    #[test]
    fn every_kernel_gives_the_same_integer_sums() {
        let mut r = lcg(11);
        let (k, n) = (200, 100);
        let w: Vec<f32> = (0..k * n).map(|_| r()).collect();
        let q = QuantMat::new(&w, k, n);
        let mut xq = vec![0u8; 2 * TILE_ROWS * q.kp];
        xq.iter_mut().for_each(|b| *b = ((r() + 1.0) * 127.9) as u8);
        for p in 0..n.div_ceil(PANEL) {
            let panel = q.panel(p);
            // Reference straight from the quantized weights, not through the packing.
            let mut reference = vec![[0i32; PANEL]; 2 * TILE_ROWS];
            for (row, out) in reference.iter_mut().enumerate() {
                for (c, o) in out.iter_mut().enumerate() {
                    for i in 0..k {
                        let wq = panel[(i / 4) * GROUP + c * 4 + i % 4];
                        *o += i32::from(xq[row * q.kp + i]) * i32::from(wq);
                    }
                }
            }
            for (row, want) in reference.iter().enumerate() {
                let x = &xq[row * q.kp..(row + 1) * q.kp];
                let mut got = [0i32; PANEL];
                panel_dot_portable(x, panel, &mut got);
                assert_eq!(&got, want, "portable, panel {p} row {row}");
                panel_dot(x, panel, q.panel_colsum(p), &mut got);
                assert_eq!(&got, want, "dispatched one-row kernel, panel {p} row {row}");
                #[cfg(target_arch = "x86_64")]
                if is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU has AVX2.
                    unsafe { panel_dot_avx2(x, panel, q.panel_colsum(p), &mut got) };
                    assert_eq!(&got, want, "AVX2 kernel, panel {p} row {row}");
                }
                #[cfg(target_arch = "aarch64")]
                if std::arch::is_aarch64_feature_detected!("dotprod") {
                    // SAFETY: the CPU has the dot-product extension.
                    unsafe { panel_dot_neon(x, panel, q.panel_colsum(p), &mut got) };
                    assert_eq!(&got, want, "NEON sdot kernel, panel {p} row {row}");
                }
            }
            #[cfg(all(target_arch = "x86_64", target_os = "linux"))]
            if crate::cpu::amx_granted() {
                assert_eq!(amx::panel_sums(&xq, &q, p), reference, "AMX, panel {p}");
            }
        }
    }
}
