//! The paired corpus on disk: `manifest.json` (provenance of every song and window) plus
//! `windows.npz` (`positions` f32 [N, W, 17, 3], `mfcc` f32 [N, W, 26], `beats` u8 [N, W],
//! `level` f32 [N, W]: the [song-level loudness](crate::song_cues::song_level)).
//!
//! Windows are [`WINDOW`] = 480 frames (20 s at 24 fps, the model's context) with a
//! [`HOP`] = 240-frame hop (50% overlap); a song's last window is aligned to its end so no tail
//! is lost. Songs shorter than one window are listed in the manifest but give no window. Both
//! files are written to a temporary name in the same folder and renamed, the npz first and the
//! manifest last, so a folder with a manifest always holds a complete corpus.

use crate::DataError;
use crate::choreograph::{Choreography, Placement};
use crate::song_cues::song_level;
use choreo_motion::{Fps, Motion, Skeleton};
use npyz::WriterBuilder;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Frames per window (20 s at 24 fps).
pub const WINDOW: usize = 480;
/// Frames between window starts (50% overlap).
pub const HOP: usize = 240;
/// Frame rate of the corpus.
pub const FPS: f64 = 24.0;
const JOINTS: usize = 17;
const MANIFEST: &str = "manifest.json";
const WINDOWS: &str = "windows.npz";

/// Which side of the song-level split a window is on. Songs are never in both.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// 80% of the songs: what the model is fitted on.
    Train,
    /// 20% of the songs, held out: validation loss during training and every evaluation.
    Test,
}

/// One training example: 480 frames of dance with the music features of the same frames.
#[derive(Debug, Clone, PartialEq)]
pub struct Window {
    pub song: String,
    pub split: Split,
    /// H36M joint positions in metres, frame-major (`frames * 17`), 24 fps.
    pub positions: Vec<[f32; 3]>,
    /// 13 MFCC + 13 deltas per frame (unnormalised, as `SongFeatures::mfcc26`).
    pub mfcc: Vec<[f32; 26]>,
    /// Music beat on this frame.
    pub beats: Vec<bool>,
    /// The [song-level loudness](crate::song_cues::song_level) of each frame, ranked over the
    /// whole song (which the window alone cannot tell).
    pub level: Vec<f32>,
    /// Style label of the move pool the dance was made from.
    pub style: String,
}

impl Window {
    pub fn num_frames(&self) -> usize {
        self.beats.len()
    }

    /// The window's dance as a 24 fps H36M [`Motion`].
    pub fn motion(&self) -> Result<Motion, DataError> {
        Ok(Motion::new(
            Fps::new(FPS)?,
            Skeleton::h36m(),
            self.positions.clone(),
        )?)
    }

    /// The music's loudness, one value per frame: MFCC coefficient 0, the orthonormal DCT-II's
    /// first coefficient of the 128-band log-mel spectrum (dB), i.e. √128 × the mean log-mel
    /// power in dB (unnormalised, as the corpus stores it). What energy following and the
    /// choreographer's intensity matching read as loudness; correlations ignore its scale.
    pub fn loudness(&self) -> Vec<f32> {
        self.mfcc.iter().map(|m| m[0]).collect()
    }

    /// Frames of the music beats of the window, from its first frame.
    pub fn beat_frames(&self) -> Vec<usize> {
        (0..self.num_frames()).filter(|&f| self.beats[f]).collect()
    }

    /// Times (s) of the music beats of the window, from its first frame.
    pub fn beat_times(&self) -> Vec<f64> {
        self.beat_frames()
            .into_iter()
            .map(|f| f as f64 / FPS)
            .collect()
    }
}

/// Music of one song on the 24 fps grid, as the audio front end reports it.
#[derive(Debug, Clone, PartialEq)]
pub struct Music {
    pub mfcc: Vec<[f32; 26]>,
    pub beat_times: Vec<f64>,
    pub beat_frames: Vec<usize>,
    /// The beats that start a bar (s); empty when the tracker does not find bars.
    pub downbeat_times: Vec<f64>,
    pub tempo_bpm: f64,
}

