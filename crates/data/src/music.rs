//! Music of the corpus: the paper's features (`choreo_audio`) for every song, cached on disk.
//!
//! Three kinds of source (docs/ARCHITECTURE.md §4): audio files (nexuiz OGG tracks), MIDI songs rendered
//! with a SoundFont (openMSX; their exact tempo-map beats are kept as a reference), and short
//! loops tiled to a usable length (sonic-pi). Features are computed once per source and stored
//! as `<cache>/<name>-<key>.npz`, where the key covers the file's size and modification time and
//! the feature settings, so a rebuild only decodes new or changed songs.

use crate::DataError;
use crate::corpus::{FPS, Music, atomic_write};
use choreo_audio::{
    Audio, BeatTracker, FeatureConfig, NormalizeConfig, decode, features, loudness, midi, resample,
};
use npyz::WriterBuilder;
use std::path::{Path, PathBuf};

/// Bump when the feature settings or the cache layout change.
const CACHE_VERSION: u32 = 2;

/// Where a song's audio comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum MusicSource {
    /// Any audio file `choreo_audio` decodes.
    File(PathBuf),
    /// A MIDI song rendered with a SoundFont at 44.1 kHz.
    Midi { midi: PathBuf, soundfont: PathBuf },
    /// A short loop repeated until it lasts at least `min_seconds`.
    Loop { path: PathBuf, min_seconds: f64 },
}

impl MusicSource {
    /// The main file of the source.
    pub fn path(&self) -> &Path {
        match self {
            Self::File(p) | Self::Loop { path: p, .. } => p,
            Self::Midi { midi, .. } => midi,
        }
    }

    /// Song name: the file stem, e.g. `loop_amen`.
    pub fn name(&self) -> String {
        self.path()
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "song".into())
    }
}

/// Features of one song at 24 fps, plus the MIDI tempo-map beats when the source has them.
#[derive(Debug, Clone, PartialEq)]
pub struct AnalysedSong {
    pub music: Music,
    /// Exact beats of a MIDI song's tempo map (seconds); empty for audio.
    pub reference_beats: Vec<f64>,
    /// Whether the features came from the cache.
    pub cached: bool,
}

/// Features of `source` with the beats of `tracker`, from `cache_dir` when present there,
/// else computed and cached.
pub fn analyze(
    source: &MusicSource,
    cache_dir: Option<&Path>,
    tracker: BeatTracker,
) -> Result<AnalysedSong, DataError> {
    let cache_path = match cache_dir {
        Some(dir) => Some(dir.join(format!(
            "{}-{}{}.npz",
            source.name(),
            cache_key(source)?,
            match tracker {
                BeatTracker::Librosa => "",
                BeatTracker::Learned => "-learned",
            }
        ))),
        None => None,
    };
    if let Some(path) = cache_path.as_deref().filter(|p| p.exists()) {
        // A damaged cache entry is recomputed rather than trusted.
        if let Ok(song) = read_cache(path) {
            return Ok(AnalysedSong {
                cached: true,
                ..song
            });
        }
    }
    let (audio, reference_beats) = match source {
        MusicSource::File(path) => (choreo_audio::prepare(path)?, Vec::new()),
        MusicSource::Midi { midi, soundfont } => {
            let (audio, beats) = midi::render(midi, soundfont, resample::TARGET_RATE)?;
            (normalise(audio)?, beats)
        }
        MusicSource::Loop { path, min_seconds } => {
            let one = decode::load(path)?;
            let tiled = tile(&one, *min_seconds);
            (
                normalise(resample::resample(&tiled, resample::TARGET_RATE)?)?,
                Vec::new(),
            )
        }
    };
    let f = features::analyze_with(
        &audio,
        &FeatureConfig {
            tracker,
            ..FeatureConfig::new(FPS)
        },
    )?;
    let music = Music {
        mfcc: (0..f.num_frames).map(|k| f.mfcc26(k)).collect(),
        beat_times: f.beat_times.clone(),
        beat_frames: f.beat_frames.clone(),
        downbeat_times: f.downbeat_times.clone(),
        tempo_bpm: f.tempo_bpm,
    };
    let song = AnalysedSong {
        music,
        reference_beats,
        cached: false,
    };
    if let Some(path) = &cache_path {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| DataError::io(dir, e))?;
        }
        write_cache(path, &song)?;
    }
    Ok(song)
}

/// EBU R128 to -23 LUFS, as `choreo_audio::prepare` does for files.
fn normalise(mut audio: Audio) -> Result<Audio, DataError> {
    let loud = loudness::measure(&audio.samples, audio.sample_rate)?;
    loudness::apply_gain(&mut audio.samples, loud.gain(&NormalizeConfig::default()));
    Ok(audio)
}

/// `audio` repeated whole until it lasts at least `min_seconds` (once when already longer).
pub fn tile(audio: &Audio, min_seconds: f64) -> Audio {
    let d = audio.duration_s();
    let repeats = if d > 0.0 && min_seconds.is_finite() {
        ((min_seconds / d).ceil() as usize).clamp(1, 10_000)
    } else {
        1
    };
    Audio {
        samples: audio.samples.repeat(repeats),
        sample_rate: audio.sample_rate,
    }
}

