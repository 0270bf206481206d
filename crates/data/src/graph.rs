//! The move library: real clips cut at their motion beats into moves, the nodes of a motion
//! graph whose edges are pose-similar joins (Kovar et al. 2002; Kim et al. 2003 §5).
//!
//! A *move* spans one to [`LibraryParams::max_intervals`] consecutive beat intervals of one clip,
//! played forwards, optionally mirrored. Any move may follow any other; the cost of the edge is
//! the distance between the end pose of the first and the start pose of the second, both
//! root-relative and turned to face +z, so the choreographer can prefer joins that need little
//! blending.

use crate::DataError;
use crate::facing::{canonical, mirror_positions, pose_distance};
use crate::speed_minima::{BeatParams, mean_speed, motion_beats, smoothed_speed};
use choreo_motion::{Motion, h36m};

/// How clips are cut into moves.
#[derive(Debug, Clone, PartialEq)]
pub struct LibraryParams {
    pub beats: BeatParams,
    /// Longest move in beat intervals (default 4).
    pub max_intervals: usize,
    /// Also add every clip mirrored left/right (default true).
    pub mirror: bool,
    /// Count the first and last frame as beats when the dancer moves slower there than the
    /// clip's median speed (default true): one-shot clips such as a kick start and end at rest.
    pub boundary_beats: bool,
}

impl Default for LibraryParams {
    fn default() -> Self {
        Self {
            beats: BeatParams::default(),
            max_intervals: 4,
            mirror: true,
            boundary_beats: true,
        }
    }
}

/// One clip of the library (a real capture, or its mirror image), H36M, at its own frame rate.
#[derive(Debug, Clone)]
pub struct Variant {
    /// The clip's name (file stem, e.g. `humanoid3d_dance_a`).
    pub clip: String,
    /// The style pool label of the clip (e.g. `dance`).
    pub style: String,
    pub mirrored: bool,
    pub motion: Motion,
    /// Motion beats in seconds from the clip start.
    pub beats: Vec<f64>,
}

/// A node of the motion graph.
#[derive(Debug, Clone)]
pub struct Move {
    /// Index into [`MoveLibrary::variants`].
    pub variant: usize,
    /// Source times of the move's motion beats in seconds (at least two: start and end).
    pub beats: Vec<f64>,
    /// Canonical (root-relative, facing +z) pose at the first and last beat.
    pub start_pose: Vec<[f32; 3]>,
    pub end_pose: Vec<[f32; 3]>,
    /// Mean joint speed over the move as captured (m/s): its energy before any warp.
    pub speed_mps: f64,
}

/// Every move of every clip.
#[derive(Debug, Clone)]
pub struct MoveLibrary {
    pub variants: Vec<Variant>,
    pub moves: Vec<Move>,
}

/// A clip given to [`MoveLibrary::new`]: name, style label and H36M motion (any frame rate).
#[derive(Debug, Clone)]
pub struct ClipInput {
    pub name: String,
    pub style: String,
    pub motion: Motion,
}

impl MoveLibrary {
    /// Detects the beats of every clip and cuts it into moves.
    ///
    /// Errors when a clip is not H36M; a clip with fewer than two beats contributes no moves,
    /// and a library without any move is an error.
    pub fn new(clips: &[ClipInput], params: &LibraryParams) -> Result<Self, DataError> {
        let mut variants = Vec::new();
        for clip in clips {
            if !clip.motion.skeleton().is_h36m() {
                return Err(DataError::Clip {
                    clip: clip.name.clone(),
                    problem: "is not on the 17-joint H36M skeleton (retarget it first)".into(),
                });
            }
            let mut versions = vec![(false, clip.motion.clone())];
            if params.mirror {
                let mirrored = Motion::new(
                    clip.motion.fps(),
                    clip.motion.skeleton().clone(),
                    mirror_positions(clip.motion.positions()),
                )?;
                versions.push((true, mirrored));
            }
            for (mirrored, motion) in versions {
                let beats = clip_beats(&motion, params);
                variants.push(Variant {
                    clip: clip.name.clone(),
                    style: clip.style.clone(),
                    mirrored,
                    motion,
                    beats,
                });
            }
        }
        let mut moves = Vec::new();
        for (v, variant) in variants.iter().enumerate() {
            let b = &variant.beats;
            let speed = mean_speed(&variant.motion);
            let fps = variant.motion.fps().get();
            for start in 0..b.len() {
                for n in 1..=params.max_intervals {
                    let Some(slice) = b.get(start..=start + n) else {
                        break;
                    };
                    moves.push(Move {
                        variant: v,
                        beats: slice.to_vec(),
                        start_pose: canonical(frame_at(&variant.motion, slice[0])),
                        end_pose: canonical(frame_at(&variant.motion, slice[n])),
                        speed_mps: mean_over(&speed, slice[0] * fps, slice[n] * fps),
                    });
                }
            }
        }
        if moves.is_empty() {
            return Err(DataError::NoMoves(format!(
                "none of the {} clips has two motion beats",
                clips.len()
            )));
        }
        Ok(Self { variants, moves })
    }

