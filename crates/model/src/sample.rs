//! Generation: autoregressive sampling of N dancers for one song with the fused engine
//! (the private `engine` module): KV-cached incremental decoding, a sliding window for songs longer than
//! the training window, temperature / top-k / nucleus sampling, seed frames, and one ChaCha8
//! stream per dancer keyed by `(seed, dancer)`, so a request is reproducible.

use std::ops::ControlFlow;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::engine::Engine;
pub use crate::engine::Precision;
use crate::engine::decoder::{Decoder, no_song};
use crate::token_sampler::{SamplingParams, TokenSampler};
use crate::{BoneConstraint, Checkpoint, ModelError, Sequence, TsmtConfig, heard_audio};

/// What to generate.
#[derive(Clone, Debug)]
pub struct GenerateRequest {
    /// `k >= 1` seed frames x `pose_dims` tokens; every dancer starts from them (the public code
    /// seeds with 1 real frame).
    pub seed_tokens: Vec<u16>,
    /// `frames * mfcc_dims` normalised MFCC features of the song (at least).
    pub mfcc: Vec<f32>,
    /// `frames` beat flags (at least).
    pub beats: Vec<bool>,
    /// Total frames per dancer, seed frames included.
    pub frames: usize,
    /// Number of dancers sampled together.
    pub dancers: usize,
    /// Softmax temperature (1.0 in the public code; 0 = greedy).
    pub temperature: f32,
    /// Keep only the k most likely bins per coordinate.
    pub top_k: Option<usize>,
    /// Nucleus sampling: keep the most likely bins up to this probability mass.
    pub top_p: Option<f32>,
    /// Seed of all randomness.
    pub seed: u64,
    /// Redraw joints whose bones stretch or shrink beyond a tolerance (`None`: plain sampling).
    pub bones: Option<BoneConstraint>,
}

pub(crate) type DancerSampler = (TokenSampler, ChaCha8Rng);

/// Largest music guidance [`Sampler::generate_guided`] accepts: far past it the logits are
/// extrapolated so far that sampling is no longer the model's.
pub const MAX_GUIDANCE: f32 = 10.0;

/// A loaded model ready to sample.
pub struct Sampler {
    engine: Engine,
}

impl Sampler {
    /// Prepares the engine from a checkpoint's weights, in f32.
    pub fn new(ck: &Checkpoint) -> Result<Sampler, ModelError> {
        Self::with_precision(ck, Precision::F32)
    }

    /// Prepares the engine in the given precision ([`Precision::F16`] needs every weight within
    /// the half-precision range, +-65504).
    pub fn with_precision(ck: &Checkpoint, precision: Precision) -> Result<Sampler, ModelError> {
        ck.config.validate()?;
        if precision == Precision::F16
            && let Some(v) = ck.weights.iter().flatten().find(|v| v.abs() > 65504.0)
        {
            return Err(ModelError::Input(format!(
                "weight {v} is beyond the half-precision range: sample this model in f32"
            )));
        }
        let ck = Checkpoint::new(
            ck.config.clone(),
            ck.preprocessing.clone(),
            ck.weights.clone(),
        )?;
        Ok(Sampler {
            engine: Engine::new(&ck.config, ck.weights, precision),
        })
    }

    /// The model configuration.
    pub fn config(&self) -> &TsmtConfig {
        &self.engine.cfg
    }

