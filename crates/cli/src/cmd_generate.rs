//! `choreo generate MUSIC -o OUT`: a dance for a song with a trained TSMT (the shipped default
//! model unless `--model` names another).
//!
//! Pipeline: `choreo_audio::analyze_file_with` (decode, 44.1 kHz, -23 LUFS, MFCC + delta and
//! beats at 24 fps) -> `choreo_data::prep::Preprocessing` (MFCC standardisation, seed pose) ->
//! `choreo_model::Sampler` (KV-cached autoregressive sampling, all dancers in one batch, joints
//! redrawn where a bone stretches past `--bone-tolerance`) ->
//! tokens decoded to root-relative poses, root height from floor contact, dancers spaced
//! on a grid -> Hodrick-Prescott smoothing (`--smooth`) -> retiming onto the beats
//! (`choreo_data::retime`, unless `--no-beat-sync`) -> `choreo_motion::io::write` (atomic, so an existing OUT is never half-written).

use anyhow::{Context, bail};
use choreo_audio::{FeatureConfig, NormalizeConfig};
use choreo_data::prep::Preprocessing;
use choreo_data::retime::{RetimeParams, beat_sync};
use choreo_model::{BoneConstraint, Checkpoint, GenerateRequest, Precision, Sampler};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Frames per second of the model and of every generated motion.
const FPS: f64 = 24.0;
/// `--bone-tolerance` of `generate`: halves the bone-length drift of the default model's
/// samples (0.129 -> 0.056) and raises Coherence 0.60 -> 0.68 (models/default/README.md).
const DEFAULT_BONE_TOLERANCE: f32 = 0.05;
/// Distance between neighbouring dancers on the floor grid (metres).
const SPACING_M: f32 = 1.5;

/// Generate a dance for a song.
///
/// Reads any audio format (MP3, OGG, FLAC, WAV, ...), detects its beats and tempo, and samples
/// a 24 fps dance on the 17-joint H36M skeleton with the Two-Stream Motion Transformer. Without
/// `--model` it uses the default model shipped with choreo (trained on beat-retimed real
/// mocap; see models/default/README.md). Several dancers are sampled together, each with its
/// own random stream, and written as OUT with `_01`, `_02`, ... before the extension.
///
/// Example: `choreo generate assets/sample-song.flac -o dance.bvh --dancers 4 --seed 7`
#[derive(clap::Args)]
pub struct Args {
    /// The song.
    music: PathBuf,
    /// Output file; its extension picks the format unless --format is given.
    #[arg(short, long)]
    out: PathBuf,
    /// Model folder (config.json, preprocessing.json, weights.safetensors), e.g. an export of
    /// `choreo train` or a run folder.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Dance only the first S seconds of the song.
    #[arg(long)]
    seconds: Option<f64>,
    /// Number of dancers sampled together.
    #[arg(long, default_value_t = 1)]
    dancers: usize,
    /// Seed of all randomness: the same song, model and seed give the same dance.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Sampling temperature: 1.0 samples the model's distribution (the paper's setting), lower
    /// is calmer and smoother. The default 0.7 suits the shipped model, which is still
    /// undertrained (see models/default/README.md: less jitter, better authenticity).
    #[arg(long, default_value_t = 0.7)]
    temperature: f32,
    /// Keep only the k most likely bins per coordinate.
    #[arg(long)]
    top_k: Option<usize>,
    /// Smooth the dance with the Hodrick-Prescott trend of this lambda (the filter the paper's
    /// data pipeline uses). Every coordinate is sampled on its own, so raw samples shake by
    /// about a centimetre from frame to frame; lambda 1 removes that (half gain at 4 Hz) and
    /// keeps the moves. 0 writes the raw samples.
    #[arg(long, default_value_t = 1.0)]
    smooth: f64,
    /// Write the dance as sampled, without retiming it to the beat. By default each dancer's
    /// motion beats (where the movement slows and turns) are pulled onto the nearest music
    /// beats by a time warp (each stretch between two beats plays 0.5x-2x as fast, as in the
    /// training corpus):
    /// the model keeps a steady rhythm of its own but does not yet lock it to the music's
    /// phase by itself (models/default/README.md).
    #[arg(long)]
    no_beat_sync: bool,
    /// Output format (default: from OUT's extension, else bvh).
    #[arg(long, value_enum)]
    format: Option<Format>,
    /// Number format of the sampler. f32 reproduces the trained model exactly; f16 keeps the
    /// weights and the attention cache in half precision (f32 arithmetic), which halves the
    /// memory read per frame, so large models sample up to ~2x faster, at about 1e-3 relative
    /// error in the logits (a different dance for the same seed, of the same quality). int8
    /// quantizes the weights, the activations of the matrix products and the attention cache
    /// (exact integer sums, on AMX or AVX-512 VNNI where the CPU has them), the fastest, at
    /// about 1e-2 relative error in the logits.
    #[arg(long, value_enum, default_value_t = PrecisionArg::F32)]
    precision: PrecisionArg,
    #[command(flatten)]
    bones: BoneArgs,
}

