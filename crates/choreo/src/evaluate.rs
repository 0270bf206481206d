//! [`evaluate`]: a model dances to every held-out window of a corpus and is scored against the
//! ground truth with every metric of the paper and of the AIST++ protocol (`choreo_eval`),
//! and with the music-following scores, whose shuffled-music control pairs windows as
//! [`shuffled_partner`] does.

use std::path::PathBuf;
use std::time::Instant;

use choreo_data::prep::Preprocessing;
use choreo_data::retime::{RetimeParams, beat_sync};
use choreo_motion::path::PathParams;

use crate::dancer::anchor;
use choreo_data::{Corpus, Split, Window};
use choreo_eval::report::{Embedder, MusicGain, OnsetGain, Reference, Report, Sample, Stage};
use choreo_eval::shuffled_partner;
use choreo_model::{GenerateRequest, Precision, PrecisionPolicy};
use choreo_train::classifier::ClassifierConfig;

use crate::style::{StyleEmbedder, StyleSource, style_embedder, style_following};
use crate::{BoneOptions, ChoreoError, Dancer, ModelSource, PathMode, sequences};
use choreo_eval::structure_following::structure_following;

/// What to evaluate and how.
#[derive(Clone, Debug)]
pub struct EvalOptions {
    /// Model folder (from `choreo train`).
    pub model: PathBuf,
    /// Corpus folder (from `choreo data build`).
    pub corpus: PathBuf,
    /// Split to evaluate on (the held-out songs: [`Split::Test`]).
    pub split: Split,
    /// Number of generated dances (1000).
    pub n: usize,
    /// Dances per piece of music (2; S-music-D needs at least 2).
    pub dancers: usize,
    /// Seed of generation and of the classifier's training.
    pub seed: u64,
    /// Sampling temperature (1.0 as in the paper's code).
    pub temperature: f32,
    /// Style-classifier folder: loaded if it holds one, else the trained classifier is saved there.
    pub classifier: Option<PathBuf>,
    /// Training steps of a freshly trained classifier (600).
    pub classifier_steps: usize,
    /// Hodrick-Prescott lambda applied to each dance before scoring (0: raw samples).
    pub smooth: f64,
    /// Retime each dance onto the beats of the music it heard, after smoothing.
    pub beat_sync: bool,
    /// The root path of each dance, after retiming ([`PathMode::Fixed`]: the samples' own
    /// fixed root; [`PathMode::Anchored`]: as `choreo generate` makes it, without a radius).
    pub path: PathMode,
    /// Control: each dance hears the music of another window (its [`shuffled_partner`]) but
    /// is scored against its own window's music.
    pub shuffle_music: bool,
    /// Number format of the sampler.
    pub precision: PrecisionPolicy,
    /// Bone-length constraint (off by default: score the model's own samples).
    pub bones: BoneOptions,
    /// Also measure the music gain (teacher-forced loss with own vs other music).
    pub music_gain: bool,
    /// Classifier-free music guidance of the sampler (1: off).
    pub music_guidance: f32,
    /// Sampling runs with different seeds (1); with 2 or more the report holds the model
    /// metrics' standard deviation over them (the first run's values are the report's).
    pub seeds: usize,
}

impl EvalOptions {
    /// `choreo eval`'s defaults for a model and a corpus.
    pub fn new(model: PathBuf, corpus: PathBuf) -> Self {
        EvalOptions {
            model,
            corpus,
            split: Split::Test,
            n: 1000,
            dancers: 2,
            seed: 0,
            temperature: 1.0,
            classifier: None,
            classifier_steps: 600,
            smooth: 0.0,
            beat_sync: false,
            path: PathMode::Fixed,
            shuffle_music: false,
            precision: Precision::F32.into(),
            bones: BoneOptions::OFF,
            music_gain: false,
            music_guidance: 1.0,
            seeds: 1,
        }
    }
}

/// Progress of [`evaluate`], as (done, total) where there are counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EvalProgress {
    /// Dances generated.
    Generating(usize, usize),
    /// Classifier training steps.
    Classifier(usize, usize),
    /// Dances scored.
    Scoring(usize, usize),
    /// Style features being computed.
    StyleFeatures,
}

