//! The one resource budget of choreo.
//!
//! Every number that a file or a command-line flag can set, and that decides how much memory
//! or time is spent (a sample rate, a joint count, a model width, an archive member's size),
//! is checked against a limit here *before* anything is allocated from it. A refusal is an
//! [`Exceeded`] that names the field, the value and the limit; the crate that reads the file
//! adds the file's name.
//!
//! The limits are far above what real songs, dances and models need, and low enough that any
//! input under 10 MB stays well under 1 GB of memory.

use std::fmt::Display;
use std::ops::RangeInclusive;

/// Sample rates an audio stream may declare (telephone speech to studio masters).
/// Memory after resampling scales with 44 100 / rate, so a lying 1 Hz header must not pass.
pub const SAMPLE_RATE_HZ: RangeInclusive<u32> = 8_000..=384_000;
/// Channels an audio stream may declare (beyond 7.1.4 and ambisonics orders up to 6).
pub const MAX_CHANNELS: usize = 64;
/// Frame rates a motion may have (a BVH `Frame Time` of 2 s to 1 ms; mocap tops out near 480).
pub const MOTION_FPS: RangeInclusive<f64> = 0.5..=1000.0;
/// Frame rates a model's preprocessing may declare (the audio analysis runs at this rate).
pub const MODEL_FPS: RangeInclusive<f64> = 1.0..=240.0;
/// Joints in one skeleton (SMPL-X has 55, a full Mixamo rig with fingers 65).
pub const MAX_JOINTS: usize = 1024;
/// Coordinates (frames x joints x 3) in one motion: 2^25, 128 MiB of f32. That is 17 joints
/// for 18 hours at 24 fps, or a 65-joint rig for 70 minutes at 120 fps.
pub const MAX_MOTION_VALUES: u64 = 1 << 25;
/// Uncompressed bytes of one member of an NPZ archive: a full-size motion stored as float64
/// plus headroom for the header. Archives claiming more are refused before inflating.
pub const MAX_ARCHIVE_MEMBER_BYTES: u64 = 8 * MAX_MOTION_VALUES + (1 << 20);
/// Frames a resampling or a generated dance may produce in one motion (a day at 24 fps,
/// 2.3 hours at 240 fps).
pub const MAX_FRAMES: u64 = 2_000_000;
/// Seconds of dance one command may generate, summed over all dancers (8 hours).
pub const MAX_DANCE_SECONDS: f64 = 8.0 * 3600.0;
/// Transformer blocks per stream, attention heads, widths and window of a model.
pub const MAX_MODEL_BLOCKS: usize = 64;
pub const MAX_MODEL_HEADS: usize = 256;
pub const MAX_MODEL_WIDTH: usize = 16_384;
pub const MAX_MODEL_WINDOW: usize = 16_384;
/// Scalar weights of one model: 2^28 = 1 GiB of f32 (the paper's model has 17 M).
pub const MAX_MODEL_PARAMS: u64 = 1 << 28;
/// Redraw passes of the bone constraint per frame (a handful is plenty; each is a full pass).
pub const MAX_BONE_REDRAWS: usize = 64;

/// A value outside its limit: which field, what it was, what is allowed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field} is {value}, {allowed}")]
pub struct Exceeded {
    pub field: String,
    pub value: String,
    pub allowed: String,
}

/// `value` must be at most `max`.
pub fn at_most<T: PartialOrd + Display>(field: &str, value: T, max: T) -> Result<T, Exceeded> {
    if value <= max {
        Ok(value)
    } else {
        Err(Exceeded {
            field: field.to_string(),
            value: value.to_string(),
            allowed: format!("more than the limit of {max}"),
        })
    }
}

/// `value` must lie in `range` (NaN never does).
pub fn within<T: PartialOrd + Display + Copy>(
    field: &str,
    value: T,
    range: &RangeInclusive<T>,
) -> Result<T, Exceeded> {
    if range.contains(&value) {
        Ok(value)
    } else {
        Err(Exceeded {
            field: field.to_string(),
            value: value.to_string(),
            allowed: format!("outside {}..={}", range.start(), range.end()),
        })
    }
}

/// The product of `factors` (a shape's element count), refused when it overflows or exceeds
/// `max`; `field` names what the factors are, e.g. "positions shape [T, J, 3]".
pub fn product_at_most(field: &str, factors: &[u64], max: u64) -> Result<u64, Exceeded> {
    let refuse = || Exceeded {
        field: field.to_string(),
        value: format!("{factors:?}"),
        allowed: format!("more than the limit of {max} elements"),
    };
    let mut n: u64 = 1;
    for &f in factors {
        n = n.checked_mul(f).ok_or_else(refuse)?;
    }
    if n > max { Err(refuse()) } else { Ok(n) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refusals_name_the_field_the_value_and_the_limit() {
        let e = within("sample rate (Hz)", 1, &SAMPLE_RATE_HZ).unwrap_err();
        assert_eq!(
            e.to_string(),
            "sample rate (Hz) is 1, outside 8000..=384000"
        );
        let e = at_most("n_blocks", 1_000_000_000, MAX_MODEL_BLOCKS).unwrap_err();
        assert_eq!(
            e.to_string(),
            "n_blocks is 1000000000, more than the limit of 64"
        );
        assert_eq!(within("fps", 24.0, &MOTION_FPS), Ok(24.0));
        assert!(within("fps", f64::NAN, &MOTION_FPS).is_err());
    }

    #[test]
    fn products_that_overflow_or_exceed_are_refused() {
        assert_eq!(product_at_most("shape", &[10, 17, 3], 1000), Ok(510));
        assert!(product_at_most("shape", &[1 << 62, 1 << 62, 3], u64::MAX).is_err());
        assert!(product_at_most("shape", &[1 << 20, 17, 3], MAX_MOTION_VALUES).is_err());
        assert_eq!(product_at_most("shape", &[], 1), Ok(1));
    }
}