/// The sampler's bone-length constraint, shared by `generate` and `eval`.
#[derive(Clone, Debug, clap::Args)]
pub struct BoneArgs {
    /// Redraw a sampled joint whose bone to its parent is longer or shorter than the model's
    /// reference length (the median over its real seed poses) by more than this fraction.
    /// Each coordinate is sampled on its own, so an unlikely draw can stretch a limb; the
    /// redraws come from the same distributions. 0 turns the constraint off. Default: 0.05 for
    /// `generate`, off for `eval` (which scores the model's own samples unless asked).
    #[arg(long, allow_negative_numbers = true)]
    pub bone_tolerance: Option<f32>,
    /// Redraws of a joint before the draw closest to the reference length is kept.
    #[arg(long, default_value_t = 8)]
    pub bone_redraws: usize,
}

impl BoneArgs {
    /// The constraint for a model's preprocessing, if one was asked for (`default`: the
    /// command's tolerance when none was given).
    pub fn constraint(
        &self,
        prep: &Preprocessing,
        default: f32,
    ) -> anyhow::Result<Option<BoneConstraint>> {
        let tolerance = self.bone_tolerance.unwrap_or(default);
        if tolerance == 0.0 {
            return Ok(None);
        }
        if !(tolerance > 0.0 && tolerance.is_finite()) {
            bail!("--bone-tolerance {tolerance} must be a positive fraction (or 0 for none)");
        }
        let r = prep.bone_reference()?;
        Ok(Some(BoneConstraint {
            bin_values: r.bin_values,
            bones: r.bones,
            lengths: r.lengths,
            tolerance,
            max_redraws: self.bone_redraws,
        }))
    }
}

/// `--precision` values.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum PrecisionArg {
    F32,
    F16,
    Int8,
}

