//! `choreo data build`: from the fetched sources (docs/ARCHITECTURE.md §4) to a saved corpus.
//!
//! 1. Every motion clip is read, retargeted to H36M and put on the floor; the clips form one
//!    [`MoveLibrary`].
//! 2. Every song is analysed (cached, see [`crate::music`]).
//! 3. Songs are split 80/20 by song, stratified by source group ([`crate::split`]), and each
//!    song gets a style pool: round-robin over a seeded shuffle so pools are balanced
//!    ([`StyleRule::Shuffled`]), or from its music's tempo and timbre ([`StyleRule::Music`],
//!    [`crate::style_match`]).
//! 4. Each song's dance is synthesised from its pool's moves ([`crate::choreograph`]) with a
//!    random stream seeded by the build seed and the song name only, so a song's dance does
//!    not change when other songs are added or removed.

use crate::choreograph::{ChoreoParams, MusicCues, choreograph_to_music};
use crate::corpus::{ClipEntry, Corpus, PairedSong, SkippedSong, Split};
use crate::expression::{ExpressionParams, express};
use crate::graph::{ClipInput, LibraryParams, MoveLibrary};
use crate::music::{MusicSource, analyze};
use crate::style_match::{SongTraits, pools_from_music};
use crate::{DataError, split};
use choreo_motion::{Motion, h36m};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A motion clip file (BVH, DeepMimic, ... anything `choreo_motion::io::read` reads).
#[derive(Debug, Clone, PartialEq)]
pub struct ClipSource {
    pub path: PathBuf,
}

impl ClipSource {
    pub fn name(&self) -> String {
        stem(&self.path)
    }
}

/// A song and its group for the stratified split (e.g. `nexuiz`, `openmsx`, `loops`).
#[derive(Debug, Clone, PartialEq)]
pub struct SongSource {
    pub source: MusicSource,
    pub group: String,
}

/// A style: a name and the clips (file stems) whose moves it may use.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pool {
    pub name: String,
    pub clips: Vec<String>,
}

/// Everything a build reads.
#[derive(Debug, Clone, PartialEq)]
pub struct Sources {
    pub clips: Vec<ClipSource>,
    pub songs: Vec<SongSource>,
}

impl Sources {
    /// Keeps the first `n` songs of each group (source) and drops the rest: a small corpus for
    /// quick builds and tests.
    pub fn limit_songs_per_group(&mut self, n: usize) {
        let mut seen = std::collections::HashMap::<String, usize>::new();
        self.songs.retain(|s| {
            let count = seen.entry(s.group.clone()).or_insert(0);
            *count += 1;
            *count <= n
        });
    }
}

/// The data folder [`default_sources`] reads when none is given: `$CHOREO_DATA_DIR`, else
/// `.data` in the working directory (where `scripts/fetch-test-data` puts it).
pub fn default_data_dir() -> PathBuf {
    std::env::var_os("CHOREO_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(".data"))
}

/// Settings of [`build`]; [`Default`] gives the shipped corpus.
#[derive(Debug, Clone)]
pub struct BuildConfig {
    pub seed: u64,
    /// Fraction of songs held out per group (default 0.2).
    pub test_fraction: f64,
    pub pools: Vec<Pool>,
    pub library: LibraryParams,
    pub choreo: ChoreoParams,
    /// How the music shapes each frame's amplitude and bounce (default: on; `None` keeps the
    /// moves as captured).
    pub expression: Option<ExpressionParams>,
    /// Songs are cut to this length in seconds (default: whole songs).
    pub max_song_seconds: Option<f64>,
    /// Where analysed features are cached (default: none).
    pub cache_dir: Option<PathBuf>,
    /// Songs with fewer detected beats are skipped (default 8).
    pub min_beats: usize,
    /// The beat tracker every song's beats come from (default: librosa's).
    pub beats: choreo_audio::BeatTracker,
    /// How each song's move pool is chosen (default: shuffled, as the corpora before
    /// [`StyleRule::Music`]).
    pub styles: StyleRule,
}

/// How [`build`] gives each song a style (move pool).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum StyleRule {
    /// Round-robin over a seeded shuffle of the songs: balanced, and unrelated to the music.
    #[default]
    Shuffled,
    /// From the music's tempo and timbre ([`crate::style_match`]): calm music gets the calmest
    /// pool, driving music the liveliest.
    Music,
}

