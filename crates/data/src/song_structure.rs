//! Which bars of a song repeat an earlier one: the song's structure, for choreography that
//! dances a repeated section with the moves it had the first time (a chorus gets its routine
//! back), as music-driven choreography does (Shiratori et al. 2006 segment the music by
//! structure; ChoreoMaster 2021 keeps repeated music with repeated dance).
//!
//! Each bar (between two downbeats) is described as the evaluation's structure following does
//! ([`choreo_eval::structure_following::bar_sound`]): its mean MFCC 0-12, standardised over the
//! song's bars so the song's constant colour drops out. Bar `b` repeats bar `a` when `a` lies at
//! least [`MIN_LAG_BARS`] bars earlier and the two agree (cosine similarity at least
//! [`SIMILARITY`]) together with a neighbour pair (`a - 1, b - 1` or `a + 1, b + 1`), so one
//! chance match of a single bar is not a section; of several such bars the most similar wins.

use choreo_eval::structure_following::{bar_sound, cosine};

/// Bars a repeat must lie behind the bar it repeats (a section, not the bar before).
pub const MIN_LAG_BARS: usize = 4;
/// Cosine similarity of standardised bar features above which two bars sound alike.
pub const SIMILARITY: f64 = 0.8;

/// For each bar `[bar_starts[b], bar_starts[b + 1])` (frames; the last bar ends at the end of
/// `mfcc`), the earlier bar it repeats, if any.
pub fn repeated_bars(mfcc: &[[f32; 26]], bar_starts: &[usize]) -> Vec<Option<usize>> {
    let n = bar_starts.len();
    let bars: Vec<(usize, usize)> = (0..n)
        .map(|b| {
            let end = bar_starts.get(b + 1).copied().unwrap_or(mfcc.len());
            (bar_starts[b], end)
        })
        .collect();
    // The evaluation's bar description, so the corpus repeats what its score compares.
    let unit = bar_sound(mfcc, &bars);
    let sim = |a: usize, b: usize| -> Option<f64> {
        Some(cosine(unit.get(a)?.as_ref()?, unit.get(b)?.as_ref()?))
    };
    let alike = |a: usize, b: usize| sim(a, b).is_some_and(|s| s >= SIMILARITY);
    (0..n)
        .map(|b| {
            let mut best: Option<(usize, f64)> = None;
            for a in 0..b.saturating_sub(MIN_LAG_BARS - 1) {
                let Some(s) = sim(a, b).filter(|&s| s >= SIMILARITY) else {
                    continue;
                };
                let neighbour = (a > 0 && alike(a - 1, b - 1)) || alike(a + 1, b + 1);
                if neighbour && best.is_none_or(|(_, t)| s > t) {
                    best = Some((a, s));
                }
            }
            best.map(|(a, _)| a)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use choreo_eval::structure_following::MUSIC_DIMS;

    /// A song of 8-frame bars whose sections follow `form` ('A', 'B', ...), each section 2 bars
    /// with its own two-bar timbre, plus a little noise.
    fn song(form: &str) -> (Vec<[f32; 26]>, Vec<usize>) {
        let mut mfcc = Vec::new();
        let mut starts = Vec::new();
        let mut noise = 0.37f32;
        for section in form.chars() {
            let s = (section as u8 - b'A') as f32;
            for bar in 0..2 {
                starts.push(mfcc.len());
                for _ in 0..8 {
                    noise = (noise * 3.9 * (1.0 - noise)).clamp(0.01, 0.99);
                    let mut m = [0f32; 26];
                    for (k, v) in m.iter_mut().enumerate().take(MUSIC_DIMS) {
                        *v = ((s + 1.0) * (k as f32 + 1.0) + bar as f32 * 2.5 * k as f32).sin()
                            * 10.0
                            + noise;
                    }
                    mfcc.push(m);
                }
            }
        }
        (mfcc, starts)
    }

    #[test]
    fn a_returning_section_repeats_its_first_time() {
        let (mfcc, starts) = song("ABCAB");
        let r = repeated_bars(&mfcc, &starts);
        // A = bars 0-1, B = 2-3, C = 4-5, then A again = 6-7 and B = 8-9.
        assert_eq!(&r[..6], &[None; 6], "{r:?}");
        assert_eq!(&r[6..], &[Some(0), Some(1), Some(2), Some(3)], "{r:?}");
    }

    #[test]
    fn a_song_that_never_returns_has_no_repeats() {
        let (mfcc, starts) = song("ABCDEF");
        assert!(repeated_bars(&mfcc, &starts).iter().all(Option::is_none));
        assert_eq!(repeated_bars(&mfcc, &[]), Vec::<Option<usize>>::new());
        assert_eq!(repeated_bars(&[], &[0, 8]), vec![None, None]);
    }
}
