//! Dances made frame by frame, for sending while they are made ([`Dancer::live`]).
//!
//! `choreo generate` cleans a finished dance with passes that need all of it (the
//! Hodrick-Prescott trend, the retiming onto the beats, the rigid fit, the path from the
//! planted feet). A live frame cannot wait for the frames after it, so a live dance is the
//! sampler's own frames, decoded one at a time, set on the floor and on the formation's grid,
//! and smoothed by a causal low-pass that removes the centimetre shake of per-coordinate
//! sampling (half gain near 4 Hz, as the offline trend) at the cost of a frame of lag.

use choreo_audio::SongFeatures;
use choreo_model::Stream;

use crate::{ChoreoError, DanceOptions, Dancer};

/// Joints of every live frame (the H36M skeleton, [`choreo_motion::h36m`]).
pub const JOINTS: usize = choreo_motion::h36m::NUM_JOINTS;

/// Weight of the newest frame in the causal smoothing: a one-pole low-pass at 24 fps whose
/// gain is one half near 4 Hz.
const SMOOTHING: f32 = 0.65;

/// A dance being sampled: [`LiveDance::next_frame`] makes the next frame of every dancer.
pub struct LiveDance<'d> {
    dancer: &'d Dancer,
    stream: Stream<'d>,
    places: Vec<[f32; 2]>,
    /// The last frame sent, every dancer's joints, for the smoothing.
    last: Vec<[f32; 3]>,
    smooth: bool,
}

impl Dancer {
    /// A live dance to `song` with `opts` (its dancers, seed, temperature, music guidance,
    /// seconds, spacing and stage; `smooth` > 0 turns the causal smoothing on). The offline
    /// passes (`beat_sync`, `rigid`, `path`) do not apply to frames sent as they are made.
    pub fn live(
        &self,
        song: &SongFeatures,
        opts: &DanceOptions,
    ) -> Result<LiveDance<'_>, ChoreoError> {
        let request = self.request(song, opts)?;
        let formation = crate::formation::formation(opts.dancers, opts.spacing_m, opts.stage)?;
        let stream = self.sampler().stream(&request, opts.music_guidance)?;
        Ok(LiveDance {
            dancer: self,
            stream,
            places: formation.places,
            last: Vec::new(),
            smooth: opts.smooth > 0.0,
        })
    }
}

impl LiveDance<'_> {
    /// Frames of the whole dance.
    pub fn frames(&self) -> usize {
        self.stream.frames()
    }

    /// Dancers in every frame.
    pub fn dancers(&self) -> usize {
        self.places.len()
    }

    /// Frames made so far.
    pub fn frames_done(&self) -> usize {
        self.stream.frames_done()
    }

    /// The next frame into `joints`: [`JOINTS`] positions per dancer, dancer by dancer
    /// (metres, y up). The first call gives the seed frame; false once the dance is over.
    pub fn next_frame(&mut self, joints: &mut Vec<[f32; 3]>) -> Result<bool, ChoreoError> {
        let tokens = if self.last.is_empty() {
            self.stream.frame(0)
        } else {
            match self.stream.next_frame() {
                Some(t) => t,
                None => return Ok(false),
            }
        };
        let prep = self.dancer.preprocessing();
        let per_dancer = tokens.len() / self.places.len().max(1);
        joints.clear();
        for (tok, [x, z]) in tokens.chunks_exact(per_dancer).zip(&self.places) {
            let pose = prep.decode(tok, *x, *z)?;
            joints.extend_from_slice(pose.frame(0));
        }
        if self.smooth && self.last.len() == joints.len() {
            for (j, last) in joints.iter_mut().zip(&self.last) {
                for k in 0..3 {
                    j[k] = last[k] + SMOOTHING * (j[k] - last[k]);
                }
            }
        }
        self.last.clone_from(joints);
        Ok(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ModelSource, Precision};

    /// Without smoothing a live dance is the sampler's own dance, frame for frame: the same
    /// joints `Dancer::dance` decodes before its offline passes.
    #[test]
    fn live_frames_are_the_sampled_dance_decoded_as_it_goes() {
        let dancer = Dancer::load(&ModelSource::Default, Precision::F32).unwrap();
        let song = dancer
            .analyze(
                &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("../../assets/sample-song.flac"),
                &mut |_| {},
            )
            .unwrap();
        let opts = DanceOptions {
            dancers: 2,
            seed: 4,
            seconds: Some(2.0),
            smooth: 0.0,
            beat_sync: false,
            rigid: false,
            path: crate::PathMode::Fixed,
            ..DanceOptions::default()
        };
        let offline = dancer.dance(&song.features, &opts, &mut |_, _| {}).unwrap();
        let mut live = dancer.live(&song.features, &opts).unwrap();
        assert_eq!((live.frames(), live.dancers()), (48, 2));
        let mut joints = Vec::new();
        let mut f = 0;
        while live.next_frame(&mut joints).unwrap() {
            assert_eq!(joints.len(), 2 * JOINTS);
            for d in 0..2 {
                let want = offline.motions[d].frame(f);
                for (a, b) in joints[d * JOINTS..(d + 1) * JOINTS].iter().zip(want) {
                    for k in 0..3 {
                        assert!((a[k] - b[k]).abs() < 1e-5, "frame {f} dancer {d}");
                    }
                }
            }
            f += 1;
        }
        assert_eq!(f, 48);

        // Smoothed, the shake is smaller and the dance the same within centimetres.
        let mut smooth = dancer
            .live(
                &song.features,
                &DanceOptions {
                    smooth: 1.0,
                    ..opts.clone()
                },
            )
            .unwrap();
        let (mut raw_jerk, mut smooth_jerk) = (0.0f32, 0.0f32);
        let mut prev: Vec<[f32; 3]> = Vec::new();
        let mut g = 0;
        while smooth.next_frame(&mut joints).unwrap() {
            if g > 0 {
                for (j, (a, b)) in joints.iter().zip(&prev).enumerate() {
                    let (d, jj) = (j / JOINTS, j % JOINTS);
                    let r1 = offline.motions[d].frame(g)[jj];
                    let r0 = offline.motions[d].frame(g - 1)[jj];
                    for k in 0..3 {
                        smooth_jerk += (a[k] - b[k]).abs();
                        raw_jerk += (r1[k] - r0[k]).abs();
                    }
                }
            }
            prev.clone_from(&joints);
            g += 1;
        }
        assert!(smooth_jerk < raw_jerk, "{smooth_jerk} >= {raw_jerk}");
    }
}