impl Default for BuildConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            test_fraction: 0.2,
            pools: default_pools(),
            library: LibraryParams::default(),
            choreo: ChoreoParams::default(),
            expression: Some(ExpressionParams::default()),
            max_song_seconds: None,
            cache_dir: None,
            min_beats: 8,
            beats: choreo_audio::BeatTracker::Librosa,
            styles: StyleRule::Shuffled,
        }
    }
}

/// The three styles of the shipped corpus. Floor work (crawl, roll, get-ups) and the backflip
/// are left out: they do not chain into standing dance.
pub fn default_pools() -> Vec<Pool> {
    let pool = |name: &str, clips: &[&str]| Pool {
        name: name.into(),
        clips: clips.iter().map(|c| (*c).to_string()).collect(),
    };
    vec![
        pool(
            "dance",
            &[
                "humanoid3d_dance_a",
                "humanoid3d_dance_b",
                "humanoid3d_spin",
            ],
        ),
        pool(
            "martial",
            &[
                "Boxing_Toes",
                "humanoid3d_punch",
                "humanoid3d_kick",
                "humanoid3d_spinkick",
            ],
        ),
        pool(
            "freestyle",
            &[
                "humanoid3d_dance_a",
                "humanoid3d_dance_b",
                "humanoid3d_jump",
                "humanoid3d_walk",
                "humanoid3d_run",
                "humanoid3d_cartwheel",
                "01_01",
                "01_03",
                "Boxing_Toes",
            ],
        ),
    ]
}

/// The sources in a data folder laid out by `scripts/fetch-test-data`: `bvh/*.bvh`,
/// `deepmimic/humanoid3d_*.txt`, `music/nexuiz/*.ogg`, `music/openmsx/*.mid` (rendered with
/// `music/TimGM6mb.sf2`) and `loops/loop_*.flac` (tiled to 40 s). Missing folders are skipped;
/// an empty result is an error.
pub fn default_sources(data: &Path) -> Result<Sources, DataError> {
    let list = |dir: &str, ext: &str| -> Vec<PathBuf> {
        let Ok(entries) = std::fs::read_dir(data.join(dir)) else {
            return Vec::new();
        };
        let mut v: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == ext))
            .collect();
        v.sort();
        v
    };
    let mut clips: Vec<ClipSource> = list("bvh", "bvh")
        .into_iter()
        .map(|path| ClipSource { path })
        .collect();
    clips.extend(
        list("deepmimic", "txt")
            .into_iter()
            .map(|path| ClipSource { path }),
    );
    let mut songs: Vec<SongSource> = list("music/nexuiz", "ogg")
        .into_iter()
        .map(|p| SongSource {
            source: MusicSource::File(p),
            group: "nexuiz".into(),
        })
        .collect();
    let soundfont = data.join("music/TimGM6mb.sf2");
    if soundfont.exists() {
        songs.extend(
            list("music/openmsx", "mid")
                .into_iter()
                .map(|midi| SongSource {
                    source: MusicSource::Midi {
                        midi,
                        soundfont: soundfont.clone(),
                    },
                    group: "openmsx".into(),
                }),
        );
    }
    songs.extend(list("loops", "flac").into_iter().map(|path| SongSource {
        source: MusicSource::Loop {
            path,
            min_seconds: 40.0,
        },
        group: "loops".into(),
    }));
    if clips.is_empty() || songs.is_empty() {
        return Err(DataError::corrupt(
            data,
            format!(
                "holds {} motion clips and {} songs; run scripts/fetch-corpus-sources",
                clips.len(),
                songs.len()
            ),
        ));
    }
    Ok(Sources { clips, songs })
}

/// What happened during a build, for progress reporting.
#[derive(Debug, Clone, PartialEq)]
pub enum BuildEvent {
    ClipLoaded {
        name: String,
        seconds: f64,
    },
    ClipSkipped {
        name: String,
        reason: String,
    },
    /// A song's music was analysed (first pass, every song).
    SongAnalysed {
        index: usize,
        total: usize,
        name: String,
        cached: bool,
    },
    /// A song was danced (second pass).
    SongDone {
        index: usize,
        total: usize,
        name: String,
        cached: bool,
    },
    SongSkipped {
        name: String,
        reason: String,
    },
}