    fn check(&self, req: &GenerateRequest) -> Result<usize, ModelError> {
        let c = &self.engine.cfg;
        let bad = |m: String| Err(ModelError::Input(m));
        let p = c.pose_dims;
        if req.seed_tokens.is_empty() || !req.seed_tokens.len().is_multiple_of(p) {
            return bad(format!(
                "seed_tokens must hold k >= 1 frames of {p} tokens (got {} values)",
                req.seed_tokens.len()
            ));
        }
        let k = req.seed_tokens.len() / p;
        if let Some(v) = req.seed_tokens.iter().find(|&&v| v as usize >= c.n_bins) {
            return bad(format!("seed token {v} >= n_bins {}", c.n_bins));
        }
        if req.frames < k {
            return bad(format!(
                "frames ({}) is fewer than the {k} seed frames",
                req.frames
            ));
        }
        if req.mfcc.len() < req.frames * c.mfcc_dims || req.beats.len() < req.frames {
            return bad(format!(
                "music features cover {} frames (MFCC) / {} (beats), {} requested",
                req.mfcc.len() / c.mfcc_dims,
                req.beats.len(),
                req.frames
            ));
        }
        let heard = (req.frames + c.audio_lookahead).min(req.mfcc.len() / c.mfcc_dims);
        if req.mfcc[..heard * c.mfcc_dims]
            .iter()
            .any(|v| !v.is_finite())
        {
            return bad("MFCC features contain NaN or infinity".into());
        }
        if req.dancers == 0 {
            return bad("dancers must be at least 1".into());
        }
        if !(req.temperature >= 0.0 && req.temperature.is_finite()) {
            return bad(format!(
                "temperature {} must be finite and >= 0",
                req.temperature
            ));
        }
        if let Some(b) = &req.bones {
            b.validate(c.pose_dims, c.n_bins)?;
        }
        if req.top_k == Some(0) {
            return bad("top_k must be at least 1".into());
        }
        if let Some(tp) = req.top_p
            && !(tp > 0.0 && tp <= 1.0)
        {
            return bad(format!("top_p {tp} must be in (0, 1]"));
        }
        Ok(k)
    }

    /// Samples `dancers` sequences of `frames` frames (seed frames first); `progress` receives
    /// the number of frames done. Returns per dancer `frames * pose_dims` tokens.
    pub fn generate(
        &self,
        req: &GenerateRequest,
        progress: &mut (dyn FnMut(usize) + Send),
    ) -> Result<Vec<Vec<u16>>, ModelError> {
        self.generate_guided(req, 1.0, progress)
    }

    /// [`Sampler::generate`] with classifier-free music guidance (Ho & Salimans 2022; EDGE uses
    /// it for dance): every step's logits are `l(no music) + w * (l(music) - l(no music))`,
    /// where "no music" is the feature mean (zero normalised MFCC) without beats, the input a
    /// model trained with `music_dropout` learned for a missing song. `w` = 1 is plain
    /// sampling (the same bytes as `generate`); `w` > 1 follows the music more than the model
    /// does by itself, `w` = 0 ignores it. The guided run decodes twice per frame.
    pub fn generate_guided(
        &self,
        req: &GenerateRequest,
        music_guidance: f32,
        progress: &mut (dyn FnMut(usize) + Send),
    ) -> Result<Vec<Vec<u16>>, ModelError> {
        self.generate_guided_until(req, music_guidance, &mut |done| {
            progress(done);
            ControlFlow::Continue(())
        })
    }

    /// [`Sampler::generate_guided`] that stops early when `progress` breaks (a server cancelling
    /// a job): it then returns [`ModelError::Cancelled`] with the frames done.
    pub fn generate_guided_until(
        &self,
        req: &GenerateRequest,
        music_guidance: f32,
        progress: &mut (dyn FnMut(usize) -> ControlFlow<()> + Send),
    ) -> Result<Vec<Vec<u16>>, ModelError> {
        // The decoding loop runs on a worker of the thread pool, so it takes part in its own
        // parallel steps instead of handing each one to the pool and sleeping until it ends.
        rayon::scope(|_| self.generate_on_pool(req, music_guidance, progress))
    }

