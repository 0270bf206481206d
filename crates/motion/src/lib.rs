//! Motion core of choreo: skeletons, joint-position motion, file formats, retargeting to the
//! canonical 17-joint Human3.6M layout, filtering, resampling and the 300-bin pose quantizer.
//!
//! ```
//! use choreo_motion::{Fps, Motion, Skeleton};
//! let skeleton = Skeleton::h36m();
//! let rest: Vec<[f32; 3]> = vec![[0.0; 3]; skeleton.len()];
//! let motion = Motion::new(Fps::new(24.0).unwrap(), skeleton, rest).unwrap();
//! assert_eq!(motion.num_frames(), 1);
//! ```

mod error;
pub mod filter;
pub mod io;
mod motion;
pub mod pose;
pub mod quantize;
pub mod resample;
pub mod retarget;
mod skeleton;

pub use error::MotionError;
pub use motion::{Fps, Motion};
pub use skeleton::{Joint, Skeleton, h36m};