/// Builds the corpus in memory (call [`Corpus::save`] to write it).
pub fn build(
    sources: &Sources,
    cfg: &BuildConfig,
    progress: &mut dyn FnMut(&BuildEvent),
) -> Result<Corpus, DataError> {
    let wanted: Vec<&str> = cfg
        .pools
        .iter()
        .flat_map(|p| p.clips.iter().map(String::as_str))
        .collect();
    let mut inputs = Vec::new();
    let mut clip_entries = Vec::new();
    for clip in &sources.clips {
        let name = clip.name();
        if !wanted.contains(&name.as_str()) {
            continue;
        }
        let motion = match load_clip(&clip.path) {
            Ok(m) => m,
            Err(e) => {
                // A clip the readers reject costs variety, not the corpus.
                progress(&BuildEvent::ClipSkipped {
                    name,
                    reason: e.to_string(),
                });
                continue;
            }
        };
        let styles: Vec<&str> = cfg
            .pools
            .iter()
            .filter(|p| p.clips.contains(&name))
            .map(|p| p.name.as_str())
            .collect();
        progress(&BuildEvent::ClipLoaded {
            name: name.clone(),
            seconds: motion.duration_seconds(),
        });
        clip_entries.push(ClipEntry {
            name: name.clone(),
            source: clip.path.display().to_string(),
            style: styles.join(","),
            seconds: motion.duration_seconds(),
            motion_beats: 0,
        });
        inputs.push(ClipInput {
            name,
            style: styles.join(","),
            motion,
        });
    }
    let library = MoveLibrary::new(&inputs, &cfg.library)?;
    for entry in &mut clip_entries {
        entry.motion_beats = library
            .variants
            .iter()
            .find(|v| v.clip == entry.name && !v.mirrored)
            .map_or(0, |v| v.beats.len());
    }

    let names: Vec<(String, String)> = sources
        .songs
        .iter()
        .map(|s| (s.source.name(), s.group.clone()))
        .collect();
    let splits = split::assign(&names, cfg.test_fraction, cfg.seed);

    // First every song's music (a song that cannot be analysed is skipped), since a style
    // chosen from the music needs all songs' traits before the first dance.
    let mut analysed_songs = Vec::new();
    let mut skipped = Vec::new();
    let total = sources.songs.len();
    for (i, song) in sources.songs.iter().enumerate() {
        let name = names[i].0.clone();
        let skip =
            |reason: String, skipped: &mut Vec<SkippedSong>| skip_song(&name, reason, skipped);
        let analysed = match analyze(&song.source, cfg.cache_dir.as_deref(), cfg.beats) {
            Ok(a) => a,
            Err(e) => {
                // One undecodable song must not sink a corpus of fifty.
                progress(&skip(e.to_string(), &mut skipped));
                continue;
            }
        };
        let mut music = analysed.music;
        if let Some(max) = cfg.max_song_seconds {
            let frames = (max * crate::corpus::FPS) as usize;
            music.mfcc.truncate(frames);
            music.beat_frames.retain(|&f| f < frames);
            music.beat_times.retain(|&t| t < max);
            music.downbeat_times.retain(|&t| t < max);
        }
        if music.beat_times.len() < cfg.min_beats {
            let reason = format!("only {} beats detected", music.beat_times.len());
            progress(&skip(reason, &mut skipped));
            continue;
        }
        let Some(traits) = SongTraits::of(&music) else {
            progress(&skip("no tempo or no frames".into(), &mut skipped));
            continue;
        };
        progress(&BuildEvent::SongAnalysed {
            index: i,
            total,
            name: name.clone(),
            cached: analysed.cached,
        });
        analysed_songs.push((i, music, analysed.cached, traits));
    }
    let styles: Vec<String> = match cfg.styles {
        StyleRule::Shuffled => {
            let all = assign_styles(&names, &cfg.pools, cfg.seed);
            analysed_songs
                .iter()
                .map(|(i, ..)| all[*i].clone())
                .collect()
        }
        StyleRule::Music => {
            let traits: Vec<SongTraits> = analysed_songs.iter().map(|a| a.3).collect();
            let train: Vec<bool> = analysed_songs
                .iter()
                .map(|(i, ..)| splits[*i] == Split::Train)
                .collect();
            let energy: Vec<f64> = cfg.pools.iter().map(|p| pool_energy(&library, p)).collect();
            pools_from_music(&traits, &train, &energy, cfg.seed)
                .into_iter()
                .map(|p| cfg.pools[p].name.clone())
                .collect()
        }
    };

    let mut paired = Vec::new();
    for ((i, music, cached, _), style) in analysed_songs.into_iter().zip(styles) {
        let name = names[i].0.clone();
        let song = &sources.songs[i];
        let skip =
            |reason: String, skipped: &mut Vec<SkippedSong>| skip_song(&name, reason, skipped);
        let Some(pool) = cfg.pools.iter().find(|p| p.name == style) else {
            continue;
        };
        let duration = music.mfcc.len() as f64 / crate::corpus::FPS;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed ^ fnv1a(&name));
        let allowed = |v: &crate::graph::Variant| pool.clips.contains(&v.clip);
        // MFCC 0 is the frame's mean log-mel power: the loudness the moves' energy follows.
        let loudness: Vec<f64> = music.mfcc.iter().map(|m| f64::from(m[0])).collect();
        let cues = MusicCues {
            beats: &music.beat_times,
            downbeats: &music.downbeat_times,
            loudness: &loudness,
            mfcc: &music.mfcc,
        };
        let mut dance = match choreograph_to_music(
            &library,
            &allowed,
            &cues,
            duration,
            &cfg.choreo,
            &mut rng,
        ) {
            Ok(d) => d,
            Err(e) => {
                progress(&skip(e.to_string(), &mut skipped));
                continue;
            }
        };
        if let Some(expression) = &cfg.expression {
            // MFCC 1 is the spectral tilt: high for a bright sound, low for a dark one.
            let timbre: Vec<f64> = music.mfcc.iter().map(|m| f64::from(m[1])).collect();
            express(
                &mut dance.positions,
                dance.fps,
                &music.beat_times,
                &loudness,
                &timbre,
                expression,
            );
        }
        progress(&BuildEvent::SongDone {
            index: i,
            total,
            name: name.clone(),
            cached,
        });
        paired.push(PairedSong {
            name,
            source: song.source.path().display().to_string(),
            style: pool.name.clone(),
            split: splits[i],
            music,
            dance,
        });
    }
    if !paired.iter().any(|s| s.split == Split::Train) {
        return Err(DataError::NoMoves(
            "no training song survived (see the skipped songs)".into(),
        ));
    }
    let mut corpus = Corpus::from_songs(&paired, cfg.seed, clip_entries);
    corpus.manifest.skipped = skipped;
    corpus.manifest.beat_tracker = cfg.beats.into();
    Ok(corpus)
}

