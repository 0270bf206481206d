//! `choreo motion info|convert`: inspect and convert motion files (thin over `choreo_motion`).

use std::path::PathBuf;

use anyhow::Context;
use choreo_motion::{Fps, Motion, filter, io, resample, retarget};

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
    /// filter (--hp-lambda) -> cubic resampling (--fps) -> write. The output format comes from
    /// OUT's extension (.bvh, .json, .npy, .npz); the write is atomic.
    ///
    /// Example (the training-data preparation of the paper):
    /// `choreo motion convert 01_01.bvh 01_01.npz --skeleton h36m --hp-lambda 1 --fps 24`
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
    /// Output file; its extension picks the format (.bvh, .json, .npy, .npz).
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
}

pub fn run(cmd: Command) -> anyhow::Result<()> {
    match cmd {
        Command::Info(args) => info(args),
        Command::Convert(args) => convert(args),
    }
}

fn skeleton_label(m: &Motion) -> String {
    if m.skeleton().is_h36m() {
        "H36M 17-joint (canonical)".to_string()
    } else if let Some(t) = retarget::table_for(m.skeleton()) {
        format!("{} (retargetable to H36M)", t.skeleton)
    } else {
        "custom (no H36M retargeting table)".to_string()
    }
}

fn bounding_box(m: &Motion) -> ([f32; 3], [f32; 3]) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in m.positions() {
        for c in 0..3 {
            lo[c] = lo[c].min(p[c]);
            hi[c] = hi[c].max(p[c]);
        }
    }
    (lo, hi)
}

/// The text `info` prints for a motion (without the joint list).
fn summary(file: &std::path::Path, m: &Motion) -> String {
    let (lo, hi) = bounding_box(m);
    format!(
        "file:     {}\nskeleton: {}\njoints:   {}\nframes:   {}\nfps:      {:.3}\nduration: {:.2} s\n\
         bbox:     x {:.3}..{:.3}  y {:.3}..{:.3}  z {:.3}..{:.3} m (y up)\n",
        file.display(),
        skeleton_label(m),
        m.num_joints(),
        m.num_frames(),
        m.fps().get(),
        m.duration_seconds(),
        lo[0],
        hi[0],
        lo[1],
        hi[1],
        lo[2],
        hi[2]
    )
}

fn info(args: InfoArgs) -> anyhow::Result<()> {
    let m = io::read(&args.file).with_context(|| format!("reading {}", args.file.display()))?;
    let (lo, hi) = bounding_box(&m);
    let lengths = retarget::median_bone_lengths(&m);
    let sk = m.skeleton();
    if args.json {
        let joints: Vec<serde_json::Value> = (0..sk.len())
            .map(|j| {
                serde_json::json!({
                    "name": sk.name(j),
                    "parent": sk.parent(j).map(|p| sk.name(p)),
                    "median_bone_length_m": lengths[j],
                })
            })
            .collect();
        let v = serde_json::json!({
            "file": args.file.display().to_string(),
            "skeleton": skeleton_label(&m),
            "joints": sk.len(),
            "frames": m.num_frames(),
            "fps": m.fps().get(),
            "duration_s": m.duration_seconds(),
            "bbox_min_m": lo,
            "bbox_max_m": hi,
            "joint_list": if args.joints { serde_json::Value::from(joints) } else { serde_json::Value::Null },
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    print!("{}", summary(&args.file, &m));
    if args.joints {
        println!(
            "{:>3}  {:<20} {:<20} {:>8}",
            "#", "joint", "parent", "bone m"
        );
        for (j, len) in lengths.iter().enumerate() {
            println!(
                "{j:>3}  {:<20} {:<20} {:>8.3}",
                sk.name(j),
                sk.parent(j).map_or("-", |p| sk.name(p)),
                len
            );
        }
    }
    Ok(())
}

fn convert(args: ConvertArgs) -> anyhow::Result<()> {
    let fps = args
        .fps
        .map(Fps::new)
        .transpose()
        .context("--fps must be a positive number")?;
    if let Some(l) = args.hp_lambda {
        anyhow::ensure!(
            l.is_finite() && l >= 0.0,
            "--hp-lambda must be finite and >= 0, got {l}"
        );
    }
    let steps = 2
        + u64::from(args.skeleton == SkeletonChoice::H36m)
        + u64::from(args.hp_lambda.is_some())
        + u64::from(fps.is_some());
    let bar = indicatif::ProgressBar::new(steps);
    bar.set_style(indicatif::ProgressStyle::with_template(
        "{spinner} [{pos}/{len}] {msg}",
    )?);
    bar.set_message(format!("reading {}", args.input.display()));
    let mut m =
        io::read(&args.input).with_context(|| format!("reading {}", args.input.display()))?;
    bar.inc(1);
    let source = (m.num_joints(), m.num_frames(), m.fps().get());
    if args.skeleton == SkeletonChoice::H36m {
        bar.set_message("retargeting to H36M");
        m = retarget::to_h36m(&m).context("retargeting")?;
        bar.inc(1);
    }
    if let Some(l) = args.hp_lambda {
        bar.set_message(format!("Hodrick-Prescott filter, lambda {l}"));
        m = filter::hp_filter_motion(&m, l);
        bar.inc(1);
    }
    if let Some(f) = fps {
        bar.set_message(format!("resampling to {} fps", f.get()));
        m = resample::resample(&m, f);
        bar.inc(1);
    }
    bar.set_message(format!("writing {}", args.output.display()));
    io::write(&args.output, &m).with_context(|| format!("writing {}", args.output.display()))?;
    bar.inc(1);
    bar.finish_and_clear();
    println!(
        "{} ({} joints, {} frames @ {:.3} fps) -> {} ({} joints, {} frames @ {:.3} fps, {:.2} s)",
        args.input.display(),
        source.0,
        source.1,
        source.2,
        args.output.display(),
        m.num_joints(),
        m.num_frames(),
        m.fps().get(),
        m.duration_seconds()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn info_and_convert_on_cmu_01_01() {
        let input = choreo_testdata::path("bvh/01_01.bvh");
        let m = io::read(&input).unwrap();
        let text = summary(&input, &m);
        for want in [
            "joints:   31\n",
            "frames:   2752\n",
            "fps:      120.000\n",
            "duration: 22.93 s",
            "CMU 31-joint",
        ] {
            assert!(text.contains(want), "{want:?} not in\n{text}");
        }
        let dir = std::env::temp_dir().join(format!("choreo-cli-motion-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let output = dir.join("01_01.npz");
        convert(ConvertArgs {
            input,
            output: output.clone(),
            fps: Some(24.0),
            hp_lambda: Some(1.0),
            skeleton: SkeletonChoice::H36m,
        })
        .unwrap();
        let back = io::read(&output).unwrap();
        assert_eq!((back.num_frames(), back.num_joints()), (551, 17));
        let thigh = retarget::median_bone_lengths(&back)[choreo_motion::h36m::LKNEE];
        assert!((0.37..0.43).contains(&thigh), "thigh {thigh}");
        let bad = convert(ConvertArgs {
            input: output.clone(),
            output: dir.join("x.fbx"),
            fps: Some(-1.0),
            hp_lambda: None,
            skeleton: SkeletonChoice::Source,
        });
        assert!(bad.is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
