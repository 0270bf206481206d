//! Many dances sampled together, each to its own song and each at its own frame
//! ([`Sampler::crowd`]): what a live server steps, so that every weight is read once per
//! frame for all its clients' dancers instead of once per client.
//!
//! A dance joins whenever its client comes and leaves when it ends or its client goes; each
//! [`Crowd::step`] samples the next frame of the dances named, in one batch. A dance's frames
//! are those [`Sampler::stream`] makes for the same request.

use rayon::prelude::*;

use crate::engine::{CrowdDecoder, SongStep};
use crate::sample::Dance;
use crate::{GenerateRequest, ModelError, Sampler};

/// A dance in a [`Crowd`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct DanceId(usize);

/// Dances of many songs, sampled together ([`Sampler::crowd`]).
pub struct Crowd<'s> {
    sampler: &'s Sampler,
    dec: CrowdDecoder<'s>,
    /// By the decoder's song id.
    dances: Vec<Option<Dance>>,
    /// Per dance (by id): the first of its rows of logits in the current step, None when it
    /// is not stepped.
    first_row: Vec<Option<usize>>,
}

impl Sampler {
    /// An empty crowd of dances sampled by this model.
    pub fn crowd(&self) -> Crowd<'_> {
        Crowd {
            sampler: self,
            dec: CrowdDecoder::new(self.engine()),
            dances: Vec::new(),
            first_row: Vec::new(),
        }
    }
}

