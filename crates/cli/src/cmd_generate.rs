//! `choreo generate MUSIC -o OUT`: a dance for a song with a trained TSMT (the shipped default
//! model unless `--model` names another); the pipeline is `choreo::Dancer`.

use anyhow::Context;
use choreo::output::{Format, dancer_paths};
use choreo::{DanceOptions, Dancer, ModelSource};
use choreo_motion::io::WriteOptions;
use choreo_motion::io::bvh_write::BoneNames;
use std::path::PathBuf;
use std::time::Instant;

use crate::args::{BoneArgs, FormatArg, PrecisionArg, RigArg, bar, non_negative, positive};

/// Generate a dance for a song.
///
/// Reads any common audio format (MP3, AAC/M4A, Ogg Vorbis, Opus, WebM, FLAC, WAV, ...),
/// detects its beats and tempo, and samples a 24 fps dance on the 17-joint H36M skeleton with
/// the Two-Stream Motion Transformer. Without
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
    /// Dance only the first S seconds of the song. Only those seconds and 30 s after them are
    /// decoded and analysed (loudness, tempo and beats come from that part), so a short dance
    /// to a long file is quick.
    #[arg(long, value_parser = positive)]
    seconds: Option<f64>,
    /// Number of dancers sampled together.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=1024))]
    dancers: u16,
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
    #[arg(long, default_value_t = 1.0, value_parser = non_negative)]
    smooth: f64,
    /// Write the dance as sampled, without retiming it to the beat. By default each dancer's
    /// motion beats (where the movement slows and turns) are pulled onto the nearest music
    /// beats by a time warp (each stretch between two beats plays 0.5x-2x as fast, as in the
    /// training corpus): the model keeps a steady rhythm of its own but does not yet lock it
    /// to the music's phase by itself (models/default/README.md).
    #[arg(long)]
    no_beat_sync: bool,
    /// Write the sampled joint positions as they are, bones stretching a little from frame to
    /// frame. By default one rigid skeleton is fitted to each dance (every bone at its median
    /// length), so BVH, NPZ and JSON hold the same joints; a BVH is always rigid.
    #[arg(long)]
    no_rigid: bool,
    /// Output format (default: from OUT's extension, else bvh): bvh, glb (skinned glTF), vrma
    /// (VRM avatars), vmd (MikuMikuDance models), npz or json (joint positions).
    #[arg(long, value_enum)]
    format: Option<FormatArg>,
    /// Joint names of a BVH: `choreo` (the H36M names, helpers `<child>__link`) or `mixamo`
    /// (Mixamo's skeleton and `mixamorig:` names, with Spine, Neck and shoulder bones), so
    /// retargeting tools map the dance onto Mixamo characters by name. BVH output only.
    #[arg(long, value_enum, default_value_t = RigArg::Choreo)]
    rig: RigArg,
    /// Number format of the sampler. f32 reproduces the trained model exactly; f16 keeps the
    /// weights and the attention cache in half precision (f32 arithmetic), which halves the
    /// memory read per frame, at about 1e-3 relative error in the logits (a different dance for
    /// the same seed, of the same quality). int8 quantizes the weights, the activations of the
    /// matrix products and the attention cache (exact integer sums, on AMX, AVX-512 VNNI or
    /// AVX2), at about 1e-2 relative error in the logits. Which is fastest depends on the CPU
    /// and the model: `auto` picks by a fixed rule per instruction set (`choreo bench model`
    /// prints it), then checks the pick on a short dance against f32 and falls back to f32
    /// where the model fails the check. The same CPU always gets the same pick, so `--seed`
    /// still reproduces a dance; set CHOREO_SIMD=portable|avx2 to run slower kernels.
    #[arg(long, value_enum, default_value_t = PrecisionArg::Auto)]
    precision: PrecisionArg,
    #[command(flatten)]
    bones: BoneArgs,
    /// Classifier-free music guidance: each frame's logits become u + W * (m - u), with m the
    /// logits with the music and u those without it. 1 samples the model as trained; above 1
    /// the dance follows the music more than the model does by itself (EDGE uses 2), at twice
    /// the sampling cost. It needs a model trained with `music_dropout`, as the shipped model
    /// was. Default: what the model folder's `sampling.json` recommends (3 for the shipped
    /// model, measured in its model card), else 1.
    #[arg(long)]
    music_guidance: Option<f32>,
    /// Beat tracker: `learned` (choreo's beat network; fewer tempo-octave and off-beat errors,
    /// see `choreo audio beats --help`) or `librosa`. The beats feed the model and the retiming
    /// onto the music. Default: the tracker the model was trained with (its
    /// `preprocessing.json`), so the model hears beats placed as in its training corpus.
    #[arg(long, value_enum)]
    beats: Option<crate::cmd_audio::Tracker>,
    /// How each dancer crosses the floor. `anchored`: the root moves by what keeps the planted
    /// feet still (a foot within 4 cm of the floor is planted), and each planted foot is held
    /// on its spot by inverse kinematics on the leg, so the dancer steps, travels and turns
    /// with its feet instead of sliding them; a body that takes off fast enough flies a
    /// parabola under gravity before it lands. `fixed`: every dancer stays on its grid place,
    /// as the model samples it (a standing foot then slides with the body, and no jump leaves
    /// the floor).
    #[arg(long, value_enum, default_value_t = PathArg::Anchored)]
    path: PathArg,
    /// Metres between neighbouring dancers on the floor grid (at least 0.6). Each dancer's
    /// root stays within (spacing - 0.6) / 2 of its place, so no two come closer than 0.6 m.
    #[arg(long, default_value_t = 1.5)]
    spacing: f32,
    /// A stage WIDTHxDEPTH in metres (e.g. 6x4) that every dancer stays on, 0.3 m inside its
    /// edges; the grid shrinks to fit it, and a stage too small for the crowd is an error.
    #[arg(long, value_parser = parse_stage)]
    stage: Option<[f32; 2]>,
    /// Also draw the dance with the song into this file (.mp4, .gif or .png; see `choreo
    /// render --help`, which draws it the same way from the written dance files).
    #[arg(long)]
    preview: Option<PathBuf>,
}

