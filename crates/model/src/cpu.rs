//! What this CPU can run, and the means to compile a kernel once per instruction set.
//!
//! A leaf module: it depends on nothing else in the crate, so the f32 kernels
//! ([`crate::kernels`]) and the int8 kernels ([`crate::int8`]) can both dispatch on the same
//! answers without depending on each other. Each answer is computed once and cached, because the
//! hot loops ask on every product.

/// Whether this CPU runs AVX2 + FMA code (checked once).
#[cfg(target_arch = "x86_64")]
pub(crate) fn has_avx2_fma() -> bool {
    use std::sync::OnceLock;
    static HAS: OnceLock<bool> = OnceLock::new();
    *HAS.get_or_init(|| is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"))
}

/// Whether this CPU runs AVX-512 (foundation) code (checked once).
#[cfg(target_arch = "x86_64")]
pub(crate) fn has_avx512() -> bool {
    use std::sync::OnceLock;
    static HAS: OnceLock<bool> = OnceLock::new();
    *HAS.get_or_init(|| has_avx2_fma() && is_x86_feature_detected!("avx512f"))
}

/// Whether this CPU has AVX-512 VNNI byte dot products (checked once).
#[cfg(target_arch = "x86_64")]
pub(crate) fn has_avx512_vnni() -> bool {
    use std::sync::OnceLock;
    static HAS: OnceLock<bool> = OnceLock::new();
    *HAS.get_or_init(|| has_avx512() && is_x86_feature_detected!("avx512vnni"))
}

/// Defines `fn name(args) -> ret` whose body is compiled three times: for AVX-512, for AVX2 +
/// FMA (the best one the CPU has is chosen at run time) and for the baseline target. The body
/// sees a const `FMA: bool` and uses [`madd`] so the fast copies fuse multiply-adds. Everything
/// the body calls must be `#[inline(always)]` to be compiled for the same features.
///
/// A macro rather than a generic function because `#[target_feature]` applies to a function
/// definition: each copy must be a separate item for the compiler to vectorise it differently.
macro_rules! multiversion {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            #[allow(clippy::too_many_arguments)]
            fn inner<const FMA: bool>($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            {
                /// The body compiled for AVX2 + FMA.
                ///
                /// # Safety
                /// The CPU must support AVX2 and FMA ([`has_avx2_fma`](crate::cpu::has_avx2_fma)).
                #[target_feature(enable = "avx2,fma")]
                #[allow(clippy::too_many_arguments)]
                unsafe fn fast($($arg: $ty),*) $(-> $ret)? {
                    inner::<true>($($arg),*)
                }
                /// The body compiled for AVX-512.
                ///
                /// # Safety
                /// The CPU must support AVX-512F, AVX2 and FMA
                /// ([`has_avx512`](crate::cpu::has_avx512)).
                #[target_feature(enable = "avx512f,avx2,fma")]
                #[allow(clippy::too_many_arguments)]
                unsafe fn fast512($($arg: $ty),*) $(-> $ret)? {
                    inner::<true>($($arg),*)
                }
                if $crate::cpu::has_avx512() {
                    // SAFETY: the CPU supports the features `fast512` is compiled for.
                    return unsafe { fast512($($arg),*) };
                }
                if $crate::cpu::has_avx2_fma() {
                    // SAFETY: the CPU supports the features `fast` is compiled for.
                    return unsafe { fast($($arg),*) };
                }
            }
            inner::<false>($($arg),*)
        }
    };
}
pub(crate) use multiversion;

/// `a * b + c`, fused into one instruction in the AVX2 + FMA copy of a kernel (so the fast
/// copies round once where the baseline copy rounds twice: the copies differ in the last bit).
#[inline(always)]
pub(crate) fn madd<const FMA: bool>(a: f32, b: f32, c: f32) -> f32 {
    if FMA { a.mul_add(b, c) } else { a * b + c }
}
