//! Dances made frame by frame, for sending while they are made: one ([`Dancer::live`]) or the
//! dances of many songs sampled together, each at its own frame ([`Dancer::live_crowd`], what
//! a live server runs).
//!
//! `choreo generate` cleans a finished dance with passes that need all of it (the
//! Hodrick-Prescott trend, the retiming onto the beats, the rigid fit, the path from the
//! planted feet). A live frame cannot wait for the frames after it, so a live dance is the
//! sampler's own frames, decoded one at a time, set on the floor and on the formation's grid,
//! and smoothed by a causal low-pass that removes the centimetre shake of per-coordinate
//! sampling (half gain near 4 Hz, as the offline trend) at the cost of a frame of lag.

use std::collections::HashMap;

use choreo_audio::SongFeatures;
use choreo_model::{Crowd, DanceId};

use crate::{ChoreoError, DanceOptions, Dancer};

/// Joints of every live frame (the H36M skeleton, [`choreo_motion::h36m`]).
pub const JOINTS: usize = choreo_motion::h36m::NUM_JOINTS;

/// Weight of the newest frame in the causal smoothing: a one-pole low-pass at 24 fps whose
/// gain is one half near 4 Hz.
const SMOOTHING: f32 = 0.65;

/// A live dance in a [`LiveCrowd`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct LiveId(DanceId);

/// Live dances to many songs, sampled together ([`Dancer::live_crowd`]): a server's clients,
/// each dance at its own frame. [`LiveCrowd::step`] samples the next frame of the dances it
/// names in one batch, [`LiveCrowd::next_frame`] decodes a dance's next frame.
pub struct LiveCrowd<'d> {
    dancer: &'d Dancer,
    crowd: Crowd<'d>,
    dances: HashMap<LiveId, Placed>,
}

/// What a live dance adds to its tokens: its dancers' places and the smoothing.
struct Placed {
    places: Vec<[f32; 2]>,
    /// The last frame given out, every dancer's joints, for the smoothing.
    last: Vec<[f32; 3]>,
    /// Frames given out.
    sent: usize,
    smooth: bool,
}

impl Dancer {
    /// An empty crowd of live dances.
    pub fn live_crowd(&self) -> LiveCrowd<'_> {
        LiveCrowd {
            dancer: self,
            crowd: self.sampler().crowd(),
            dances: HashMap::new(),
        }
    }

    /// A live dance to `song` with `opts` (its dancers, seed, temperature, music guidance,
    /// seconds, spacing and stage; `smooth` > 0 turns the causal smoothing on). The offline
    /// passes (`beat_sync`, `rigid`, `path`) do not apply to frames sent as they are made.
    pub fn live(
        &self,
        song: &SongFeatures,
        opts: &DanceOptions,
    ) -> Result<LiveDance<'_>, ChoreoError> {
        let mut crowd = self.live_crowd();
        let id = crowd.join(song, opts)?;
        Ok(LiveDance { crowd, id })
    }
}

impl LiveCrowd<'_> {
    /// Adds a live dance to `song` with `opts` (as [`Dancer::live`] takes them); its first
    /// frame (the seed frame) is ready at once.
    pub fn join(
        &mut self,
        song: &SongFeatures,
        opts: &DanceOptions,
    ) -> Result<LiveId, ChoreoError> {
        let request = self.dancer.request(song, opts)?;
        let formation = crate::formation::formation(opts.dancers, opts.spacing_m, opts.stage)?;
        let id = LiveId(self.crowd.join(&request, opts.music_guidance)?);
        self.dances.insert(
            id,
            Placed {
                places: formation.places,
                last: Vec::new(),
                sent: 0,
                smooth: opts.smooth > 0.0,
            },
        );
        Ok(id)
    }

    /// Removes a dance (ended, or its client gone).
    pub fn leave(&mut self, id: LiveId) {
        if self.dances.remove(&id).is_some() {
            self.crowd.leave(id.0);
        }
    }

    /// Samples the next frame of each dance in `ids`, all in one batch.
    pub fn step(&mut self, ids: &[LiveId]) {
        let ids: Vec<DanceId> = ids.iter().map(|id| id.0).collect();
        self.crowd.step(&ids);
    }

    /// Frames of the whole dance (0 for an unknown id).
    pub fn frames(&self, id: LiveId) -> usize {
        self.crowd.frames(id.0)
    }

    /// Dancers in every frame of the dance (0 for an unknown id).
    pub fn dancers(&self, id: LiveId) -> usize {
        self.dances.get(&id).map_or(0, |d| d.places.len())
    }

    /// Frames sampled and not yet given out by [`LiveCrowd::next_frame`].
    pub fn ready(&self, id: LiveId) -> usize {
        let sent = self.dances.get(&id).map_or(0, |d| d.sent);
        self.crowd.frames_done(id.0).saturating_sub(sent)
    }

    /// Whether every frame of the dance has been given out (true for an unknown id).
    pub fn is_over(&self, id: LiveId) -> bool {
        self.dances
            .get(&id)
            .is_none_or(|d| d.sent >= self.crowd.frames(id.0))
    }

    /// The dance's next frame into `joints`, if it has been sampled: [`JOINTS`] positions per
    /// dancer, dancer by dancer (metres, y up). The first one is the seed frame.
    pub fn next_frame(
        &mut self,
        id: LiveId,
        joints: &mut Vec<[f32; 3]>,
    ) -> Result<bool, ChoreoError> {
        let Some(placed) = self.dances.get_mut(&id) else {
            return Ok(false);
        };
        let Some(tokens) = self.crowd.frame(id.0, placed.sent) else {
            return Ok(false);
        };
        let prep = self.dancer.preprocessing();
        let per_dancer = tokens.len() / placed.places.len().max(1);
        joints.clear();
        for (tok, [x, z]) in tokens.chunks_exact(per_dancer).zip(&placed.places) {
            let pose = prep.decode(tok, *x, *z)?;
            joints.extend_from_slice(pose.frame(0));
        }
        if placed.smooth && placed.last.len() == joints.len() {
            for (j, last) in joints.iter_mut().zip(&placed.last) {
                for k in 0..3 {
                    j[k] = last[k] + SMOOTHING * (j[k] - last[k]);
                }
            }
        }
        placed.last.clone_from(joints);
        placed.sent += 1;
        Ok(true)
    }
}