/// A song with the dance made for it, ready to be cut into windows.
#[derive(Debug, Clone)]
pub struct PairedSong {
    pub name: String,
    /// Where the music came from (a path or a package file), for provenance.
    pub source: String,
    pub style: String,
    pub split: Split,
    pub music: Music,
    pub dance: Choreography,
}

/// Provenance of one song.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SongEntry {
    pub name: String,
    pub source: String,
    pub style: String,
    pub split: Split,
    pub frames: usize,
    pub tempo_bpm: f64,
    pub num_beats: usize,
    pub placements: Vec<Placement>,
}

/// Provenance of one window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WindowEntry {
    pub song: String,
    pub split: Split,
    pub style: String,
    pub start_frame: usize,
    pub frames: usize,
    /// Source clips of the moves overlapping the window (sorted, unique; `"hold"` for holds).
    pub clips: Vec<String>,
    /// Smallest and largest warp factor of those moves.
    pub warp_min: f64,
    pub warp_max: f64,
}

/// Provenance of one source clip.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClipEntry {
    pub name: String,
    pub source: String,
    pub style: String,
    pub seconds: f64,
    pub motion_beats: usize,
}

/// A song left out of the corpus and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkippedSong {
    pub song: String,
    pub reason: String,
}

/// Which beat tracker placed a corpus's beats, recorded so that a model trained on it hears the
/// beats of new songs from the same tracker.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BeatSource {
    /// librosa's `beat_track` reproduced exactly (every corpus from before the field).
    #[default]
    Librosa,
    /// choreo's beat network and its tempo/phase DBN.
    Learned,
}

impl From<choreo_audio::BeatTracker> for BeatSource {
    fn from(t: choreo_audio::BeatTracker) -> Self {
        match t {
            choreo_audio::BeatTracker::Librosa => Self::Librosa,
            choreo_audio::BeatTracker::Learned => Self::Learned,
        }
    }
}

impl From<BeatSource> for choreo_audio::BeatTracker {
    fn from(b: BeatSource) -> Self {
        match b {
            BeatSource::Librosa => Self::Librosa,
            BeatSource::Learned => Self::Learned,
        }
    }
}

/// `manifest.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format_version: u32,
    pub fps: f64,
    pub window: usize,
    pub hop: usize,
    pub seed: u64,
    /// How the dances were made, in words (for the model card).
    pub method: String,
    pub clips: Vec<ClipEntry>,
    pub songs: Vec<SongEntry>,
    pub windows: Vec<WindowEntry>,
    /// Songs left out (too few beats, undecodable) and why.
    #[serde(default)]
    pub skipped: Vec<SkippedSong>,
    /// The tracker every song's beats came from.
    #[serde(default)]
    pub beat_tracker: BeatSource,
}

impl Manifest {
    /// Minutes of paired music-dance (each song counted once) on one side of the split, or all.
    pub fn minutes(&self, split: Option<Split>) -> f64 {
        self.songs
            .iter()
            .filter(|s| split.is_none_or(|x| s.split == x))
            .map(|s| s.frames as f64 / self.fps / 60.0)
            .sum()
    }
}

/// A loaded corpus.
#[derive(Debug, Clone)]
pub struct Corpus {
    pub manifest: Manifest,
    windows: Vec<Window>,
}

/// Window start frames for a song of `frames` frames: every `hop` frames, plus one aligned to
/// the end when the regular windows leave a tail; none when the song is shorter than `window`.
pub fn window_starts(frames: usize, window: usize, hop: usize) -> Vec<usize> {
    if window == 0 || hop == 0 || frames < window {
        return Vec::new();
    }
    let mut starts: Vec<usize> = (0..=frames - window).step_by(hop).collect();
    if starts.last().is_some_and(|&s| s + window < frames) {
        starts.push(frames - window);
    }
    starts
}

