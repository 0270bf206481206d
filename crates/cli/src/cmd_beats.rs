//! `choreo audio beat-train` and `choreo audio beat-eval`: the learned beat tracker trained
//! and scored on MIDI songs, leave-songs-out.

use std::path::{Path, PathBuf};

use anyhow::Context;
use choreo::beat_training::{
    fold_of, in_fold, render_example, render_jobs, render_song, score, train, training_variations,
};
use choreo_audio::beat_eval::midi_files;
use choreo_audio::beat_net::BeatNet;
use choreo_audio::midi::{MidiRenderer, Variation};
use choreo_train::beat_net::BeatNetConfig;
use indicatif::{ProgressBar, ProgressStyle};

/// Train the beat network on MIDI songs rendered with SoundFonts.
///
/// Each song is rendered with every `--soundfont` at five tempos, 0.8x to 1.25x
/// (instruments swapped in the changed versions); beats and downbeats come from the MIDI
/// tempo map. With `--folds N`, N networks are trained, network k without the songs of fold k
/// (song i is in fold i mod N, in sorted order), so `beat-eval` can score every song with a
/// network that never heard it; the network on all songs is written as `all.safetensors`.
#[derive(clap::Args)]
pub struct TrainArgs {
    /// MIDI files or folders of .mid files.
    #[arg(required = true)]
    pub midi: Vec<PathBuf>,
    /// SoundFont(s) to render with (e.g. TimGM6mb.sf2); give several for more timbres.
    #[arg(long, required = true)]
    pub soundfont: Vec<PathBuf>,
    /// More MIDI files or folders that every network trains on and none is scored on (e.g.
    /// the accompaniment songs of `scripts/make-grooves`). Each is rendered once, as written,
    /// with one of the SoundFonts in turn.
    #[arg(long)]
    pub extra: Vec<PathBuf>,
    /// Leave-songs-out folds (0: only the network on all songs).
    #[arg(long, default_value_t = 0)]
    pub folds: usize,
    /// Output folder: fold{k}.safetensors and all.safetensors.
    #[arg(short, long)]
    pub out: PathBuf,
    /// Optimiser steps per network.
    #[arg(long, default_value_t = BeatNetConfig::default().steps)]
    pub steps: usize,
    /// Hidden channels.
    #[arg(long, default_value_t = BeatNetConfig::default().channels)]
    pub channels: usize,
    /// Seed of initialisation and crops.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// Score the learned beat tracker on MIDI songs: F-measure, CMLt, AMLt per song and mean.
///
/// With `--weights-dir` from `beat-train --folds N`, song i is scored by fold{i mod N}'s
/// network, which never heard it; with `--weights`, every song by that one network.
#[derive(clap::Args)]
pub struct EvalArgs {
    /// MIDI files or folders of .mid files.
    #[arg(required = true)]
    pub midi: Vec<PathBuf>,
    /// SoundFont to render with.
    #[arg(long)]
    pub soundfont: PathBuf,
    /// A folder written by `beat-train --folds N` (scores leave-songs-out).
    #[arg(long, conflicts_with = "weights")]
    pub weights_dir: Option<PathBuf>,
    /// Folds of `--weights-dir`.
    #[arg(long, default_value_t = 0)]
    pub folds: usize,
    /// One weight file scoring every song.
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// With `--weights` and `--folds N`: score only the songs of this fold (those the fold
    /// network was not trained on).
    #[arg(long, requires = "weights")]
    pub fold: Option<usize>,
}

fn progress(len: usize, msg: &str) -> ProgressBar {
    let pb = ProgressBar::new(len as u64);
    if let Ok(style) = ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ({elapsed})") {
        pb.set_style(style);
    }
    pb.set_message(msg.to_string());
    pb
}

/// Every song of `files` rendered with each of `soundfonts`, each variation of
/// `variations(song index)`, by `render`: `(song index, rendering)` pairs.
fn render_all<T: Send>(
    files: &[PathBuf],
    soundfonts: &[PathBuf],
    variations: &dyn Fn(usize) -> Vec<Variation>,
    render: &(dyn Fn(&MidiRenderer, &Path, Variation) -> Result<T, choreo::ChoreoError> + Sync),
) -> anyhow::Result<Vec<(usize, T)>> {
    let mut index = Vec::new();
    let mut jobs = Vec::new();
    for (i, f) in files.iter().enumerate() {
        for v in variations(i) {
            index.push(i);
            jobs.push((f.clone(), v));
        }
    }
    let pb = progress(jobs.len() * soundfonts.len(), "rendering");
    let mut out = Vec::new();
    for sf in soundfonts {
        let renderer = MidiRenderer::new(sf)?;
        let songs = render_jobs(&jobs, &|midi, v| render(&renderer, midi, v), &|| pb.inc(1))?;
        out.extend(index.iter().copied().zip(songs));
    }
    pb.finish_and_clear();
    Ok(out)
}

/// The training-only songs of `inputs`, song i rendered as written with soundfont i mod n.
fn render_extra(
    inputs: &[PathBuf],
    soundfonts: &[PathBuf],
) -> anyhow::Result<Vec<choreo_train::beat_net::BeatExample>> {
    if inputs.is_empty() {
        return Ok(Vec::new());
    }
    let files = midi_files(inputs)?;
    let mut out = Vec::with_capacity(files.len());
    for (k, sf) in soundfonts.iter().enumerate() {
        let share: Vec<PathBuf> = files
            .iter()
            .skip(k)
            .step_by(soundfonts.len())
            .cloned()
            .collect();
        let songs = render_all(
            &share,
            std::slice::from_ref(sf),
            &|_| vec![Variation::ORIGINAL],
            &render_example,
        )?;
        out.extend(songs.into_iter().map(|(_, song)| song));
    }
    Ok(out)
}

