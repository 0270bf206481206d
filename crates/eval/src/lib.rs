//! Evaluation of generated dance: every metric of the paper (§5.1) and of today's
//! music-to-dance benchmarks, computed on 17-joint Human3.6M motion, gathered in one report.
//!
//! | metric | module | source |
//! |---|---|---|
//! | Authenticity, Coherence | [`plausibility`] (angles: [`joint_angles`], limits: [`limits`]) | paper §5.1.1, DeepMimic humanoid URDF |
//! | motion beats, beat P/R/F (±2 frames) | [`motion_beats`] | Kim et al. 2003, paper §5.1.2 |
//! | Beat Align Score, FACT and Bailando variants | [`bas`] | Li et al. 2021, Li et al. 2022 |
//! | energy following, groove alignment (pelvis-height BAS) | [`music_following`] | (choreo: does the dance follow the music) |
//! | structure following (repeated music, repeated moves) | [`structure_following`] | (choreo: does the dance follow the song's form) |
//! | FID (careful matrix square root) | [`fid`] | Heusel et al. 2017 |
//! | A-seq-D, I-seq-D, S-music-D, Div_k, Div_g | [`diversity`] | paper §5.1.3, AIST++ |
//! | kinetic features (FID_k, Div_k) | [`kinetic`] | AIST++ / fairmotion |
//! | 32 geometric features (FID_g, Div_g) | [`geometric`] | Müller et al. 2005, AIST++ |
//! | PFC | [`pfc`] | EDGE (Tseng et al. 2023) |
//! | foot skating, root travel, jumps | `choreo_motion::contact::foot_stats` | (choreo: planted feet and the global path) |
//! | bone-length drift | [`bones`] | (choreo: checks the sampler's bone constraint) |
//! | the paper's table, Markdown + JSON | [`report`] | |
//!
//! Metric functions take a [`Motion`](choreo_motion::Motion) on the canonical 17-joint skeleton
//! (any frame rate; lengths that references state in frames are scaled) and music beat times in
//! seconds. Style-classifier features (FID, A-seq-D, I-seq-D, S-music-D) come in through the
//! [`report::Embedder`] trait, which the CLI implements with the classifier of
//! `choreo_train::classifier`, so this crate stays free of the ML framework.
//!
//! Checking: every formula is compared with an independent numpy/scipy/mir_eval version of the
//! published reference code (`tools/oracles/eval_{fid,bas,features}.py`, run by the unit tests
//! on synthetic and real motion), and `tests/real_mocap.rs` runs the metrics on the real clips
//! in `.data`. `cargo run -p choreo-eval --example mocap_ranges` prints the real-mocap ranges
//! behind [`limits`]; `cargo run -p choreo-eval --example bench_eval` times 1000 dances of 20 s.
//!
//! ```
//! use choreo_motion::{Fps, Motion, Skeleton, h36m};
//! # fn rest() -> Vec<[f32; 3]> {
//! #     let mut p = vec![[0.0f32; 3]; h36m::NUM_JOINTS];
//! #     for j in 0..h36m::NUM_JOINTS {
//! #         let o = h36m::REST_OFFSETS[j];
//! #         let base = h36m::PARENTS[j].map_or([0.0; 3], |q| p[q]);
//! #         p[j] = [base[0] + o[0], base[1] + o[1], base[2] + o[2]];
//! #     }
//! #     p
//! # }
//! // Two seconds of a frozen rest pose at 24 fps.
//! let frames: Vec<[f32; 3]> = (0..48).flat_map(|_| rest()).collect();
//! let motion = Motion::new(Fps::new(24.0).unwrap(), Skeleton::h36m(), frames).unwrap();
//! assert_eq!(choreo_eval::plausibility::coherence(&motion).unwrap(), 1.0);
//! assert_eq!(choreo_eval::plausibility::authenticity(&motion).unwrap(), 1.0);
//! assert!(choreo_eval::motion_beats::motion_beats(&motion).unwrap().is_empty());
//! ```

#![forbid(unsafe_code)]

pub mod bas;
pub mod bones;
pub mod diversity;
mod error;
pub mod fid;
pub mod geometric;
pub mod joint_angles;
pub mod kinetic;
pub mod limits;
pub mod motion_beats;
pub mod music_following;
#[cfg(test)]
mod oracle_tests;
pub mod pfc;
pub mod plausibility;
pub mod report;
pub mod structure_following;
#[cfg(test)]
mod testutil;

pub use error::EvalError;
pub use report::shuffled_partner;
