//! A corpus at a glance: minutes of music-dance pairs per split, songs, windows, source clips
//! styles and repeated sections (what `choreo data build` and `choreo data info` print).

use std::fmt;

use crate::{Corpus, Split};

impl Corpus {
    /// Size, split and styles as a few lines of text.
    pub fn summary(&self) -> CorpusSummary<'_> {
        CorpusSummary(self)
    }
}

/// See [`Corpus::summary`].
pub struct CorpusSummary<'a>(&'a Corpus);

impl fmt::Display for CorpusSummary<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let corpus = self.0;
        let m = &corpus.manifest;
        let count = |s| corpus.windows(s).count();
        writeln!(
            f,
            "corpus: {:.1} min of music-dance pairs ({:.1} min train, {:.1} min test), {} songs, \
             {} windows ({} train, {} test) of {} frames at {} fps",
            m.minutes(None),
            m.minutes(Some(Split::Train)),
            m.minutes(Some(Split::Test)),
            m.songs.len(),
            m.windows.len(),
            count(Split::Train),
            count(Split::Test),
            m.window,
            m.fps
        )?;
        let source_s: f64 = m.clips.iter().map(|c| c.seconds).sum();
        writeln!(
            f,
            "motion: {} real clips, {:.0} s of source mocap; skipped songs: {}",
            m.clips.len(),
            source_s,
            m.skipped.len()
        )?;
        let mut styles: Vec<&str> = m.songs.iter().map(|s| s.style.as_str()).collect();
        styles.sort_unstable();
        styles.dedup();
        for style in styles {
            let n = m.songs.iter().filter(|s| s.style == style).count();
            writeln!(f, "  style {style}: {n} songs")?;
        }
        let moves = || m.songs.iter().flat_map(|s| &s.placements);
        let echoes = moves().filter(|p| p.echo).count();
        if echoes > 0 {
            writeln!(
                f,
                "structure: {echoes} of {} moves repeat an earlier section's",
                moves().filter(|p| p.clip.is_some()).count()
            )?;
        }
        Ok(())
    }
}
