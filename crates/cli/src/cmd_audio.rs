//! `choreo audio ...` and `choreo bench audio`: thin wrappers over `choreo_audio`.

use std::path::{Path, PathBuf};
use std::process::Command as Process;
use std::time::Instant;

use anyhow::{Context, bail};
use choreo_audio::features::{FeatureConfig, FeatureExtractor};
use choreo_audio::{NormalizeConfig, analyze_file_with, beat_eval, midi, prepare, wav};
use indicatif::{ProgressBar, ProgressStyle};

#[derive(clap::Subcommand)]
pub enum Command {
    /// Codec, sample rate, channels, duration, loudness and tempo of a song.
    ///
    /// Decodes the whole file (any of wav, mp3, flac, ogg, m4a/AAC, aiff, or the audio track of
    /// an mp4/mkv video), measures EBU R128 integrated loudness and true peak on the mono
    /// 44.1 kHz signal, and prints the gain `choreo` applies to reach -23 LUFS.
    Info {
        /// The song.
        file: PathBuf,
    },
    /// Compute the model's music features and write them as .npz.
    ///
    /// Frame k is centred at k/fps seconds (exact, fractional hop). Arrays: mfcc (T,13),
    /// mfcc_delta (T,13), mfcc26 (T,26), onset (T), beat_flags (T), beat_frames, beat_times (s),
    /// fps, tempo_bpm. Load with numpy: `np.load("feats.npz")`.
    Features {
        /// The song.
        file: PathBuf,
        /// Output .npz (written atomically).
        #[arg(short, long)]
        output: PathBuf,
        /// Feature frames per second (the motion frame rate).
        #[arg(long, default_value_t = 24.0)]
        fps: f64,
    },
    /// Track the beats of a song and print their times; optionally write a click track.
    ///
    /// `--click out.wav` writes the normalised song with a short tick on every beat, so you can
    /// hear whether the tracker follows the music.
    Beats {
        /// The song.
        file: PathBuf,
        /// Write the song plus a click on every beat to this WAV file.
        #[arg(long)]
        click: Option<PathBuf>,
        /// Frame rate of the printed beat frames.
        #[arg(long, default_value_t = 24.0)]
        fps: f64,
    },
    /// Beat accuracy on MIDI ground truth: render songs, track beats, score with mir_eval's
    /// F-measure (70 ms), next to librosa's tracker on the same audio (`--librosa`).
    BeatEval {
        /// MIDI files or folders of .mid files.
        #[arg(required = true)]
        midi: Vec<PathBuf>,
        /// SoundFont used to render (e.g. TimGM6mb.sf2).
        #[arg(long)]
        soundfont: PathBuf,
        /// Also run librosa via `python3 tools/oracles/audio_beats.py` (needs librosa, mir_eval).
        #[arg(long)]
        librosa: bool,
        /// Beat tolerance in seconds.
        #[arg(long, default_value_t = 0.07)]
        window: f64,
    },
}

pub fn run(cmd: Command) -> anyhow::Result<()> {
    match cmd {
        Command::Info { file } => info(&file),
        Command::Features { file, output, fps } => features(&file, &output, fps),
        Command::Beats { file, click, fps } => beats(&file, click.as_deref(), fps),
        Command::BeatEval {
            midi,
            soundfont,
            librosa,
            window,
        } => beat_eval_cmd(&midi, &soundfont, librosa, window),
    }
}

fn bar(msg: &str) -> ProgressBar {
    let pb = ProgressBar::new(1000);
    if let Ok(style) = ProgressStyle::with_template("{msg} [{bar:40}] {percent}% ({elapsed})") {
        pb.set_style(style);
    }
    pb.set_message(msg.to_string());
    pb
}