pub fn train_cmd(args: TrainArgs) -> anyhow::Result<()> {
    let files = midi_files(&args.midi)?;
    let songs = render_all(
        &files,
        &args.soundfont,
        &training_variations,
        &render_example,
    )?;
    let extra = render_extra(&args.extra, &args.soundfont)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let cfg = BeatNetConfig {
        steps: args.steps,
        channels: args.channels,
        seed: args.seed,
        ..BeatNetConfig::default()
    };
    let runs: Vec<Option<usize>> = (0..args.folds).map(Some).chain([None]).collect();
    for run in runs {
        let subset: Vec<_> = songs
            .iter()
            .filter(|(i, _)| run.is_none_or(|k| !in_fold(*i, k, args.folds)))
            .map(|(_, s)| s)
            .chain(&extra)
            .collect();
        let name = run.map_or("all".to_string(), |k| format!("fold{k}"));
        let pb = progress(
            cfg.steps,
            &format!("training {name} ({} renders)", subset.len()),
        );
        let started = std::time::Instant::now();
        let weights = train(&cfg, &subset, &mut |p| {
            pb.set_position(p.step as u64);
            if p.step % 50 == 0 {
                pb.set_message(format!("training {name}: loss {:.4}", p.loss));
            }
        })?;
        pb.finish_and_clear();
        eprintln!(
            "{name}: trained in {:.0} s",
            started.elapsed().as_secs_f64()
        );
        let path = args.out.join(format!("{name}.safetensors"));
        let bytes = weights.to_safetensors(&path)?;
        choreo_atomic::write(&path, &bytes)
            .with_context(|| format!("writing {}", path.display()))?;
        println!(
            "{name}: {} parameters, {} renders -> {}",
            weights.parameters(),
            subset.len(),
            path.display()
        );
    }
    Ok(())
}

fn load(path: &Path) -> anyhow::Result<BeatNet> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(BeatNet::from_safetensors(
        &path.display().to_string(),
        &bytes,
    )?)
}

pub fn eval_cmd(args: EvalArgs) -> anyhow::Result<()> {
    let files = midi_files(&args.midi)?;
    let nets: Vec<BeatNet> = match (&args.weights_dir, &args.weights) {
        (Some(dir), _) => {
            if args.folds == 0 {
                anyhow::bail!("--weights-dir needs --folds N (as given to beat-train)");
            }
            (0..args.folds)
                .map(|k| load(&dir.join(format!("fold{k}.safetensors"))))
                .collect::<anyhow::Result<_>>()?
        }
        (None, Some(w)) => vec![load(w)?],
        (None, None) => anyhow::bail!("give --weights FILE or --weights-dir DIR --folds N"),
    };
    let files: Vec<PathBuf> = files
        .into_iter()
        .enumerate()
        .filter(|(i, _)| args.fold.is_none_or(|k| in_fold(*i, k, args.folds)))
        .map(|(_, f)| f)
        .collect();
    if files.is_empty() {
        anyhow::bail!("no song is in fold {:?} of {}", args.fold, args.folds);
    }
    let songs = render_all(
        &files,
        std::slice::from_ref(&args.soundfont),
        &|_| vec![Variation::ORIGINAL],
        &|renderer, midi, _| render_song(renderer, midi),
    )?;
    println!(
        "| {:<24} | {:>8} | {:>8} | {:>6} | {:>6} | {:>6} | {:>6} | {:>6} | {:>6} | {:>6} |",
        "song", "MIDI bpm", "bpm", "F", "CMLt", "AMLt", "F down", "lib F", "lib CMLt", "lib AMLt"
    );
    println!("|{}|", ["---"; 10].join("|"));
    let mut sums = [0f64; 7];
    for (i, song) in &songs {
        let net = &nets[fold_of(*i, nets.len())];
        let s = score(net, song)?;
        let values = [
            s.f_measure,
            s.cmlt,
            s.amlt,
            s.downbeat_f,
            s.librosa_f,
            s.librosa_cmlt,
            s.librosa_amlt,
        ];
        let cells: Vec<String> = values.iter().map(|v| format!("{v:>6.3}")).collect();
        println!(
            "| {:<24} | {:>8.1} | {:>8.1} | {} |",
            s.name,
            s.truth_bpm,
            s.tempo_bpm,
            cells.join(" | ")
        );
        for (a, v) in sums.iter_mut().zip(values) {
            *a += v;
        }
    }
    let n = songs.len().max(1) as f64;
    println!(
        "mean over {} songs{}: F {:.3}  CMLt {:.3}  AMLt {:.3}  downbeat F {:.3}; \
         librosa-equivalent tracker: F {:.3}  CMLt {:.3}  AMLt {:.3}",
        songs.len(),
        if nets.len() > 1 {
            " (each scored by the fold network that never heard it)"
        } else {
            ""
        },
        sums[0] / n,
        sums[1] / n,
        sums[2] / n,
        sums[3] / n,
        sums[4] / n,
        sums[5] / n,
        sums[6] / n
    );
    Ok(())
}