/// Reads a clip, retargets it to H36M and shifts it vertically so its feet rest on the floor
/// (the 10th percentile over frames of the lowest joint sits at the H36M rest ankle height,
/// 0.11 m), since the sources disagree about where the floor is.
pub fn load_clip(path: &Path) -> Result<Motion, DataError> {
    let raw = choreo_motion::io::read(path)?;
    let motion = choreo_motion::retarget::to_h36m(&raw)?;
    let name = stem(path);
    if motion.num_frames() < 2 {
        return Err(DataError::Clip {
            clip: name,
            problem: "has fewer than two frames".into(),
        });
    }
    let mut lows: Vec<f32> = motion
        .frames()
        .map(|f| f.iter().map(|p| p[1]).fold(f32::INFINITY, f32::min))
        .collect();
    lows.sort_by(f32::total_cmp);
    let floor = lows[lows.len() / 10];
    let ankle = h36m::REST_OFFSETS[h36m::HIP][1]
        + h36m::REST_OFFSETS[h36m::RHIP][1]
        + h36m::REST_OFFSETS[h36m::RKNEE][1]
        + h36m::REST_OFFSETS[h36m::RANKLE][1];
    let shift = ankle - floor;
    let (fps, skeleton, mut positions) = motion.into_parts();
    for p in &mut positions {
        p[1] += shift;
    }
    let motion = Motion::new(fps, skeleton, positions)?;
    tile_if_cyclic(&motion, CYCLIC_TILE_SECONDS)
}

/// Cyclic clips (last pose within [`CYCLIC_TOLERANCE_M`] of the first, like the DeepMimic
/// `"Loop": "wrap"` dances) are repeated to at least this many seconds, so that moves can cross
/// the loop point and short loops yield more than one or two beats.
pub const CYCLIC_TILE_SECONDS: f64 = 8.0;
/// Mean joint distance (m) between the canonical first and last pose of a cyclic clip.
pub const CYCLIC_TOLERANCE_M: f64 = 0.05;

