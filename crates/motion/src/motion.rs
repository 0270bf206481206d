//! [`Motion`]: joint positions over time on a skeleton.

use crate::{MotionError, Skeleton};

/// Frames per second, a positive finite rate.
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd)]
pub struct Fps(f64);

impl Fps {
    pub fn new(fps: f64) -> Result<Self, MotionError> {
        if choreo_limits::MOTION_FPS.contains(&fps) {
            Ok(Self(fps))
        } else {
            Err(MotionError::InvalidFps(fps))
        }
    }

    pub fn get(self) -> f64 {
        self.0
    }

    /// Seconds covered by `frames` frames.
    pub fn duration(self, frames: usize) -> f64 {
        frames as f64 / self.0
    }
}

/// Joint positions in metres (y-up, right-handed) for `T` frames of a skeleton with `J` joints,
/// stored frame-major: `positions[t * J + j]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    fps: Fps,
    skeleton: Skeleton,
    positions: Vec<[f32; 3]>,
}

impl Motion {
    /// Builds a motion; `positions.len()` must be a multiple of the joint count and every value finite.
    pub fn new(
        fps: Fps,
        skeleton: Skeleton,
        positions: Vec<[f32; 3]>,
    ) -> Result<Self, MotionError> {
        let joints = skeleton.len();
        if !positions.len().is_multiple_of(joints) {
            return Err(MotionError::ShapeMismatch {
                values: positions.len(),
                joints,
            });
        }
        if let Some(i) = positions
            .iter()
            .position(|p| p.iter().any(|v| !v.is_finite()))
        {
            return Err(MotionError::NonFinite {
                frame: i / joints,
                joint: i % joints,
            });
        }
        Ok(Self {
            fps,
            skeleton,
            positions,
        })
    }

    pub fn fps(&self) -> Fps {
        self.fps
    }

    pub fn skeleton(&self) -> &Skeleton {
        &self.skeleton
    }

    pub fn num_frames(&self) -> usize {
        self.positions.len() / self.skeleton.len()
    }

    pub fn num_joints(&self) -> usize {
        self.skeleton.len()
    }

    pub fn duration_seconds(&self) -> f64 {
        self.fps.duration(self.num_frames())
    }

    /// Joint positions of frame `t`.
    pub fn frame(&self, t: usize) -> &[[f32; 3]] {
        let j = self.skeleton.len();
        &self.positions[t * j..(t + 1) * j]
    }

    pub fn frames(&self) -> impl ExactSizeIterator<Item = &[[f32; 3]]> {
        self.positions.chunks_exact(self.skeleton.len())
    }

    /// All positions, frame-major.
    pub fn positions(&self) -> &[[f32; 3]] {
        &self.positions
    }

    pub fn into_parts(self) -> (Fps, Skeleton, Vec<[f32; 3]>) {
        (self.fps, self.skeleton, self.positions)
    }

    /// Frames `range` as a new motion.
    pub fn slice(&self, range: std::ops::Range<usize>) -> Self {
        let j = self.skeleton.len();
        Self {
            fps: self.fps,
            skeleton: self.skeleton.clone(),
            positions: self.positions[range.start * j..range.end * j].to_vec(),
        }
    }
}
