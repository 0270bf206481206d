//! `choreo`: music in, 3D dance out. A thin binary: every subcommand parses its arguments and
//! calls a library function of the workspace crates.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod args;
mod cmd_audio;
#[cfg(feature = "train")]
mod cmd_beats;
mod cmd_data;
#[cfg(feature = "train")]
mod cmd_eval;
mod cmd_generate;
mod cmd_model;
mod cmd_motion;
mod cmd_render;
mod cmd_serve;
#[cfg(feature = "train")]
mod cmd_train;
mod cmd_view;

// Training allocates and frees tensors of up to hundreds of MB every step; glibc hands such
// blocks back to the kernel and then pays page faults to zero fresh ones (a fifth of a training
// step). mimalloc, told never to purge (see `keep_freed_memory`), reuses them.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Sets mimalloc's `purge_delay` to -1 (never return freed memory to the OS): measured on the
/// paper configuration, a training step takes 7.6 s instead of 11.9 s with mimalloc's default
/// (and 9.3 s with glibc), for 20 % more peak memory.
fn keep_freed_memory() {
    // `mi_option_purge_delay` in mimalloc.h (v2 and v3); the Rust bindings do not name it.
    const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;
    // SAFETY: mi_option_set only stores an integer option; any value is valid for this one.
    unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1) };
}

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
    Render(cmd_render::Args),
    View(cmd_view::Args),
    Serve(cmd_serve::Args),
    /// Build the paired music-dance training corpus.
    #[command(subcommand)]
    Data(cmd_data::Command),
    #[cfg(feature = "train")]
    Train(cmd_train::Args),
    #[cfg(feature = "train")]
    Eval(cmd_eval::Args),
    /// Print speed figures (audio front end, model training and sampling, preview rendering,
    /// live dancers served).
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Subcommand)]
enum BenchCommand {
    Audio(cmd_audio::BenchArgs),
    Model(cmd_model::BenchArgs),
    Render(cmd_render::BenchArgs),
    Serve(cmd_serve::BenchArgs),
}

fn main() -> ExitCode {
    keep_freed_memory();
    let cli = Cli::parse();
    // Ctrl-C or a SIGTERM mid-write would leave the half-written temporaries behind (no
    // destructor runs): remove them, then exit as an interrupted program does. The server
    // writes no files and stops gracefully on its own handlers.
    if !matches!(cli.command, Command::Serve(_)) {
        let _ = ctrlc::set_handler(|| {
            choreo::clean_up_after_interrupt();
            std::process::exit(130);
        });
    }
    // Print the error chain ourselves: users need "what and where", not a backtrace.
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {}", choreo::one_line(error.as_ref()));
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Generate(args) => cmd_generate::run(args),
        Command::Motion(cmd) => cmd_motion::run(cmd),
        Command::Render(args) => cmd_render::run(args),
        Command::View(args) => cmd_view::run(args),
        Command::Serve(args) => cmd_serve::run(args),
        Command::Audio(cmd) => cmd_audio::run(cmd),
        Command::Data(cmd) => cmd_data::run(cmd),
        #[cfg(feature = "train")]
        Command::Train(args) => cmd_train::run(args),
        #[cfg(feature = "train")]
        Command::Eval(args) => cmd_eval::run(args),
        Command::Bench(BenchCommand::Audio(args)) => cmd_audio::bench(args),
        Command::Bench(BenchCommand::Model(args)) => cmd_model::bench(args),
        Command::Bench(BenchCommand::Render(args)) => cmd_render::bench(args),
        Command::Bench(BenchCommand::Serve(args)) => cmd_serve::bench(args),
    }
}
