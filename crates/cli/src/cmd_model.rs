//! `choreo bench model`: speed and memory of TSMT training and sampling on this machine.

use anyhow::{Context, bail};
use choreo_model::TsmtConfig;
use choreo_model::bench::{BenchOptions, run};

use crate::args::PrecisionArg;

/// Measure TSMT training and sampling speed (paper configuration by default).
///
/// Prints: seconds per training step (forward + backward + Adam) for a batch of windows,
/// milliseconds per generated frame for one dancer with the KV-cached fused sampler (the context
/// grows to the 480-frame window, then slides), frames per second for many dancers sampled
/// together, and the peak resident memory of each phase. Weights are random: speed does not
/// depend on them.
#[derive(clap::Args)]
pub struct BenchArgs {
    /// Model configuration: paper, official or tiny, or a path to a config.json.
    #[arg(long, default_value = "paper")]
    config: String,
    /// Windows per training batch.
    #[arg(long, default_value_t = 32)]
    batch: usize,
    /// Frames per training window.
    #[arg(long, default_value_t = 240)]
    train_frames: usize,
    /// Timed training steps (after one warm-up step).
    #[arg(long, default_value_t = 3)]
    train_steps: usize,
    /// Frames generated per dancer (seed frame included).
    #[arg(long, default_value_t = 960)]
    frames: usize,
    /// Dancers sampled together in the batched run.
    #[arg(long, default_value_t = 64)]
    dancers: usize,
    /// Skip the training measurement (it takes the longest).
    #[arg(long)]
    skip_train: bool,
    /// Number format of the sampler's weights and KV cache (see `choreo generate --help`).
    /// `auto` (the default) picks what `choreo generate` would pick.
    #[arg(long, value_enum, default_value_t = PrecisionArg::Auto)]
    precision: PrecisionArg,
}

pub fn bench(args: BenchArgs) -> anyhow::Result<()> {
    let config: TsmtConfig = match TsmtConfig::preset(&args.config) {
        Some(config) => config,
        None => {
            let path = &args.config;
            let text = std::fs::read_to_string(path).with_context(|| format!("reading {path}"))?;
            serde_json::from_str(&text)
                .with_context(|| format!("parsing {path} as a TSMT config"))?
        }
    };
    if !args.skip_train && !cfg!(feature = "train") {
        bail!("this choreo was built without training; pass --skip-train");
    }
    let opts = BenchOptions {
        config: config.clone(),
        frames: args.frames,
        dancers: args.dancers,
        precision: args.precision.policy(),
    };
    println!(
        "TSMT `{}` ({} threads, {:?} sampler){}",
        args.config,
        std::thread::available_parallelism().map_or(1, |n| n.get()),
        args.precision,
        if cfg!(debug_assertions) {
            ", debug build"
        } else {
            ""
        }
    );
    let report = run(&opts, &mut |line| println!("  {line}"))?;
    #[cfg(feature = "train")]
    if !args.skip_train {
        let train = choreo_train::bench::TrainBenchOptions {
            config,
            train_batch: args.batch,
            train_frames: args.train_frames,
            train_steps: args.train_steps,
        };
        choreo_train::bench::run(&train, &mut |line| println!("  {line}"))?;
    }
    println!("  parameters: {}", report.params);
    Ok(())
}
