//! `cargo xtask beat-eval`: beat accuracy on MIDI ground truth, next to librosa's tracker.
//!
//! Scoring is `choreo_audio::beat_eval::score_midi`; this tool adds the oracle columns and the
//! table.

use std::collections::HashMap;
use std::path::PathBuf;

use anyhow::Context;
use choreo_audio::beat_eval::{MidiBeatScore, midi_files, score_midi};
use indicatif::ProgressBar;
use serde_json::Value;

use crate::{write_f32, write_times};

/// Beat accuracy on MIDI ground truth: render songs, track beats, score with mir_eval's
/// F-measure (70 ms), next to librosa's tracker on the same audio (`--librosa`).
#[derive(clap::Args)]
pub struct Args {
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
    #[arg(long, default_value_t = choreo_audio::beat_eval::WINDOW_S)]
    window: f64,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let files = midi_files(&args.midi)?;
    let pb = ProgressBar::new(files.len() as u64);
    let mut rows = Vec::new();
    for path in &files {
        pb.set_message(path.display().to_string());
        rows.push(score_midi(path, &args.soundfont, args.window)?);
        pb.inc(1);
    }
    pb.finish_and_clear();
    let oracle = if args.librosa {
        librosa_scores(&rows)?
    } else {
        HashMap::new()
    };
    print_table(&rows, &oracle);
    Ok(())
}

/// `tools/oracles/audio_beats.py` on every rendered song: its JSON answer per song name.
fn librosa_scores(rows: &[MidiBeatScore]) -> anyhow::Result<HashMap<String, Value>> {
    let scratch = tempfile::tempdir().context("creating a scratch folder")?;
    let mut audio_files = Vec::new();
    for row in rows {
        let base = scratch.path().join(&row.name);
        let audio = base.with_extension("f32");
        write_f32(&audio, &row.audio.samples)?;
        write_times(&base.with_extension("ref.txt"), &row.truth)?;
        write_times(&base.with_extension("choreo.txt"), &row.estimated)?;
        audio_files.push(audio);
    }
    eprintln!("running librosa on {} songs ...", audio_files.len());
    let stdout = choreo_testdata::oracle::run("audio_beats.py", &audio_files)?;
    let mut out = HashMap::new();
    for line in stdout.lines() {
        let v: Value = serde_json::from_str(line).context("oracle output")?;
        if let Some(n) = v.get("name").and_then(|n| n.as_str()) {
            out.insert(n.to_string(), v.clone());
        }
    }
    Ok(out)
}

fn print_table(rows: &[MidiBeatScore], oracle: &HashMap<String, Value>) {
    let get = |name: &str, key: &str| {
        oracle
            .get(name)
            .and_then(|v| v.get(key))
            .and_then(|v| v.as_f64())
    };
    println!(
        "{:<28} {:>8} {:>8} {:>8} {:>10} {:>10} {:>10}",
        "song", "MIDI bpm", "bpm", "F choreo", "F(mireval)", "F lib441", "F libdef"
    );
    let (mut sum, mut sum_441, mut sum_def, mut n_lib) = (0.0, 0.0, 0.0, 0usize);
    for r in rows {
        let name = &r.name;
        let fmt = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.3}"));
        println!(
            "{name:<28} {:>8.1} {:>8.1} {:>8.3} {:>10} {:>10} {:>10}",
            r.truth_bpm,
            r.tempo_bpm,
            r.f_measure,
            fmt(get(name, "choreo")),
            fmt(get(name, "librosa_441")),
            fmt(get(name, "librosa_default")),
        );
        sum += r.f_measure;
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
}
