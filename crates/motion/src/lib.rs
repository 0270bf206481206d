//! Motion core of choreo: skeletons, joint-position motion, file formats, retargeting to the
//! canonical 17-joint Human3.6M layout, filtering, resampling, the 300-bin pose quantizer, and the
//! one-dimensional signals (joint speed, Gaussian smoothing, local minima) that motion beats are
//! found in ([`signal`]).
//!
//! A [`Motion`] is joint positions in metres (y-up, right-handed) over frames at an [`Fps`], on
//! a [`Skeleton`]. The paper's data preparation is one line per step:
//!
//! ```no_run
//! use std::path::Path;
//! use choreo_motion::{Fps, filter, io, pose, quantize::Quantizer, resample, retarget};
//! # fn main() -> Result<(), choreo_motion::MotionError> {
//! let cmu = io::read(Path::new(".data/bvh/01_01.bvh"))?;      // 31 joints, 120 fps
//! let h36m = retarget::to_h36m(&cmu)?;                           // 17 joints
//! let smooth = filter::hp_filter_motion(&h36m, filter::DEFAULT_LAMBDA); // HP filter, λ = 1
//! let m24 = resample::resample(&smooth, Fps::new(24.0)?);       // 551 frames at 24 fps
//! let (_root, poses) = pose::to_root_relative(&m24)?;            // 48 coordinates per frame
//! let flat: Vec<f32> = poses.iter().flatten().copied().collect();
//! let q = Quantizer::fit(&flat, pose::POSE_DIMS, 300, 0.05)?;   // 300 bins per coordinate
//! println!("{:?}", q.round_trip_error(&flat)?);
//! io::write(Path::new("01_01.bvh"), &m24)?;                      // BVH on the H36M skeleton
//! # Ok(()) }
//! ```
//!
//! A motion built in memory:
//!
//! ```
//! use choreo_motion::{Fps, Motion, Skeleton};
//! let skeleton = Skeleton::h36m();
//! let rest: Vec<[f32; 3]> = vec![[0.0; 3]; skeleton.len()];
//! let motion = Motion::new(Fps::new(24.0).unwrap(), skeleton, rest).unwrap();
//! assert_eq!(motion.num_frames(), 1);
//! ```

#![forbid(unsafe_code)]

pub mod contact;
pub mod convert;
mod error;
pub mod filter;
pub mod io;
mod motion;
pub mod path;
pub mod pose;
pub mod quantize;
pub mod resample;
pub mod retarget;
pub mod rigid;
pub mod signal;
mod skeleton;
pub mod summary;

pub use error::MotionError;
pub use motion::{Fps, Motion};
pub use skeleton::{Joint, Skeleton, h36m};