fn analyze(file: &Path, fps: f64) -> anyhow::Result<choreo_audio::FileAnalysis> {
    let pb = bar("analysing");
    let res = analyze_file_with(
        file,
        &FeatureConfig::new(fps),
        &NormalizeConfig::default(),
        &mut |f| pb.set_position((f * 1000.0) as u64),
    );
    pb.finish_and_clear();
    let res = res?;
    if res.truncated {
        eprintln!(
            "warning: {} ends mid-stream (truncated?); analysed the {:.1} s that decoded",
            file.display(),
            res.duration_s
        );
    }
    Ok(res)
}

fn info(file: &Path) -> anyhow::Result<()> {
    let a = analyze(file, 24.0)?;
    let i = &a.info;
    println!("file:        {}", file.display());
    println!("container:   {}", i.container);
    println!("codec:       {}", i.codec);
    println!("sample rate: {} Hz", i.sample_rate);
    println!("channels:    {}", i.channels);
    println!("duration:    {:.3} s", a.duration_s);
    println!(
        "loudness:    {:.2} LUFS integrated, true peak {:.2} dBTP (mono, 44.1 kHz)",
        a.loudness.integrated_lufs,
        a.loudness.true_peak_dbtp()
    );
    println!(
        "gain:        {:+.2} dB to -23 LUFS (true peak <= -2 dBTP)",
        20.0 * a.gain.log10()
    );
    println!(
        "tempo:       {:.2} BPM, {} beats",
        a.features.tempo_bpm,
        a.features.beat_times.len()
    );
    Ok(())
}

fn features(file: &Path, output: &Path, fps: f64) -> anyhow::Result<()> {
    let a = analyze(file, fps)?;
    choreo_audio::export::write_npz(output, &a.features)?;
    println!(
        "{}: {} frames at {fps} fps, {:.2} BPM, {} beats -> {}",
        file.display(),
        a.features.num_frames,
        a.features.tempo_bpm,
        a.features.beat_times.len(),
        output.display()
    );
    Ok(())
}

fn beats(file: &Path, click: Option<&Path>, fps: f64) -> anyhow::Result<()> {
    let a = analyze(file, fps)?;
    let f = &a.features;
    println!(
        "# tempo {:.2} BPM, {} beats",
        f.tempo_bpm,
        f.beat_times.len()
    );
    println!("# time_s\tframe@{fps}fps");
    for (t, k) in f.beat_times.iter().zip(&f.beat_frames) {
        println!("{t:.3}\t{k}");
    }
    if let Some(out) = click {
        let mut audio = prepare(file)?;
        wav::add_clicks(&mut audio, &f.beat_times, 0.3);
        wav::write_wav(out, &audio)?;
        eprintln!("click track written to {}", out.display());
    }
    Ok(())
}

fn workspace_script(name: &str) -> anyhow::Result<PathBuf> {
    let candidates = [
        PathBuf::from("tools/oracles").join(name),
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../tools/oracles")
            .join(name),
    ];
    candidates
        .into_iter()
        .find(|p| p.exists())
        .with_context(|| format!("tools/oracles/{name} not found (run from the choreo checkout)"))
}

