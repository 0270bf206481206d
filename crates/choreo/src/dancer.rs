//! [`Dancer`]: a loaded model that turns a song's features into dances.
//!
//! Pipeline of [`Dancer::dance`]: the song's MFCC + delta and beats on the model's frame grid
//! -> the model's preprocessing (MFCC standardisation, a real seed pose) ->
//! [`choreo_model::Sampler`] (KV-cached autoregressive sampling, all dancers in one batch,
//! joints redrawn where a bone stretches past the tolerance) -> tokens decoded to poses, root
//! height from floor contact, dancers on their places of the [`crate::formation`] ->
//! Hodrick-Prescott smoothing -> retiming onto the beats (`choreo_data::retime`) -> one rigid
//! skeleton -> jumps kept in the air -> the root moved along the path the planted feet imply,
//! those feet held still, within the formation's radius (`choreo_motion::path`).

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use choreo_audio::{BeatTracker, FeatureConfig, FileAnalysis, NormalizeConfig, SongFeatures};
use choreo_data::prep::Preprocessing;
use choreo_data::retime::{RetimeParams, beat_sync};
use choreo_data::song_cues::song_level;
use choreo_model::{
    BoneConstraint, Checkpoint, GenerateRequest, PrecisionChoice, PrecisionPolicy, Sampler,
};
use choreo_motion::Motion;
use choreo_motion::path::PathParams;

use crate::sampling::SamplingDefaults;
use crate::{ChoreoError, ModelSource};

/// Most dancers one call samples together (memory grows with the batch).
pub const MAX_DANCERS: usize = 1024;

/// Seconds of music past a short dance's end that are still analysed: the tempo and beats of
/// the danced part are estimated with some context after it, as they would be for the whole
/// song, while `--seconds 10` on a 3-hour file decodes 40 s instead of 3 hours.
pub const ANALYSIS_MARGIN_S: f64 = 30.0;

/// How to dance; [`Default`] gives `choreo generate`'s defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct DanceOptions {
    /// Dancers sampled together, each with its own random stream (1).
    pub dancers: usize,
    /// Seed of all randomness: the same song, model and seed give the same dances (0).
    pub seed: u64,
    /// Sampling temperature: 1.0 samples the model's distribution (the paper's setting); the
    /// default 0.7 suits the shipped model, which is still undertrained (calmer, less jitter).
    pub temperature: f32,
    /// Keep only the k most likely bins per coordinate (None: all).
    pub top_k: Option<usize>,
    /// Dance only the first this many seconds of the song (None: all of it).
    pub seconds: Option<f64>,
    /// Lambda of the Hodrick-Prescott trend each dance is smoothed with; 0 keeps the raw
    /// samples (1.0: removes the centimetre frame-to-frame shake of per-coordinate sampling,
    /// half gain at 4 Hz, keeps the moves).
    pub smooth: f64,
    /// Pull each dancer's motion beats onto the nearest music beats by a time warp (true).
    pub beat_sync: bool,
    /// Fit one rigid skeleton to each dance (every bone at its median length, aimed where the
    /// sample puts it, knees bending forwards, no limb folded flat) so every output format holds the same joints.
    /// Off: the sampled joint positions as they are (a BVH is rigid whatever this says).
    pub rigid: bool,
    /// The bone-length constraint of the sampler.
    pub bones: BoneOptions,
    /// Distance between neighbouring dancers on the floor grid, metres (1.5; at least
    /// [`crate::formation::MIN_DISTANCE_M`] for several dancers).
    pub spacing_m: f32,
    /// A stage `[width, depth]` in metres that every dancer stays on (None: the floor is open;
    /// see [`crate::formation`]).
    pub stage: Option<[f32; 2]>,
    /// How each dancer moves across the floor (anchored on its planted feet).
    pub path: PathMode,
    /// Classifier-free music guidance weight (1: off, the model as trained; see
    /// [`choreo_model::Sampler::generate_guided`]). Above 1 the dance follows the music more
    /// than the model does by itself; it needs a model trained with `music_dropout`.
    pub music_guidance: f32,
}