impl Crowd<'_> {
    /// Adds the dance of `req` sampled with `music_guidance` (see
    /// [`Sampler::generate_guided`]); its seed frames are made, the rest wait for
    /// [`Crowd::step`]. A single-stream model (whose pose stream hears the music) can join
    /// only unguided (guidance 1).
    pub fn join(
        &mut self,
        req: &GenerateRequest,
        music_guidance: f32,
    ) -> Result<DanceId, ModelError> {
        let start = self.sampler.start(req, music_guidance)?;
        let guided = music_guidance != 1.0;
        if guided && !self.dec.can_guide() {
            return Err(ModelError::Input(format!(
                "music guidance {music_guidance} in a crowd needs a model whose pose stream does \
                 not hear the music (two streams); sample this single-stream model with guidance 1"
            )));
        }
        let id = self
            .dec
            .add(req.dancers, &start.mfcc, &start.beats, req.frames, guided);
        if self.dances.len() <= id {
            self.dances.resize_with(id + 1, || None);
            self.first_row.resize(id + 1, None);
        }
        self.dances[id] = Some(start.dance);
        Ok(DanceId(id))
    }

    /// Removes a dance (ended, or its client gone); its id may name a later dance.
    pub fn leave(&mut self, id: DanceId) {
        if let Some(d) = self.dances.get_mut(id.0) {
            *d = None;
            self.dec.remove(id.0);
        }
    }

    /// Samples the next frame of each dance in `ids` (each at most once; dances that are
    /// complete or gone are skipped), all in one batch.
    pub fn step(&mut self, ids: &[DanceId]) {
        // On a worker of the thread pool, which then takes part in the step's parallel parts
        // instead of handing each one over and sleeping until it ends.
        rayon::scope(|_| self.step_on_pool(ids));
    }

    fn step_on_pool(&mut self, ids: &[DanceId]) {
        self.first_row.fill(None);
        let mut rows = 0;
        let mut steps = Vec::with_capacity(ids.len());
        for id in ids {
            let Some(d) = self.dances.get(id.0).and_then(Option::as_ref) else {
                continue;
            };
            if d.t >= d.frames || self.first_row[id.0].is_some() {
                continue;
            }
            steps.push(SongStep {
                song: id.0,
                t: d.t,
                history: &d.hist,
            });
            self.first_row[id.0] = Some(rows);
            rows += d.dancers;
        }
        if steps.is_empty() {
            return;
        }
        self.dec.step(&steps);
        drop(steps);
        let row = self.dec.logits.len() / rows;
        // Each dance draws its dancers on one thread and the dances share the threads: many
        // small dances would otherwise each hand a handful of draws to the pool. Fewer dances
        // than threads draw their dancers in parallel.
        let (logits, silent) = (&self.dec.logits, &self.dec.silent_logits);
        let mut drawing: Vec<(&mut Dance, usize)> = self
            .dances
            .iter_mut()
            .zip(&self.first_row)
            .filter_map(|(d, r0)| Some((d.as_mut()?, (*r0)?)))
            .collect();
        let few = drawing.len() < rayon::current_num_threads();
        drawing.par_iter_mut().for_each(|(d, r0)| {
            let span = *r0 * row..(*r0 + d.dancers) * row;
            let guided = d.music_guidance() != 1.0;
            let unconditional = guided.then(|| &silent[span.clone()]);
            d.draw(&logits[span], unconditional, few);
        });
    }

    /// Frames made so far of a dance, the seed frames included (0 for an unknown id).
    pub fn frames_done(&self, id: DanceId) -> usize {
        self.dance(id).map_or(0, |d| d.t)
    }

    /// Frames the dance will have (0 for an unknown id).
    pub fn frames(&self, id: DanceId) -> usize {
        self.dance(id).map_or(0, |d| d.frames)
    }

    /// The tokens `[dancer][pose_dims]` of frame `f` (< [`Crowd::frames_done`]) of a dance.
    pub fn frame(&self, id: DanceId, f: usize) -> Option<&[u16]> {
        self.dance(id).filter(|d| f < d.t).map(|d| d.frame(f))
    }

    /// Dances in the crowd.
    pub fn len(&self) -> usize {
        self.dances.iter().flatten().count()
    }

    /// Whether the crowd has no dance.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn dance(&self, id: DanceId) -> Option<&Dance> {
        self.dances.get(id.0).and_then(Option::as_ref)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::tests::{request, sampler};

    /// [`request`] to a song of its own: the made-up song's features started `song` frames
    /// later.
    fn song(frames: usize, dancers: usize, song: usize) -> GenerateRequest {
        let mut req = request(frames, dancers, song as u64);
        req.mfcc.rotate_left(song * 26);
        req
    }

    /// Dances that join a crowd at different steps, guided or not, and leave when they end,
    /// get the frames `Sampler::stream` makes for each alone.
    #[test]
    fn a_crowd_samples_each_dance_as_its_own_stream_does() {
        let s = sampler();
        // (request, guidance, the step it joins at)
        let plan = [
            (song(30, 2, 1), 1.0, 0),
            (song(20, 1, 2), 3.0, 3),
            (song(25, 3, 3), 2.0, 7),
            (song(10, 2, 4), 1.0, 20),
        ];
        let mut crowd = s.crowd();
        let mut ids: Vec<Option<DanceId>> = vec![None; plan.len()];
        let mut done = vec![false; plan.len()];
        for step in 0..40 {
            for (k, (req, w, joins)) in plan.iter().enumerate() {
                if *joins == step {
                    ids[k] = Some(crowd.join(req, *w).unwrap());
                }
            }
            let live: Vec<DanceId> = ids.iter().flatten().copied().collect();
            crowd.step(&live);
            for (k, (req, w, _)) in plan.iter().enumerate() {
                let Some(id) = ids[k] else { continue };
                if crowd.frames_done(id) < req.frames {
                    continue;
                }
                let mut alone = s.stream(req, *w).unwrap();
                while alone.next_frame().is_some() {}
                for f in 0..req.frames {
                    assert_eq!(
                        crowd.frame(id, f),
                        Some(alone.frame(f)),
                        "dance {k} frame {f}"
                    );
                }
                crowd.leave(id);
                ids[k] = None;
                done[k] = true;
            }
        }
        assert!(done.iter().all(|&d| d) && crowd.is_empty());
        assert!(crowd.join(&song(10, 0, 1), 1.0).is_err());
        assert!(crowd.join(&song(10, 1, 1), f32::NAN).is_err());
    }
}
