//! `choreo data build`, `info` and `ceiling`: the paired music-dance corpus (`choreo_data`).

use anyhow::Context;
use choreo_data::Corpus;
use choreo_data::build::{
    BuildConfig, BuildEvent, StyleRule, build, default_data_dir, default_sources,
};
use choreo_data::ceiling::ceiling;
use choreo_data::expression::HitTiming;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Subcommand)]
pub enum Command {
    /// Build the training corpus: real mocap retimed onto real music.
    ///
    /// Every song (nexuiz OGG tracks, rendered openMSX MIDI songs, tiled sonic-pi loops) gets its
    /// own dance, made by cutting the real motion clips (DeepMimic, CMU, boxing) at their motion
    /// beats and time-warping the moves (0.5x-2x) so every motion beat lands on a music beat
    /// (Kim et al. 2003). Which move comes next follows the music's loudness: quiet passages
    /// get slow moves or half time, loud ones fast moves or double time (`choreo data
    /// ceiling` measures how much that tells a model). Output: DIR/manifest.json (provenance of every window) and
    /// DIR/windows.npz (480-frame windows, 50% overlap, 24 fps), 80/20 split by song.
    /// Analysed music is cached in DIR/cache, so rebuilding takes seconds.
    ///
    /// Example: `scripts/fetch-corpus-sources && choreo data build --out corpus`
    Build(BuildArgs),
    /// Print a corpus's size, split and styles.
    Info {
        /// Corpus folder (with manifest.json).
        dir: PathBuf,
    },
    /// How much the corpus's music says about its dance, before any training: energy
    /// following (loudness vs joint-speed envelopes, own vs shuffled music) and a held-out
    /// classifier from bar-level music features to the dance's energy class, and a next-frame
    /// probe: the nats per coordinate that a frame's own music (against another song's) adds
    /// to a linear prediction of its motion from the last poses, the reference for the music
    /// gain of `choreo eval --music-gain`. A corpus whose moves ignore the music scores chance;
    /// no model trained on it can listen.
    Ceiling {
        /// Corpus folder (with manifest.json).
        dir: PathBuf,
    },
}

#[derive(clap::Args)]
pub struct BuildArgs {
    /// Output folder.
    #[arg(long, short)]
    out: PathBuf,
    /// Folder with the fetched sources (default: $CHOREO_DATA_DIR or ./.data).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Seed of every random choice (split, styles, moves).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Use at most this many songs of each source (nexuiz, openmsx, loops); for quick tests.
    #[arg(long)]
    songs_per_source: Option<usize>,
    /// Cut songs to this many seconds.
    #[arg(long)]
    max_seconds: Option<f64>,
    /// Cache folder for analysed music (default: OUT/cache).
    #[arg(long)]
    cache: Option<PathBuf>,
    /// How strongly a move's energy must match the music's loudness, in metres of pose
    /// distance for a full mismatch; 0 builds the timing-only corpus (moves chosen without
    /// listening), the control of `choreo data ceiling`.
    #[arg(long, default_value_t = choreo_data::choreograph::ChoreoParams::default().intensity_weight_m, value_parser = crate::args::non_negative)]
    intensity_weight: f64,
    /// Keep every move's amplitude as captured: no loudness-scaled upper body, no accents, no
    /// pelvis bounce on the beat (the moves are still chosen by --intensity-weight).
    #[arg(long)]
    no_expression: bool,
    /// Add hits to the expression pass: on the strongest onsets the arms take a pose the
    /// music's brightness picks and the knees drop. `--hits` or `--hits onsets` snaps on the
    /// onset itself (an experiment: the dance lands fewer motion beats on the beat);
    /// `--hits beats` lands the pose on each beat that has an onset: the arms snap into it
    /// over the four frames before and hold it on the beat. See models/default/README.md for what each did to the network.
    #[arg(long, value_enum, num_args = 0..=1, default_missing_value = "onsets", conflicts_with = "no_expression")]
    hits: Option<HitsArg>,
    /// Beat tracker of every song: `learned` (choreo's beat network, what the shipped model's
    /// last stage was trained on; see `choreo audio beats --help`) or `librosa` (its earlier
    /// stages). Its beats place every move, and a model trained on the corpus records it, so
    /// `choreo generate` hears new songs' beats from the same tracker.
    #[arg(long, value_enum, default_value_t = crate::cmd_audio::Tracker::Learned)]
    beats: crate::cmd_audio::Tracker,
    /// How each song gets its move pool (dance, martial, freestyle): `shuffled` deals the pools
    /// out at random, balanced; `music` picks them from the song's tempo and timbre, calm music
    /// the calmest pool and driving music the liveliest (songs clustered on the training
    /// songs' traits), so the music says which moves a song gets.
    #[arg(long, value_enum, default_value_t = StylesArg::Shuffled)]
    styles: StylesArg,
    /// Dance the song's structure: where a bar's music repeats an earlier section's (its
    /// timbre and loudness, bar by bar), the moves that section had come back at the same
    /// places. Needs the bars, so the learned tracker's beats.
    #[arg(long)]
    structure: bool,
}

