//! Beat-tracking accuracy, with `mir_eval.beat` semantics, and its measurement on MIDI songs
//! whose tempo map gives exact ground truth ([`score_midi`]).

use std::path::{Path, PathBuf};

use crate::decode::Audio;
use crate::{AudioError, NormalizeConfig, features, loudness, midi};

/// Sample rate MIDI songs are rendered at (Hz): the rate every song is analysed at.
pub const RENDER_RATE: u32 = 44_100;

/// Frame rate of the features analysed for scoring (the motion frame rate).
pub const SCORE_FPS: f64 = 24.0;

/// Beats before this time (s) are left out of the score, as `mir_eval.beat.evaluate` does.
pub const MIN_BEAT_TIME_S: f64 = 5.0;

/// One MIDI song rendered, tracked and scored against its tempo map.
#[derive(Debug, Clone)]
pub struct MidiBeatScore {
    /// The MIDI file's stem.
    pub name: String,
    /// Mean tempo of the ground truth (BPM); 0 with fewer than two beats.
    pub truth_bpm: f64,
    /// choreo's tempo estimate (BPM).
    pub tempo_bpm: f64,
    /// [`f_measure`] of choreo's beats against the ground truth, both trimmed at
    /// [`MIN_BEAT_TIME_S`].
    pub f_measure: f64,
    /// The rendered song at [`RENDER_RATE`], normalised to -23 LUFS: what was analysed.
    pub audio: Audio,
    /// Ground-truth beat times (s), untrimmed.
    pub truth: Vec<f64>,
    /// choreo's beat times (s), untrimmed.
    pub estimated: Vec<f64>,
}

/// Renders `midi` with `soundfont` ([`midi::render`]), normalises it like every song (EBU R128
/// to -23 LUFS), tracks its beats at [`SCORE_FPS`] and scores them with [`f_measure`] within
/// `window_s` seconds (mir_eval's default: 0.07).
pub fn score_midi(
    midi: &Path,
    soundfont: &Path,
    window_s: f64,
) -> Result<MidiBeatScore, AudioError> {
    let name = song_name(midi);
    let (mut audio, truth) = midi::render(midi, soundfont, RENDER_RATE)?;
    let loud = loudness::measure(&audio.samples, audio.sample_rate)?;
    loudness::apply_gain(&mut audio.samples, loud.gain(&NormalizeConfig::default()));
    let feats = features::analyze(&audio, SCORE_FPS)?;
    // Ground truth stops at the last MIDI event; the rendered tail adds nothing to score.
    let f = f_measure(
        &trim_beats(&truth, MIN_BEAT_TIME_S),
        &trim_beats(&feats.beat_times, MIN_BEAT_TIME_S),
        window_s,
    );
    Ok(MidiBeatScore {
        name,
        truth_bpm: mean_bpm(&truth),
        tempo_bpm: feats.tempo_bpm,
        f_measure: f,
        audio,
        truth,
        estimated: feats.beat_times,
    })
}

/// mir_eval's default F-measure window (s).
pub const WINDOW_S: f64 = 0.07;

/// A song's name in score tables: its file stem.
pub fn song_name(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Mean tempo (BPM) of increasing beat times, from the first to the last; 0 with fewer than
/// two beats.
pub fn mean_bpm(beats: &[f64]) -> f64 {
    match (beats.first(), beats.last()) {
        (Some(first), Some(last)) if beats.len() > 1 => {
            60.0 * (beats.len() - 1) as f64 / (last - first)
        }
        _ => 0.0,
    }
}

/// The MIDI files among `inputs`: files as given, folders expanded to their `.mid` files
/// (sorted by name, not recursive). An empty result is an error.
pub fn midi_files(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, AudioError> {
    let mut out = Vec::new();
    for p in inputs {
        if p.is_dir() {
            let entries = std::fs::read_dir(p).map_err(|source| AudioError::Io {
                path: p.clone(),
                source,
            })?;
            let mut v: Vec<PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("mid")))
                .collect();
            v.sort();
            out.extend(v);
        } else {
            out.push(p.clone());
        }
    }
    if out.is_empty() {
        return Err(AudioError::InvalidParameter("no MIDI files given".into()));
    }
    Ok(out)
}