/// `--stage WIDTHxDEPTH`, metres.
fn parse_stage(s: &str) -> Result<[f32; 2], String> {
    let (w, d) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{s}` is not WIDTHxDEPTH in metres (e.g. 6x4)"))?;
    let side = |v: &str| {
        v.trim()
            .parse::<f32>()
            .ok()
            .filter(|v| v.is_finite() && *v > 0.0)
            .ok_or_else(|| format!("`{v}` in `{s}` is not a positive number of metres"))
    };
    Ok([side(w)?, side(d)?])
}

/// `--path`.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum PathArg {
    Anchored,
    Fixed,
}

impl From<PathArg> for choreo::PathMode {
    fn from(p: PathArg) -> Self {
        match p {
            PathArg::Anchored => choreo::PathMode::Anchored,
            PathArg::Fixed => choreo::PathMode::Fixed,
        }
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let started = Instant::now();
    let opts = DanceOptions {
        dancers: usize::from(args.dancers),
        seed: args.seed,
        temperature: args.temperature,
        top_k: args.top_k,
        seconds: args.seconds,
        smooth: args.smooth,
        beat_sync: !args.no_beat_sync,
        rigid: !args.no_rigid,
        bones: args.bones.options(choreo::BoneOptions::default().tolerance),
        music_guidance: args.music_guidance.unwrap_or(1.0),
        path: args.path.into(),
        spacing_m: args.spacing,
        stage: args.stage,
    };
    opts.validate()?;
    let outputs = dancer_paths(&args.out, args.format.map(Format::from), opts.dancers)?;
    let write = WriteOptions {
        bvh_names: args.rig.into(),
    };
    if write.bvh_names != BoneNames::Choreo
        && !outputs
            .iter()
            .all(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("bvh")))
    {
        anyhow::bail!("--rig mixamo names the joints of a BVH; write a .bvh (or leave --rig out)");
    }
    let source = args
        .model
        .clone()
        .map_or(ModelSource::Default, ModelSource::Dir);
    let dancer = Dancer::load(&source, args.precision.policy())?;
    let opts = DanceOptions {
        music_guidance: args
            .music_guidance
            .unwrap_or(dancer.sampling().music_guidance),
        ..opts
    };
    opts.validate()?;

    let bar = bar(
        1000,
        "{spinner} {msg:12} {bar:30} {percent}% [{elapsed}]",
        None,
    );
    bar.set_message("analysing");
    let tracker = args.beats.map_or_else(|| dancer.beat_tracker(), Into::into);
    let song = dancer.analyze_with(&args.music, tracker, args.seconds, &mut |f| {
        bar.set_position((f * 1000.0) as u64)
    })?;
    let analysed_s = started.elapsed().as_secs_f64();
    if song.truncated {
        bar.suspend(|| {
            eprintln!(
                "warning: {} ends mid-stream (truncated?); dancing to the {:.1} s that decoded",
                args.music.display(),
                song.duration_s
            )
        });
    }
    bar.set_message("dancing");
    bar.set_position(0);
    let sampling = Instant::now();
    let dances = dancer
        .dance(&song.features, &opts, &mut |done, frames| {
            bar.set_length(frames as u64);
            bar.set_position(done as u64)
        })
        .with_context(|| format!("dancing to {}", args.music.display()))?;
    let sampled_s = sampling.elapsed().as_secs_f64();
    bar.set_message("writing");
    dances.write_with(&outputs, &write)?;
    bar.finish_and_clear();

    for path in &outputs {
        println!("{}", path.display());
    }
    if let Some(preview) = &args.preview {
        crate::cmd_render::draw(
            &outputs,
            Some(&args.music),
            preview,
            &choreo::preview::PreviewOptions::default(),
        )?;
        println!("{}", preview.display());
    }
    let feats = &song.features;
    // The beats of the danced part (the analysis may reach past it).
    let danced_s = dances.frames as f64 / dancer.fps();
    let beats = feats.beat_times.iter().filter(|&&t| t < danced_s).count();
    let mut beat_note = if beats == 0 {
        "no beats detected (silent or beatless music)".to_string()
    } else {
        let by = match tracker {
            choreo_audio::BeatTracker::Learned => "learned",
            choreo_audio::BeatTracker::Librosa => "librosa",
        };
        format!("{:.1} BPM, {beats} beats ({by} tracker)", feats.tempo_bpm)
    };
    if opts.beat_sync {
        beat_note += &format!(
            ", {} of {} motion beats retimed onto them",
            dances.anchored, dances.motion_beats
        );
    }
    let (n, frames, fps) = (opts.dancers, dances.frames, dancer.fps());
    let guidance = if opts.music_guidance == 1.0 {
        String::new()
    } else {
        format!(", music guidance {}", opts.music_guidance)
    };
    println!(
        "{n} dancer{} x {frames} frames at {fps} fps ({:.1} s), {beat_note}{guidance}; {:.1} s \
         wall (music {analysed_s:.1} s, sampling {sampled_s:.1} s in {:?})",
        if n == 1 { "" } else { "s" },
        frames as f64 / fps,
        started.elapsed().as_secs_f64(),
        dancer.precision().precision
    );
    Ok(())
}