    /// Edge cost from the end of move `a` to the start of move `b`, in metres.
    pub fn transition_cost(&self, a: usize, b: usize) -> f64 {
        match (self.moves.get(a), self.moves.get(b)) {
            (Some(a), Some(b)) => pose_distance(&a.end_pose, &b.start_pose),
            _ => f64::INFINITY,
        }
    }

    /// Total seconds of source motion (each variant counted once).
    pub fn source_seconds(&self) -> f64 {
        self.variants
            .iter()
            .filter(|v| !v.mirrored)
            .map(|v| v.motion.duration_seconds())
            .sum()
    }
}

/// Mean of `series` over the frames `[from, to)` (fractional bounds rounded), 0 when empty.
fn mean_over(series: &[f64], from: f64, to: f64) -> f64 {
    let a = (from.round().max(0.0) as usize).min(series.len());
    let b = (to.round().max(0.0) as usize).clamp(a, series.len());
    if b == a {
        return 0.0;
    }
    series[a..b].iter().sum::<f64>() / (b - a) as f64
}

/// Motion beats of a clip in seconds, with the slow boundary frames of
/// [`LibraryParams::boundary_beats`].
fn clip_beats(motion: &Motion, params: &LibraryParams) -> Vec<f64> {
    let fps = motion.fps().get();
    let mut frames = motion_beats(motion, &params.beats);
    let n = motion.num_frames();
    if params.boundary_beats && n >= 2 {
        let speed = smoothed_speed(motion, &params.beats);
        let mut sorted = speed.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[sorted.len() / 2];
        let gap = (params.beats.min_interval_seconds * fps).round() as usize;
        for end in [0, n - 1] {
            if speed[end] < median && frames.iter().all(|&f| f.abs_diff(end) >= gap) {
                frames.push(end);
            }
        }
        frames.sort_unstable();
    }
    frames.into_iter().map(|f| f as f64 / fps).collect()
}

/// The frame nearest to `seconds` (clamped), for poses at beats.
pub(crate) fn frame_at(motion: &Motion, seconds: f64) -> &[[f32; 3]] {
    let last = motion.num_frames().saturating_sub(1);
    let f = ((seconds * motion.fps().get()).round().max(0.0) as usize).min(last);
    motion.frame(f)
}

/// Joint count of the canonical skeleton, re-exported for the choreographer.
pub(crate) const JOINTS: usize = h36m::NUM_JOINTS;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::swing;

    #[test]
    fn a_swing_is_cut_at_its_turning_points() {
        let clip = ClipInput {
            name: "swing".into(),
            style: "test".into(),
            motion: swing(60.0, 3.0, 1.0),
        };
        let lib = MoveLibrary::new(&[clip], &LibraryParams::default()).unwrap();
        assert_eq!(lib.variants.len(), 2);
        let beats = &lib.variants[0].beats;
        assert_eq!(beats.len(), 6, "{beats:?}");
        // 6 beats: 5 + 4 + 3 + 2 moves of 1..4 intervals, twice (mirrored).
        assert_eq!(lib.moves.len(), 2 * (5 + 4 + 3 + 2));
        // A move from a top to a top of the swing joins itself seamlessly.
        let two = lib
            .moves
            .iter()
            .position(|m| m.variant == 0 && m.beats.len() == 3)
            .unwrap();
        assert!(lib.transition_cost(two, two) < 1e-3);
        assert!(lib.source_seconds() > 2.9 && lib.source_seconds() < 3.1);
    }

    #[test]
    fn still_clips_give_a_clear_error() {
        let clip = ClipInput {
            name: "statue".into(),
            style: "test".into(),
            motion: swing(24.0, 2.0, 0.0),
        };
        let err = MoveLibrary::new(&[clip], &LibraryParams::default()).unwrap_err();
        assert!(err.to_string().contains("two motion beats"), "{err}");
    }

    #[test]
    fn non_h36m_clips_are_rejected() {
        let skeleton = choreo_motion::Skeleton::new(vec![choreo_motion::Joint {
            name: "root".into(),
            parent: None,
            offset: [0.0; 3],
        }])
        .unwrap();
        let motion = Motion::new(
            choreo_motion::Fps::new(24.0).unwrap(),
            skeleton,
            vec![[0.0; 3]; 4],
        )
        .unwrap();
        let clip = ClipInput {
            name: "blob".into(),
            style: "x".into(),
            motion,
        };
        let err = MoveLibrary::new(&[clip], &LibraryParams::default()).unwrap_err();
        assert!(err.to_string().contains("blob"), "{err}");
    }
}
