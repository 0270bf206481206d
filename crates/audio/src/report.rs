//! What `choreo audio info` and `choreo audio beats` print for an analysed song, as [`Display`]
//! values so any front end prints the same text.
//!
//! [`Display`]: std::fmt::Display

use std::fmt;
use std::path::Path;

use crate::{FileAnalysis, SongFeatures};

impl FileAnalysis {
    /// The applied gain in dB (`20 log10(gain)`).
    pub fn gain_db(&self) -> f64 {
        20.0 * self.gain.log10()
    }

    /// Codec, rate, channels, duration, loudness, gain and tempo of the song at `path`, one
    /// labelled line each.
    pub fn summary<'a>(&'a self, path: &'a Path) -> SongSummary<'a> {
        SongSummary {
            path,
            analysis: self,
        }
    }
}

/// See [`FileAnalysis::summary`].
pub struct SongSummary<'a> {
    path: &'a Path,
    analysis: &'a FileAnalysis,
}

impl fmt::Display for SongSummary<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let a = self.analysis;
        let i = &a.info;
        writeln!(f, "file:        {}", self.path.display())?;
        writeln!(f, "container:   {}", i.container)?;
        writeln!(f, "codec:       {}", i.codec)?;
        writeln!(f, "sample rate: {} Hz", i.sample_rate)?;
        writeln!(f, "channels:    {}", i.channels)?;
        writeln!(f, "duration:    {:.3} s", a.duration_s)?;
        writeln!(
            f,
            "loudness:    {:.2} LUFS integrated, true peak {:.2} dBTP (mono, 44.1 kHz)",
            a.loudness.integrated_lufs,
            a.loudness.true_peak_dbtp()
        )?;
        writeln!(
            f,
            "gain:        {:+.2} dB to -23 LUFS (true peak <= -2 dBTP)",
            a.gain_db()
        )?;
        writeln!(
            f,
            "tempo:       {:.2} BPM, {} beats",
            a.features.tempo_bpm,
            a.features.beat_times.len()
        )
    }
}

impl SongFeatures {
    /// The beats as a table: a `#` header with tempo and count, then one `time_s<TAB>frame`
    /// line per beat (time in seconds to the millisecond, frame at [`SongFeatures::fps`]).
    pub fn beat_table(&self) -> BeatTable<'_> {
        BeatTable(self)
    }
}

/// See [`SongFeatures::beat_table`].
pub struct BeatTable<'a>(&'a SongFeatures);

impl fmt::Display for BeatTable<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = self.0;
        writeln!(
            f,
            "# tempo {:.2} BPM, {} beats",
            s.tempo_bpm,
            s.beat_times.len()
        )?;
        writeln!(f, "# time_s\tframe@{}fps", s.fps)?;
        for (t, k) in s.beat_times.iter().zip(&s.beat_frames) {
            writeln!(f, "{t:.3}\t{k}")?;
        }
        Ok(())
    }
}
