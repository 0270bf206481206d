//! BVH (Biovision hierarchy) reader and forward kinematics.
//!
//! Accepts any joint tree and any channel order per joint (3-channel rotation joints, 6-channel
//! joints anywhere, `CHANNELS 0`), `End Site` blocks, Windows line endings, tabs, braces on the
//! same line as the keyword, and `#` or `//` comments. Every error carries the 1-based line number.
//!
//! Conventions (those of the Biovision format as Blender and MotionBuilder use it):
//! - rotation channels are in degrees and compose in the listed order, so
//!   `Zrotation Xrotation Yrotation` means `R = Rz · Rx · Ry` (a child point `p` maps to the
//!   parent frame as `R · p`);
//! - a joint's local translation is its `OFFSET` plus its position channels (the root's `OFFSET`
//!   is usually zero, in which case this is the same as the channels replacing it);
//! - positions are joint origins; `End Site`s are kept in [`Bvh`] but are not joints of the
//!   resulting [`Motion`] (CMU's 31 joints are its 31 `ROOT`/`JOINT` entries).
//!
//! Units: BVH has none. [`Bvh::detect_unit_scale`] picks the factor to metres among metres,
//! centimetres, millimetres, inches and CMU's ASF unit (1/0.45 inch, i.e. 0.0254/0.45 m: the
//! CMU ASF files declare `:length 0.45`) as the one that makes the rest skeleton's largest extent
//! closest to a 1.7 m adult. For CMU 01_01 that is the ASF unit, which gives a thigh of 0.40 m.
//!
//! Joints whose name ends in [`HELPER_SUFFIX`] are alignment helpers written by choreo's BVH
//! writer (a zero-offset joint that gives one bone its own rotation); they are folded into
//! their parent when converting to a [`Motion`].

mod fk;
mod fuzz;
mod parse;

pub use fuzz::fuzz_one;
pub use parse::parse;

/// Name suffix of the alignment helper joints written by [`super::bvh_write`].
pub const HELPER_SUFFIX: &str = "__link";

/// One transform channel of a BVH joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    Xposition,
    Yposition,
    Zposition,
    Xrotation,
    Yrotation,
    Zrotation,
}

impl Channel {
    fn parse(s: &str) -> Option<Self> {
        Some(match s.to_ascii_lowercase().as_str() {
            "xposition" => Self::Xposition,
            "yposition" => Self::Yposition,
            "zposition" => Self::Zposition,
            "xrotation" => Self::Xrotation,
            "yrotation" => Self::Yrotation,
            "zrotation" => Self::Zrotation,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Xposition => "Xposition",
            Self::Yposition => "Yposition",
            Self::Zposition => "Zposition",
            Self::Xrotation => "Xrotation",
            Self::Yrotation => "Yrotation",
            Self::Zrotation => "Zrotation",
        }
    }
}

/// A joint of a parsed BVH file (units of the file).
#[derive(Debug, Clone, PartialEq)]
pub struct BvhJoint {
    pub name: String,
    pub parent: Option<usize>,
    pub offset: [f64; 3],
    pub channels: Vec<Channel>,
    /// Offsets of this joint's `End Site` blocks.
    pub end_sites: Vec<[f64; 3]>,
}

/// A parsed BVH file: the hierarchy and the raw channel values.
#[derive(Debug, Clone, PartialEq)]
pub struct Bvh {
    pub joints: Vec<BvhJoint>,
    /// Seconds per frame (`Frame Time`).
    pub frame_time: f64,
    /// Channel values, frame-major, in hierarchy order; `num_channels()` per frame.
    pub values: Vec<f64>,
}

/// What went wrong where in a BVH file (lines are 1-based).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BvhError {
    #[error("line {line}: unexpected end of file, expected {expected}")]
    UnexpectedEof { line: usize, expected: &'static str },
    #[error("line {line}: expected {expected}, found `{found}`")]
    UnexpectedToken {
        line: usize,
        found: String,
        expected: &'static str,
    },
    #[error("line {line}: unknown keyword `{found}`")]
    UnknownKeyword { line: usize, found: String },
    #[error("line {line}: `{found}` is not a number")]
    BadNumber { line: usize, found: String },
    #[error("line {line}: non-finite value `{found}`")]
    NonFinite { line: usize, found: String },
    #[error("line {line}: unknown channel `{found}`")]
    BadChannel { line: usize, found: String },
    #[error("line {line}: CHANNELS {count} (a joint has at most 6 channels)")]
    TooManyChannels { line: usize, count: usize },
    #[error("line {line}: frame has {found} values, the hierarchy declares {expected} channels")]
    ChannelCount {
        line: usize,
        found: usize,
        expected: usize,
    },
    #[error("line {line}: file ends after {found} of {declared} declared frames (truncated?)")]
    Truncated {
        line: usize,
        declared: usize,
        found: usize,
    },
    #[error("line {line}: {message}")]
    Invalid { line: usize, message: String },
}
