//! The paper's data preparation as one call: read -> retarget to H36M -> Hodrick-Prescott
//! filter -> cubic resampling -> (optionally) the root path anchored on the planted feet ->
//! write (what `choreo motion convert` runs).
//!
//! ```no_run
//! use std::path::Path;
//! use choreo_motion::Fps;
//! use choreo_motion::convert::{ConvertOptions, convert};
//! let opts = ConvertOptions {
//!     to_h36m: true,
//!     hp_lambda: Some(1.0),
//!     fps: Some(Fps::new(24.0)?),
//!     ..ConvertOptions::default()
//! };
//! let report = convert(Path::new("01_01.bvh"), Path::new("01_01.npz"), &opts, &mut |_| {})?;
//! println!("{report}");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::fmt;
use std::path::{Path, PathBuf};

use crate::{Fps, Motion, MotionError, filter, io, path, resample, retarget};

/// Which steps [`convert`] runs between reading and writing. [`Default`]: none (a plain format
/// conversion).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ConvertOptions {
    /// Retarget to the canonical 17-joint H36M skeleton ([`retarget::to_h36m`]).
    pub to_h36m: bool,
    /// Smooth every joint coordinate with [`filter::hp_filter_motion`] of this lambda (finite,
    /// >= 0; the paper uses 1).
    pub hp_lambda: Option<f64>,
    /// Resample to this frame rate ([`resample::resample`], Catmull-Rom; the paper uses 24).
    pub fps: Option<Fps>,
    /// Move the root along the path the planted feet imply, hold those feet still and keep
    /// jumps in the air ([`path::infer_path`]): what `choreo generate`
    /// does to a dance sampled on one spot. Needs the H36M skeleton.
    pub anchor_feet: bool,
}

impl ConvertOptions {
    /// Number of steps [`convert`] reports, reading and writing included.
    pub fn num_steps(&self) -> usize {
        2 + usize::from(self.to_h36m)
            + usize::from(self.hp_lambda.is_some())
            + usize::from(self.fps.is_some())
            + usize::from(self.anchor_feet)
    }
}

/// A step of [`convert`], announced before it runs; [`Display`](fmt::Display) says what it does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ConvertStep<'a> {
    Read(&'a Path),
    Retarget,
    Filter { lambda: f64 },
    Resample { fps: Fps },
    Anchor,
    Write(&'a Path),
}

impl fmt::Display for ConvertStep<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Read(p) => write!(f, "reading {}", p.display()),
            Self::Retarget => write!(f, "retargeting to H36M"),
            Self::Filter { lambda } => write!(f, "Hodrick-Prescott filter, lambda {lambda}"),
            Self::Resample { fps } => write!(f, "resampling to {} fps", fps.get()),
            Self::Anchor => write!(f, "anchoring the root path on the planted feet"),
            Self::Write(p) => write!(f, "writing {}", p.display()),
        }
    }
}

/// Why [`convert`] failed: the step, the file where there is one, and the cause.
#[derive(Debug, thiserror::Error)]
pub enum ConvertError {
    #[error("hp_lambda must be finite and >= 0, got {0}")]
    InvalidLambda(f64),
    #[error("reading {}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: MotionError,
    },
    #[error("resampling to {fps} fps: {source}")]
    Resample {
        fps: f64,
        #[source]
        source: choreo_limits::Exceeded,
    },
    #[error("retargeting")]
    Retarget(#[source] MotionError),
    #[error("anchoring the root path on the feet")]
    Anchor(#[source] MotionError),
    #[error("writing {}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: MotionError,
    },
}

/// Shape of a motion before or after [`convert`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shape {
    pub joints: usize,
    pub frames: usize,
    /// Frames per second.
    pub fps: f64,
    pub duration_s: f64,
}

impl Shape {
    fn of(m: &Motion) -> Self {
        Self {
            joints: m.num_joints(),
            frames: m.num_frames(),
            fps: m.fps().get(),
            duration_s: m.duration_seconds(),
        }
    }
}

/// What [`convert`] did; displays as one line `IN (shape) -> OUT (shape)`.
#[derive(Debug, Clone, PartialEq)]
pub struct ConvertReport {
    pub input: PathBuf,
    pub output: PathBuf,
    pub source: Shape,
    pub result: Shape,
}

impl fmt::Display for ConvertReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (s, r) = (&self.source, &self.result);
        write!(
            f,
            "{} ({} joints, {} frames @ {:.3} fps) -> {} ({} joints, {} frames @ {:.3} fps, {:.2} s)",
            self.input.display(),
            s.joints,
            s.frames,
            s.fps,
            self.output.display(),
            r.joints,
            r.frames,
            r.fps,
            r.duration_s
        )
    }
}