    fn generate_on_pool(
        &self,
        req: &GenerateRequest,
        music_guidance: f32,
        progress: &mut (dyn FnMut(usize) -> ControlFlow<()> + Send),
    ) -> Result<Vec<Vec<u16>>, ModelError> {
        let mut stream = self.stream(req, music_guidance)?;
        let stop = |done: usize| ModelError::Cancelled {
            frames_done: done,
            frames: req.frames,
        };
        if progress(stream.frames_done()).is_break() {
            return Err(stop(stream.frames_done()));
        }
        while stream.next_frame().is_some() {
            if progress(stream.frames_done()).is_break() {
                return Err(stop(stream.frames_done()));
            }
        }
        Ok(stream.into_dances())
    }

    /// A dance sampled one frame at a time, for a caller that sends frames as they are made
    /// (a live server): the same frames, in the same order, as [`Sampler::generate_guided`]
    /// returns for the same request.
    pub fn stream(
        &self,
        req: &GenerateRequest,
        music_guidance: f32,
    ) -> Result<Stream<'_>, ModelError> {
        let start = self.start(req, music_guidance)?;
        let (mfcc, beats) = (&start.mfcc, &start.beats);
        let (e, n) = (&self.engine, req.dancers);
        let (dec, silent) = if music_guidance == 1.0 {
            (Decoder::new(e, n, mfcc, beats, req.frames), Silence::None)
        } else if let Some(dec) = Decoder::with_silence(e, n, mfcc, beats, req.frames) {
            (dec, Silence::Shared)
        } else {
            let (no_mfcc, no_beats) = no_song(mfcc, beats);
            (
                Decoder::new(e, n, mfcc, beats, req.frames),
                Silence::Own(Box::new(Decoder::new(
                    e, n, &no_mfcc, &no_beats, req.frames,
                ))),
            )
        };
        Ok(Stream {
            dec,
            silent,
            dance: start.dance,
        })
    }

    /// Checks a request and its guidance and sets up its dance: the seed frames in the
    /// history, one token sampler and random stream per dancer, and the audio the model hears.
    pub(crate) fn start(
        &self,
        req: &GenerateRequest,
        music_guidance: f32,
    ) -> Result<DanceStart, ModelError> {
        if !(music_guidance.is_finite() && (0.0..=MAX_GUIDANCE).contains(&music_guidance)) {
            return Err(ModelError::Input(format!(
                "music guidance {music_guidance} must be in 0..={MAX_GUIDANCE}"
            )));
        }
        let k = self.check(req)?;
        let c = &self.engine.cfg;
        let (p, nb, n) = (c.pose_dims, c.n_bins, req.dancers);
        let mut hist = vec![0u16; req.frames * n * p];
        for f in 0..k {
            for d in 0..n {
                hist[(f * n + d) * p..(f * n + d + 1) * p]
                    .copy_from_slice(&req.seed_tokens[f * p..(f + 1) * p]);
            }
        }
        let params = SamplingParams {
            temperature: req.temperature,
            top_k: req.top_k,
            top_p: req.top_p,
        };
        let samplers: Vec<DancerSampler> = (0..n)
            .map(|d| {
                let mut rng = ChaCha8Rng::seed_from_u64(req.seed);
                rng.set_stream(d as u64);
                (TokenSampler::new(params, nb), rng)
            })
            .collect();
        let (mfcc, beats) = heard_audio(c, &req.mfcc, &req.beats, 0, req.frames);
        Ok(DanceStart {
            mfcc,
            beats,
            dance: Dance {
                music_guidance,
                samplers,
                bones: req.bones.clone(),
                hist,
                guided: Vec::new(),
                t: k,
                frames: req.frames,
                dancers: n,
                pose_dims: p,
                n_bins: nb,
            },
        })
    }

    pub(crate) fn engine(&self) -> &Engine {
        &self.engine
    }

    /// Teacher-forced logits of every frame `1 .. frames` of `seq` (`[frames - 1]` rows of
    /// `pose_dims * n_bins`), decoded incrementally with the same cache and sliding window as
    /// [`Sampler::generate`]. Row `t - 1` predicts frame t from the true frames before it.
    pub fn teacher_forced_logits(&self, seq: &Sequence) -> Result<Vec<Vec<f32>>, ModelError> {
        seq.validate(&self.engine.cfg)?;
        let frames = seq.frames();
        let (mfcc, beats) = heard_audio(&self.engine.cfg, &seq.mfcc, &seq.beats, 0, frames);
        let mut dec = Decoder::new(&self.engine, 1, &mfcc, &beats, frames);
        Ok((1..frames)
            .map(|t| dec.step(t, &seq.tokens).to_vec())
            .collect())
    }
}