/// Generates, scores and describes: the report with its notes (provenance, timings).
pub fn evaluate(
    opts: &EvalOptions,
    progress: &mut dyn FnMut(EvalProgress),
) -> Result<Report, ChoreoError> {
    if opts.seeds == 0 {
        return Err(ChoreoError::option("seeds", "must be at least 1"));
    }
    if opts.n < 2 {
        return Err(ChoreoError::option(
            "n",
            "must be at least 2 (diversity needs pairs)",
        ));
    }
    let corpus = Corpus::load(&opts.corpus).map_err(|source| ChoreoError::Corpus {
        path: opts.corpus.clone(),
        source,
    })?;
    let windows: Vec<&Window> = corpus.windows(opts.split).collect();
    if windows.len() < 2 {
        return Err(ChoreoError::TooFewWindows {
            path: opts.corpus.clone(),
            split: split_name(opts.split),
            windows: windows.len(),
        });
    }
    let dancer = Dancer::load(&ModelSource::Dir(opts.model.clone()), opts.precision)?;
    let t_gen = Instant::now();
    let generated = generate_all(opts, &dancer, &windows, progress)?;
    let ground_truth = ground_truth(&windows)?;
    let gen_s = t_gen.elapsed().as_secs_f64();

    let cfg = ClassifierConfig {
        steps: opts.classifier_steps,
        seed: opts.seed,
        ..ClassifierConfig::default()
    };
    let t_clf = Instant::now();
    let (embedder, source) = style_embedder(&corpus, opts.classifier.as_deref(), &cfg, &mut |p| {
        progress(EvalProgress::Classifier(p.step, cfg.steps))
    })?;
    let mut notes = vec![provenance(
        opts,
        dancer.precision().precision,
        windows.len(),
    )];
    notes.push(match source {
        StyleSource::Loaded => format!(
            "style classifier loaded from {}",
            opts.classifier.as_deref().unwrap_or(std::path::Path::new("")).display()
        ),
        StyleSource::Trained { windows } => format!(
            "style classifier trained on {windows} training windows in {:.1} s (classes = corpus style labels)",
            t_clf.elapsed().as_secs_f64()
        ),
        StyleSource::TooFewStyles { styles } => format!(
            "the corpus has {styles} style label(s) in its training split; the style classifier needs 2 \
             or more, so FID, A-seq-D, I-seq-D and S-music-D are n/a"
        ),
    });

    let t_eval = Instant::now();
    let total = ground_truth.len() + generated.len();
    let style_of = |samples: &[Sample]| -> Result<Option<f64>, ChoreoError> {
        let Some(e) = embedder.as_ref() else {
            return Ok(None);
        };
        following_of(e, samples, &windows)
    };
    let mut style_runs = Vec::new();
    let style_truth = style_of(&ground_truth)?;
    style_runs.extend(style_of(&generated)?);
    let structure_truth = structure_of(&ground_truth, &windows)?;
    let mut structure_runs = vec![structure_of(&generated, &windows)?];
    let embedder_ref = embedder.as_ref();
    let embedder = embedder_ref.map(|e| e as &dyn Embedder);
    let mut scoring = |stage, done, _| match stage {
        Stage::Motions => progress(EvalProgress::Scoring(done, total)),
        Stage::Classifier => progress(EvalProgress::StyleFeatures),
    };
    // The ground truth is scored once, for every sampling run.
    let reference = Reference::new(&ground_truth, embedder, &mut scoring)?;
    let mut done = ground_truth.len();
    let mut report = reference.report(&generated, embedder, &mut scoring, &mut done, total)?;
    let eval_s = t_eval.elapsed().as_secs_f64();
    notes.push(format!(
        "generation {gen_s:.1} s; metrics {eval_s:.1} s for {} + {} dances",
        generated.len(),
        ground_truth.len()
    ));
    if opts.seeds > 1 {
        let mut rows = vec![report.model.clone()];
        for run in 1..opts.seeds {
            // A seed base far from the first run's, whose pieces use seed, seed + 1, ...
            let other = EvalOptions {
                seed: opts.seed.wrapping_add((run as u64) << 32),
                ..opts.clone()
            };
            let generated = generate_all(&other, &dancer, &windows, progress)?;
            style_runs.extend(style_of(&generated)?);
            structure_runs.push(structure_of(&generated, &windows)?);
            let mut done = 0;
            rows.push(reference.model_row(
                &generated,
                embedder,
                &mut |_, _, _| {},
                &mut done,
                0,
            )?);
        }
        report.model_spread = Some(choreo_eval::report::seed_spread(&rows)?);
        notes.push(format!(
            "seed spread: {} sampling runs (seed bases {} + k * 2^32)",
            opts.seeds, opts.seed
        ));
    }
    if opts.music_gain {
        report.music_gain = music_gain(&dancer, &windows)?;
    }
    let (mean, sd) = mean_sd(&structure_runs);
    notes.push(format!(
        "structure following (where a window's music repeats an earlier bar's, does the dance \
         repeat its moves: r over bar pairs 4 or more bars apart, scored against each window's \
         own music): model {mean:.3} ± {sd:.3} over {} run(s), ground truth {structure_truth:.3}",
        structure_runs.len()
    ));
    if let (Some(truth), Some(e), false) = (style_truth, embedder_ref, style_runs.is_empty()) {
        let (mean, sd) = mean_sd(&style_runs);
        notes.push(format!(
            "style following (the classifier's top-1 against the style the corpus gave each \
             window, over its {}-frame windows): model {mean:.3} ± {sd:.3} over {} run(s), \
             ground truth {truth:.3}",
            e.classifier.window(),
            style_runs.len()
        ));
    }
    report.notes = notes;
    Ok(report)
}

