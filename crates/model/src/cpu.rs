//! What this CPU can run, and the means to compile a kernel once per instruction set.
//!
//! A leaf module: it depends on nothing else in the crate, so the f32 kernels
//! ([`crate::kernels`]) and the int8 kernels ([`crate::int8`]) can both dispatch on the same
//! answers without depending on each other. Each answer is computed once and cached, because the
//! hot loops ask on every product. `CHOREO_SIMD` caps the tier ([`SIMD_ENV`]), so every fast
//! kernel can be checked against the portable one on one machine.

/// The most capable instruction-set tier the kernels may use, in increasing order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum SimdTier {
    /// Plain Rust compiled for the baseline target: the reference every fast kernel equals.
    Portable,
    /// Arm NEON (with the dot-product extension where the CPU has it) on aarch64: every
    /// aarch64 CPU has NEON and fused multiply-adds.
    Neon,
    /// AVX2 + FMA (+ F16C for half precision) on x86-64.
    Avx2,
    /// AVX-512 (with VNNI byte dot products and AMX tiles where the CPU has them).
    Avx512,
}

impl SimdTier {
    /// The name `CHOREO_SIMD` and `choreo bench model` use.
    pub fn name(self) -> &'static str {
        match self {
            SimdTier::Portable => "portable",
            SimdTier::Neon => "neon",
            SimdTier::Avx2 => "avx2",
            SimdTier::Avx512 => "avx512",
        }
    }
}

/// The environment variable that caps the kernels' tier, so tests and benchmarks can run the
/// portable, NEON or AVX2 kernels on a CPU that has more (`portable`, `neon`, `avx2` or
/// `avx512`).
pub const SIMD_ENV: &str = "CHOREO_SIMD";

/// What this CPU offers and what the kernels use (see [`cpu_report`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CpuReport {
    /// The instruction-set extensions the kernels can use that this CPU has, by name.
    pub features: Vec<&'static str>,
    /// The best tier this CPU runs.
    pub detected: SimdTier,
    /// The tier the kernels use: `detected`, or lower where [`SIMD_ENV`] caps it.
    pub active: SimdTier,
    /// `SIMD_ENV`'s value where it was set but not understood (it is then ignored).
    pub ignored_env: Option<String>,
}

/// The CPU's features and the tier in use (computed once; `CHOREO_SIMD` is read then).
pub fn cpu_report() -> &'static CpuReport {
    use std::sync::OnceLock;
    static REPORT: OnceLock<CpuReport> = OnceLock::new();
    REPORT.get_or_init(|| {
        let features = detected_features();
        let has = |f: &str| features.contains(&f);
        let detected = if has("avx512f") && has("avx2") && has("fma") {
            SimdTier::Avx512
        } else if has("avx2") && has("fma") {
            SimdTier::Avx2
        } else if has("neon") {
            SimdTier::Neon
        } else {
            SimdTier::Portable
        };
        let (cap, ignored_env) = match std::env::var(SIMD_ENV) {
            Ok(v) => match v.trim().to_ascii_lowercase().as_str() {
                "portable" | "scalar" => (SimdTier::Portable, None),
                "neon" => (SimdTier::Neon, None),
                "avx2" => (SimdTier::Avx2, None),
                "avx512" | "native" | "" => (SimdTier::Avx512, None),
                _ => (SimdTier::Avx512, Some(v)),
            },
            Err(_) => (SimdTier::Avx512, None),
        };
        CpuReport {
            features,
            detected,
            active: detected.min(cap),
            ignored_env,
        }
    })
}

#[cfg(target_arch = "x86_64")]
fn detected_features() -> Vec<&'static str> {
    let mut f = Vec::new();
    macro_rules! probe {
        ($($name:tt),*) => {
            $(if is_x86_feature_detected!($name) { f.push($name); })*
        };
    }
    probe!("avx2", "fma", "f16c", "avx512f", "avx512vnni", "avxvnni");
    // AMX needs the kernel's permission too: reported where the int8 kernels may use it.
    if amx_granted() {
        f.push("amx-int8");
    }
    f
}

/// Whether the CPU has AMX with int8 and Linux granted this process the tile state (asked
/// once).
#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
pub(crate) fn amx_granted() -> bool {
    use std::sync::OnceLock;
    static HAS: OnceLock<bool> = OnceLock::new();
    *HAS.get_or_init(|| {
        // CPUID leaf 7: EDX bit 24 is AMX-TILE, bit 25 AMX-INT8.
        let leaf = std::arch::x86_64::__cpuid_count(7, 0);
        if leaf.edx & (3 << 24) != 3 << 24 {
            return false;
        }
        const ARCH_REQ_XCOMP_PERM: libc::c_long = 0x1023;
        const XFEATURE_XTILEDATA: libc::c_long = 18;
        // SAFETY: a plain system call with integer arguments.
        unsafe {
            libc::syscall(
                libc::SYS_arch_prctl,
                ARCH_REQ_XCOMP_PERM,
                XFEATURE_XTILEDATA,
            ) == 0
        }
    })
}

/// AMX tiles need Linux's permission; elsewhere they are not used.
#[cfg(all(target_arch = "x86_64", not(target_os = "linux")))]
pub(crate) fn amx_granted() -> bool {
    false
}

#[cfg(target_arch = "aarch64")]
fn detected_features() -> Vec<&'static str> {
    let mut f = vec!["neon"];
    if std::arch::is_aarch64_feature_detected!("dotprod") {
        f.push("dotprod");
    }
    f
}

#[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
fn detected_features() -> Vec<&'static str> {
    Vec::new()
}

/// Whether the kernels may use the Arm dot-product extension (`sdot`).
#[cfg(target_arch = "aarch64")]
pub(crate) fn has_neon_dotprod() -> bool {
    cpu_report().active >= SimdTier::Neon && cpu_report().features.contains(&"dotprod")
}

/// Whether the kernels may run AVX2 + FMA code.
#[cfg(target_arch = "x86_64")]
pub(crate) fn has_avx2_fma() -> bool {
    cpu_report().active >= SimdTier::Avx2
}

/// Whether the kernels may run AVX2 + FMA code with F16C half-precision conversions.
#[cfg(target_arch = "x86_64")]
pub(crate) fn has_avx2_f16c() -> bool {
    has_avx2_fma() && cpu_report().features.contains(&"f16c")
}

/// Whether the kernels may run AVX-512 (foundation) code.
#[cfg(target_arch = "x86_64")]
pub(crate) fn has_avx512() -> bool {
    cpu_report().active >= SimdTier::Avx512
}

/// Whether the kernels may use AVX-512 VNNI byte dot products.
#[cfg(target_arch = "x86_64")]
pub(crate) fn has_avx512_vnni() -> bool {
    has_avx512() && cpu_report().features.contains(&"avx512vnni")
}

/// Whether the kernels may use AMX int8 tiles.
pub(crate) fn has_amx() -> bool {
    cpu_report().active >= SimdTier::Avx512 && cpu_report().features.contains(&"amx-int8")
}

/// Defines `fn name(args) -> ret` whose body is compiled three times: for AVX-512, for AVX2 +
/// FMA (the best one the CPU has is chosen at run time) and for the baseline target (on
/// aarch64 the baseline, NEON, with fused multiply-adds unless `CHOREO_SIMD=portable`). The body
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
            // Every aarch64 CPU fuses multiply-adds (`fmla`) on NEON.
            #[cfg(target_arch = "aarch64")]
            if $crate::cpu::cpu_report().active >= $crate::cpu::SimdTier::Neon {
                return inner::<true>($($arg),*);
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
