//! Corpus building for choreo: real motion capture paired with real music by beat-synchronous
//! retiming (docs/ARCHITECTURE.md §4), cut into 480-frame windows with a song-level train/test split.
//!
//! There is no large dance-motion dataset offline, so the corpus is made from what exists: real
//! mocap clips (DeepMimic, CMU, boxing) are cut at their motion beats, the minima of their joint
//! speed ([`speed_minima`]), into moves ([`graph`]), and each song gets its own dance by walking
//! the motion graph and time-warping every move so its motion beats land on the song's beats
//! ([`warp`], [`choreograph`]), the rhythmic-motion synthesis of Kim et al. 2003. The corpus is therefore *retimed real mocap*,
//! not recorded dance.
//!
//! ```
//! use choreo_data::choreograph::{ChoreoParams, choreograph};
//! use choreo_data::graph::{ClipInput, LibraryParams, MoveLibrary};
//! use choreo_motion::{Fps, Motion, Skeleton};
//! use rand::SeedableRng;
//!
//! // A toy clip: the T-pose with both hands bobbing once a second.
//! let skeleton = Skeleton::h36m();
//! let rest: Vec<[f32; 3]> = skeleton.joints().iter().map(|j| j.offset).collect();
//! let mut positions = Vec::new();
//! for t in 0..120 {
//!     let bob = (t as f32 / 60.0 * std::f32::consts::TAU).sin() * 0.2;
//!     for (j, p) in rest.iter().enumerate() {
//!         positions.push([p[0], p[1] + if j == 13 || j == 16 { bob } else { 0.0 }, p[2]]);
//!     }
//! }
//! let motion = Motion::new(Fps::new(60.0).unwrap(), skeleton, positions).unwrap();
//! let clip = ClipInput { name: "bob".into(), style: "demo".into(), motion };
//! let library = MoveLibrary::new(&[clip], &LibraryParams::default()).unwrap();
//!
//! // Dance 10 s to a 110 BPM beat.
//! let beats: Vec<f64> = (0..19).map(|k| 0.3 + k as f64 * 60.0 / 110.0).collect();
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
//! let dance = choreograph(&library, &|_| true, &beats, 10.0, &ChoreoParams::default(), &mut rng)
//!     .unwrap();
//! assert_eq!(dance.frames, 240);
//! assert_eq!(dance.positions.len(), 240 * 17);
//! ```

#![forbid(unsafe_code)]

pub mod build;
pub mod ceiling;
pub mod choreograph;
pub mod corpus;
mod error;
pub mod expression;
pub mod facing;
pub mod graph;
pub mod music;
pub mod next_frame_probe;
pub mod prep;
pub mod retime;
pub mod song_cues;
pub mod song_structure;
pub mod speed_minima;
pub mod split;
pub mod style_match;
mod summary;
#[cfg(test)]
mod testutil;
pub mod warp;

pub use corpus::{BeatSource, Corpus, Manifest, Split, Window};
pub use error::DataError;
pub use summary::CorpusSummary;

/// Options of an `.npz` entry: a fixed entry time (the zip epoch, 1980-01-01) instead of the
/// clock's, so the same input gives the same bytes.
pub(crate) fn npz_entry() -> zip::write::FileOptions {
    zip::write::FileOptions::default().last_modified_time(zip::DateTime::default())
}