impl Default for DanceOptions {
    fn default() -> Self {
        DanceOptions {
            dancers: 1,
            seed: 0,
            temperature: 0.7,
            top_k: None,
            seconds: None,
            smooth: 1.0,
            beat_sync: true,
            rigid: true,
            bones: BoneOptions::default(),
            spacing_m: 1.5,
            stage: None,
            path: PathMode::Anchored,
            music_guidance: 1.0,
        }
    }
}

/// `motion` moved along the path its planted feet imply (`choreo_motion::path`), without the
/// kept flights or a radius: the path before the retiming. Applied to an already anchored
/// motion it finds the same path, so `infer_path` can run again after the steps that move the
/// feet a little.
pub(crate) fn anchor(motion: &Motion, params: &PathParams) -> Result<Motion, ChoreoError> {
    Ok(choreo_motion::path::anchor_path(motion, params)
        .map_err(choreo_data::DataError::from)?
        .0)
}

/// How a dancer's root moves over the floor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum PathMode {
    /// Moved by what keeps its planted feet still, and those feet held by inverse kinematics
    /// ([`choreo_motion::path::anchor_path`]): the dancer travels, turns and steps as its feet
    /// say, a standing foot does not slide, and a fast take-off keeps its flight
    /// ([`choreo_motion::path::keep_flight`]).
    #[default]
    Anchored,
    /// On one spot, as the model samples it: the root keeps its grid place and planted feet
    /// slide with the body.
    Fixed,
}

/// The sampler's bone-length constraint: a sampled joint whose bone to its parent is longer or
/// shorter than the model's reference length (the median over its real seed poses) by more
/// than `tolerance` is redrawn, up to `redraws` times, from the same distributions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoneOptions {
    /// Allowed relative deviation; 0 turns the constraint off. The default 0.05 is the one
    /// the model card measures (bone drift and Coherence with and without it:
    /// models/default/README.md).
    pub tolerance: f32,
    /// Redraws of a joint before the draw closest to the reference length is kept (8).
    pub redraws: usize,
}

impl Default for BoneOptions {
    fn default() -> Self {
        BoneOptions {
            tolerance: 0.05,
            redraws: 8,
        }
    }
}

impl BoneOptions {
    /// No constraint: the model's own samples.
    pub const OFF: BoneOptions = BoneOptions {
        tolerance: 0.0,
        redraws: 8,
    };

    /// The constraint for a model's preprocessing (None when off).
    pub fn constraint(&self, prep: &Preprocessing) -> Result<Option<BoneConstraint>, ChoreoError> {
        if self.tolerance == 0.0 {
            return Ok(None);
        }
        if !(self.tolerance > 0.0 && self.tolerance.is_finite()) {
            return Err(ChoreoError::option(
                "bone tolerance",
                format!(
                    "{} must be a positive fraction (or 0 for none)",
                    self.tolerance
                ),
            ));
        }
        let max = choreo_limits::MAX_BONE_REDRAWS;
        if self.redraws > max {
            return Err(ChoreoError::option(
                "bone redraws",
                format!("must be at most {max} (got {})", self.redraws),
            ));
        }
        let r = prep.bone_reference()?;
        Ok(Some(BoneConstraint {
            bin_values: r.bin_values,
            bones: r.bones,
            lengths: r.lengths,
            tolerance: self.tolerance,
            max_redraws: self.redraws,
        }))
    }
}

