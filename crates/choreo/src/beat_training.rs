//! Training data, training and leave-songs-out scoring of the learned beat tracker.
//!
//! Ground truth comes from MIDI: each song is rendered with a SoundFont, and its tempo map
//! and time signatures give exact beats and downbeats. Every song is also rendered as
//! variations ([`choreo_audio::midi::Variation`]): faster and slower, with its instruments
//! swapped, so the network cannot learn a song's tempo or timbre by heart. Songs are split
//! into folds by their sorted position; a fold's scores come from a network that never heard
//! any version of its songs.

use std::path::{Path, PathBuf};

use choreo_audio::beat_continuity::continuity_default;
use choreo_audio::beat_eval::{
    MIN_BEAT_TIME_S, RENDER_RATE, SCORE_FPS, WINDOW_S, f_measure, mean_bpm, song_name, trim_beats,
};
use choreo_audio::beat_input::{BEAT_FPS, BeatInput, N_INPUTS};
use choreo_audio::beat_net::{BeatNet, dbn_config};
use choreo_audio::features::beat_input;
use choreo_audio::midi::{BeatGrid, MidiRenderer, Variation, read_midi, vary};
use choreo_audio::{Audio, NormalizeConfig, loudness};
use choreo_train::beat_net::{BeatExample, BeatNetConfig, BeatNetProgress, BeatNetWeights, widen};

use crate::ChoreoError;

/// The original rendering of a MIDI song, for scoring: the tracker's input, the ground truth
/// and the baseline tracker's beats on the same audio.
#[derive(Debug, Clone)]
pub struct RenderedSong {
    /// The MIDI file.
    pub midi: PathBuf,
    /// The tracker's input frames.
    pub input: BeatInput,
    /// Beat times (s).
    pub beats: Vec<f64>,
    /// Downbeat times (s).
    pub downbeats: Vec<f64>,
    /// Beats of the librosa-equivalent tracker on the same audio (s): the baseline.
    pub librosa_beats: Vec<f64>,
}

/// Tempo scales of the training variations: each song is heard from 20 % slower to 25 %
/// faster, so no tempo belongs to one song and the pulse level has to be heard, not
/// remembered.
pub const TRAINING_TEMPO_SCALES: [f64; 5] = [0.8, 0.9, 1.0, 1.12, 1.25];

/// The variations each training song is rendered as: one per [`TRAINING_TEMPO_SCALES`], the
/// changed tempos with the instruments swapped as well (a seed per song and variation).
pub fn training_variations(song_index: usize) -> Vec<Variation> {
    TRAINING_TEMPO_SCALES
        .iter()
        .enumerate()
        .map(|(k, &tempo_scale)| Variation {
            tempo_scale,
            program_seed: (tempo_scale != 1.0).then_some(song_index as u64 * 7919 + k as u64),
        })
        .collect()
}

fn song_err(path: &Path, source: choreo_audio::AudioError) -> ChoreoError {
    ChoreoError::Song {
        path: path.to_path_buf(),
        source,
    }
}

/// `midi` as `variation`, rendered with `renderer` and normalised to -23 LUFS like every
/// song, with its beat grid and the tracker's input.
fn render(
    renderer: &MidiRenderer,
    midi: &Path,
    variation: Variation,
) -> Result<(Audio, BeatGrid, BeatInput), ChoreoError> {
    let bytes = read_midi(midi).map_err(|e| song_err(midi, e))?;
    let bytes = vary(midi, &bytes, &variation).map_err(|e| song_err(midi, e))?;
    let (mut audio, grid) = renderer
        .render_bytes(midi, &bytes, RENDER_RATE)
        .map_err(|e| song_err(midi, e))?;
    let loud =
        loudness::measure(&audio.samples, audio.sample_rate).map_err(|e| song_err(midi, e))?;
    loudness::apply_gain(&mut audio.samples, loud.gain(&NormalizeConfig::default()));
    let input = beat_input(&audio).map_err(|e| song_err(midi, e))?;
    Ok((audio, grid, input))
}

/// A training example: `midi` rendered as `variation`, its beats and downbeats as widened
/// per-frame targets.
pub fn render_example(
    renderer: &MidiRenderer,
    midi: &Path,
    variation: Variation,
) -> Result<BeatExample, ChoreoError> {
    let (_, grid, input) = render(renderer, midi, variation)?;
    let n = input.num_frames;
    Ok(BeatExample {
        input: input.values,
        beats: widen(&to_frames(&grid.beats, n), n),
        downbeats: widen(&to_frames(&grid.downbeats, n), n),
    })
}