fn cache_key(source: &MusicSource) -> Result<String, DataError> {
    let stamp = |p: &Path| -> Result<(u64, u64), DataError> {
        let meta = std::fs::metadata(p).map_err(|e| DataError::io(p, e))?;
        let mtime = meta
            .modified()
            .ok()
            .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
            .map_or(0, |d| d.as_secs());
        Ok((meta.len(), mtime))
    };
    let (size, mtime) = stamp(source.path())?;
    let extra = match source {
        MusicSource::File(_) => String::new(),
        MusicSource::Midi { soundfont, .. } => {
            let (s, m) = stamp(soundfont)?;
            format!("-sf{s}.{m}")
        }
        MusicSource::Loop { min_seconds, .. } => format!("-loop{min_seconds}"),
    };
    Ok(format!("v{CACHE_VERSION}-{size}.{mtime}{extra}"))
}

fn write_cache(path: &Path, song: &AnalysedSong) -> Result<(), DataError> {
    atomic_write(path, |file| {
        let mut npz = npyz::npz::NpzWriter::new(std::io::BufWriter::new(file));
        let m = &song.music;
        let mut a = npz
            .array::<f32>("mfcc", Default::default())?
            .default_dtype()
            .shape(&[m.mfcc.len() as u64, 26])
            .begin_nd()?;
        a.extend(m.mfcc.iter().flatten().copied())?;
        a.finish()?;
        for (name, values) in [
            ("beat_times", &m.beat_times),
            ("downbeat_times", &m.downbeat_times),
            ("reference_beats", &song.reference_beats),
            ("tempo_bpm", &vec![m.tempo_bpm]),
        ] {
            let mut a = npz
                .array::<f64>(name, Default::default())?
                .default_dtype()
                .shape(&[values.len() as u64])
                .begin_nd()?;
            a.extend(values.iter().copied())?;
            a.finish()?;
        }
        let mut a = npz
            .array::<u64>("beat_frames", Default::default())?
            .default_dtype()
            .shape(&[m.beat_frames.len() as u64])
            .begin_nd()?;
        a.extend(m.beat_frames.iter().map(|&f| f as u64))?;
        a.finish()?;
        let mut inner = npz.zip_writer().finish().map_err(std::io::Error::other)?;
        std::io::Write::flush(&mut inner)
    })
}

fn read_cache(path: &Path) -> Result<AnalysedSong, DataError> {
    let mut npz = npyz::npz::NpzArchive::open(path).map_err(|e| DataError::io(path, e))?;
    let mfcc: Vec<f32> = read_vec(&mut npz, path, "mfcc")?;
    let beat_times: Vec<f64> = read_vec(&mut npz, path, "beat_times")?;
    let downbeat_times: Vec<f64> = read_vec(&mut npz, path, "downbeat_times")?;
    let reference_beats: Vec<f64> = read_vec(&mut npz, path, "reference_beats")?;
    let tempo: Vec<f64> = read_vec(&mut npz, path, "tempo_bpm")?;
    let beat_frames: Vec<u64> = read_vec(&mut npz, path, "beat_frames")?;
    if !mfcc.len().is_multiple_of(26) || mfcc.iter().any(|v| !v.is_finite()) {
        return Err(DataError::corrupt(path, "bad mfcc array"));
    }
    Ok(AnalysedSong {
        music: Music {
            mfcc: mfcc
                .chunks_exact(26)
                .map(|c| std::array::from_fn(|k| c[k]))
                .collect(),
            beat_times,
            beat_frames: beat_frames.into_iter().map(|f| f as usize).collect(),
            downbeat_times,
            tempo_bpm: tempo.first().copied().unwrap_or(0.0),
        },
        reference_beats,
        cached: true,
    })
}

fn read_vec<T: npyz::Deserialize>(
    npz: &mut npyz::npz::NpzArchive<std::io::BufReader<std::fs::File>>,
    path: &Path,
    name: &str,
) -> Result<Vec<T>, DataError> {
    npz.by_name(name)
        .map_err(|e| DataError::io(path, e))?
        .ok_or_else(|| DataError::corrupt(path, format!("no array `{name}`")))?
        .into_vec()
        .map_err(|e| DataError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiling_repeats_whole_loops() {
        let a = Audio {
            samples: vec![0.0, 1.0, 2.0, 3.0],
            sample_rate: 4,
        };
        assert_eq!(tile(&a, 2.5).samples.len(), 12);
        assert_eq!(tile(&a, 0.1).samples.len(), 4);
        assert_eq!(tile(&a, f64::INFINITY).samples.len(), 4);
        let empty = Audio {
            samples: vec![],
            sample_rate: 4,
        };
        assert!(tile(&empty, 3.0).samples.is_empty());
    }

    #[test]
    fn cache_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.npz");
        let song = AnalysedSong {
            music: Music {
                mfcc: vec![[0.5; 26], [-1.0; 26]],
                beat_times: vec![0.1, 0.6],
                beat_frames: vec![2, 14],
                downbeat_times: vec![0.1],
                tempo_bpm: 120.0,
            },
            reference_beats: vec![0.125],
            cached: false,
        };
        write_cache(&path, &song).unwrap();
        let back = read_cache(&path).unwrap();
        assert_eq!(back.music, song.music);
        assert_eq!(back.reference_beats, song.reference_beats);
        std::fs::write(&path, b"junk").unwrap();
        assert!(read_cache(&path).is_err());
    }
}
