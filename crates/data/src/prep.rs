//! From corpus windows to the model's arrays and back: the preprocessing that a checkpoint
//! stores (docs/ARCHITECTURE.md §3).
//!
//! - poses: root-relative H36M joints 1..17 (48 coordinates, `choreo_motion::pose`), quantized
//!   to 300 uniform bins per coordinate over the training split's range widened by 5%
//!   (`choreo_motion::quantize::Quantizer`);
//! - music: the 26 MFCC + delta values standardised by the training split's mean and standard
//!   deviation;
//! - the global path, which TSMT does not predict: generated poses get the root height that puts
//!   their lowest joint at the corpus's typical floor clearance, and a fixed floor position.
//!
//! The struct serialises to the JSON that `choreo train` hands to the model crate as the opaque
//! `preprocessing` blob, so `choreo generate` recovers it from any checkpoint.

use crate::DataError;
use crate::corpus::{BeatSource, Corpus, FPS, Split, Window};
use choreo_motion::pose::{POSE_DIMS, from_root_relative, to_root_relative};
use choreo_motion::quantize::Quantizer;
use choreo_motion::{Fps, Motion, Skeleton};
use serde::{Deserialize, Serialize};

/// Format tag stored in the JSON, checked on load.
pub const FORMAT: &str = "choreo-preprocessing/1";
/// Bins per coordinate (the paper's 300).
pub const N_BINS: usize = 300;
/// Range margin of the quantizer, as a fraction of each coordinate's span.
pub const MARGIN: f32 = 0.05;
/// Real frames kept for seeding generation.
const SEED_FRAMES: usize = 32;

/// Everything needed to turn corpus windows into model arrays and generated tokens into motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Preprocessing {
    pub format: String,
    pub fps: f64,
    pub quantizer: Quantizer,
    /// Per-dimension mean and standard deviation of the 26 MFCC + delta features.
    pub mfcc_mean: Vec<f32>,
    pub mfcc_std: Vec<f32>,
    /// Median height (m) of the lowest joint above the floor over training frames.
    pub floor_clearance: f32,
    /// Real root-relative poses from the training split (one per training song start), used as
    /// the seed frame of generation.
    pub seed_poses: Vec<Vec<f32>>,
    /// Minutes of training and held-out music in the corpus the model was fitted on.
    pub corpus_train_minutes: f64,
    pub corpus_test_minutes: f64,
    /// Whether the model's audio input ends with the [song-level
    /// loudness](crate::song_cues::song_level) ([`MUSIC_DIMS_WITH_LEVEL`] wide instead of
    /// [`MUSIC_DIMS`]). Models from before it have none.
    #[serde(default)]
    pub song_level: bool,
    /// The tracker the training corpus's beats came from, so new songs get their beats from it
    /// too. Models from before it were all trained on librosa's.
    #[serde(default)]
    pub beat_tracker: BeatSource,
}

/// Width of the model's audio input per frame: 13 MFCC + 13 deltas.
pub const MUSIC_DIMS: usize = 26;
/// The same plus the song-level loudness.
pub const MUSIC_DIMS_WITH_LEVEL: usize = MUSIC_DIMS + 1;

/// The skeleton as the model's tokens see it, for the sampler's bone-length constraint.
#[derive(Debug, Clone, PartialEq)]
pub struct BoneReference {
    /// `48 * N_BINS`: the root-relative value (m) token `t` of coordinate `d` decodes to, at
    /// `d * N_BINS + t`.
    pub bin_values: Vec<f32>,
    /// `(parent, child)` joints of the 48-d pose (H36M joints 1..17 as 0..16), parents first;
    /// `None` is the root.
    pub bones: Vec<(Option<usize>, usize)>,
    /// Median length (m) of each bone over the seed poses (real training poses).
    pub lengths: Vec<f32>,
}

/// One window as model arrays: `tokens` T*48, `mfcc` T*[`Preprocessing::music_dims`]
/// normalised, `beats` T.
#[derive(Debug, Clone, PartialEq)]
pub struct Encoded {
    pub tokens: Vec<u16>,
    pub mfcc: Vec<f32>,
    pub beats: Vec<bool>,
}