/// First frame of the context the sampler uses to predict frame `t` with a model window of
/// `window` frames: 0 until the window is full, then it advances `window - window / 2` frames at
/// a time (the last `window / 2` frames are kept and re-encoded at their new positions).
pub fn window_start(t: usize, window: usize) -> usize {
    use crate::engine::window as policy;
    policy::window_start(t, window, policy::keep_frames(window))
}

/// Where a guided stream's logits without the song come from.
enum Silence<'s> {
    /// Unguided: none are needed.
    None,
    /// The decoder's own silent side, on the same pose stream (two-stream models).
    Shared,
    /// A second decoder (single-stream models, whose pose stream hears the music).
    Own(Box<Decoder<'s>>),
}

/// What [`Sampler::start`] sets up: the audio the model hears and the dance's state.
pub(crate) struct DanceStart {
    pub mfcc: Vec<f32>,
    pub beats: Vec<bool>,
    pub dance: Dance,
}

/// The sampling state of one dance of `dancers` dancers, whoever decodes it.
pub(crate) struct Dance {
    music_guidance: f32,
    samplers: Vec<DancerSampler>,
    bones: Option<BoneConstraint>,
    /// Tokens `[frame][dancer][pose_dims]` of every frame so far.
    pub hist: Vec<u16>,
    guided: Vec<f32>,
    /// The next frame to sample.
    pub t: usize,
    pub frames: usize,
    pub dancers: usize,
    pose_dims: usize,
    n_bins: usize,
}

impl Dance {
    pub fn music_guidance(&self) -> f32 {
        self.music_guidance
    }

    /// The tokens `[dancer][pose_dims]` of frame `f` (< `t`).
    pub fn frame(&self, f: usize) -> &[u16] {
        let w = self.dancers * self.pose_dims;
        &self.hist[f * w..(f + 1) * w]
    }

    /// Draws frame `t` from its logits (`[dancer][pose_dims * n_bins]`) and, for a guided
    /// dance, the logits without the music: `u + w * (m - u)`. The dancers are drawn in
    /// parallel when `parallel` and there are several.
    pub fn draw(&mut self, logits: &[f32], unconditional: Option<&[f32]>, parallel: bool) {
        let t = self.t;
        let (p, nb, n) = (self.pose_dims, self.n_bins, self.dancers);
        let logits: &[f32] = match unconditional {
            None => logits,
            Some(unconditional) => {
                let w = self.music_guidance;
                self.guided.clear();
                self.guided.extend(
                    unconditional
                        .iter()
                        .zip(logits)
                        .map(|(u, m)| u + w * (m - u)),
                );
                &self.guided
            }
        };
        let (_, rest) = self.hist.split_at_mut(t * n * p);
        let frame = &mut rest[..n * p];
        let bones = &self.bones;
        let draw = |((out, lg), (s, rng)): ((&mut [u16], &[f32]), &mut DancerSampler)| {
            for (o, l) in out.iter_mut().zip(lg.chunks_exact(nb)) {
                *o = s.sample(l, rng);
            }
            if let Some(bones) = bones {
                bones.enforce(out, lg, nb, s, rng);
            }
        };
        if parallel && n > 1 {
            frame
                .par_chunks_mut(p)
                .zip(logits.par_chunks(p * nb))
                .zip(self.samplers.par_iter_mut())
                .for_each(draw);
        } else {
            frame
                .chunks_mut(p)
                .zip(logits.chunks(p * nb))
                .zip(self.samplers.iter_mut())
                .for_each(draw);
        }
        self.t += 1;
    }