/// Reads `input`, runs the steps `opts` asks for in the paper's order (retarget, filter,
/// resample) and writes `output` atomically in the format of its extension ([`io::write`]).
/// `on_step` is called before each step (for progress display).
pub fn convert(
    input: &Path,
    output: &Path,
    opts: &ConvertOptions,
    on_step: &mut dyn FnMut(ConvertStep<'_>),
) -> Result<ConvertReport, ConvertError> {
    if let Some(l) = opts.hp_lambda
        && !(l.is_finite() && l >= 0.0)
    {
        return Err(ConvertError::InvalidLambda(l));
    }
    on_step(ConvertStep::Read(input));
    let mut m = io::read(input).map_err(|source| ConvertError::Read {
        path: input.to_path_buf(),
        source,
    })?;
    let source = Shape::of(&m);
    if opts.to_h36m {
        on_step(ConvertStep::Retarget);
        m = retarget::to_h36m(&m).map_err(ConvertError::Retarget)?;
    }
    if let Some(lambda) = opts.hp_lambda {
        on_step(ConvertStep::Filter { lambda });
        m = filter::hp_filter_motion(&m, lambda);
    }
    if let Some(fps) = opts.fps {
        on_step(ConvertStep::Resample { fps });
        let frames = resample::resampled_len(m.num_frames(), m.fps(), fps) as u64;
        let limit = |source| ConvertError::Resample {
            fps: fps.get(),
            source,
        };
        choreo_limits::at_most(
            "the resampled frame count",
            frames,
            choreo_limits::MAX_FRAMES,
        )
        .map_err(limit)?;
        choreo_limits::product_at_most(
            "the resampled motion's coordinates",
            &[frames, m.num_joints() as u64, 3],
            choreo_limits::MAX_MOTION_VALUES,
        )
        .map_err(limit)?;
        m = resample::resample(&m, fps);
    }
    if opts.anchor_feet {
        on_step(ConvertStep::Anchor);
        m = path::infer_path(&m, &path::PathParams::default()).map_err(ConvertError::Anchor)?;
    }
    on_step(ConvertStep::Write(output));
    io::write(output, &m).map_err(|source| ConvertError::Write {
        path: output.to_path_buf(),
        source,
    })?;
    Ok(ConvertReport {
        input: input.to_path_buf(),
        output: output.to_path_buf(),
        source,
        result: Shape::of(&m),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::summary::MotionSummary;

    #[test]
    fn info_and_convert_on_cmu_01_01() {
        let input = choreo_testdata::path("bvh/01_01.bvh");
        let m = io::read(&input).unwrap();
        let text = MotionSummary::new(&input, &m).to_string();
        for want in [
            "joints:   31\n",
            "frames:   2752\n",
            "fps:      120.000\n",
            "duration: 22.93 s",
            "CMU 31-joint",
        ] {
            assert!(text.contains(want), "{want:?} not in\n{text}");
        }
        let dir = tempfile::tempdir().unwrap();
        let output = dir.path().join("01_01.npz");
        let opts = ConvertOptions {
            to_h36m: true,
            hp_lambda: Some(1.0),
            fps: Some(Fps::new(24.0).unwrap()),
            anchor_feet: false,
        };
        let mut steps = Vec::new();
        let report = convert(&input, &output, &opts, &mut |s| steps.push(s.to_string())).unwrap();
        assert_eq!(steps.len(), opts.num_steps());
        assert_eq!(steps[2], "Hodrick-Prescott filter, lambda 1");
        assert_eq!((report.result.frames, report.result.joints), (551, 17));
        let back = io::read(&output).unwrap();
        assert_eq!((back.num_frames(), back.num_joints()), (551, 17));
        let thigh = retarget::median_bone_lengths(&back)[crate::h36m::LKNEE];
        assert!((0.37..0.43).contains(&thigh), "thigh {thigh}");
        let bad = convert(
            &output,
            &dir.path().join("x.fbx"),
            &ConvertOptions::default(),
            &mut |_| {},
        );
        assert!(matches!(bad, Err(ConvertError::Write { .. })), "{bad:?}");
        let bad = ConvertOptions {
            hp_lambda: Some(-1.0),
            ..ConvertOptions::default()
        };
        let err = convert(&output, &output, &bad, &mut |_| {}).unwrap_err();
        assert!(err.to_string().contains("hp_lambda"), "{err}");
        // Anchoring needs H36M joints: the CMU skeleton as it is is refused, by step.
        let anchor = ConvertOptions {
            anchor_feet: true,
            ..ConvertOptions::default()
        };
        let err = convert(&input, &dir.path().join("a.npz"), &anchor, &mut |_| {}).unwrap_err();
        assert!(matches!(err, ConvertError::Anchor(_)), "{err:?}");
    }

    #[test]
    fn anchoring_a_dance_put_on_one_spot_stops_its_feet_sliding() {
        let dir = tempfile::tempdir().unwrap();
        let spot = dir.path().join("spot.npz");
        let m =
            retarget::to_h36m(&io::read(&choreo_testdata::path("bvh/01_03.bvh")).unwrap()).unwrap();
        let m = resample::resample(&m, Fps::new(24.0).unwrap());
        io::write(&spot, &path::on_one_spot(&m).unwrap()).unwrap();
        let out = dir.path().join("anchored.npz");
        let opts = ConvertOptions {
            anchor_feet: true,
            ..ConvertOptions::default()
        };
        convert(&spot, &out, &opts, &mut |_| {}).unwrap();
        let stats = |p: &Path| crate::contact::foot_stats(&io::read(p).unwrap()).unwrap();
        let (before, after) = (stats(&spot), stats(&out));
        assert!(before.root_travel_per_min < 1e-3, "{before:?}");
        assert!(
            after.foot_skating < before.foot_skating / 5.0 && after.root_travel_per_min > 10.0,
            "{before:?} -> {after:?}"
        );
    }
}
