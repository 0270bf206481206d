//! MIDI songs with exact beat ground truth: render with rustysynth (a SoundFont synthesiser)
//! and read the beats from the file's tempo map with midly.
//!
//! A MIDI "beat" is a quarter note (`ticks_per_beat` ticks); beat `k` sits at tick
//! `k * ticks_per_beat` and its time follows every tempo change (`Set Tempo` meta events,
//! default 120 BPM). Songs whose perceived beat is not the quarter note (swing, 6/8, pickups
//! played off the grid) make imperfect ground truth; the beat report says which.

use std::path::Path;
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

/// Quarter-note beat times (s) of a standard MIDI file from its tempo map, from tick 0 up to
/// the last event of any track.
pub fn beat_times(midi: &Path) -> Result<Vec<f64>, AudioError> {
    let bytes = read(midi)?;
    let smf = Smf::parse(&bytes).map_err(|e| midi_err(midi, format!("not a MIDI file: {e}")))?;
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
    let mut end_tick = 0u64;
    let mut offset = 0u64;
    for track in &smf.tracks {
        let mut tick = if sequential { offset } else { 0 };
        for ev in track {
            tick += u64::from(ev.delta.as_int());
            if let TrackEventKind::Meta(MetaMessage::Tempo(us)) = ev.kind {
                tempos.push((tick, us.as_int()));
            }
        }
        end_tick = end_tick.max(tick);
        offset = tick;
    }
    tempos.sort_by_key(|t| t.0);
    let mut beats = Vec::new();
    let (mut seg_tick, mut seg_time, mut us_per_beat) = (0u64, 0.0f64, 500_000u32);
    let mut next = 0usize;
    let mut k = 0u64;
    while k * tpb <= end_tick {
        let tick = k * tpb;
        if beats.last().is_some_and(|&t: &f64| t > MAX_LENGTH_S) {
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
        beats
            .push(seg_time + (tick - seg_tick) as f64 / tpb as f64 * f64::from(us_per_beat) * 1e-6);
        k += 1;
    }
    Ok(beats)
}

/// Renders `midi` with `soundfont` to mono audio at `sample_rate` Hz (the mean of rustysynth's
/// stereo output, song length plus a 1 s tail), and returns it with the beat times of
/// [`beat_times`].
pub fn render(
    midi: &Path,
    soundfont: &Path,
    sample_rate: u32,
) -> Result<(Audio, Vec<f64>), AudioError> {
    let beats = beat_times(midi)?;
    let sf_bytes = read(soundfont)?;
    let sf = SoundFont::new(&mut sf_bytes.as_slice())
        .map_err(|e| midi_err(soundfont, format!("not a SoundFont: {e}")))?;
    let midi_bytes = read(midi)?;
    let file = MidiFile::new(&mut midi_bytes.as_slice())
        .map_err(|e| midi_err(midi, format!("rustysynth cannot read it: {e}")))?;
    let rate = i32::try_from(sample_rate)
        .map_err(|_| AudioError::InvalidParameter(format!("sample rate {sample_rate} Hz")))?;
    let settings = SynthesizerSettings::new(rate);
    let synth = Synthesizer::new(&Arc::new(sf), &settings)
        .map_err(|e| midi_err(soundfont, format!("synthesiser: {e}")))?;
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
        beats,
    ))
}