/// How `choreo data build --styles` gives each song a pool.
#[derive(Clone, Copy, clap::ValueEnum)]
enum StylesArg {
    /// Pools dealt out in turn over a seeded shuffle of the songs.
    Shuffled,
    /// Pools chosen from the music's tempo and timbre.
    Music,
}

/// When the hits of `choreo data build --hits` happen.
#[derive(Clone, Copy, clap::ValueEnum)]
enum HitsArg {
    /// The arms snap on the onset itself.
    Onsets,
    /// The arms land the pose on a beat that has an onset.
    Beats,
}

pub fn run(cmd: Command) -> anyhow::Result<()> {
    match cmd {
        Command::Build(args) => build_cmd(args),
        Command::Info { dir } => {
            print!("{}", Corpus::load(&dir)?.summary());
            Ok(())
        }
        Command::Ceiling { dir } => {
            print!("{}", ceiling(&Corpus::load(&dir)?)?);
            Ok(())
        }
    }
}

fn build_cmd(args: BuildArgs) -> anyhow::Result<()> {
    let data = args.data.unwrap_or_else(default_data_dir);
    let mut sources = default_sources(&data)
        .with_context(|| format!("looking for corpus sources in {}", data.display()))?;
    if let Some(n) = args.songs_per_source {
        sources.limit_songs_per_group(n);
    }
    let mut cfg = BuildConfig {
        seed: args.seed,
        max_song_seconds: args.max_seconds,
        beats: args.beats.into(),
        styles: match args.styles {
            StylesArg::Shuffled => StyleRule::Shuffled,
            StylesArg::Music => StyleRule::Music,
        },
        cache_dir: Some(args.cache.unwrap_or_else(|| args.out.join("cache"))),
        ..BuildConfig::default()
    };
    cfg.choreo.intensity_weight_m = args.intensity_weight;
    if args.structure {
        cfg.choreo.echo_bonus_m = choreo_data::choreograph::ECHO_BONUS_M;
    }
    if args.no_expression {
        cfg.expression = None;
    }
    if let Some(hits) = args.hits
        && let Some(expression) = &mut cfg.expression
    {
        expression.hit_strength = choreo_data::expression::HITS_STRENGTH;
        expression.hit_timing = match hits {
            HitsArg::Onsets => HitTiming::Onset,
            HitsArg::Beats => HitTiming::Beat,
        };
    }
    let started = Instant::now();
    // Each song is counted twice: once when its music is analysed, once when it is danced.
    let bar = ProgressBar::new(2 * sources.songs.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut on_event = |e: &BuildEvent| match e {
        BuildEvent::ClipLoaded { name, seconds } => {
            bar.set_message(format!("clip {name} ({seconds:.1} s)"));
        }
        BuildEvent::ClipSkipped { name, reason } => {
            bar.println(format!("skipped clip {name}: {reason}"));
        }
        BuildEvent::SongAnalysed { name, cached, .. } => {
            bar.inc(1);
            bar.set_message(format!(
                "analysed {name}{}",
                if *cached { " (cached)" } else { "" }
            ));
        }
        BuildEvent::SongDone { name, cached, .. } => {
            bar.inc(1);
            bar.set_message(format!("{name}{}", if *cached { " (cached)" } else { "" }));
        }
        BuildEvent::SongSkipped { name, reason } => {
            bar.inc(1);
            bar.println(format!("skipped {name}: {reason}"));
        }
    };
    let corpus = build(&sources, &cfg, &mut on_event)?;
    bar.finish_and_clear();
    corpus
        .save(&args.out)
        .with_context(|| format!("writing the corpus to {}", args.out.display()))?;
    println!(
        "wrote {} in {:.0} s",
        args.out.display(),
        started.elapsed().as_secs_f64()
    );
    print!("{}", corpus.summary());
    Ok(())
}