/// The window a sample keyed `song#index` was made for.
fn window_of<'a>(sample: &Sample, windows: &[&'a Window]) -> Option<(usize, &'a Window)> {
    let (_, index) = sample.key.rsplit_once('#')?;
    let index = index.parse::<usize>().ok()?;
    Some((index, windows.get(index)?))
}

/// Mean and population standard deviation.
fn mean_sd(x: &[f64]) -> (f64, f64) {
    let n = x.len().max(1) as f64;
    let mean = x.iter().sum::<f64>() / n;
    let sd = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
    (mean, sd)
}

/// Mean structure following of samples keyed `song#index`, each against its own window's music
/// and bars, whatever it heard (as BAS is scored).
fn structure_of(samples: &[Sample], windows: &[&Window]) -> Result<f64, ChoreoError> {
    let mut total = 0.0;
    let mut n = 0usize;
    for s in samples {
        let Some((index, w)) = window_of(s, windows) else {
            continue;
        };
        total += structure_following(&s.motion, &w.beat_frames(), &w.mfcc).map_err(|source| {
            ChoreoError::Data(choreo_data::DataError::Metric {
                window: index,
                song: w.song.clone(),
                source,
            })
        })?;
        n += 1;
    }
    Ok(total / n.max(1) as f64)
}

/// [`style_following`] of samples keyed `song#index` against their windows' styles.
fn following_of(
    embedder: &StyleEmbedder,
    samples: &[Sample],
    windows: &[&Window],
) -> Result<Option<f64>, ChoreoError> {
    let mut dances = Vec::new();
    let mut labels = Vec::new();
    for s in samples {
        if let Some((_, w)) = window_of(s, windows) {
            dances.push(&s.motion);
            labels.push(w.style.as_str());
        }
    }
    style_following(embedder, &dances, &labels)
}

/// The split as `choreo eval --split` names it.
fn split_name(split: Split) -> &'static str {
    match split {
        Split::Train => "train",
        Split::Test => "val",
    }
}

/// The first note: what was evaluated, on what, and how.
fn provenance(opts: &EvalOptions, precision: Precision, windows: usize) -> String {
    let split = split_name(opts.split);
    let mut note = format!(
        "model {}, corpus {} ({split} split, {windows} windows), {} dance(s) per piece, seed {}, temperature {}",
        opts.model.display(),
        opts.corpus.display(),
        opts.dancers,
        opts.seed,
        opts.temperature
    );
    if opts.smooth > 0.0 {
        note += &format!(", HP-smoothed (lambda {})", opts.smooth);
    }
    if opts.beat_sync {
        note += ", retimed to the beat";
    }
    if opts.path == PathMode::Anchored {
        note += ", root path anchored on the planted feet";
    }
    note += &format!(", {precision:?} sampler");
    if opts.bones.tolerance > 0.0 {
        note += &format!(
            ", bone constraint {} ({} redraws)",
            opts.bones.tolerance, opts.bones.redraws
        );
    }
    if opts.music_guidance != 1.0 {
        note += &format!(", music guidance {}", opts.music_guidance);
    }
    if opts.shuffle_music {
        note += "; control: each dance hears the music of another window";
    }
    note
}

