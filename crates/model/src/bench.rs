//! Sampling benchmarks behind `choreo bench model`: speed for one dancer and for a batch, and
//! the peak resident memory of each phase (the training step is timed by `choreo_train::bench`).
//! They print figures; no test times them.
//!
//! Peak memory is Linux's `VmHWM` from `/proc/self/status`, reset before each phase by writing
//! `5` to `/proc/self/clear_refs` (where that is not permitted the figure is the process peak).

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::precision_choice::{PrecisionPolicy, choose};
use crate::{Checkpoint, GenerateRequest, ModelError, Precision, Sampler, TsmtConfig};

/// What to measure.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    /// Model configuration (default: [`TsmtConfig::paper`], the size the paper trains).
    pub config: TsmtConfig,
    /// Frames generated per dancer (960: the first 480 fill the window, the rest slide it).
    pub frames: usize,
    /// Dancers of the batched sampling run (64).
    pub dancers: usize,
    /// Number format of the sampler's weights and KV cache (`Auto`: as `choreo generate`
    /// would choose it).
    pub precision: PrecisionPolicy,
}

impl Default for BenchOptions {
    fn default() -> Self {
        BenchOptions {
            config: TsmtConfig::paper(),
            frames: 960,
            dancers: 64,
            precision: PrecisionPolicy::Auto,
        }
    }
}

/// Measured figures.
#[derive(Clone, Debug)]
pub struct BenchReport {
    /// Scalar parameters of the model.
    pub params: usize,
    /// Milliseconds per generated frame for one dancer, over all generated frames.
    pub one_ms_per_frame: f64,
    /// The same while the context fills (frames up to the window).
    pub one_ms_per_frame_filling: f64,
    /// Peak RSS of the one-dancer phase, MiB.
    pub one_peak_mib: f64,
    /// Dancer-frames per second with `dancers` sampled together.
    pub batch_frames_per_s: f64,
    /// Peak RSS of the batched phase, MiB.
    pub batch_peak_mib: f64,
}

/// Which kernels the products and the attention of `precision` run on this CPU for a model of
/// `cfg`, `dancers` sampled together: read from the selections the dispatch itself makes.
pub fn kernel_paths(cfg: &TsmtConfig, precision: Precision, dancers: usize) -> String {
    use crate::cpu::SimdTier;
    use crate::engine::CacheKernel;
    use crate::int8::{DotKernel, amx_batched};
    use crate::kernels::F16Kernel;
    let fma_copy = match crate::cpu::cpu_report().active {
        SimdTier::Avx512 => "AVX-512 copy",
        SimdTier::Avx2 => "AVX2 + FMA copy",
        SimdTier::Neon => "NEON + FMA copy",
        SimdTier::Portable => "portable copy",
    };
    let heads = |kernel: &dyn Fn(usize) -> &'static str| {
        let (pose, audio) = (cfg.pose.d_head, cfg.audio.d_head);
        if kernel(pose) == kernel(audio) {
            kernel(pose).to_string()
        } else {
            format!("pose heads {}, audio heads {}", kernel(pose), kernel(audio))
        }
    };
    let cache = |dk: usize| match CacheKernel::select(dk) {
        CacheKernel::Avx512 => "AVX-512",
        CacheKernel::Avx2 => "AVX2 + F16C",
        CacheKernel::Portable => "portable",
    };
    let (products, attention) = match precision {
        Precision::F32 => (
            format!("one-row products: f32 panels ({fma_copy})"),
            format!("attention: f32 cache ({fma_copy})"),
        ),
        Precision::F16 => {
            let conv = match F16Kernel::select() {
                F16Kernel::Avx512 => "AVX-512 vcvtph2ps",
                F16Kernel::F16c => "AVX2 F16C vcvtph2ps",
                F16Kernel::Portable => "portable conversion",
            };
            (
                format!("one-row products: f16 panels ({conv})"),
                format!("attention: f16 cache ({})", heads(&cache)),
            )
        }
        Precision::Int8 => {
            let products = if amx_batched(dancers) {
                "products: AMX tdpbusd tiles".to_string()
            } else {
                let row = match DotKernel::select() {
                    DotKernel::Vnni => "AVX-512 VNNI vpdpbusd",
                    DotKernel::Avx2 => "AVX2 vpmaddubsw + vpmaddwd",
                    DotKernel::NeonSdot => "NEON sdot",
                    DotKernel::Portable => "portable i32 loop",
                };
                format!("products: {row}")
            };
            (
                products,
                format!("attention: int8 cache ({})", heads(&cache)),
            )
        }
    };
    let batched = if dancers > 1 && precision != Precision::Int8 {
        "; batched products: gemm crate (f32)"
    } else {
        ""
    };
    format!("{products}{batched}; {attention}")
}

/// User + system CPU seconds of this process (`/proc/self/stat`, 100 ticks/s): less sensitive
/// than wall time to other processes competing for the cores.
pub fn cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = s.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// CPU seconds since `start` (a [`cpu_seconds`] reading); NaN where the platform has none.
pub fn cpu_since(start: Option<f64>) -> f64 {
    match (start, cpu_seconds()) {
        (Some(a), Some(b)) => b - a,
        _ => f64::NAN,
    }
}

/// Starts a new peak-memory phase (Linux; elsewhere the peak stays the process peak).
pub fn reset_peak() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// Peak resident set size (`VmHWM`) in MiB, if the platform reports it.
pub fn peak_rss_mib() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