/// Repeats a cyclic clip until it lasts `min_seconds`: each repeat drops its duplicated first
/// frame and is turned and moved to continue from where the previous one ended. Clips that do
/// not close on themselves are returned unchanged.
pub fn tile_if_cyclic(motion: &Motion, min_seconds: f64) -> Result<Motion, DataError> {
    use crate::facing::{canonical, pose_distance, rotate_y, yaw};
    let frames = motion.num_frames();
    if frames < 3 || motion.duration_seconds() >= min_seconds {
        return Ok(motion.clone());
    }
    let (first, last) = (motion.frame(0), motion.frame(frames - 1));
    if pose_distance(&canonical(first), &canonical(last)) > CYCLIC_TOLERANCE_M {
        return Ok(motion.clone());
    }
    let mut positions = motion.positions().to_vec();
    let j = motion.num_joints();
    while (positions.len() / j) as f64 / motion.fps().get() < min_seconds {
        let end: Vec<[f32; 3]> = positions[positions.len() - j..].to_vec();
        let turn = yaw(&end) - yaw(first);
        let (root0, target) = (first[0], end[0]);
        for f in 1..frames {
            for p in motion.frame(f) {
                let q = rotate_y(*p, turn, root0);
                positions.push([
                    q[0] - root0[0] + target[0],
                    q[1],
                    q[2] - root0[2] + target[2],
                ]);
            }
        }
    }
    Ok(Motion::new(
        motion.fps(),
        motion.skeleton().clone(),
        positions,
    )?)
}

/// Records that `name` was left out and why; the event to report.
fn skip_song(name: &str, reason: String, skipped: &mut Vec<SkippedSong>) -> BuildEvent {
    skipped.push(SkippedSong {
        song: name.to_string(),
        reason: reason.clone(),
    });
    BuildEvent::SongSkipped {
        name: name.to_string(),
        reason,
    }
}

/// Mean joint speed (m/s) of the moves `pool` may use: how lively its dancing is.
pub fn pool_energy(library: &MoveLibrary, pool: &Pool) -> f64 {
    let speeds: Vec<f64> = library
        .moves
        .iter()
        .filter(|m| pool.clips.contains(&library.variants[m.variant].clip))
        .map(|m| m.speed_mps)
        .collect();
    if speeds.is_empty() {
        0.0
    } else {
        speeds.iter().sum::<f64>() / speeds.len() as f64
    }
}

/// Style per song: songs sorted by name, shuffled by `seed`, then pools in turn.
fn assign_styles(songs: &[(String, String)], pools: &[Pool], seed: u64) -> Vec<String> {
    let mut order: Vec<usize> = (0..songs.len()).collect();
    order.sort_by(|&a, &b| songs[a].0.cmp(&songs[b].0));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed.wrapping_add(0x5354_594c));
    order.shuffle(&mut rng);
    let mut out = vec![String::new(); songs.len()];
    for (k, &i) in order.iter().enumerate() {
        if let Some(p) = pools.get(k % pools.len().max(1)) {
            out[i] = p.name.clone();
        }
    }
    out
}

/// FNV-1a, a stable (toolchain-independent) hash for per-song random streams.
fn fnv1a(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

fn stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn song_limit_applies_per_group_in_order() {
        let song = |name: &str, group: &str| SongSource {
            source: MusicSource::File(PathBuf::from(name)),
            group: group.into(),
        };
        let mut sources = Sources {
            clips: Vec::new(),
            songs: vec![
                song("a1", "a"),
                song("b1", "b"),
                song("a2", "a"),
                song("a3", "a"),
            ],
        };
        sources.limit_songs_per_group(2);
        assert_eq!(
            sources.songs,
            [song("a1", "a"), song("b1", "b"), song("a2", "a")]
        );
    }

    #[test]
    fn styles_are_balanced_and_seeded() {
        let songs: Vec<(String, String)> = (0..9).map(|i| (format!("s{i}"), "g".into())).collect();
        let pools = default_pools();
        let a = assign_styles(&songs, &pools, 3);
        for p in &pools {
            assert_eq!(a.iter().filter(|s| **s == p.name).count(), 3);
        }
        assert_eq!(a, assign_styles(&songs, &pools, 3));
        assert_ne!(a, assign_styles(&songs, &pools, 4));
    }

    #[test]
    fn the_hash_is_stable() {
        assert_eq!(fnv1a(""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a("a"), 0xaf63_dc4c_8601_ec8c);
    }
}