impl From<PrecisionArg> for Precision {
    fn from(p: PrecisionArg) -> Self {
        match p {
            PrecisionArg::F32 => Precision::F32,
            PrecisionArg::F16 => Precision::F16,
            PrecisionArg::Int8 => Precision::Int8,
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Format {
    Bvh,
    Npz,
    Json,
}

impl Format {
    fn ext(self) -> &'static str {
        match self {
            Format::Bvh => "bvh",
            Format::Npz => "npz",
            Format::Json => "json",
        }
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let started = Instant::now();
    if args.dancers == 0 || args.dancers > 1024 {
        bail!(
            "--dancers must be between 1 and 1024 (got {})",
            args.dancers
        );
    }
    if !(args.temperature.is_finite() && args.temperature >= 0.0) {
        bail!(
            "--temperature must be a non-negative number (got {})",
            args.temperature
        );
    }
    if !(args.smooth.is_finite() && args.smooth >= 0.0) {
        bail!(
            "--smooth must be a non-negative number (got {})",
            args.smooth
        );
    }
    if let Some(s) = args.seconds
        && !(s.is_finite() && s > 0.0)
    {
        bail!("--seconds must be positive (got {s})");
    }
    let outputs = output_paths(&args.out, args.format, args.dancers)?;

    let model_dir = match &args.model {
        Some(dir) => dir.clone(),
        None => default_model_dir()?,
    };
    let ck = Checkpoint::load(&model_dir)
        .with_context(|| format!("loading the model {}", model_dir.display()))?;
    let prep = Preprocessing::from_json(&ck.preprocessing)
        .with_context(|| format!("{} was not trained by `choreo train`", model_dir.display()))?;
    let sampler = Sampler::with_precision(&ck, args.precision.into())?;

    let bar = ProgressBar::new(1000);
    bar.set_style(
        ProgressStyle::with_template("{spinner} {msg:12} {bar:30} {percent}% [{elapsed}]")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_message("analysing");
    let analysis = choreo_audio::analyze_file_with(
        &args.music,
        &FeatureConfig::new(FPS),
        &NormalizeConfig::default(),
        &mut |f| bar.set_position((f * 1000.0) as u64),
    )
    .with_context(|| format!("reading the song {}", args.music.display()))?;
    let feats = analysis.features;
    let analysed_s = started.elapsed().as_secs_f64();
    let mut frames = feats.num_frames;
    if let Some(s) = args.seconds {
        frames = frames.min((s * FPS).round() as usize);
    }
    if frames < 2 {
        bail!(
            "{} is too short to dance to ({} frames at 24 fps; at least 2 are needed)",
            args.music.display(),
            frames
        );
    }
    let mfcc26: Vec<[f32; 26]> = (0..frames).map(|k| feats.mfcc26(k)).collect();
    let mut beats = feats.beat_flags();
    beats.resize(frames, false);
    let request = GenerateRequest {
        seed_tokens: prep.seed_tokens(args.seed as usize),
        mfcc: prep.normalise_mfcc(&mfcc26),
        beats,
        frames,
        dancers: args.dancers,
        temperature: args.temperature,
        top_k: args.top_k,
        top_p: None,
        seed: args.seed,
        bones: args.bones.constraint(&prep, DEFAULT_BONE_TOLERANCE)?,
    };
    bar.set_message("dancing");
    bar.set_length(frames as u64);
    bar.set_position(0);
    let sampling = Instant::now();
    let tokens = sampler.generate(&request, &mut |done| bar.set_position(done as u64))?;
    let sampled_s = sampling.elapsed().as_secs_f64();
    bar.set_message("writing");
    let cols = (args.dancers as f64).sqrt().ceil() as usize;
    let (mut anchored, mut found) = (0usize, 0usize);
    for (d, (tok, path)) in tokens.iter().zip(&outputs).enumerate() {
        let (row, col) = (d / cols, d % cols);
        let x = (col as f32 - (cols - 1) as f32 / 2.0) * SPACING_M;
        let z = -(row as f32) * SPACING_M;
        let mut motion = prep.decode(tok, x, z)?;
        if args.smooth > 0.0 {
            motion = choreo_motion::filter::hp_filter_motion(&motion, args.smooth);
        }
        if !args.no_beat_sync {
            let (synced, info) = beat_sync(&motion, &feats.beat_times, &RetimeParams::default())
                .with_context(|| format!("retiming dancer {} to the beat", d + 1))?;
            motion = synced;
            anchored += info.anchored;
            found += info.motion_beats;
        }
        choreo_motion::io::write(path, &motion)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    bar.finish_and_clear();
    for path in &outputs {
        println!("{}", path.display());
    }
    let beat_note = if feats.beat_times.is_empty() {
        "no beats detected (silent or beatless music)".to_string()
    } else {
        format!(
            "{:.1} BPM, {} beats",
            feats.tempo_bpm,
            feats.beat_times.len()
        )
    };
    let beat_note = if args.no_beat_sync {
        beat_note
    } else {
        format!("{beat_note}, {anchored} of {found} motion beats retimed onto them")
    };
    println!(
        "{} dancer{} x {frames} frames at {FPS} fps ({:.1} s), {beat_note}; {:.1} s wall \
         (music {analysed_s:.1} s, sampling {sampled_s:.1} s)",
        args.dancers,
        if args.dancers == 1 { "" } else { "s" },
        frames as f64 / FPS,
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// OUT for one dancer, else OUT's stem with `_01`, `_02`, ...; the extension follows `format`.
fn output_paths(
    out: &Path,
    format: Option<Format>,
    dancers: usize,
) -> anyhow::Result<Vec<PathBuf>> {
    let ext = out
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    let ext = match (format, ext.as_deref()) {
        (Some(f), None) => f.ext().to_string(),
        (Some(f), Some(e)) if e == f.ext() => e.to_string(),
        (Some(f), Some(e)) => bail!(
            "{} has extension .{e} but --format is {}",
            out.display(),
            f.ext()
        ),
        (None, None) => "bvh".to_string(),
        (None, Some(e @ ("bvh" | "npz" | "json"))) => e.to_string(),
        (None, Some(e)) => bail!("cannot write .{e} files: use .bvh, .npz or .json (or --format)",),
    };
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .filter(|s| !s.is_empty())
        .context("the output path has no file name")?;
    let dir = out.parent().unwrap_or(Path::new(""));
    if !dir.as_os_str().is_empty() && !dir.is_dir() {
        bail!("the output folder {} does not exist", dir.display());
    }
    Ok(if dancers == 1 {
        vec![dir.join(format!("{stem}.{ext}"))]
    } else {
        (1..=dancers)
            .map(|d| dir.join(format!("{stem}_{d:02}.{ext}")))
            .collect()
    })
}

/// The default model, compiled into the binary so `choreo generate` works from any folder and
/// any install location (models/default, ~2 MB).
const EMBEDDED: [(&str, &[u8]); 3] = [
    (
        "config.json",
        include_bytes!("../../../models/default/config.json"),
    ),
    (
        "preprocessing.json",
        include_bytes!("../../../models/default/preprocessing.json"),
    ),
    (
        "weights.safetensors",
        include_bytes!("../../../models/default/weights.safetensors"),
    ),
];

/// `$CHOREO_MODEL` when set, else the embedded default model, unpacked once into a folder of the
/// system temp dir named by its content hash (written to a temporary name, then renamed, so a
/// concurrent or interrupted run never sees a partial model).
fn default_model_dir() -> anyhow::Result<PathBuf> {
    if let Some(dir) = std::env::var_os("CHOREO_MODEL") {
        return Ok(PathBuf::from(dir));
    }
    let hash = EMBEDDED
        .iter()
        .fold(0xcbf2_9ce4_8422_2325u64, |h, (_, bytes)| {
            bytes
                .iter()
                .fold(h, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
        });
    let dir = std::env::temp_dir().join(format!("choreo-default-model-{hash:016x}"));
    if dir.join("config.json").is_file() {
        return Ok(dir);
    }
    let tmp = dir.with_extension(format!("tmp-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    for (name, bytes) in EMBEDDED {
        std::fs::write(tmp.join(name), bytes)
            .with_context(|| format!("unpacking the default model into {}", tmp.display()))?;
    }
    if std::fs::rename(&tmp, &dir).is_err() {
        // Another choreo unpacked it first; use theirs.
        let _ = std::fs::remove_dir_all(&tmp);
    }
    if !dir.join("config.json").is_file() {
        bail!("could not unpack the default model into {}", dir.display());
    }
    Ok(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn output_names_follow_format_and_dancers() {
        let one = output_paths(Path::new("dance.bvh"), None, 1).unwrap();
        assert_eq!(one, vec![PathBuf::from("dance.bvh")]);
        let many = output_paths(Path::new("dance"), Some(Format::Npz), 3).unwrap();
        assert_eq!(many[2], PathBuf::from("dance_03.npz"));
        assert!(output_paths(Path::new("dance.bvh"), Some(Format::Json), 1).is_err());
        assert!(output_paths(Path::new("dance.mp4"), None, 1).is_err());
        assert!(output_paths(Path::new("/no/such/folder/dance.bvh"), None, 1).is_err());
    }
}