fn random_request(cfg: &TsmtConfig, frames: usize, dancers: usize) -> GenerateRequest {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    GenerateRequest {
        seed_tokens: (0..cfg.pose_dims)
            .map(|_| rng.random_range(0..cfg.n_bins as u16))
            .collect(),
        mfcc: (0..frames * cfg.mfcc_dims)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect(),
        beats: (0..frames).map(|f| f % 12 == 0).collect(),
        frames,
        dancers,
        temperature: 1.0,
        top_k: None,
        top_p: None,
        seed: 1,
        bones: None,
    }
}

/// Runs the sampling benchmark; `log` receives a line per phase as it finishes.
pub fn run(opts: &BenchOptions, log: &mut dyn FnMut(&str)) -> Result<BenchReport, ModelError> {
    let cfg = &opts.config;
    cfg.validate()?;
    let weights = crate::layout::Layout::new(cfg).init(0);
    let ck = Checkpoint::new(cfg.clone(), serde_json::json!({}), weights)?;
    let params = ck.num_params();
    let cpu = crate::cpu::cpu_report();
    log(&format!(
        "CPU: {} (kernels: {}{})",
        if cpu.features.is_empty() {
            "no SIMD extension the kernels use".to_string()
        } else {
            cpu.features.join(" ")
        },
        cpu.active.name(),
        match &cpu.ignored_env {
            Some(v) => format!("; {}={v:?} not understood, ignored", crate::cpu::SIMD_ENV),
            None if cpu.active < cpu.detected => format!(", capped by {}", crate::cpu::SIMD_ENV),
            None => String::new(),
        }
    ));
    let choice = choose(&ck, opts.precision)?;
    log(&format!(
        "sampling in {:?} ({})",
        choice.precision, choice.reason
    ));
    log(&format!(
        "kernels for one dancer: {}",
        kernel_paths(cfg, choice.precision, 1)
    ));
    let sampler = Sampler::with_precision(&ck, choice.precision)?;

    // One dancer.
    reset_peak();
    let req = random_request(cfg, opts.frames.max(2), 1);
    let window = cfg.window.min(req.frames);
    let c0 = cpu_seconds();
    let t0 = Instant::now();
    let mut t_fill = None;
    sampler.generate(&req, &mut |done| {
        if done == window {
            t_fill = Some(t0.elapsed().as_secs_f64());
        }
    })?;
    let total = t0.elapsed().as_secs_f64();
    let generated = (req.frames - 1) as f64;
    let one_ms_per_frame = total * 1e3 / generated;
    let one_ms_per_frame_filling = t_fill.unwrap_or(total) * 1e3 / (window - 1).max(1) as f64;
    let one_cpu_ms = cpu_since(c0) * 1e3 / generated;
    let one_peak_mib = peak_rss_mib().unwrap_or(f64::NAN);
    log(&format!(
        "one dancer: {one_ms_per_frame:.3} ms/frame over {} frames ({one_ms_per_frame_filling:.3} ms/frame while the {}-frame window fills), {:.0}x real time at 24 fps; CPU {one_cpu_ms:.3} ms/frame; peak {one_peak_mib:.0} MiB",
        req.frames,
        cfg.window,
        1000.0 / 24.0 / one_ms_per_frame
    ));

    // Batched dancers.
    log(&format!(
        "kernels for {} dancers: {}",
        opts.dancers.max(1),
        kernel_paths(cfg, choice.precision, opts.dancers.max(1))
    ));
    reset_peak();
    let req = random_request(cfg, opts.frames.max(2), opts.dancers.max(1));
    let c0 = cpu_seconds();
    let t0 = Instant::now();
    sampler.generate(&req, &mut |_| {})?;
    let dt = t0.elapsed().as_secs_f64();
    let dancer_frames = (req.frames - 1) as f64 * req.dancers as f64;
    let batch_frames_per_s = dancer_frames / dt;
    let batch_cpu_per_s = dancer_frames / cpu_since(c0);
    let batch_peak_mib = peak_rss_mib().unwrap_or(f64::NAN);
    log(&format!(
        "{} dancers: {batch_frames_per_s:.0} frames/s ({:.0} dancers in real time at 24 fps); {batch_cpu_per_s:.0} frames per CPU-second; peak {batch_peak_mib:.0} MiB",
        req.dancers,
        batch_frames_per_s / 24.0
    ));

    Ok(BenchReport {
        params,
        one_ms_per_frame,
        one_ms_per_frame_filling,
        one_peak_mib,
        batch_frames_per_s,
        batch_peak_mib,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernel_paths_name_what_the_dispatch_runs_for_each_head_width() {
        let paper = TsmtConfig::paper();
        let mut odd = paper.clone();
        odd.audio.d_head = 12; // not a multiple of 8: the cache kernels fall back to portable
        let both = kernel_paths(&paper, Precision::Int8, 1);
        let split = kernel_paths(&odd, Precision::Int8, 1);
        match crate::engine::CacheKernel::select(paper.pose.d_head) {
            crate::engine::CacheKernel::Portable => assert_eq!(both, split, "{both}"),
            _ => {
                assert!(
                    !both.contains("portable") && !both.contains("heads"),
                    "{both}"
                );
                assert!(split.contains("audio heads portable"), "{split}");
            }
        }
        let f32_paths = kernel_paths(&paper, Precision::F32, 64);
        assert!(
            f32_paths.contains("f32 cache") && f32_paths.contains("gemm"),
            "{f32_paths}"
        );
    }
}
