//! `choreo audio ...` and `choreo bench audio`: thin wrappers over `choreo_audio`.

use std::path::{Path, PathBuf};

use choreo_audio::bench::{BenchConfig, BenchSong, time_song};
use choreo_audio::features::FeatureConfig;
use choreo_audio::{NormalizeConfig, analyze_file_with, wav};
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
    /// downbeat_times (s; empty with `--tracker librosa`), fps, tempo_bpm. Load with numpy:
    /// `np.load("feats.npz")`.
    Features {
        /// The song.
        file: PathBuf,
        /// Output .npz (written atomically).
        #[arg(short, long)]
        output: PathBuf,
        /// Feature frames per second (the motion frame rate).
        #[arg(long, default_value_t = 24.0)]
        fps: f64,
        /// Which beat tracker marks the beats: `learned` (choreo's beat network, what the
        /// shipped dance model was trained on last, so what `generate` hears; also finds the
        /// bars) or `librosa` (librosa's `beat_track` reproduced exactly).
        #[arg(long, value_enum, default_value_t = Tracker::Learned)]
        tracker: Tracker,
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
        /// Which tracker: `learned` (choreo's beat network and a tempo/phase DBN, also prints
        /// downbeats; the more accurate one, `models/beats/README.md`) or `librosa`
        /// (librosa's dynamic programming, reproduced exactly; what `generate` and the corpus
        /// use by default, because the shipped dance model was trained on its beats).
        #[arg(long, value_enum, default_value_t = Tracker::Learned)]
        tracker: Tracker,
    },
    /// Train the learned beat tracker on MIDI songs (see `beat-train --help`).
    #[cfg(feature = "train")]
    BeatTrain(crate::cmd_beats::TrainArgs),
    /// Score the learned beat tracker on MIDI songs, leave-songs-out.
    #[cfg(feature = "train")]
    BeatEval(crate::cmd_beats::EvalArgs),
}

/// Beat trackers `choreo audio beats` can run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Tracker {
    Librosa,
    Learned,
}

impl From<Tracker> for choreo_audio::BeatTracker {
    fn from(t: Tracker) -> Self {
        match t {
            Tracker::Librosa => Self::Librosa,
            Tracker::Learned => Self::Learned,
        }
    }
}

pub fn run(cmd: Command) -> anyhow::Result<()> {
    match cmd {
        Command::Info { file } => info(&file),
        Command::Features {
            file,
            output,
            fps,
            tracker,
        } => features(&file, &output, fps, tracker),
        Command::Beats {
            file,
            click,
            fps,
            tracker,
        } => beats(&file, click.as_deref(), fps, tracker),
        #[cfg(feature = "train")]
        Command::BeatTrain(args) => crate::cmd_beats::train_cmd(args),
        #[cfg(feature = "train")]
        Command::BeatEval(args) => crate::cmd_beats::eval_cmd(args),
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

fn analyze(file: &Path, fps: f64, tracker: Tracker) -> anyhow::Result<choreo_audio::FileAnalysis> {
    let pb = bar("analysing");
    let res = analyze_file_with(
        file,
        &FeatureConfig {
            tracker: tracker.into(),
            ..FeatureConfig::new(fps)
        },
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
    let a = analyze(file, 24.0, Tracker::Librosa)?;
    print!("{}", a.summary(file));
    Ok(())
}

fn features(file: &Path, output: &Path, fps: f64, tracker: Tracker) -> anyhow::Result<()> {
    let a = analyze(file, fps, tracker)?;
    choreo_audio::export::write_npz(output, &a.features)?;
    let bars = match tracker {
        Tracker::Learned => format!(", {} downbeats", a.features.downbeat_times.len()),
        Tracker::Librosa => String::new(),
    };
    println!(
        "{}: {} frames at {fps} fps, {:.2} BPM, {} beats{bars} -> {}",
        file.display(),
        a.features.num_frames,
        a.features.tempo_bpm,
        a.features.beat_times.len(),
        output.display()
    );
    Ok(())
}

fn beats(file: &Path, click: Option<&Path>, fps: f64, tracker: Tracker) -> anyhow::Result<()> {
    let times = match tracker {
        Tracker::Librosa => {
            let a = analyze(file, fps, tracker)?;
            print!("{}", a.features.beat_table());
            a.features.beat_times
        }
        Tracker::Learned => {
            let pb = bar("tracking beats");
            let tracked = choreo_audio::track_beats_file(file);
            pb.finish_and_clear();
            let tracked = tracked?;
            print!("{}", tracked.table(fps));
            tracked.beats
        }
    };
    if let Some(out) = click {
        wav::write_click_track(file, &times, out)?;
        eprintln!("click track written to {}", out.display());
    }
    Ok(())
}

/// Audio features + beats: seconds and times real time on one song.
///
/// In a source checkout, `cargo xtask bench-audio --librosa` also times librosa on the song.
#[derive(clap::Args)]
pub struct BenchArgs {
    /// Song to time (a 3-minute song is the reference case). Without it a 3-minute synthetic
    /// song is generated.
    pub file: Option<PathBuf>,
    /// Feature frames per second.
    #[arg(long, default_value_t = 24.0)]
    pub fps: f64,
    /// Repetitions (the best run is reported).
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
}

pub fn bench(args: BenchArgs) -> anyhow::Result<()> {
    let song = BenchSong::new(args.file.as_deref())?;
    let cfg = BenchConfig {
        fps: args.fps,
        repeat: args.repeat,
    };
    println!("{}", time_song(song.path(), &cfg)?);
    Ok(())
}
