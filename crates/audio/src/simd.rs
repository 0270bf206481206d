//! Runtime dispatch of hot loops to an AVX2 copy.
//!
//! The release build targets baseline x86-64 (SSE2), so LLVM vectorises these loops 4 lanes
//! wide; the AVX2 copy of the same source runs 8 lanes wide. Neither copy uses FMA and the
//! loops fix their own summation order, so both round identically: results never depend on
//! the CPU.

/// Defines `fn $name(args) -> ret` whose body is compiled twice (baseline and AVX2) and picks
/// the AVX2 copy when the CPU has it.
macro_rules! avx2_dispatch {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            fn inner($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                unsafe fn avx2($($arg: $ty),*) $(-> $ret)? {
                    inner($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU supports the feature `avx2` is compiled for.
                    return unsafe { avx2($($arg),*) };
                }
            }
            inner($($arg),*)
        }
    };
}
pub(crate) use avx2_dispatch;

// Inline building blocks for dispatched loops (a dispatch per call would cost more than a
// short dot product).

/// `sum p[i] w[i]` with eight partial sums (vectorised; fixed order).
#[inline(always)]
pub(crate) fn dot_f32(p: &[f32], w: &[f32]) -> f32 {
    let mut lanes = [0f32; 8];
    let (pc, wc) = (p.chunks_exact(8), w.chunks_exact(8));
    let tail: f32 = pc
        .remainder()
        .iter()
        .zip(wc.remainder())
        .map(|(p, w)| p * w)
        .sum();
    for (p, w) in pc.zip(wc) {
        for ((l, p), w) in lanes.iter_mut().zip(p).zip(w) {
            *l += p * w;
        }
    }
    lanes.iter().sum::<f32>() + tail
}

/// `sum p[i] w[i]` in f64 with four partial sums (vectorised; fixed order).
#[inline(always)]
pub(crate) fn dot_f64_f32(p: &[f64], w: &[f32]) -> f64 {
    let mut lanes = [0f64; 4];
    let (pc, wc) = (p.chunks_exact(4), w.chunks_exact(4));
    let tail: f64 = pc
        .remainder()
        .iter()
        .zip(wc.remainder())
        .map(|(p, w)| p * f64::from(*w))
        .sum();
    for (p, w) in pc.zip(wc) {
        for ((l, p), w) in lanes.iter_mut().zip(p).zip(w) {
            *l += p * f64::from(*w);
        }
    }
    lanes.iter().sum::<f64>() + tail
}