impl Corpus {
    /// Cuts every song into windows. A song whose music and dance disagree in length is cut to
    /// the shorter of the two.
    pub fn from_songs(songs: &[PairedSong], seed: u64, clips: Vec<ClipEntry>) -> Self {
        let mut windows = Vec::new();
        let mut entries = Vec::new();
        let mut song_entries = Vec::new();
        for song in songs {
            let frames = song.dance.frames.min(song.music.mfcc.len());
            let level = song_level(&song.music.mfcc, FPS);
            let mut flags = vec![false; frames];
            for &b in &song.music.beat_frames {
                if let Some(f) = flags.get_mut(b) {
                    *f = true;
                }
            }
            for start in window_starts(frames, WINDOW, HOP) {
                let end = start + WINDOW;
                let overlapping: Vec<&Placement> = song
                    .dance
                    .placements
                    .iter()
                    .filter(|p| p.start_frame < end && p.end_frame > start)
                    .collect();
                let mut clip_names: Vec<String> = overlapping
                    .iter()
                    .map(|p| p.clip.clone().unwrap_or_else(|| "hold".into()))
                    .collect();
                clip_names.sort();
                clip_names.dedup();
                let factors = overlapping.iter().flat_map(|p| p.warp_factors.iter());
                let warp_min = factors.clone().copied().fold(f64::INFINITY, f64::min);
                let warp_max = factors.copied().fold(f64::NEG_INFINITY, f64::max);
                entries.push(WindowEntry {
                    song: song.name.clone(),
                    split: song.split,
                    style: song.style.clone(),
                    start_frame: start,
                    frames: WINDOW,
                    clips: clip_names,
                    warp_min: if warp_min.is_finite() { warp_min } else { 1.0 },
                    warp_max: if warp_max.is_finite() { warp_max } else { 1.0 },
                });
                windows.push(Window {
                    song: song.name.clone(),
                    split: song.split,
                    positions: song.dance.positions[start * JOINTS..end * JOINTS].to_vec(),
                    mfcc: song.music.mfcc[start..end].to_vec(),
                    beats: flags[start..end].to_vec(),
                    level: level[start..end].to_vec(),
                    style: song.style.clone(),
                });
            }
            song_entries.push(SongEntry {
                name: song.name.clone(),
                source: song.source.clone(),
                style: song.style.clone(),
                split: song.split,
                frames,
                tempo_bpm: song.music.tempo_bpm,
                num_beats: song.music.beat_frames.len(),
                placements: song.dance.placements.clone(),
            });
        }
        let manifest = Manifest {
            format_version: 1,
            fps: FPS,
            window: WINDOW,
            hop: HOP,
            seed,
            method: "beat-synchronous retiming of real motion capture (Kim et al. 2003): clips \
                     cut at motion beats into moves, moves time-warped (0.5x-2x) so motion beats \
                     land on the song's beats, chained through a pose-similarity motion graph \
                     with blended joins; not recorded dance"
                .into(),
            clips,
            songs: song_entries,
            windows: entries,
            skipped: Vec::new(),
            beat_tracker: BeatSource::default(),
        };
        Self { manifest, windows }
    }

    /// Windows on one side of the split, in manifest order.
    pub fn windows(&self, split: Split) -> impl Iterator<Item = &Window> {
        self.windows.iter().filter(move |w| w.split == split)
    }

    pub fn all_windows(&self) -> &[Window] {
        &self.windows
    }

    /// Writes `dir/windows.npz` then `dir/manifest.json`, each atomically; creates `dir`.
    pub fn save(&self, dir: &Path) -> Result<(), DataError> {
        std::fs::create_dir_all(dir).map_err(|e| DataError::io(dir, e))?;
        let npz_path = dir.join(WINDOWS);
        atomic_write(&npz_path, |file| self.write_npz(file))?;
        let json = serde_json::to_vec_pretty(&self.manifest).map_err(|e| DataError::Json {
            path: dir.join(MANIFEST),
            source: e,
        })?;
        atomic_write(&dir.join(MANIFEST), |file| {
            std::io::Write::write_all(file, &json)
        })
    }