impl DanceOptions {
    /// Checks every option against its range.
    pub fn validate(&self) -> Result<(), ChoreoError> {
        if self.dancers == 0 || self.dancers > MAX_DANCERS {
            return Err(ChoreoError::option(
                "dancers",
                format!("must be between 1 and {MAX_DANCERS} (got {})", self.dancers),
            ));
        }
        if !(self.temperature.is_finite() && self.temperature >= 0.0) {
            return Err(ChoreoError::option(
                "temperature",
                format!("must be a non-negative number (got {})", self.temperature),
            ));
        }
        if !(self.smooth.is_finite() && self.smooth >= 0.0) {
            return Err(ChoreoError::option(
                "smooth",
                format!("must be a non-negative number (got {})", self.smooth),
            ));
        }
        if let Some(s) = self.seconds
            && !(s.is_finite() && s > 0.0)
        {
            return Err(ChoreoError::option(
                "seconds",
                format!("must be positive (got {s})"),
            ));
        }
        if let Some(s) = self.seconds {
            let total = s * self.dancers as f64;
            let max = choreo_limits::MAX_DANCE_SECONDS;
            if total > max {
                return Err(ChoreoError::option(
                    "seconds",
                    format!(
                        "x dancers must be at most {max} s of dance (got {s} s x {} = {total} s)",
                        self.dancers
                    ),
                ));
            }
        }
        let max = choreo_model::sample::MAX_GUIDANCE;
        if !(self.music_guidance.is_finite() && (0.0..=max).contains(&self.music_guidance)) {
            return Err(ChoreoError::option(
                "music guidance",
                format!("must be in 0..={max} (got {})", self.music_guidance),
            ));
        }
        if !(self.spacing_m.is_finite() && self.spacing_m >= 0.0) {
            return Err(ChoreoError::option(
                "spacing",
                format!("must be a non-negative distance (got {})", self.spacing_m),
            ));
        }
        crate::formation::formation(self.dancers, self.spacing_m, self.stage)?;
        Ok(())
    }
}

/// The dances of one song.
#[derive(Clone, Debug)]
pub struct Dances {
    /// One motion per dancer, at the model's frame rate, on the 17-joint H36M skeleton.
    pub motions: Vec<Motion>,
    /// Frames of each dance.
    pub frames: usize,
    /// Motion beats found in the raw dances, all dancers together (with beat sync).
    pub motion_beats: usize,
    /// Of those, the ones retimed onto a music beat.
    pub anchored: usize,
}

impl Dances {
    /// Writes dance `d` to `paths[d]` (format from the extension). All or nothing: every file
    /// is written to a temporary beside its target first, and only when all are complete are
    /// they renamed into place, so a full disk at dancer 7 leaves every old file as it was.
    pub fn write(&self, paths: &[PathBuf]) -> Result<(), ChoreoError> {
        self.write_with(paths, &choreo_motion::io::WriteOptions::default())
    }

    /// Dance `d` as the bytes of the file `names[d]` would hold (format from the extension),
    /// in memory: what a server sends.
    pub fn to_bytes(
        &self,
        names: &[PathBuf],
        options: &choreo_motion::io::WriteOptions,
    ) -> Result<Vec<Vec<u8>>, ChoreoError> {
        if names.len() != self.motions.len() {
            return Err(ChoreoError::option(
                "output names",
                format!("{} names for {} dances", names.len(), self.motions.len()),
            ));
        }
        self.motions
            .iter()
            .zip(names)
            .map(|(motion, name)| {
                choreo_motion::io::to_bytes(name, motion, options).map_err(|source| {
                    ChoreoError::Write {
                        path: name.clone(),
                        source,
                    }
                })
            })
            .collect()
    }