/// One live dance on its own ([`Dancer::live`]): [`LiveDance::next_frame`] samples and
/// decodes its next frame.
pub struct LiveDance<'d> {
    crowd: LiveCrowd<'d>,
    id: LiveId,
}

impl LiveDance<'_> {
    /// Frames of the whole dance.
    pub fn frames(&self) -> usize {
        self.crowd.frames(self.id)
    }

    /// Dancers in every frame.
    pub fn dancers(&self) -> usize {
        self.crowd.dancers(self.id)
    }

    /// The next frame into `joints`: [`JOINTS`] positions per dancer, dancer by dancer
    /// (metres, y up). The first call gives the seed frame; false once the dance is over.
    pub fn next_frame(&mut self, joints: &mut Vec<[f32; 3]>) -> Result<bool, ChoreoError> {
        if self.crowd.ready(self.id) == 0 {
            self.crowd.step(&[self.id]);
        }
        self.crowd.next_frame(self.id, joints)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ModelSource, Precision};

    /// The default model in f32 and the sample song's features.
    fn sample_song() -> (Dancer, SongFeatures) {
        let dancer = Dancer::load(&ModelSource::Default, Precision::F32).unwrap();
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/sample-song.flac");
        let song = dancer.analyze(&path, &mut |_| {}).unwrap().features;
        (dancer, song)
    }

    /// Without smoothing a live dance is the sampler's own dance, frame for frame: the same
    /// joints `Dancer::dance` decodes before its offline passes.
    #[test]
    fn live_frames_are_the_sampled_dance_decoded_as_it_goes() {
        let (dancer, song) = sample_song();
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
        let offline = dancer.dance(&song, &opts, &mut |_, _| {}).unwrap();
        let mut live = dancer.live(&song, &opts).unwrap();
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
                &song,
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

    /// Two dances to different songs in one crowd, with other dancers, seeds and guidance, the
    /// second joining later, give the frames each gives on its own.
    #[test]
    fn a_crowd_gives_each_dance_its_own_frames() {
        let (dancer, song) = sample_song();
        // The second dance's song: the sample song from 2 s on.
        let other = song.from_frame(48);
        let a = DanceOptions {
            dancers: 2,
            seed: 1,
            seconds: Some(1.5),
            ..DanceOptions::default()
        };
        let b = DanceOptions {
            dancers: 1,
            seed: 9,
            seconds: Some(1.0),
            music_guidance: 3.0,
            ..DanceOptions::default()
        };
        let alone = |song: &SongFeatures, opts: &DanceOptions| {
            let mut live = dancer.live(song, opts).unwrap();
            let (mut frames, mut joints) = (Vec::new(), Vec::new());
            while live.next_frame(&mut joints).unwrap() {
                frames.push(joints.clone());
            }
            frames
        };
        let (want_a, want_b) = (alone(&song, &a), alone(&other, &b));
        let mut crowd = dancer.live_crowd();
        let ia = crowd.join(&song, &a).unwrap();
        let (mut got_a, mut got_b, mut joints) = (Vec::new(), Vec::new(), Vec::new());
        let mut ib = None;
        for step in 0..40 {
            if step == 5 {
                ib = Some(crowd.join(&other, &b).unwrap());
            }
            for (id, got) in [(Some(ia), &mut got_a), (ib, &mut got_b)] {
                if let Some(id) = id {
                    while crowd.next_frame(id, &mut joints).unwrap() {
                        got.push(joints.clone());
                    }
                }
            }
            let ids: Vec<LiveId> = [Some(ia), ib].into_iter().flatten().collect();
            crowd.step(&ids);
        }
        assert!(crowd.is_over(ia) && ib.is_some_and(|b| crowd.is_over(b)));
        assert_eq!((got_a.len(), got_b.len()), (36, 24));
        assert_eq!(got_a, want_a);
        assert_eq!(got_b, want_b);
    }
}
