//! MIDI songs with exact beat ground truth: render with rustysynth (a SoundFont synthesiser)
//! and read the beats from the file's tempo map with midly.
//!
//! A MIDI "beat" is a quarter note (`ticks_per_beat` ticks); beat `k` sits at tick
//! `k * ticks_per_beat` and its time follows every tempo change (`Set Tempo` meta events,
//! default 120 BPM). Songs whose perceived beat is not the quarter note (swing, 6/8, pickups
//! played off the grid) make imperfect ground truth; the beat report says which.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use midly::{MetaMessage, Smf, Timing, TrackEventKind};
use rustysynth::{MidiFile, MidiFileSequencer, SoundFont, Synthesizer, SynthesizerSettings};

use crate::AudioError;
use crate::decode::Audio;

/// Seconds of release tail rendered after the last MIDI event.
const TAIL_S: f64 = 1.0;

/// Longest song accepted (s): a corrupt delta time must not make us render for days.
const MAX_LENGTH_S: f64 = 6.0 * 3600.0;

fn midi_err(path: &Path, reason: impl std::fmt::Display) -> AudioError {
    AudioError::Midi {
        path: path.to_path_buf(),
        reason: reason.to_string(),
    }
}

fn read(path: &Path) -> Result<Vec<u8>, AudioError> {
    let bytes = std::fs::read(path).map_err(|source| AudioError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    if bytes.is_empty() {
        return Err(AudioError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(bytes)
}

/// The beat grid of a MIDI song from its tempo map and time signatures.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BeatGrid {
    /// Quarter-note times (s), from tick 0 up to the last event of any track.
    pub beats: Vec<f64>,
    /// The subset of [`BeatGrid::beats`] that start a bar (time signature meta events; 4/4
    /// until the first one).
    pub downbeats: Vec<f64>,
}

/// Quarter-note beat times (s) of a standard MIDI file from its tempo map, from tick 0 up to
/// the last event of any track.
pub fn beat_times(midi: &Path) -> Result<Vec<f64>, AudioError> {
    Ok(beat_grid(midi)?.beats)
}

/// Beats and downbeats of a standard MIDI file ([`BeatGrid`]).
pub fn beat_grid(midi: &Path) -> Result<BeatGrid, AudioError> {
    grid_of(midi, &read(midi)?)
}

/// [`beat_grid`] of MIDI bytes; `midi` names them in errors.
fn grid_of(midi: &Path, bytes: &[u8]) -> Result<BeatGrid, AudioError> {
    let smf = Smf::parse(bytes).map_err(|e| midi_err(midi, format!("not a MIDI file: {e}")))?;
    let tpb = match smf.header.timing {
        Timing::Metrical(t) => u64::from(t.as_int()),
        Timing::Timecode(..) => {
            return Err(midi_err(midi, "SMPTE-timed MIDI has no beat grid"));
        }
    };
    if tpb == 0 {
        return Err(midi_err(midi, "ticks per beat is 0"));
    }
    let sequential = matches!(smf.header.format, midly::Format::Sequential);
    let mut tempos: Vec<(u64, u32)> = Vec::new();
    // (tick, bar length in ticks) of every time signature.
    let mut meters: Vec<(u64, u64)> = Vec::new();
    let mut end_tick = 0u64;
    let mut offset = 0u64;
    for track in &smf.tracks {
        let mut tick = if sequential { offset } else { 0 };
        for ev in track {
            tick += u64::from(ev.delta.as_int());
            match ev.kind {
                TrackEventKind::Meta(MetaMessage::Tempo(us)) => tempos.push((tick, us.as_int())),
                // A bar is `num` notes of value 1 / 2^den_pow, i.e. num * 4 / 2^den_pow
                // quarter notes; implausible meters are ignored.
                TrackEventKind::Meta(MetaMessage::TimeSignature(num, den_pow, _, _))
                    if num > 0 && den_pow <= 6 =>
                {
                    let bar = (u64::from(num) * tpb * 4) >> den_pow;
                    if bar > 0 {
                        meters.push((tick, bar));
                    }
                }
                _ => {}
            }
        }
        end_tick = end_tick.max(tick);
        offset = tick;
    }
    tempos.sort_by_key(|t| t.0);
    meters.sort_by_key(|m| m.0);
    let mut grid = BeatGrid::default();
    let (mut seg_tick, mut seg_time, mut us_per_beat) = (0u64, 0.0f64, 500_000u32);
    let mut next = 0usize;
    let (mut bar_start, mut bar_len, mut next_meter) = (0u64, 4 * tpb, 0usize);
    let mut k = 0u64;
    while k * tpb <= end_tick {
        let tick = k * tpb;
        if grid.beats.last().is_some_and(|&t: &f64| t > MAX_LENGTH_S) {
            return Err(midi_err(
                midi,
                format!("longer than {MAX_LENGTH_S} s: corrupt timing?"),
            ));
        }
        while let Some(&(t, us)) = tempos.get(next) {
            if t > tick {
                break;
            }
            seg_time += (t - seg_tick) as f64 / tpb as f64 * f64::from(us_per_beat) * 1e-6;
            seg_tick = t;
            us_per_beat = us;
            next += 1;
        }
        while let Some(&(t, len)) = meters.get(next_meter) {
            if t > tick {
                break;
            }
            (bar_start, bar_len) = (t, len);
            next_meter += 1;
        }
        let time = seg_time + (tick - seg_tick) as f64 / tpb as f64 * f64::from(us_per_beat) * 1e-6;
        grid.beats.push(time);
        if (tick - bar_start).is_multiple_of(bar_len) {
            grid.downbeats.push(time);
        }
        k += 1;
    }
    Ok(grid)
}

/// A variation of a MIDI song for training data: the same notes at another tempo, played by
/// other instruments. The beat grid of the result is exact, like the original's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Variation {
    /// Every tempo multiplied by this (1 = as written; 1.2 plays 20 % faster).
    pub tempo_scale: f64,
    /// Seed of a permutation of the melodic General MIDI programs (0-111) applied to every
    /// program change outside the drum channel; `None` keeps the instruments.
    pub program_seed: Option<u64>,
}

impl Variation {
    /// The song as written.
    pub const ORIGINAL: Self = Self {
        tempo_scale: 1.0,
        program_seed: None,
    };
}

/// The MIDI bytes of `variation` of the song in `bytes` (`midi` names it in errors).
pub fn vary(midi: &Path, bytes: &[u8], variation: &Variation) -> Result<Vec<u8>, AudioError> {
    let scale = variation.tempo_scale;
    if !(scale.is_finite() && (0.25..=4.0).contains(&scale)) {
        return Err(AudioError::InvalidParameter(format!(
            "tempo scale {scale}: expected 0.25-4"
        )));
    }
    let mut smf = Smf::parse(bytes).map_err(|e| midi_err(midi, format!("not a MIDI file: {e}")))?;
    let programs = variation.program_seed.map(program_permutation);
    for track in &mut smf.tracks {
        for ev in track.iter_mut() {
            match &mut ev.kind {
                TrackEventKind::Meta(MetaMessage::Tempo(us)) => {
                    let scaled = (f64::from(us.as_int()) / scale).round();
                    *us = midly::num::u24::new(scaled.clamp(1.0, f64::from(0x00ff_ffffu32)) as u32);
                }
                TrackEventKind::Midi { channel, message } if channel.as_int() != DRUM_CHANNEL => {
                    if let (Some(table), midly::MidiMessage::ProgramChange { program }) =
                        (&programs, message)
                    {
                        let p = usize::from(program.as_int());
                        if let Some(&q) = table.get(p) {
                            *program = midly::num::u7::new(q);
                        }
                    }
                }
                _ => {}
            }
        }
    }
    // A song without any tempo event plays at the default 120 BPM: give it one.
    if scale != 1.0 && !has_tempo(&smf) {
        let us = (500_000.0 / scale).round() as u32;
        if let Some(first) = smf.tracks.first_mut() {
            first.insert(
                0,
                midly::TrackEvent {
                    delta: 0.into(),
                    kind: TrackEventKind::Meta(MetaMessage::Tempo(midly::num::u24::new(us))),
                },
            );
        }
    }
    let mut out = Vec::with_capacity(bytes.len() + 16);
    smf.write_std(&mut out)
        .map_err(|e| midi_err(midi, format!("re-encoding the variation: {e}")))?;
    Ok(out)
}

/// General MIDI's percussion channel (10, zero-based 9): its "programs" are drum kits.
const DRUM_CHANNEL: u8 = 9;

/// Melodic programs that are remapped; 112-127 are sound effects and percussion.
const MELODIC_PROGRAMS: u8 = 112;

fn has_tempo(smf: &Smf) -> bool {
    smf.tracks
        .iter()
        .flatten()
        .any(|ev| matches!(ev.kind, TrackEventKind::Meta(MetaMessage::Tempo(_))))
}

/// A seeded permutation of the melodic programs (Fisher-Yates over splitmix64).
fn program_permutation(seed: u64) -> Vec<u8> {
    let mut table: Vec<u8> = (0..MELODIC_PROGRAMS).collect();
    let mut state = seed;
    for i in (1..table.len()).rev() {
        state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        table.swap(i, (z % (i as u64 + 1)) as usize);
    }
    table
}

/// A SoundFont loaded once, rendering many songs.
pub struct MidiRenderer {
    soundfont: Arc<SoundFont>,
    path: PathBuf,
}

impl MidiRenderer {
    /// Loads the SoundFont at `soundfont`.
    pub fn new(soundfont: &Path) -> Result<Self, AudioError> {
        let sf_bytes = read(soundfont)?;
        let sf = SoundFont::new(&mut sf_bytes.as_slice())
            .map_err(|e| midi_err(soundfont, format!("not a SoundFont: {e}")))?;
        Ok(Self {
            soundfont: Arc::new(sf),
            path: soundfont.to_path_buf(),
        })
    }

    /// Renders the MIDI song `bytes` (`midi` names it in errors) to mono audio at
    /// `sample_rate` Hz (the mean of rustysynth's stereo output, song length plus a 1 s tail),
    /// with its [`BeatGrid`].
    pub fn render_bytes(
        &self,
        midi: &Path,
        bytes: &[u8],
        sample_rate: u32,
    ) -> Result<(Audio, BeatGrid), AudioError> {
        let grid = grid_of(midi, bytes)?;
        let file = MidiFile::new(&mut &bytes[..])
            .map_err(|e| midi_err(midi, format!("rustysynth cannot read it: {e}")))?;
        let rate = i32::try_from(sample_rate)
            .map_err(|_| AudioError::InvalidParameter(format!("sample rate {sample_rate} Hz")))?;
        let settings = SynthesizerSettings::new(rate);
        let synth = Synthesizer::new(&self.soundfont, &settings)
            .map_err(|e| midi_err(&self.path, format!("synthesiser: {e}")))?;
        let file = Arc::new(file);
        let length_s = file.get_length();
        if !length_s.is_finite() || !(0.0..=MAX_LENGTH_S).contains(&length_s) {
            return Err(midi_err(midi, format!("implausible length {length_s} s")));
        }
        let mut seq = MidiFileSequencer::new(synth);
        seq.play(&file, false);
        let total = ((length_s + TAIL_S) * f64::from(sample_rate)).ceil() as usize;
        let block = 4096;
        let (mut left, mut right) = (vec![0f32; block], vec![0f32; block]);
        let mut samples = Vec::with_capacity(total);
        while samples.len() < total {
            let n = block.min(total - samples.len());
            seq.render(&mut left[..n], &mut right[..n]);
            samples.extend(
                left[..n]
                    .iter()
                    .zip(&right[..n])
                    .map(|(l, r)| 0.5 * (l + r)),
            );
        }
        Ok((
            Audio {
                samples,
                sample_rate,
            },
            grid,
        ))
    }
}

/// Renders `midi` with `soundfont` to mono audio at `sample_rate` Hz (the mean of rustysynth's
/// stereo output, song length plus a 1 s tail), and returns it with the beat times of
/// [`beat_times`].
pub fn render(
    midi: &Path,
    soundfont: &Path,
    sample_rate: u32,
) -> Result<(Audio, Vec<f64>), AudioError> {
    let bytes = read(midi)?;
    let (audio, grid) = MidiRenderer::new(soundfont)?.render_bytes(midi, &bytes, sample_rate)?;
    Ok((audio, grid.beats))
}

/// The bytes of the MIDI file at `midi` (an empty file is an error).
pub fn read_midi(midi: &Path) -> Result<Vec<u8>, AudioError> {
    read(midi)
}
