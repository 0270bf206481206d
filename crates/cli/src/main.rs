//! `choreo`: music in, 3D dance out. A thin binary: every subcommand parses its arguments and
//! calls a library function of the workspace crates.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cmd_audio;
mod cmd_data;
mod cmd_eval;
mod cmd_generate;
mod cmd_model;
mod cmd_motion;
mod cmd_train;

/// Turn music into 3D dance with the Two-Stream Motion Transformer (TSMT).
///
/// Start with `choreo generate song.mp3 -o dance.bvh`: it uses the default model shipped
/// inside the binary. Every subcommand has its own `--help`.
#[derive(Parser)]
#[command(name = "choreo", version, about, long_about = None, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

// Subcommands whose argument struct carries its own doc comment take their help from it.
#[derive(Subcommand)]
enum Command {
    Generate(cmd_generate::Args),
    /// Inspect and convert motion files (BVH, DeepMimic, NPY/NPZ, JSON).
    #[command(subcommand)]
    Motion(cmd_motion::Command),
    /// Inspect songs, compute features and beats.
    #[command(subcommand)]
    Audio(cmd_audio::Command),
    /// Build the paired music-dance training corpus.
    #[command(subcommand)]
    Data(cmd_data::Command),
    Train(cmd_train::Args),
    Eval(cmd_eval::Args),
    /// Print speed figures (audio front end, model training and sampling).
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Audio features + beats versus librosa.
    Audio(cmd_audio::BenchArgs),
    Model(cmd_model::BenchArgs),
}

fn main() -> ExitCode {
    // Print the error chain ourselves: users need "what and where", not a backtrace.
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Generate(args) => cmd_generate::run(args),
        Command::Motion(cmd) => cmd_motion::run(cmd),
        Command::Audio(cmd) => cmd_audio::run(cmd),
        Command::Data(cmd) => cmd_data::run(cmd),
        Command::Train(args) => cmd_train::run(args),
        Command::Eval(args) => cmd_eval::run(args),
        Command::Bench(BenchCommand::Audio(args)) => cmd_audio::bench(args),
        Command::Bench(BenchCommand::Model(args)) => cmd_model::bench(args),
    }
}
