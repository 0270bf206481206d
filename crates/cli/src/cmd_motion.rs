//! `choreo motion info|convert`: inspect and convert motion files (thin over `choreo_motion`).

use std::path::PathBuf;

use anyhow::Context;
use choreo_motion::convert::ConvertOptions;
use choreo_motion::summary::MotionSummary;
use choreo_motion::{Fps, io};

#[derive(clap::Subcommand)]
pub enum Command {
    /// Print a motion file's skeleton, joints, frames, frame rate, duration and bounding box.
    ///
    /// Formats: .bvh, DeepMimic .txt/.json clips, choreo .json, .npy and .npz.
    /// Example: `choreo motion info .data/bvh/01_01.bvh`
    Info(InfoArgs),
    /// Convert between motion formats, optionally retargeting, smoothing and resampling.
    ///
    /// Steps run in the paper's order: read -> retarget (--skeleton h36m) -> Hodrick-Prescott
    /// filter (--hp-lambda) -> cubic resampling (--fps) -> the root path anchored on the feet
    /// (--anchor-feet) -> write. The output format comes from
    /// OUT's extension (.bvh, .json, .npy, .npz, .glb; .vrma and .vmd from an H36M skeleton);
    /// the write is atomic.
    ///
    /// Example (the training-data preparation of the paper):
    /// `choreo motion convert 01_01.bvh 01_01.npz --skeleton h36m --hp-lambda 1 --fps 24`
    ///
    /// Feet that slide in another model's dance: `choreo motion convert dance.npz fixed.npz
    /// --skeleton h36m --anchor-feet`
    Convert(ConvertArgs),
}

#[derive(clap::Args)]
pub struct InfoArgs {
    /// Motion file to inspect.
    pub file: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Also list every joint with its parent and median bone length.
    #[arg(long)]
    pub joints: bool,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SkeletonChoice {
    /// Keep the source skeleton (all its joints).
    Source,
    /// Retarget to the canonical 17-joint Human3.6M layout (what the model uses).
    H36m,
}

#[derive(clap::Args)]
pub struct ConvertArgs {
    /// Input motion file (.bvh, DeepMimic .txt/.json, .json, .npy, .npz).
    pub input: PathBuf,
    /// Output file; its extension picks the format (.bvh, .json, .npy, .npz, .glb, .vrma, .vmd).
    pub output: PathBuf,
    /// Resample to this frame rate with cubic (Catmull-Rom) interpolation; the paper uses 24.
    /// Default: keep the source rate.
    #[arg(long)]
    pub fps: Option<f64>,
    /// Smooth every joint coordinate with a Hodrick-Prescott filter of this lambda before
    /// resampling; the paper uses 1. Default: no smoothing.
    #[arg(long = "hp-lambda")]
    pub hp_lambda: Option<f64>,
    /// Output skeleton.
    #[arg(long, value_enum, default_value = "source")]
    pub skeleton: SkeletonChoice,
    /// Last, move the root along the path the planted feet imply (a foot within 4 cm of the
    /// floor does not slide, so the body moves over it), hold those feet still by inverse
    /// kinematics and keep fast take-offs in the air: what `choreo generate` does to its
    /// dances, for a dance made on one spot by any other tool. Needs `--skeleton h36m` (or an
    /// H36M input). `choreo motion info` prints how fast planted feet slide, before and after.
    #[arg(long)]
    pub anchor_feet: bool,
}

pub fn run(cmd: Command) -> anyhow::Result<()> {
    match cmd {
        Command::Info(args) => info(args),
        Command::Convert(args) => convert(args),
    }
}

fn info(args: InfoArgs) -> anyhow::Result<()> {
    let m = io::read(&args.file).with_context(|| format!("reading {}", args.file.display()))?;
    let summary = MotionSummary::new(&args.file, &m);
    if args.json {
        let v = summary.to_json(args.joints);
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    print!("{summary}");
    if args.joints {
        print!("{}", summary.joint_table());
    }
    Ok(())
}

fn convert(args: ConvertArgs) -> anyhow::Result<()> {
    let fps = args
        .fps
        .map(Fps::new)
        .transpose()
        .map_err(|e| anyhow::anyhow!("--fps: {e}"))?;
    if let Some(l) = args.hp_lambda {
        anyhow::ensure!(
            l.is_finite() && l >= 0.0,
            "--hp-lambda must be finite and >= 0, got {l}"
        );
    }
    let opts = ConvertOptions {
        to_h36m: args.skeleton == SkeletonChoice::H36m,
        hp_lambda: args.hp_lambda,
        fps,
        anchor_feet: args.anchor_feet,
    };
    let bar = indicatif::ProgressBar::new(opts.num_steps() as u64);
    bar.set_style(indicatif::ProgressStyle::with_template(
        "{spinner} [{pos}/{len}] {msg}",
    )?);
    let mut done = 0;
    let report = choreo_motion::convert::convert(&args.input, &args.output, &opts, &mut |step| {
        bar.set_position(done);
        bar.set_message(step.to_string());
        done += 1;
    });
    bar.finish_and_clear();
    println!("{}", report?);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn convert_checks_its_flags_before_reading() {
        let dir = tempfile::tempdir().unwrap();
        let args = |fps, hp_lambda| ConvertArgs {
            input: dir.path().join("missing.bvh"),
            output: dir.path().join("out.npz"),
            fps,
            hp_lambda,
            skeleton: SkeletonChoice::Source,
            anchor_feet: false,
        };
        let err = convert(args(Some(-1.0), None)).unwrap_err();
        assert!(
            format!("{err:#}").starts_with("--fps: frame rate -1 fps is outside 0.5..=1000"),
            "{err:#}"
        );
        let err = convert(args(None, Some(f64::NAN))).unwrap_err();
        assert!(
            format!("{err:#}").starts_with("--hp-lambda must be"),
            "{err:#}"
        );
        let err = convert(args(None, None)).unwrap_err();
        assert!(format!("{err:#}").starts_with("reading "), "{err:#}");
    }
}