/// Per-dimension mean and standard deviation of MFCC + delta rows; None without a row.
pub(crate) fn mfcc_moments<'a>(
    rows: impl IntoIterator<Item = &'a [f32; 26]>,
) -> Option<([f64; 26], [f64; 26])> {
    let (mut sum, mut sq, mut n) = ([0f64; 26], [0f64; 26], 0usize);
    for m in rows {
        for k in 0..26 {
            sum[k] += f64::from(m[k]);
            sq[k] += f64::from(m[k]).powi(2);
        }
        n += 1;
    }
    if n == 0 {
        return None;
    }
    let mean = sum.map(|s| s / n as f64);
    let mut sd = [0f64; 26];
    for k in 0..26 {
        sd[k] = (sq[k] / n as f64 - mean[k] * mean[k]).max(0.0).sqrt();
    }
    Some((mean, sd))
}

impl Preprocessing {
    /// Fits the quantizer, MFCC statistics, floor clearance and seed poses on the training
    /// windows of `corpus`.
    pub fn fit(corpus: &Corpus) -> Result<Self, DataError> {
        let mut poses: Vec<f32> = Vec::new();
        let mut lows: Vec<f32> = Vec::new();
        let mut seeds = Vec::new();
        let mut last_song = String::new();
        for w in corpus.windows(Split::Train) {
            let (root, rel) = to_root_relative(&w.motion()?)?;
            for (r, p) in root.iter().zip(&rel) {
                poses.extend_from_slice(p);
                let low = p.chunks_exact(3).map(|c| c[1]).fold(0f32, f32::min);
                lows.push(r[1] + low);
            }
            if w.song != last_song && seeds.len() < SEED_FRAMES {
                if let Some(p) = rel.first() {
                    seeds.push(p.to_vec());
                }
                last_song.clone_from(&w.song);
            }
        }
        let Some((mean, sd)) = mfcc_moments(corpus.windows(Split::Train).flat_map(|w| &w.mfcc))
        else {
            return Err(DataError::NoMoves(
                "the corpus has no training window".into(),
            ));
        };
        let quantizer = Quantizer::fit(&poses, POSE_DIMS, N_BINS, MARGIN)?;
        let mean: Vec<f32> = mean.iter().map(|&m| m as f32).collect();
        let std: Vec<f32> = sd.iter().map(|&s| (s as f32).max(1e-3)).collect();
        lows.sort_by(f32::total_cmp);
        let floor_clearance = lows[lows.len() / 2];
        Ok(Self {
            format: FORMAT.into(),
            fps: FPS,
            quantizer,
            mfcc_mean: mean,
            mfcc_std: std,
            floor_clearance,
            seed_poses: seeds,
            corpus_train_minutes: corpus.manifest.minutes(Some(Split::Train)),
            corpus_test_minutes: corpus.manifest.minutes(Some(Split::Test)),
            song_level: false,
            beat_tracker: corpus.manifest.beat_tracker,
        })
    }

    /// The preprocessing for a model whose audio input is `dims` wide: [`MUSIC_DIMS`] without
    /// the song-level loudness, [`MUSIC_DIMS_WITH_LEVEL`] with it.
    pub fn for_music_dims(self, dims: usize) -> Result<Self, DataError> {
        let song_level = match dims {
            MUSIC_DIMS => false,
            MUSIC_DIMS_WITH_LEVEL => true,
            _ => {
                return Err(DataError::corrupt(
                    "config.json",
                    format!(
                        "mfcc_dims {dims}: the audio input is {MUSIC_DIMS} (MFCC and deltas) or \
                         {MUSIC_DIMS_WITH_LEVEL} (with the song-level loudness) wide"
                    ),
                ));
            }
        };
        Ok(Self { song_level, ..self })
    }

    /// Errors unless the model's audio input (`config.json`'s `mfcc_dims`) is as wide as what
    /// this preprocessing makes.
    pub fn check_music_dims(&self, model_dims: usize) -> Result<(), DataError> {
        if model_dims == self.music_dims() {
            return Ok(());
        }
        Err(DataError::corrupt(
            "preprocessing.json",
            format!(
                "makes {} audio inputs per frame (song_level {}), but the model's mfcc_dims is \
                 {model_dims}",
                self.music_dims(),
                self.song_level
            ),
        ))
    }

    /// Width of the audio input this preprocessing makes per frame.
    pub fn music_dims(&self) -> usize {
        if self.song_level {
            MUSIC_DIMS_WITH_LEVEL
        } else {
            MUSIC_DIMS
        }
    }