    /// [`Dances::write`] with the writers' options (a BVH's bone names).
    pub fn write_with(
        &self,
        paths: &[PathBuf],
        options: &choreo_motion::io::WriteOptions,
    ) -> Result<(), ChoreoError> {
        if paths.len() != self.motions.len() {
            return Err(ChoreoError::option(
                "output paths",
                format!("{} paths for {} dances", paths.len(), self.motions.len()),
            ));
        }
        let staged = self
            .motions
            .iter()
            .zip(paths)
            .map(|(motion, path)| {
                choreo_motion::io::stage_with(path, motion, options).map_err(|source| {
                    ChoreoError::Write {
                        path: path.clone(),
                        source,
                    }
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        choreo_atomic::commit_all(staged).map_err(|(path, source)| ChoreoError::Write {
            path: path.clone(),
            source: choreo_motion::MotionError::Io { path, source },
        })
    }
}

/// A trained TSMT ready to dance: checkpoint, preprocessing and sampler, loaded once.
pub struct Dancer {
    checkpoint: Checkpoint,
    prep: Preprocessing,
    sampler: Sampler,
    precision: PrecisionChoice,
    sampling: SamplingDefaults,
    dir: PathBuf,
}

impl Dancer {
    /// Loads a model and builds its sampler in the given number format, or with
    /// [`PrecisionPolicy::Auto`] in the fastest one for this CPU whose quality gates pass for
    /// this model (see [`choreo_model::precision_choice`]).
    pub fn load(
        source: &ModelSource,
        precision: impl Into<PrecisionPolicy>,
    ) -> Result<Dancer, ChoreoError> {
        let dir = source.resolve()?;
        let checkpoint = Checkpoint::load(&dir).map_err(|source| ChoreoError::LoadModel {
            path: dir.clone(),
            source,
        })?;
        let prep = Preprocessing::from_json(&checkpoint.preprocessing).map_err(|source| {
            ChoreoError::Preprocessing {
                path: dir.clone(),
                source,
            }
        })?;
        prep.check_music_dims(checkpoint.config.mfcc_dims)
            .map_err(|source| ChoreoError::Preprocessing {
                path: dir.clone(),
                source,
            })?;
        let sampling = SamplingDefaults::load(&dir)?;
        let precision = choreo_model::precision_choice::choose(&checkpoint, precision.into())?;
        let sampler = Sampler::with_precision(&checkpoint, precision.precision)?;
        Ok(Dancer {
            checkpoint,
            prep,
            sampler,
            precision,
            sampling,
            dir,
        })
    }

    /// How the model folder says it is meant to be sampled (`sampling.json`; its defaults when
    /// it has none).
    pub fn sampling(&self) -> SamplingDefaults {
        self.sampling
    }

    /// The sampler's number format, and why it was chosen.
    pub fn precision(&self) -> &PrecisionChoice {
        &self.precision
    }

    /// Frames per second of the model and of every dance it makes.
    pub fn fps(&self) -> f64 {
        self.prep.fps
    }

    /// The folder the model was loaded from.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The checkpoint (configuration and weights).
    pub fn checkpoint(&self) -> &Checkpoint {
        &self.checkpoint
    }

    /// The model's preprocessing (quantizer, MFCC normalisation, seed poses).
    pub fn preprocessing(&self) -> &Preprocessing {
        &self.prep
    }

    /// The sampler.
    pub fn sampler(&self) -> &Sampler {
        &self.sampler
    }

    /// The beat tracker the model's training corpus took its beats from.
    pub fn beat_tracker(&self) -> BeatTracker {
        self.prep.beat_tracker.into()
    }

    /// Decodes and analyses a song on the model's frame grid (44.1 kHz, -23 LUFS, MFCC + delta
    /// and beats by [`Dancer::beat_tracker`], the tracker the model was trained with);
    /// `progress(fraction)` follows the decoding.
    pub fn analyze(
        &self,
        song: &Path,
        progress: &mut dyn FnMut(f64),
    ) -> Result<FileAnalysis, ChoreoError> {
        self.analyze_with(song, self.beat_tracker(), None, progress)
    }

    /// [`Dancer::analyze`] with the beats of `tracker`. With `dance_seconds`, only that much
    /// of the song plus [`ANALYSIS_MARGIN_S`] is decoded and analysed (loudness, tempo and
    /// beats come from that part), so a short dance to a long file stays quick and small.
    pub fn analyze_with(
        &self,
        song: &Path,
        tracker: BeatTracker,
        dance_seconds: Option<f64>,
        progress: &mut dyn FnMut(f64),
    ) -> Result<FileAnalysis, ChoreoError> {
        choreo_audio::analyze_file_with(
            song,
            &FeatureConfig {
                tracker,
                max_seconds: dance_seconds.map(|s| s + ANALYSIS_MARGIN_S),
                ..FeatureConfig::new(self.fps())
            },
            &NormalizeConfig::default(),
            progress,
        )
        .map_err(|source| ChoreoError::Song {
            path: song.to_path_buf(),
            source,
        })
    }

    /// The sampler's request for `opts` on `song`: its music on the model's input, cut to the
    /// dance's length (the song-level loudness ranked over the whole song first).
    pub(crate) fn request(
        &self,
        song: &SongFeatures,
        opts: &DanceOptions,
    ) -> Result<GenerateRequest, ChoreoError> {
        opts.validate()?;
        let fps = self.fps();
        let mut frames = song.num_frames;
        if let Some(s) = opts.seconds {
            frames = frames.min((s * fps).round() as usize);
        }
        if frames < 2 {
            return Err(ChoreoError::TooShort { frames, fps });
        }
        let mut mfcc26: Vec<[f32; 26]> = (0..song.num_frames).map(|k| song.mfcc26(k)).collect();
        // Ranked over the whole song, as the corpus ranks it, before `--seconds` cuts it.
        let level = if self.prep.song_level {
            song_level(&mfcc26, fps)
        } else {
            Vec::new()
        };
        mfcc26.truncate(frames);
        let mut beats = song.beat_flags();
        beats.resize(frames, false);
        Ok(GenerateRequest {
            seed_tokens: self.prep.seed_tokens(opts.seed as usize),
            mfcc: self.prep.normalise_mfcc(&mfcc26, &level),
            beats,
            frames,
            dancers: opts.dancers,
            temperature: opts.temperature,
            top_k: opts.top_k,
            top_p: None,
            seed: opts.seed,
            bones: opts.bones.constraint(&self.prep)?,
        })
    }

    /// Dances to a song's features; `progress(frames_done, frames)` follows the sampling.
    pub fn dance(
        &self,
        song: &SongFeatures,
        opts: &DanceOptions,
        progress: &mut (dyn FnMut(usize, usize) + Send),
    ) -> Result<Dances, ChoreoError> {
        self.dance_until(song, opts, &mut |done, frames| {
            progress(done, frames);
            ControlFlow::Continue(())
        })
    }

    /// [`Dancer::dance`] that a caller can stop: when `progress` breaks, sampling ends at that
    /// frame and the result is [`ChoreoError::Model`] holding
    /// [`ModelError::Cancelled`](choreo_model::ModelError::Cancelled).
    pub fn dance_until(
        &self,
        song: &SongFeatures,
        opts: &DanceOptions,
        progress: &mut (dyn FnMut(usize, usize) -> ControlFlow<()> + Send),
    ) -> Result<Dances, ChoreoError> {
        let request = self.request(song, opts)?;
        let frames = request.frames;
        let tokens =
            self.sampler
                .generate_guided_until(&request, opts.music_guidance, &mut |done| {
                    progress(done, frames)
                })?;
        let formation = crate::formation::formation(opts.dancers, opts.spacing_m, opts.stage)?;
        let path = PathParams {
            radius_m: formation.radius_m,
            ..PathParams::default()
        };
        let mut dances = Dances {
            motions: Vec::with_capacity(tokens.len()),
            frames,
            motion_beats: 0,
            anchored: 0,
        };
        for (d, tok) in tokens.iter().enumerate() {
            let [x, z] = formation.places[d];
            let mut motion = self.prep.decode(tok, x, z)?;
            if opts.smooth > 0.0 {
                motion = choreo_motion::filter::hp_filter_motion(&motion, opts.smooth);
            }
            let anchored = opts.path == PathMode::Anchored;
            if anchored {
                // Before the retiming, so the motion beats it moves onto the music are those
                // of the travelling body (what the beat scores and an audience see).
                motion = anchor(&motion, &PathParams::default())?;
            }
            if opts.beat_sync {
                let (synced, info) = beat_sync(&motion, &song.beat_times, &RetimeParams::default())
                    .map_err(|source| ChoreoError::Retime {
                        dancer: d + 1,
                        source,
                    })?;
                motion = synced;
                dances.anchored += info.anchored;
                dances.motion_beats += info.motion_beats;
            }
            if opts.rigid {
                // Every format is written from one rigid skeleton (the BVH's), so they all
                // hold the same joints; knees and elbows are hinges; fixing a stretched shin
                // can put a foot under the floor.
                let fitted = choreo_motion::rigid::rigid(&motion)
                    .and_then(|m| choreo_motion::rigid::knees_forward(&m))
                    .and_then(|(m, _)| choreo_motion::rigid::limit_flexion(&m))
                    .map_err(choreo_data::DataError::from)?;
                motion = self.prep.lift_to_floor(fitted.0)?;
            }
            if anchored {
                // Jumps keep their flight; then the path again, within the formation's
                // radius: the warp and the rigid fit move the feet a little.
                motion = choreo_motion::path::infer_path(&motion, &path)
                    .map_err(choreo_data::DataError::from)?;
            }
            dances.motions.push(motion);
        }
        Ok(dances)
    }
}