    fn write_npz(&self, file: &mut std::fs::File) -> std::io::Result<()> {
        let n = self.windows.len() as u64;
        let w = WINDOW as u64;
        let mut npz = npyz::npz::NpzWriter::new(std::io::BufWriter::new(file));
        {
            let mut a = npz
                .array::<f32>("positions", crate::npz_entry())?
                .default_dtype()
                .shape(&[n, w, JOINTS as u64, 3])
                .begin_nd()?;
            for win in &self.windows {
                a.extend(win.positions.iter().flatten().copied())?;
            }
            a.finish()?;
        }
        {
            let mut a = npz
                .array::<f32>("mfcc", crate::npz_entry())?
                .default_dtype()
                .shape(&[n, w, 26])
                .begin_nd()?;
            for win in &self.windows {
                a.extend(win.mfcc.iter().flatten().copied())?;
            }
            a.finish()?;
        }
        {
            let mut a = npz
                .array::<u8>("beats", crate::npz_entry())?
                .default_dtype()
                .shape(&[n, w])
                .begin_nd()?;
            for win in &self.windows {
                a.extend(win.beats.iter().map(|&b| u8::from(b)))?;
            }
            a.finish()?;
        }
        {
            let mut a = npz
                .array::<f32>("level", crate::npz_entry())?
                .default_dtype()
                .shape(&[n, w])
                .begin_nd()?;
            for win in &self.windows {
                a.extend(win.level.iter().copied())?;
            }
            a.finish()?;
        }
        let mut inner = npz.zip_writer().finish().map_err(std::io::Error::other)?;
        std::io::Write::flush(&mut inner)
    }

    /// Loads a corpus written by [`Corpus::save`], checking that the arrays match the manifest.
    pub fn load(dir: &Path) -> Result<Self, DataError> {
        let manifest_path = dir.join(MANIFEST);
        let text = std::fs::read(&manifest_path).map_err(|e| DataError::io(&manifest_path, e))?;
        let manifest: Manifest = serde_json::from_slice(&text).map_err(|e| DataError::Json {
            path: manifest_path.clone(),
            source: e,
        })?;
        let npz_path = dir.join(WINDOWS);
        let mut npz =
            npyz::npz::NpzArchive::open(&npz_path).map_err(|e| DataError::io(&npz_path, e))?;
        let n = manifest.windows.len();
        let w = manifest.window;
        let positions: Vec<f32> = read_array(&mut npz, &npz_path, "positions", &[n, w, JOINTS, 3])?;
        let mfcc: Vec<f32> = read_array(&mut npz, &npz_path, "mfcc", &[n, w, 26])?;
        let beats: Vec<u8> = read_array(&mut npz, &npz_path, "beats", &[n, w])?;
        // Corpora built before the song-level loudness lack the array; say how to get it.
        let has_level = npz
            .by_name("level")
            .map_err(|e| DataError::io(&npz_path, e))?
            .is_some();
        if !has_level {
            return Err(DataError::corrupt(
                &npz_path,
                "has no array `level` (the song-level loudness): the corpus predates it; \
                 rebuild it with `choreo data build`",
            ));
        }
        let level: Vec<f32> = read_array(&mut npz, &npz_path, "level", &[n, w])?;
        let level_bound = 3f32.sqrt() + 1e-4;
        let mut windows = Vec::with_capacity(n);
        for (i, entry) in manifest.windows.iter().enumerate() {
            let p = &positions[i * w * JOINTS * 3..(i + 1) * w * JOINTS * 3];
            let m = &mfcc[i * w * 26..(i + 1) * w * 26];
            let l = &level[i * w..(i + 1) * w];
            if let Some(bad) = p.iter().chain(m).position(|v| !v.is_finite()) {
                return Err(DataError::corrupt(
                    &npz_path,
                    format!("window {i} holds a non-finite value (element {bad})"),
                ));
            }
            if let Some(bad) = l
                .iter()
                .position(|v| !v.is_finite() || v.abs() > level_bound)
            {
                return Err(DataError::corrupt(
                    &npz_path,
                    format!(
                        "array `level`, window {i}, frame {bad}: {} is outside the rank's range \
                         ±√3",
                        l[bad]
                    ),
                ));
            }
            windows.push(Window {
                song: entry.song.clone(),
                split: entry.split,
                positions: p.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
                mfcc: m
                    .chunks_exact(26)
                    .map(|c| std::array::from_fn(|k| c[k]))
                    .collect(),
                beats: beats[i * w..(i + 1) * w].iter().map(|&b| b != 0).collect(),
                level: l.to_vec(),
                style: entry.style.clone(),
            });
        }
        Ok(Self { manifest, windows })
    }
}