    /// Parses the JSON stored in a checkpoint, checking the format tag and array sizes.
    pub fn from_json(value: &serde_json::Value) -> Result<Self, DataError> {
        let bad = |problem: String| DataError::corrupt("preprocessing.json", problem);
        let p: Self = serde_json::from_value(value.clone()).map_err(|e| bad(e.to_string()))?;
        if p.format != FORMAT {
            return Err(bad(format!("format `{}`, expected `{FORMAT}`", p.format)));
        }
        choreo_limits::within("fps", p.fps, &choreo_limits::MODEL_FPS)
            .map_err(|e| bad(e.to_string()))?;
        if p.quantizer.dims() != POSE_DIMS || p.mfcc_mean.len() != 26 || p.mfcc_std.len() != 26 {
            return Err(bad(
                "quantizer or MFCC statistics have the wrong size".into()
            ));
        }
        if p.seed_poses.iter().any(|s| s.len() != POSE_DIMS) || p.seed_poses.is_empty() {
            return Err(bad("seed poses missing or of the wrong size".into()));
        }
        Ok(p)
    }

    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }

    /// The model's audio input, frame-major `frames * music_dims()`: the standardised MFCC and
    /// deltas, then (when the model hears it) the frame's song-level loudness, `level[t]`
    /// (0, the song's median, past its end).
    pub fn normalise_mfcc(&self, mfcc: &[[f32; 26]], level: &[f32]) -> Vec<f32> {
        let mut out = Vec::with_capacity(mfcc.len() * self.music_dims());
        for (t, m) in mfcc.iter().enumerate() {
            out.extend((0..26).map(|k| (m[k] - self.mfcc_mean[k]) / self.mfcc_std[k]));
            if self.song_level {
                out.push(level.get(t).copied().unwrap_or(0.0));
            }
        }
        out
    }

    /// Tokens of root-relative poses (`frames * 48`).
    pub fn encode_poses(&self, poses: &[[f32; POSE_DIMS]]) -> Vec<u16> {
        let mut out = vec![0u16; poses.len() * POSE_DIMS];
        for (p, o) in poses.iter().zip(out.chunks_exact_mut(POSE_DIMS)) {
            self.quantizer.encode(p, o);
        }
        out
    }

    /// A window as model arrays.
    pub fn encode(&self, w: &Window) -> Result<Encoded, DataError> {
        let (_, rel) = to_root_relative(&w.motion()?)?;
        Ok(Encoded {
            tokens: self.encode_poses(&rel),
            mfcc: self.normalise_mfcc(&w.mfcc, &w.level),
            beats: w.beats.clone(),
        })
    }

    /// Seed pose `k` (wrapping) as tokens.
    pub fn seed_tokens(&self, k: usize) -> Vec<u16> {
        let mut out = vec![0u16; POSE_DIMS];
        if let Some(p) = self.seed_poses.get(k % self.seed_poses.len().max(1)) {
            self.quantizer.encode(p, &mut out);
        }
        out
    }

    /// Token values, bones and reference bone lengths (see [`BoneReference`]).
    pub fn bone_reference(&self) -> Result<BoneReference, DataError> {
        let n = self.quantizer.n_bins();
        let mut bin_values = vec![0f32; POSE_DIMS * n];
        let mut frame = [0f32; POSE_DIMS];
        for t in 0..n {
            self.quantizer.decode(&[t as u16; POSE_DIMS], &mut frame);
            for (d, &v) in frame.iter().enumerate() {
                bin_values[d * n + t] = v;
            }
        }
        let skeleton = Skeleton::h36m();
        let bones: Vec<(Option<usize>, usize)> = (1..skeleton.len())
            .filter_map(|j| {
                let p = skeleton.parent(j)?;
                Some(((p > 0).then(|| p - 1), j - 1))
            })
            .collect();
        if self.seed_poses.is_empty() {
            return Err(DataError::corrupt(
                "preprocessing.json",
                "no seed poses to measure bone lengths on",
            ));
        }
        let lengths = bones
            .iter()
            .map(|&(p, c)| {
                let mut l: Vec<f32> = self
                    .seed_poses
                    .iter()
                    .map(|pose| {
                        let at = |j: Option<usize>| {
                            j.map_or([0.0; 3], |j| {
                                [pose[3 * j], pose[3 * j + 1], pose[3 * j + 2]]
                            })
                        };
                        let (a, b) = (at(p), at(Some(c)));
                        (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f32>().sqrt()
                    })
                    .collect();
                l.sort_by(f32::total_cmp);
                l[l.len() / 2]
            })
            .collect();
        Ok(BoneReference {
            bin_values,
            bones,
            lengths,
        })
    }

    /// Generated tokens (`frames * 48`) to an H36M motion at 24 fps standing at floor position
    /// `(x, z)`: each frame's root height puts its lowest joint at [`Self::floor_clearance`].
    pub fn decode(&self, tokens: &[u16], x: f32, z: f32) -> Result<Motion, DataError> {
        let frames = tokens.len() / POSE_DIMS;
        let mut poses = vec![[0f32; POSE_DIMS]; frames];
        let mut root = Vec::with_capacity(frames);
        for (t, p) in tokens.chunks_exact(POSE_DIMS).zip(poses.iter_mut()) {
            self.quantizer.decode(t, p);
            let low = p.chunks_exact(3).map(|c| c[1]).fold(0f32, f32::min);
            root.push([x, self.floor_clearance - low, z]);
        }
        Ok(from_root_relative(Fps::new(self.fps)?, &root, &poses)?)
    }

    /// Lifts every frame of `motion` whose lowest joint is under [`Self::floor_clearance`] back
    /// to it (frames above it are left alone, so a jump keeps its height).
    pub fn lift_to_floor(&self, motion: Motion) -> Result<Motion, DataError> {
        let joints = motion.num_joints().max(1);
        let (fps, skeleton, mut positions) = motion.into_parts();
        for frame in positions.chunks_exact_mut(joints) {
            let low = frame.iter().map(|p| p[1]).fold(f32::INFINITY, f32::min);
            let lift = self.floor_clearance - low;
            if lift > 0.0 {
                frame.iter_mut().for_each(|p| p[1] += lift);
            }
        }
        Ok(Motion::new(fps, skeleton, positions)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::choreograph::{ChoreoParams, choreograph};
    use crate::corpus::{Music, PairedSong};
    use crate::graph::{ClipInput, LibraryParams, MoveLibrary};
    use crate::testutil::swing;
    use rand::SeedableRng;

    fn corpus() -> Corpus {
        let clip = ClipInput {
            name: "swing".into(),
            style: "t".into(),
            motion: swing(60.0, 6.0, 1.0),
        };
        let lib = MoveLibrary::new(&[clip], &LibraryParams::default()).unwrap();
        let songs: Vec<PairedSong> = (0..3)
            .map(|i| {
                let beats: Vec<f64> = (0..60).map(|k| 0.2 + k as f64 * 0.5).collect();
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(i);
                let dance = choreograph(
                    &lib,
                    &|_| true,
                    &beats,
                    30.0,
                    &ChoreoParams::default(),
                    &mut rng,
                )
                .unwrap();
                PairedSong {
                    name: format!("s{i}"),
                    source: String::new(),
                    style: "t".into(),
                    split: if i == 2 { Split::Test } else { Split::Train },
                    music: Music {
                        mfcc: (0..720).map(|f| [f as f32 * 0.01 + i as f32; 26]).collect(),
                        beat_times: beats.clone(),
                        beat_frames: beats.iter().map(|b| (b * 24.0).round() as usize).collect(),
                        downbeat_times: vec![],
                        tempo_bpm: 120.0,
                    },
                    dance,
                }
            })
            .collect();
        Corpus::from_songs(&songs, 0, vec![])
    }

    #[test]
    fn fit_encode_decode_round_trip() {
        let c = corpus();
        let p = Preprocessing::fit(&c).unwrap();
        assert_eq!(p.quantizer.n_bins(), 300);
        let back = Preprocessing::from_json(&p.to_json()).unwrap();
        assert_eq!(back, p);
        let w = c.windows(Split::Train).next().unwrap();
        let e = p.encode(w).unwrap();
        assert_eq!(e.tokens.len(), 480 * 48);
        assert!(e.tokens.iter().all(|&t| t < 300));
        // Normalised training MFCC have ~zero mean over the training split.
        let m = p.normalise_mfcc(&w.mfcc, &w.level);
        assert!(m.iter().all(|v| v.is_finite()));
        assert_eq!(m.len(), 480 * MUSIC_DIMS);
        // A model that hears the song-level loudness gets it as the 27th input of each frame,
        // and the same MFCC before it.
        let heard = p.clone().for_music_dims(MUSIC_DIMS_WITH_LEVEL).unwrap();
        let back = Preprocessing::from_json(&heard.to_json()).unwrap();
        assert!(back.song_level && back.music_dims() == MUSIC_DIMS_WITH_LEVEL);
        let with = heard.encode(w).unwrap().mfcc;
        assert_eq!(with.len(), 480 * MUSIC_DIMS_WITH_LEVEL);
        for (t, (a, b)) in with
            .chunks_exact(MUSIC_DIMS_WITH_LEVEL)
            .zip(m.chunks_exact(MUSIC_DIMS))
            .enumerate()
        {
            assert_eq!(&a[..MUSIC_DIMS], b);
            assert_eq!(a[MUSIC_DIMS], w.level[t]);
        }
        assert!(p.clone().for_music_dims(30).is_err());
        // The corpus's beat tracker travels into the model, and models from before the field
        // were trained on librosa's beats.
        assert_eq!(p.beat_tracker, BeatSource::Librosa);
        let mut learned = c.clone();
        learned.manifest.beat_tracker = BeatSource::Learned;
        let fitted = Preprocessing::fit(&learned).unwrap();
        assert_eq!(fitted.beat_tracker, BeatSource::Learned);
        let json = fitted.to_json();
        assert_eq!(json["beat_tracker"], "learned");
        assert_eq!(Preprocessing::from_json(&json).unwrap(), fitted);
        let mut old = json;
        old.as_object_mut().unwrap().remove("beat_tracker");
        let old = Preprocessing::from_json(&old).unwrap();
        assert_eq!(old.beat_tracker, BeatSource::Librosa);
        // A model must be as wide as its preprocessing's input.
        assert!(heard.check_music_dims(MUSIC_DIMS_WITH_LEVEL).is_ok());
        let err = heard.check_music_dims(MUSIC_DIMS).unwrap_err().to_string();
        assert!(
            err.contains("preprocessing.json") && err.contains("mfcc_dims"),
            "{err}"
        );
        // The songs' MFCC 0 rises through each song, and so does its level.
        assert!(w.level[0] < w.level[479]);
        let motion = p.decode(&e.tokens, 0.0, 0.0).unwrap();
        assert_eq!(motion.num_frames(), 480);
        // Decoded poses match the originals to within a bin; the lowest joint sits at the
        // floor clearance.
        let (_, rel) = to_root_relative(&w.motion().unwrap()).unwrap();
        let (root2, rel2) = to_root_relative(&motion).unwrap();
        for (a, b) in rel.iter().zip(&rel2) {
            for d in 0..48 {
                assert!((a[d] - b[d]).abs() <= p.quantizer.bin_width(d));
            }
        }
        let low = rel2[0].chunks_exact(3).map(|c| c[1]).fold(0f32, f32::min);
        assert!((root2[0][1] + low - p.floor_clearance).abs() < 1e-5);
        assert_eq!(p.seed_tokens(0).len(), 48);
    }

    #[test]
    fn bone_reference_measures_the_skeleton_the_tokens_encode() {
        let p = Preprocessing::fit(&corpus()).unwrap();
        let r = p.bone_reference().unwrap();
        assert_eq!(r.bones.len(), 16);
        assert_eq!(r.bin_values.len(), 48 * 300);
        let mut frame = [0f32; 48];
        p.quantizer.decode(&[137; 48], &mut frame);
        for (d, &v) in frame.iter().enumerate() {
            assert_eq!(r.bin_values[d * 300 + 137], v);
        }
        // The test dances only move the wrists, so every other bone keeps its rest length.
        let skeleton = Skeleton::h36m();
        let wrists = [choreo_motion::h36m::LWRIST, choreo_motion::h36m::RWRIST];
        for (&(_, child), &len) in r.bones.iter().zip(&r.lengths) {
            let j = child + 1;
            if wrists.contains(&j) {
                continue;
            }
            let o = skeleton.joints()[j].offset;
            let rest = (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt();
            assert!(
                (len - rest).abs() < 1e-4,
                "bone to joint {j}: {len} vs {rest}"
            );
        }
    }

    #[test]
    fn bad_json_is_rejected() {
        let p = Preprocessing::fit(&corpus()).unwrap();
        let mut v = p.to_json();
        v["format"] = "other".into();
        assert!(Preprocessing::from_json(&v).is_err());
        assert!(Preprocessing::from_json(&serde_json::json!({})).is_err());
    }
}