/// `opts.n` dances: for each window in turn (cycled), the model dances `opts.dancers` times to
/// its music (or its partner's), seeded with its first real frame, as the public code does.
fn generate_all(
    opts: &EvalOptions,
    dancer: &Dancer,
    windows: &[&Window],
    progress: &mut dyn FnMut(EvalProgress),
) -> Result<Vec<Sample>, ChoreoError> {
    let prep: &Preprocessing = dancer.preprocessing();
    let bones = opts.bones.constraint(prep)?;
    let dancers = opts.dancers.max(1);
    // Pieces of music beyond the window count reuse windows: more dancers for the same key.
    let pieces = opts.n.div_ceil(dancers);
    let mut generated = Vec::new();
    for k in 0..pieces {
        let index = k % windows.len();
        let w = windows[index];
        let key = format!("{}#{index}", w.song);
        let enc = prep.encode(w)?;
        let heard_window = if opts.shuffle_music {
            windows[shuffled_partner(index, windows.len())]
        } else {
            w
        };
        let heard = if opts.shuffle_music {
            prep.encode(heard_window)?
        } else {
            enc.clone()
        };
        let heard_beats = heard_window.beat_times();
        let frames = w.num_frames().min(heard.beats.len());
        let seed_tokens = enc
            .tokens
            .get(..choreo_motion::pose::POSE_DIMS)
            .ok_or_else(|| {
                ChoreoError::Data(choreo_data::DataError::Song {
                    song: w.song.clone(),
                    problem: "a window has no frames".into(),
                })
            })?
            .to_vec();
        let req = GenerateRequest {
            seed_tokens,
            mfcc: heard.mfcc,
            beats: heard.beats,
            frames,
            dancers: dancers.min(opts.n - generated.len()),
            temperature: opts.temperature,
            top_k: None,
            top_p: None,
            seed: opts.seed.wrapping_add(k as u64),
            bones: bones.clone(),
        };
        let dances = dancer
            .sampler()
            .generate_guided(&req, opts.music_guidance, &mut |_| {})?;
        let root = w.positions.first().copied().unwrap_or([0.0; 3]);
        // Scored against its own window's music, whatever it heard.
        let beats = w.beat_times();
        let loudness = w.loudness();
        for tokens in dances {
            let mut motion = prep.decode(&tokens, root[0], root[2])?;
            if opts.smooth > 0.0 {
                motion = choreo_motion::filter::hp_filter_motion(&motion, opts.smooth);
            }
            let anchored = opts.path == PathMode::Anchored;
            if anchored {
                // Before the retiming, so its motion beats are those of the travelling body.
                motion = anchor(&motion, &PathParams::default())?;
            }
            if opts.beat_sync {
                motion = beat_sync(&motion, &heard_beats, &RetimeParams::default())?.0;
            }
            if anchored {
                // As `choreo generate` does: jumps keep their flight, then the path again.
                motion = choreo_motion::path::infer_path(&motion, &PathParams::default())
                    .map_err(choreo_data::DataError::from)?;
            }
            generated.push(Sample {
                key: key.clone(),
                motion,
                music_beats: beats.clone(),
                music_loudness: loudness.clone(),
            });
            progress(EvalProgress::Generating(generated.len(), opts.n));
        }
    }
    Ok(generated)
}

/// Every window of the split, keyed as the generated dances: the ground truth is the whole
/// split, whatever `n`, so its row does not depend on `n`.
fn ground_truth(windows: &[&Window]) -> Result<Vec<Sample>, ChoreoError> {
    windows
        .iter()
        .enumerate()
        .map(|(index, w)| {
            Ok(Sample {
                key: format!("{}#{index}", w.song),
                motion: w.motion()?,
                music_beats: w.beat_times(),
                music_loudness: w.loudness(),
            })
        })
        .collect()
}

/// [`choreo_train::train::listening`] of the model on `windows`.
fn music_gain(dancer: &Dancer, windows: &[&Window]) -> Result<Option<MusicGain>, ChoreoError> {
    let seqs = sequences(dancer.preprocessing(), windows.iter().copied())?;
    let ck = dancer.checkpoint();
    let n = seqs.len();
    let partners: Vec<_> = (0..n).map(|i| &seqs[shuffled_partner(i, n)]).collect();
    let heard = choreo_train::train::listening(ck, &seqs, &partners, ck.config.window, 16)?;
    Ok(heard.map(|l| MusicGain {
        with_own_music: f64::from(l.own),
        with_other_music: f64::from(l.other),
        at_onsets: l.at_onsets.map(|(own, other)| OnsetGain {
            with_own_music: f64::from(own),
            with_other_music: f64::from(other),
        }),
    }))
}