fn read_array<T: npyz::Deserialize>(
    npz: &mut npyz::npz::NpzArchive<std::io::BufReader<std::fs::File>>,
    path: &Path,
    name: &str,
    shape: &[usize],
) -> Result<Vec<T>, DataError> {
    let file = npz
        .by_name(name)
        .map_err(|e| DataError::io(path, e))?
        .ok_or_else(|| DataError::corrupt(path, format!("has no array `{name}`")))?;
    let found: Vec<usize> = file.shape().iter().map(|&d| d as usize).collect();
    if found != shape {
        return Err(DataError::corrupt(
            path,
            format!("array `{name}` has shape {found:?}, the manifest implies {shape:?}"),
        ));
    }
    file.into_vec::<T>()
        .map_err(|e| DataError::corrupt(path, format!("array `{name}`: {e}")))
}

/// Writes through `fill` into `path.tmp-<pid>` in the same folder, syncs, then renames over
/// `path`; on any error the temporary file is removed and `path` is untouched.
pub fn atomic_write(
    path: &Path,
    fill: impl FnOnce(&mut std::fs::File) -> std::io::Result<()>,
) -> Result<(), DataError> {
    choreo_atomic::write_with(path, fill).map_err(|e| DataError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn song(name: &str, frames: usize, split: Split) -> PairedSong {
        PairedSong {
            name: name.into(),
            source: format!("test/{name}.ogg"),
            style: "test".into(),
            split,
            music: Music {
                mfcc: (0..frames).map(|f| [f as f32; 26]).collect(),
                beat_times: vec![],
                beat_frames: (0..frames).step_by(12).collect(),
                downbeat_times: vec![],
                tempo_bpm: 120.0,
            },
            dance: Choreography {
                fps: 24.0,
                frames,
                positions: (0..frames * 17).map(|i| [i as f32, 0.5, -1.0]).collect(),
                placements: vec![Placement {
                    clip: Some("clip".into()),
                    mirrored: false,
                    source_start_s: 0.0,
                    source_end_s: 1.0,
                    start_frame: 0,
                    end_frame: frames,
                    warp_factors: vec![0.8, 1.25],
                    step: 2,
                    join_cost_m: 0.0,
                    music_rank: None,
                    energy_rank: None,
                    echo: false,
                }],
                placed_beats: vec![],
            },
        }
    }

    #[test]
    fn windows_overlap_by_half_and_cover_the_tail() {
        assert_eq!(window_starts(480, 480, 240), vec![0]);
        assert_eq!(window_starts(960, 480, 240), vec![0, 240, 480]);
        assert_eq!(window_starts(1000, 480, 240), vec![0, 240, 480, 520]);
        assert!(window_starts(479, 480, 240).is_empty());
        assert!(window_starts(1000, 480, 0).is_empty());
    }

    #[test]
    fn save_load_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let songs = [
            song("a", 1000, Split::Train),
            song("b", 300, Split::Test),
            song("c", 500, Split::Test),
        ];
        let corpus = Corpus::from_songs(&songs, 9, vec![]);
        assert_eq!(corpus.windows(Split::Train).count(), 4);
        assert_eq!(corpus.windows(Split::Test).count(), 2); // c: 0 and 20; b is too short
        assert!((corpus.manifest.minutes(None) - 1800.0 / 24.0 / 60.0).abs() < 1e-9);
        corpus.save(dir.path()).unwrap();
        let back = Corpus::load(dir.path()).unwrap();
        assert_eq!(back.manifest, corpus.manifest);
        assert_eq!(back.all_windows(), corpus.all_windows());
        let last = back.windows(Split::Train).last().unwrap();
        // The tail window of song a starts at frame 520: its data comes from there.
        assert_eq!(last.mfcc[0][0], 520.0);
        assert_eq!(last.positions[0][0], (520 * 17) as f32);
        // Beats every 12 frames: 528 is one (index 8), 524 is not.
        assert!(last.beats[8] && !last.beats[4]);
        let e = &back.manifest.windows[3];
        assert_eq!((e.start_frame, e.warp_min, e.warp_max), (520, 0.8, 1.25));
        // No temporary files are left behind.
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 2, "{names:?}");
    }

    #[test]
    fn damaged_corpora_give_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let err = Corpus::load(dir.path()).unwrap_err();
        assert!(err.to_string().contains("manifest.json"), "{err}");
        let corpus = Corpus::from_songs(&[song("a", 480, Split::Train)], 0, vec![]);
        corpus.save(dir.path()).unwrap();
        // A manifest promising more windows than the npz holds.
        let mut m = corpus.manifest.clone();
        m.windows.push(m.windows[0].clone());
        std::fs::write(dir.path().join(MANIFEST), serde_json::to_vec(&m).unwrap()).unwrap();
        let err = Corpus::load(dir.path()).unwrap_err();
        assert!(err.to_string().contains("shape"), "{err}");
        // A truncated npz.
        corpus.save(dir.path()).unwrap();
        let npz = dir.path().join(WINDOWS);
        let bytes = std::fs::read(&npz).unwrap();
        std::fs::write(&npz, &bytes[..bytes.len() / 2]).unwrap();
        let err = Corpus::load(dir.path()).unwrap_err();
        assert!(err.to_string().contains("windows.npz"), "{err}");
        std::fs::write(dir.path().join(MANIFEST), b"{not json").unwrap();
        let err = Corpus::load(dir.path()).unwrap_err();
        assert!(err.to_string().contains("JSON"), "{err}");
    }

    #[test]
    fn the_song_level_is_ranked_over_the_whole_song_and_checked_on_load() {
        let dir = tempfile::tempdir().unwrap();
        // MFCC 0 rises through the song, so the level rises too, and the tail window (frames
        // 520-999) holds the song's loudest frames, which it could not know from its own music.
        let mut corpus = Corpus::from_songs(&[song("a", 1000, Split::Train)], 0, vec![]);
        let whole = song_level(&song("a", 1000, Split::Train).music.mfcc, FPS);
        for (w, e) in corpus.all_windows().iter().zip(&corpus.manifest.windows) {
            assert_eq!(w.level, whole[e.start_frame..e.start_frame + WINDOW]);
        }
        let first = &corpus.all_windows()[0];
        assert!(first.level[0] < -1.7 && first.level[479] < 0.3);
        let tail = corpus.all_windows().last().unwrap();
        assert!(tail.level[479] > 1.7);
        // A level outside the rank's range names the array, window and frame.
        corpus.windows[1].level[7] = 2.5;
        corpus.save(dir.path()).unwrap();
        let err = Corpus::load(dir.path()).unwrap_err().to_string();
        assert!(err.contains("`level`, window 1, frame 7"), "{err}");
        // A corpus from before the level says how to get one.
        let npz = dir.path().join(WINDOWS);
        let file = std::fs::File::create(&npz).unwrap();
        let mut w = npyz::npz::NpzWriter::new(std::io::BufWriter::new(file));
        let n = corpus.windows.len() as u64;
        for (name, shape, len) in [
            ("positions", vec![n, 480, 17, 3], n as usize * 480 * 51),
            ("mfcc", vec![n, 480, 26], n as usize * 480 * 26),
        ] {
            let mut a = w
                .array::<f32>(name, crate::npz_entry())
                .unwrap()
                .default_dtype()
                .shape(&shape)
                .begin_nd()
                .unwrap();
            a.extend(std::iter::repeat_n(0f32, len)).unwrap();
            a.finish().unwrap();
        }
        let mut a = w
            .array::<u8>("beats", crate::npz_entry())
            .unwrap()
            .default_dtype()
            .shape(&[n, 480])
            .begin_nd()
            .unwrap();
        a.extend(std::iter::repeat_n(0u8, n as usize * 480))
            .unwrap();
        a.finish().unwrap();
        let mut inner = w.zip_writer().finish().unwrap();
        std::io::Write::flush(&mut inner).unwrap();
        let err = Corpus::load(dir.path()).unwrap_err().to_string();
        assert!(
            err.contains("no array `level`") && err.contains("choreo data build"),
            "{err}"
        );
    }
}