    /// Per dancer, the tokens of every frame made (`t * pose_dims`).
    fn into_dances(self) -> Vec<Vec<u16>> {
        let (n, p) = (self.dancers, self.pose_dims);
        (0..n)
            .map(|d| {
                (0..self.t)
                    .flat_map(|f| {
                        self.hist[(f * n + d) * p..(f * n + d + 1) * p]
                            .iter()
                            .copied()
                    })
                    .collect()
            })
            .collect()
    }
}

/// A dance being sampled frame by frame ([`Sampler::stream`]).
pub struct Stream<'s> {
    dec: Decoder<'s>,
    silent: Silence<'s>,
    dance: Dance,
}

impl Stream<'_> {
    /// Frames made so far, the seed frames included.
    pub fn frames_done(&self) -> usize {
        self.dance.t
    }

    /// Frames the dance will have.
    pub fn frames(&self) -> usize {
        self.dance.frames
    }

    /// The tokens `[dancer][pose_dims]` of frame `f` (< [`Stream::frames_done`]).
    pub fn frame(&self, f: usize) -> &[u16] {
        self.dance.frame(f)
    }

    /// Samples the next frame of every dancer and returns its tokens `[dancer][pose_dims]`;
    /// None once the dance is complete.
    pub fn next_frame(&mut self) -> Option<&[u16]> {
        let t = self.dance.t;
        if t >= self.dance.frames {
            return None;
        }
        self.dec.step(t, &self.dance.hist);
        let unconditional = match &mut self.silent {
            Silence::None => None,
            Silence::Shared => Some(self.dec.silent_logits()),
            Silence::Own(s) => Some(s.step(t, &self.dance.hist)),
        };
        self.dance.draw(&self.dec.logits, unconditional, true);
        Some(self.dance.frame(t))
    }

    /// Per dancer, the tokens of every frame made (`frames_done * pose_dims`).
    pub fn into_dances(self) -> Vec<Vec<u16>> {
        self.dance.into_dances()
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::layout::Layout;

    /// A tiny random model with a 16-frame window (it slides every 8 frames).
    pub(crate) fn sampler() -> Sampler {
        let cfg = TsmtConfig {
            window: 16,
            ..TsmtConfig::tiny()
        };
        let w = Layout::new(&cfg).init(4);
        Sampler::new(&Checkpoint::new(cfg, serde_json::json!({}), w).unwrap()).unwrap()
    }

    /// A request of `frames` frames for `dancers` dancers to a made-up song.
    pub(crate) fn request(frames: usize, dancers: usize, seed: u64) -> GenerateRequest {
        GenerateRequest {
            seed_tokens: (0..48).map(|i| (i * 5) as u16).collect(),
            mfcc: (0..frames * 26).map(|i| (i as f32 * 0.1).sin()).collect(),
            beats: (0..frames).map(|f| f % 6 == 0).collect(),
            frames,
            dancers,
            temperature: 1.0,
            top_k: None,
            top_p: Some(0.95),
            seed,
            bones: None,
        }
    }

    /// Frame by frame gives what the whole-dance call gives, guided or not, across a slide of
    /// the window; a caller that stops early is told how far it got.
    #[test]
    fn a_stream_samples_the_same_frames_and_can_be_stopped() {
        let s = sampler();
        let req = request(40, 3, 9);
        for w in [1.0, 2.5] {
            let whole = s.generate_guided(&req, w, &mut |_| {}).unwrap();
            let mut stream = s.stream(&req, w).unwrap();
            assert_eq!(stream.frames_done(), 1);
            let mut frames = vec![stream.frame(0).to_vec()];
            while let Some(f) = stream.next_frame() {
                frames.push(f.to_vec());
            }
            assert_eq!(frames.len(), 40);
            for (d, dance) in whole.iter().enumerate() {
                for (t, frame) in frames.iter().enumerate() {
                    assert_eq!(&dance[t * 48..(t + 1) * 48], &frame[d * 48..(d + 1) * 48]);
                }
            }
            assert_eq!(stream.into_dances(), whole);
        }
        let stopped = s.generate_guided_until(&req, 1.0, &mut |done| {
            if done >= 10 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        });
        assert!(matches!(
            stopped,
            Err(ModelError::Cancelled {
                frames_done: 10,
                frames: 40
            })
        ));
    }

    /// Guidance 1 is plain sampling; another weight changes the dance of a model that hears the
    /// music, and changes nothing for a model without an audio stream (its "music" and "no
    /// music" logits are the same, so the guided logits are too, bit for bit).
    #[test]
    fn music_guidance_moves_only_a_listening_model() {
        let s = sampler();
        let req = request(40, 2, 5);
        let plain = s.generate(&req, &mut |_| {}).unwrap();
        assert_eq!(plain, s.generate_guided(&req, 1.0, &mut |_| {}).unwrap());
        assert_ne!(plain, s.generate_guided(&req, 3.0, &mut |_| {}).unwrap());
        assert!(s.generate_guided(&req, f32::NAN, &mut |_| {}).is_err());
        assert!(s.generate_guided(&req, -1.0, &mut |_| {}).is_err());

        let deaf_cfg = TsmtConfig {
            window: 16,
            audio_features: crate::AudioFeatures::None,
            ..TsmtConfig::tiny()
        };
        let w = Layout::new(&deaf_cfg).init(4);
        let deaf =
            Sampler::new(&Checkpoint::new(deaf_cfg, serde_json::json!({}), w).unwrap()).unwrap();
        assert_eq!(
            deaf.generate(&req, &mut |_| {}).unwrap(),
            deaf.generate_guided(&req, 3.0, &mut |_| {}).unwrap()
        );
    }

    #[test]
    fn generation_is_deterministic_per_seed_and_dancers_differ() {
        let s = sampler();
        let mut done = 0;
        let a = s.generate(&request(40, 3, 7), &mut |f| done = f).unwrap();
        assert_eq!(done, 40);
        assert_eq!(a.len(), 3);
        assert!(
            a.iter()
                .all(|d| d.len() == 40 * 48 && d[..48] == request(1, 1, 0).seed_tokens[..])
        );
        assert_eq!(a, s.generate(&request(40, 3, 7), &mut |_| {}).unwrap());
        assert_ne!(a[0], a[1], "dancers must get their own random streams");
        assert_ne!(a, s.generate(&request(40, 3, 8), &mut |_| {}).unwrap());
    }

    #[test]
    fn bad_requests_are_errors() {
        let s = sampler();
        let bad = [
            GenerateRequest {
                seed_tokens: vec![],
                ..request(10, 1, 0)
            },
            GenerateRequest {
                seed_tokens: vec![300; 48],
                ..request(10, 1, 0)
            },
            GenerateRequest {
                frames: 20,
                ..request(10, 1, 0)
            },
            GenerateRequest {
                dancers: 0,
                ..request(10, 1, 0)
            },
            GenerateRequest {
                temperature: f32::NAN,
                ..request(10, 1, 0)
            },
            GenerateRequest {
                top_p: Some(0.0),
                ..request(10, 1, 0)
            },
            GenerateRequest {
                top_k: Some(0),
                ..request(10, 1, 0)
            },
            GenerateRequest {
                mfcc: vec![f32::NAN; 260],
                ..request(10, 1, 0)
            },
        ];
        for r in bad {
            assert!(matches!(
                s.generate(&r, &mut |_| {}),
                Err(ModelError::Input(_))
            ));
        }
    }
}
