//! `cargo xtask bench-audio`: `choreo bench audio`'s figures next to librosa's on the same song.

use std::ffi::OsStr;
use std::path::PathBuf;

use anyhow::Context;
use choreo_audio::bench::{BenchConfig, BenchSong, time_song};
use serde_json::Value;

use crate::write_f32;

/// Audio features + beats versus librosa: choreo's timings, then librosa's on the same song.
#[derive(clap::Args)]
pub struct Args {
    /// Song to time (a 3-minute song is the reference case). Without it a 3-minute synthetic
    /// song is generated.
    file: Option<PathBuf>,
    /// Feature frames per second.
    #[arg(long, default_value_t = 24.0)]
    fps: f64,
    /// Also time librosa on the same song (`python3 tools/oracles/audio_bench.py`).
    #[arg(long)]
    librosa: bool,
    /// Repetitions (the best run is reported).
    #[arg(long, default_value_t = 3)]
    repeat: usize,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    // Lives until librosa is done with the file: the synthetic song is removed on drop.
    let song = BenchSong::new(args.file.as_deref())?;
    let file = song.path();
    let cfg = BenchConfig {
        fps: args.fps,
        repeat: args.repeat,
    };
    let ours = time_song(file, &cfg)?;
    println!("{ours}");
    if !args.librosa {
        return Ok(());
    }
    let scratch = tempfile::tempdir().context("creating a scratch folder")?;
    let raw = scratch.path().join("prepared.f32");
    // librosa gets the very signal choreo analysed, so only the feature code is compared.
    write_f32(&raw, &choreo_audio::prepare(file)?.samples)?;
    let fps = args.fps.to_string();
    let repeat = args.repeat.to_string();
    let stdout = choreo_testdata::oracle::run(
        "audio_bench.py",
        &[
            OsStr::new("--audio"),
            raw.as_os_str(),
            OsStr::new("--file"),
            file.as_os_str(),
            OsStr::new("--fps"),
            OsStr::new(&fps),
            OsStr::new("--repeat"),
            OsStr::new(&repeat),
        ],
    )?;
    let v: Value = serde_json::from_str(&stdout).context("parsing audio_bench.py output")?;
    let seconds = |key: &str| v.get(key).and_then(Value::as_f64).unwrap_or(f64::NAN);
    let (lf, lt) = (seconds("features_s"), seconds("total_s"));
    println!(
        "librosa features+beats (in memory):  {lf:>8.3} s  -> choreo is {:.1}x faster",
        lf / ours.features_s
    );
    println!(
        "  with choreo's learned beats:        {:>8.3} s  -> choreo is {:.1}x faster",
        ours.learned_beats_s,
        lf / ours.learned_beats_s
    );
    println!(
        "librosa load(sr=44100) + features:   {lt:>8.3} s  -> choreo end to end is {:.1}x faster",
        lt / ours.end_to_end_s
    );
    Ok(())
}