/// `mir_eval.beat.f_measure(reference, estimated, f_measure_threshold=window_s)`: the largest
/// one-to-one matching of estimated to reference beats with `|ref - est| <= window_s` (default
/// in mir_eval: 0.07 s), then `F = 2PR / (P + R)`. 0 when either list is empty. Inputs are
/// sorted here; mir_eval's own `evaluate` also trims beats before 5 s first (see
/// [`trim_beats`]), `f_measure` alone does not.
pub fn f_measure(reference: &[f64], estimated: &[f64], window_s: f64) -> f64 {
    if reference.is_empty() || estimated.is_empty() {
        return 0.0;
    }
    let mut r: Vec<f64> = reference.to_vec();
    let mut e: Vec<f64> = estimated.to_vec();
    r.sort_by(f64::total_cmp);
    e.sort_by(f64::total_cmp);
    let matched = match_events(&r, &e, window_s) as f64;
    let precision = matched / e.len() as f64;
    let recall = matched / r.len() as f64;
    if precision + recall == 0.0 {
        0.0
    } else {
        2.0 * precision * recall / (precision + recall)
    }
}

/// Size of a maximum matching between sorted event lists within `window` (what
/// `mir_eval.util.match_events` computes with Hopcroft-Karp). On a line with a symmetric
/// window, greedily matching each reference to the earliest unmatched estimate in reach is
/// optimal.
pub fn match_events(reference: &[f64], estimated: &[f64], window: f64) -> usize {
    let (mut i, mut j, mut n) = (0, 0, 0);
    while i < reference.len() && j < estimated.len() {
        let d = estimated[j] - reference[i];
        if d.abs() <= window {
            n += 1;
            i += 1;
            j += 1;
        } else if d < 0.0 {
            j += 1;
        } else {
            i += 1;
        }
    }
    n
}

/// `mir_eval.beat.trim_beats(beats, min_beat_time)`: drops beats before `min_beat_time`
/// (mir_eval uses 5 s in `evaluate`, to ignore the tracker's start-up).
pub fn trim_beats(beats: &[f64], min_beat_time: f64) -> Vec<f64> {
    beats
        .iter()
        .copied()
        .filter(|&b| b >= min_beat_time)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_half_and_none() {
        let r: Vec<f64> = (0..10).map(|i| i as f64 * 0.5).collect();
        assert_eq!(f_measure(&r, &r, 0.07), 1.0);
        let shifted: Vec<f64> = r.iter().map(|t| t + 0.069).collect();
        assert_eq!(f_measure(&r, &shifted, 0.07), 1.0);
        let off: Vec<f64> = r.iter().map(|t| t + 0.2).collect();
        assert_eq!(f_measure(&r, &off, 0.07), 0.0);
        // Double-time estimate: precision 1/2, recall 1 -> F = 2/3.
        let double: Vec<f64> = (0..20).map(|i| i as f64 * 0.25).collect();
        let f = f_measure(&r, &double, 0.07);
        assert!((f - 2.0 / 3.0).abs() < 0.06, "{f}");
        assert_eq!(f_measure(&[], &r, 0.07), 0.0);
    }

    #[test]
    fn one_estimate_matches_at_most_one_reference() {
        // Two references 0.1 s apart, one estimate between them within reach of both.
        assert_eq!(match_events(&[1.0, 1.1], &[1.05], 0.07), 1);
        // Greedy must not steal the only partner of the next reference.
        assert_eq!(match_events(&[1.0, 1.1], &[0.95, 1.05], 0.07), 2);
    }

    #[test]
    fn midi_folders_expand_to_their_sorted_mid_files() {
        let dir = tempfile::tempdir().unwrap();
        for name in ["b.mid", "a.MID", "notes.txt"] {
            std::fs::write(dir.path().join(name), b"").unwrap();
        }
        let extra = PathBuf::from("c.mid");
        let files = midi_files(&[dir.path().to_path_buf(), extra.clone()]).unwrap();
        assert_eq!(
            files,
            [dir.path().join("a.MID"), dir.path().join("b.mid"), extra]
        );
        let empty = tempfile::tempdir().unwrap();
        assert!(midi_files(&[empty.path().to_path_buf()]).is_err());
    }
}
