//! `cargo xtask`: choreo's developer tools. Most compare choreo with the Python reference
//! implementations of `tools/oracles/` (librosa, mir_eval), so they run only in a source
//! checkout with the oracles installed (`pip install -r tools/oracles/requirements.txt`); the
//! shipped `choreo` binary never needs Python. `following-plot` draws the figure of
//! `docs/music-following.svg`.
//!
//! ```text
//! cargo xtask beat-eval .data/music/openmsx --soundfont .data/music/TimGM6mb.sf2 --librosa
//! cargo xtask bench-audio song.ogg --librosa
//! cargo xtask module-cycles
//! cargo xtask following-plot --model models/default SONG --shuffled OTHER -o docs/music-following.svg
//! ```

use std::path::Path;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};

mod beat_eval;
mod bench_audio;
mod following_plot;
mod module_graph;

#[derive(Parser)]
#[command(name = "cargo xtask", about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    BeatEval(beat_eval::Args),
    BenchAudio(bench_audio::Args),
    /// Plot a model's dance energy against the music's loudness, hearing the song and hearing
    /// another song (an SVG for docs/).
    FollowingPlot(following_plot::Args),
    /// Check that no crate has an import cycle between its top-level modules.
    ModuleCycles,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let res = match cli.command {
        Command::BeatEval(args) => beat_eval::run(args),
        Command::BenchAudio(args) => bench_audio::run(args),
        Command::FollowingPlot(args) => following_plot::run(args),
        Command::ModuleCycles => {
            module_graph::run(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."))
        }
    };
    match res {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            ExitCode::FAILURE
        }
    }
}

/// Writes `samples` as raw little-endian f32 (the oracles' audio input format).
fn write_f32(path: &Path, samples: &[f32]) -> anyhow::Result<()> {
    let bytes: Vec<u8> = samples.iter().flat_map(|s| s.to_le_bytes()).collect();
    std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}

/// Writes times (s) one per line (the oracles' beat-list format).
fn write_times(path: &Path, times: &[f64]) -> anyhow::Result<()> {
    let text: String = times.iter().map(|t| format!("{t:.6}\n")).collect();
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}
