//! How fast the front end is on one song, in figures a user understands (seconds and
//! "x real time"): what `choreo bench audio` prints.
//!
//! ```no_run
//! use choreo_audio::bench::{BenchConfig, SyntheticSong, time_song};
//! let song = SyntheticSong::create()?; // 3 minutes at 120 BPM
//! println!("{}", time_song(song.path(), &BenchConfig::default())?);
//! # Ok::<(), choreo_audio::AudioError>(())
//! ```

use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::features::{FeatureConfig, FeatureExtractor};
use crate::{AudioError, NormalizeConfig, analyze_file_with, prepare, synth, wav};

/// Settings of [`time_song`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BenchConfig {
    /// Feature frames per second (default 24, the motion frame rate).
    pub fps: f64,
    /// Repetitions of each measurement; the fastest is reported (default 3, at least 1 runs).
    pub repeat: usize,
}

impl Default for BenchConfig {
    fn default() -> Self {
        Self {
            fps: 24.0,
            repeat: 3,
        }
    }
}

/// Timings of one song (wall-clock seconds, best of [`BenchConfig::repeat`]).
#[derive(Debug, Clone, PartialEq)]
pub struct BenchReport {
    /// The song timed.
    pub song: PathBuf,
    /// Its duration after preparation (s).
    pub duration_s: f64,
    /// Features and beats of the prepared signal, in memory (s).
    pub features_s: f64,
    /// Features and beats by the learned tracker (network and DBN) of the prepared signal, in
    /// memory (s).
    pub learned_beats_s: f64,
    /// Decode, resample, R128, features and beats from the file (s).
    pub end_to_end_s: f64,
    /// Feature frames produced.
    pub num_frames: usize,
    /// Tempo found (BPM).
    pub tempo_bpm: f64,
}

impl fmt::Display for BenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let secs = self.duration_s;
        writeln!(f, "song: {} ({secs:.1} s)", self.song.display())?;
        writeln!(
            f,
            "choreo features+beats (in memory): {:>8.3} s  ({:.0}x real time)",
            self.features_s,
            secs / self.features_s
        )?;
        writeln!(
            f,
            "choreo features+learned beats (in memory): {:>8.3} s  ({:.0}x real time)",
            self.learned_beats_s,
            secs / self.learned_beats_s
        )?;
        write!(
            f,
            "choreo end to end (decode, resample, R128, features, beats): {:>8.3} s  ({:.0}x real time), {} frames, {:.1} BPM",
            self.end_to_end_s,
            secs / self.end_to_end_s,
            self.num_frames,
            self.tempo_bpm
        )
    }
}

/// Runs `f` `repeat` times (at least once): the fastest wall-clock time (s) and the last value.
fn best_of<T>(
    repeat: usize,
    mut f: impl FnMut() -> Result<T, AudioError>,
) -> Result<(f64, T), AudioError> {
    let t = Instant::now();
    let mut last = f()?;
    let mut best = t.elapsed().as_secs_f64();
    for _ in 1..repeat {
        let t = Instant::now();
        last = f()?;
        best = best.min(t.elapsed().as_secs_f64());
    }
    Ok((best, last))
}

/// Times choreo's front end on `song`: end to end from the file ([`analyze_file_with`]), then
/// features and beats alone on the prepared signal ([`FeatureExtractor`], one push).
pub fn time_song(song: &Path, cfg: &BenchConfig) -> Result<BenchReport, AudioError> {
    let features = FeatureConfig::new(cfg.fps);
    let (end_to_end_s, res) = best_of(cfg.repeat, || {
        analyze_file_with(song, &features, &NormalizeConfig::default(), &mut |_| {})
    })?;
    let audio = prepare(song)?;
    let (features_s, _) = best_of(cfg.repeat, || {
        let mut fx = FeatureExtractor::new(features, audio.sample_rate)?;
        fx.push(&audio.samples)?;
        fx.finish(1.0)
    })?;
    let learned = FeatureConfig {
        tracker: crate::features::BeatTracker::Learned,
        ..features
    };
    let (learned_beats_s, _) = best_of(cfg.repeat, || {
        let mut fx = FeatureExtractor::new(learned, audio.sample_rate)?;
        fx.push(&audio.samples)?;
        fx.finish(1.0)
    })?;
    Ok(BenchReport {
        song: song.to_path_buf(),
        duration_s: audio.duration_s(),
        features_s,
        learned_beats_s,
        end_to_end_s,
        num_frames: res.features.num_frames,
        tempo_bpm: res.features.tempo_bpm,
    })
}