/// Runs the Python oracle `tools/oracles/NAME` with the arguments `args` adds; its stdout.
fn run_oracle(name: &str, args: impl FnOnce(&mut Process)) -> anyhow::Result<Vec<u8>> {
    let script = workspace_script(name)?;
    let mut cmd = Process::new("python3");
    cmd.arg(&script);
    args(&mut cmd);
    let out = cmd.output().context("running python3")?;
    if !out.status.success() {
        bail!(
            "{} failed:\n{}",
            script.display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Ok(out.stdout)
}

/// A scratch folder removed on drop.
struct Scratch(PathBuf);

impl Scratch {
    fn new(tag: &str) -> anyhow::Result<Self> {
        let p = std::env::temp_dir().join(format!("choreo-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&p).with_context(|| format!("creating {}", p.display()))?;
        Ok(Self(p))
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn write_f32(path: &Path, samples: &[f32]) -> anyhow::Result<()> {
    let bytes: Vec<u8> = samples.iter().flat_map(|s| s.to_le_bytes()).collect();
    std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}

fn write_times(path: &Path, times: &[f64]) -> anyhow::Result<()> {
    let text: String = times.iter().map(|t| format!("{t:.6}\n")).collect();
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

fn midi_files(inputs: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in inputs {
        if p.is_dir() {
            let mut v: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("listing {}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("mid")))
                .collect();
            v.sort();
            out.extend(v);
        } else {
            out.push(p.clone());
        }
    }
    if out.is_empty() {
        bail!("no MIDI files given");
    }
    Ok(out)
}

fn beat_eval_cmd(
    inputs: &[PathBuf],
    soundfont: &Path,
    librosa: bool,
    window: f64,
) -> anyhow::Result<()> {
    let files = midi_files(inputs)?;
    let scratch = Scratch::new("beat-eval")?;
    let pb = ProgressBar::new(files.len() as u64);
    let mut rows = Vec::new();
    let mut f32_files = Vec::new();
    for path in &files {
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        pb.set_message(name.clone());
        let (mut audio, truth) = midi::render(path, soundfont, 44_100)?;
        // The same preprocessing as every song: R128 to -23 LUFS.
        let loud = choreo_audio::loudness::measure(&audio.samples, audio.sample_rate)?;
        choreo_audio::loudness::apply_gain(
            &mut audio.samples,
            loud.gain(&NormalizeConfig::default()),
        );
        let feats = choreo_audio::features::analyze(&audio, 24.0)?;
        // Ground truth stops at the last MIDI event; the rendered tail adds nothing to score.
        let f = beat_eval::f_measure(
            &beat_eval::trim_beats(&truth, 5.0),
            &beat_eval::trim_beats(&feats.beat_times, 5.0),
            window,
        );
        let truth_bpm = if truth.len() > 1 {
            60.0 * (truth.len() - 1) as f64 / (truth[truth.len() - 1] - truth[0])
        } else {
            0.0
        };
        if librosa {
            let base = scratch.0.join(&name);
            let audio_path = base.with_extension("f32");
            write_f32(&audio_path, &audio.samples)?;
            write_times(&base.with_extension("ref.txt"), &truth)?;
            write_times(&base.with_extension("choreo.txt"), &feats.beat_times)?;
            f32_files.push(audio_path);
        }
        rows.push((name, truth_bpm, feats.tempo_bpm, f));
        pb.inc(1);
    }
    pb.finish_and_clear();
    let mut lib: std::collections::HashMap<String, serde_json::Value> = Default::default();
    if librosa {
        eprintln!("running librosa on {} songs ...", f32_files.len());
        let stdout = run_oracle("audio_beats.py", |cmd| {
            cmd.args(&f32_files);
        })?;
        for line in String::from_utf8_lossy(&stdout).lines() {
            let v: serde_json::Value = serde_json::from_str(line).context("oracle output")?;
            if let Some(n) = v.get("name").and_then(|n| n.as_str()) {
                lib.insert(n.to_string(), v.clone());
            }
        }
    }
    let get = |name: &str, key: &str| {
        lib.get(name)
            .and_then(|v| v.get(key))
            .and_then(|v| v.as_f64())
    };
    println!(
        "{:<28} {:>8} {:>8} {:>8} {:>10} {:>10} {:>10}",
        "song", "MIDI bpm", "bpm", "F choreo", "F(mireval)", "F lib441", "F libdef"
    );
    let (mut sum, mut sum_441, mut sum_def, mut n_lib) = (0.0, 0.0, 0.0, 0usize);
    for (name, tbpm, bpm, f) in &rows {
        let fmt = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.3}"));
        println!(
            "{name:<28} {tbpm:>8.1} {bpm:>8.1} {f:>8.3} {:>10} {:>10} {:>10}",
            fmt(get(name, "choreo")),
            fmt(get(name, "librosa_441")),
            fmt(get(name, "librosa_default")),
        );
        sum += f;
        if let (Some(a), Some(b)) = (get(name, "librosa_441"), get(name, "librosa_default")) {
            sum_441 += a;
            sum_def += b;
            n_lib += 1;
        }
    }
    let n = rows.len() as f64;
    println!("mean F choreo: {:.3} over {} songs", sum / n, rows.len());
    if n_lib > 0 {
        println!(
            "mean F librosa (44.1 kHz, hop 441): {:.3}; librosa defaults (22.05 kHz, hop 512): {:.3}",
            sum_441 / n_lib as f64,
            sum_def / n_lib as f64
        );
    }
    Ok(())
}

#[derive(clap::Args)]
pub struct BenchArgs {
    /// Song to time (a 3-minute song is the reference case). Without it a 3-minute synthetic
    /// song is generated.
    pub file: Option<PathBuf>,
    /// Feature frames per second.
    #[arg(long, default_value_t = 24.0)]
    pub fps: f64,
    /// Also time librosa on the same song (`python3 tools/oracles/audio_bench.py`).
    #[arg(long)]
    pub librosa: bool,
    /// Repetitions (the best run is reported).
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
}

fn best_of<T>(n: usize, mut f: impl FnMut() -> anyhow::Result<T>) -> anyhow::Result<(f64, T)> {
    let mut best = f64::INFINITY;
    let mut last = None;
    for _ in 0..n.max(1) {
        let t = Instant::now();
        let v = f()?;
        best = best.min(t.elapsed().as_secs_f64());
        last = Some(v);
    }
    let v = last.context("no run")?;
    Ok((best, v))
}

pub fn bench(args: BenchArgs) -> anyhow::Result<()> {
    let scratch = Scratch::new("bench-audio")?;
    let file = match &args.file {
        Some(f) => f.clone(),
        None => {
            let p = scratch.0.join("synthetic-3min.wav");
            wav::write_wav(&p, &choreo_audio::synth::click_song(120.0, 180.0))?;
            p
        }
    };
    let cfg = FeatureConfig::new(args.fps);
    let (t_total, res) = best_of(args.repeat, || {
        Ok(analyze_file_with(
            &file,
            &cfg,
            &NormalizeConfig::default(),
            &mut |_| {},
        )?)
    })?;
    let audio = prepare(&file)?;
    let secs = audio.duration_s();
    let (t_feat, _) = best_of(args.repeat, || {
        let mut fx = FeatureExtractor::new(cfg, audio.sample_rate)?;
        fx.push(&audio.samples)?;
        Ok(fx.finish(1.0)?)
    })?;
    println!("song: {} ({secs:.1} s)", file.display());
    println!(
        "choreo features+beats (in memory): {:>8.3} s  ({:.0}x real time)",
        t_feat,
        secs / t_feat
    );
    println!(
        "choreo end to end (decode, resample, R128, features, beats): {:>8.3} s  ({:.0}x real time), {} frames, {:.1} BPM",
        t_total,
        secs / t_total,
        res.features.num_frames,
        res.features.tempo_bpm
    );
    if args.librosa {
        let raw = scratch.0.join("prepared.f32");
        write_f32(&raw, &audio.samples)?;
        let stdout = run_oracle("audio_bench.py", |cmd| {
            cmd.arg("--audio")
                .arg(&raw)
                .arg("--file")
                .arg(&file)
                .arg("--fps")
                .arg(args.fps.to_string())
                .arg("--repeat")
                .arg(args.repeat.to_string());
        })?;
        let v: serde_json::Value =
            serde_json::from_slice(&stdout).context("parsing audio_bench.py output")?;
        let lf = v
            .get("features_s")
            .and_then(|x| x.as_f64())
            .unwrap_or(f64::NAN);
        let lt = v
            .get("total_s")
            .and_then(|x| x.as_f64())
            .unwrap_or(f64::NAN);
        println!(
            "librosa features+beats (in memory):  {lf:>8.3} s  -> choreo is {:.1}x faster",
            lf / t_feat
        );
        println!(
            "librosa load(sr=44100) + features:   {lt:>8.3} s  -> choreo end to end is {:.1}x faster",
            lt / t_total
        );
    }
    Ok(())
}