/// `midi` as written, for [`score`]: with the librosa-equivalent tracker's beats on the same
/// audio.
pub fn render_song(renderer: &MidiRenderer, midi: &Path) -> Result<RenderedSong, ChoreoError> {
    let (audio, grid, input) = render(renderer, midi, Variation::ORIGINAL)?;
    let librosa_beats = choreo_audio::features::analyze(&audio, SCORE_FPS)
        .map_err(|e| song_err(midi, e))?
        .beat_times;
    Ok(RenderedSong {
        midi: midi.to_path_buf(),
        input,
        beats: grid.beats,
        downbeats: grid.downbeats,
        librosa_beats,
    })
}

/// `render(song, variation)` for every job, in parallel, in job order; `done` is called
/// after each.
pub fn render_jobs<T: Send>(
    jobs: &[(PathBuf, Variation)],
    render: &(dyn Fn(&Path, Variation) -> Result<T, ChoreoError> + Sync),
    done: &(dyn Fn() + Sync),
) -> Result<Vec<T>, ChoreoError> {
    use rayon::prelude::*;
    jobs.par_iter()
        .map(|(midi, v)| {
            let out = render(midi, *v);
            done();
            out
        })
        .collect()
}

/// The fold of song `index` (in sorted order) among `folds` (which must be positive).
pub fn fold_of(index: usize, folds: usize) -> usize {
    index % folds.max(1)
}

/// Whether song `index` (in sorted order) is in `fold` of `folds`.
pub fn in_fold(index: usize, fold: usize, folds: usize) -> bool {
    folds > 0 && fold_of(index, folds) == fold
}

/// Frames of `times` on the beat grid, inside `frames`.
fn to_frames(times: &[f64], frames: usize) -> Vec<usize> {
    times
        .iter()
        .map(|t| (t * BEAT_FPS).round())
        .filter(|f| *f >= 0.0 && (*f as usize) < frames)
        .map(|f| f as usize)
        .collect()
}

/// Trains the beat network on `songs` (borrowed: folds pick subsets without copies).
pub fn train(
    cfg: &BeatNetConfig,
    songs: &[&BeatExample],
    progress: &mut dyn FnMut(&BeatNetProgress),
) -> Result<BeatNetWeights, ChoreoError> {
    Ok(choreo_train::beat_net::train_beat_net(
        cfg, N_INPUTS, songs, progress,
    )?)
}

/// Scores of one song.
#[derive(Debug, Clone, PartialEq)]
pub struct SongBeatScore {
    pub name: String,
    /// Mean tempo of the ground truth (BPM).
    pub truth_bpm: f64,
    /// The tracker's median tempo (BPM).
    pub tempo_bpm: f64,
    /// F-measure (70 ms), CMLt and AMLt, all on beats from 5 s on (mir_eval's `evaluate`).
    pub f_measure: f64,
    pub cmlt: f64,
    pub amlt: f64,
    /// F-measure, CMLt and AMLt of the librosa-equivalent tracker on the same audio.
    pub librosa_f: f64,
    pub librosa_cmlt: f64,
    pub librosa_amlt: f64,
    /// Fraction of the true downbeats matched within 70 ms by estimated downbeats (recall).
    pub downbeat_f: f64,
}

/// Scores `net` on `song` (its original rendering).
pub fn score(net: &BeatNet, song: &RenderedSong) -> Result<SongBeatScore, ChoreoError> {
    let tracked = net
        .track(&song.input, &dbn_config())
        .map_err(|e| song_err(&song.midi, e))?;
    let truth = trim_beats(&song.beats, MIN_BEAT_TIME_S);
    let est = trim_beats(&tracked.beats, MIN_BEAT_TIME_S);
    let cont = continuity_default(&truth, &est);
    let base = trim_beats(&song.librosa_beats, MIN_BEAT_TIME_S);
    let base_cont = continuity_default(&truth, &base);
    Ok(SongBeatScore {
        name: song_name(&song.midi),
        truth_bpm: mean_bpm(&song.beats),
        tempo_bpm: tracked.tempo_bpm,
        f_measure: f_measure(&truth, &est, WINDOW_S),
        cmlt: cont.cmlt,
        amlt: cont.amlt,
        librosa_f: f_measure(&truth, &base, WINDOW_S),
        librosa_cmlt: base_cont.cmlt,
        librosa_amlt: base_cont.amlt,
        downbeat_f: f_measure(
            &trim_beats(&song.downbeats, MIN_BEAT_TIME_S),
            &trim_beats(&tracked.downbeats, MIN_BEAT_TIME_S),
            WINDOW_S,
        ),
    })
}