/// The reference song when none is given: 3 minutes of [`synth::click_song`] at 120 BPM,
/// written as WAV to a private temporary folder that is removed on drop.
#[derive(Debug)]
pub struct SyntheticSong {
    dir: PathBuf,
    path: PathBuf,
}

impl SyntheticSong {
    /// Tempo of the synthetic song (BPM).
    pub const BPM: f64 = 120.0;
    /// Its length (s): a typical song.
    pub const SECONDS: f64 = 180.0;

    /// Writes the song to `<temp dir>/choreo-bench-audio-<pid>/synthetic-3min.wav`.
    pub fn create() -> Result<Self, AudioError> {
        let dir = std::env::temp_dir().join(format!("choreo-bench-audio-{}", std::process::id()));
        std::fs::create_dir_all(&dir).map_err(|source| AudioError::Write {
            path: dir.clone(),
            source,
        })?;
        let path = dir.join("synthetic-3min.wav");
        // Own the folder before writing, so a failed write still cleans it up.
        let song = Self { dir, path };
        wav::write_wav(&song.path, &synth::click_song(Self::BPM, Self::SECONDS))?;
        Ok(song)
    }

    /// The WAV file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// The song a benchmark times: the user's file, or the [`SyntheticSong`] when none is given
/// (kept, and so on disk, for as long as this value lives).
#[derive(Debug)]
pub enum BenchSong {
    /// A song file given by the user.
    File(PathBuf),
    /// The generated reference song.
    Synthetic(SyntheticSong),
}

impl BenchSong {
    /// `file`, else a freshly written [`SyntheticSong`].
    pub fn new(file: Option<&Path>) -> Result<Self, AudioError> {
        Ok(match file {
            Some(f) => BenchSong::File(f.to_path_buf()),
            None => BenchSong::Synthetic(SyntheticSong::create()?),
        })
    }

    /// The song's file.
    pub fn path(&self) -> &Path {
        match self {
            BenchSong::File(f) => f,
            BenchSong::Synthetic(s) => s.path(),
        }
    }
}

impl Drop for SyntheticSong {
    fn drop(&mut self) {
        // Best effort: a leftover temporary folder is harmless.
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_a_short_song_and_prints_real_time_factors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("song.wav");
        wav::write_wav(&path, &synth::click_song(120.0, 8.0)).unwrap();
        let cfg = BenchConfig {
            repeat: 1,
            ..BenchConfig::default()
        };
        let r = time_song(&path, &cfg).unwrap();
        assert!((r.duration_s - 8.0).abs() < 1e-3, "{r:?}");
        assert!(
            r.features_s > 0.0 && r.end_to_end_s > 0.0 && r.learned_beats_s > 0.0,
            "{r:?}"
        );
        assert_eq!(r.num_frames, 8 * 24 + 1);
        let text = r.to_string();
        assert!(
            text.starts_with(&format!("song: {} (8.0 s)\n", path.display())),
            "{text}"
        );
        assert!(text.contains("x real time), 193 frames"), "{text}");
    }

    #[test]
    fn the_synthetic_song_is_removed_on_drop() {
        let song = SyntheticSong::create().unwrap();
        let path = song.path().to_path_buf();
        assert!(path.is_file());
        drop(song);
        assert!(!path.exists());
    }
}
