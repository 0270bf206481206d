//! The evaluation report: every metric for the model and for the ground truth, laid out as the
//! paper's tables (Coherence, Authenticity, Beat P/R/F, FID, A-seq-D, I-seq-D, S-music-D) plus
//! the AIST++ columns (FID_k, FID_g, Div_k, Div_g, BAS FACT, BAS Bailando, PFC), written as
//! Markdown and JSON.
//!
//! Pairing: every sample carries a `key` naming its music (one corpus window). Beat P/R/F
//! compares each generated dance with the ground-truth dance of the same key (mean over
//! generated dances); S-music-D groups the dances of one key. The ground-truth row is computed
//! the same way against itself, so its FID is 0 and its beat F-score 1 by measurement, not by
//! decree. FID_k and FID_g use features z-scored with the ground truth's mean and std
//! ([`crate::diversity::normalize_by_reference`]).
//!
//! Music following ([`crate::music_following`]): energy following and groove alignment join
//! the two BAS variants as the music-dependent scores. Besides the ground truth and the model,
//! they are computed for the *shuffled-music control*: every ground-truth dance scored against
//! the music (beats and loudness) of its partner in the ground-truth set, the dance half the
//! list away ([`shuffled_partner`], the pairing of `choreo eval --shuffle-music`). The gap
//! between the ground truth's own-music and shuffled scores is how much each score depends on
//! the music at all in this corpus: a model's score means little unless it beats the control.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use choreo_motion::Motion;
use serde::{Deserialize, Serialize};

use crate::diversity::{
    intra_sequence_diversity, mean_pairwise_distance, normalize_by_reference, same_music_diversity,
};
use crate::motion_beats::{BEAT_TOLERANCE_FRAMES, beat_prf, motion_beats};
use choreo_motion::contact::{FootStats, foot_stats};

use crate::{EvalError, bas, bones, fid, geometric, kinetic, music_following, pfc, plausibility};

/// One dance to evaluate: its motion (H36M), its music's beat times (seconds) and loudness,
/// and the key of its music (generated dances share the key of the ground-truth window they
/// accompany, and its music).
#[derive(Debug, Clone)]
pub struct Sample {
    pub key: String,
    pub motion: Motion,
    pub music_beats: Vec<f64>,
    /// The music's loudness, dB-like, one value per motion frame (choreo uses MFCC
    /// coefficient 0; see [`crate::music_following`]). Empty when unknown: energy following
    /// is then 0.
    pub music_loudness: Vec<f32>,
}

/// The shuffled-music control's pairing: dance `index` of `len` is scored against the music of
/// the dance half the list away (neighbouring corpus windows usually share a song). The one
/// definition: `choreo eval --shuffle-music`, the music gain and the corpus ceiling
/// (`choreo_data::ceiling`) pair this way too.
pub fn shuffled_partner(index: usize, len: usize) -> usize {
    (index + len / 2) % len.max(1)
}

/// Perceptual features of dances (the style classifier's penultimate layer, paper §5.1.3).
pub trait Embedder {
    /// Frames per chunk for I-seq-D (the classifier's window).
    fn chunk_frames(&self) -> usize;
    /// One feature vector per motion, all of the same length.
    fn embed(&self, motions: &[&Motion]) -> Result<Vec<Vec<f64>>, EvalError>;
    /// Features of whole dances and of their consecutive `chunk_frames()` chunks (for I-seq-D).
    /// The default embeds the dances and then every chunk; an embedder whose whole-dance
    /// feature is a function of its chunks' features can do both in one pass.
    fn embed_with_chunks(&self, motions: &[&Motion]) -> Result<WithChunks, EvalError> {
        let whole = self.embed(motions)?;
        let len = self.chunk_frames().max(2);
        let mut chunk_motions = Vec::new();
        let mut owner = Vec::new();
        for (i, m) in motions.iter().enumerate() {
            let mut start = 0;
            while start + len <= m.num_frames() {
                chunk_motions.push(m.slice(start..start + len));
                owner.push(i);
                start += len;
            }
        }
        let refs: Vec<&Motion> = chunk_motions.iter().collect();
        let feats = if refs.is_empty() {
            Vec::new()
        } else {
            self.embed(&refs)?
        };
        let mut chunks = vec![Vec::new(); motions.len()];
        for (f, o) in feats.into_iter().zip(owner) {
            if let Some(c) = chunks.get_mut(o) {
                c.push(f);
            }
        }
        Ok((whole, chunks))
    }
    /// Held-out top-1 and top-2 accuracy of the classifier, and its class names, for the report.
    fn accuracy(&self) -> Option<ClassifierInfo> {
        None
    }
}

/// Whole-dance features and, per dance, the features of its chunks.
pub type WithChunks = (Vec<Vec<f64>>, Vec<Vec<Vec<f64>>>);

/// What the report says about the style classifier.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassifierInfo {
    pub classes: Vec<String>,
    pub top1: f64,
    pub top2: f64,
    pub validation_windows: usize,
}

/// One row of the tables. Classifier columns are `None` without an embedder; S-music-D is
/// `None` when no music has two dances.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub coherence: f64,
    pub authenticity: f64,
    pub beat_precision: f64,
    pub beat_recall: f64,
    pub beat_f: f64,
    pub fid: Option<f64>,
    pub a_seq_d: Option<f64>,
    pub i_seq_d: Option<f64>,
    pub s_music_d: Option<f64>,
    pub fid_k: f64,
    pub fid_g: f64,
    pub div_k: f64,
    pub div_g: f64,
    pub bas_fact: f64,
    pub bas_bailando: f64,
    pub pfc: f64,
    /// Mean bone-length drift ([`crate::bones`]); absent in reports written before it existed.
    #[serde(default)]
    pub bone_drift: f64,
    /// Mean energy following, Pearson r in [−1, 1] ([`crate::music_following`]); 0 in
    /// reports written before it existed.
    #[serde(default)]
    pub energy_following: f64,
    /// Mean groove alignment (FACT BAS of pelvis-height minima, [`crate::music_following`]);
    /// 0 in reports written before it existed.
    #[serde(default)]
    pub groove_alignment: f64,
    /// Mean foot skating, m/s (`choreo_motion::contact::foot_stats`); 0 in reports written
    /// before it existed.
    #[serde(default)]
    pub foot_skating: f64,
    /// Mean root travel, metres per minute.
    #[serde(default)]
    pub root_travel_per_min: f64,
    /// Mean jumps per minute.
    #[serde(default)]
    pub jumps_per_min: f64,
}

/// The music-dependent scores of a set of dances, each the mean over dances: the columns of
/// the shuffled-music control.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MusicFollowing {
    pub bas_fact: f64,
    pub bas_bailando: f64,
    pub energy_following: f64,
    pub groove_alignment: f64,
}

impl Row {
    /// The row's music-dependent scores.
    pub fn music_following(&self) -> MusicFollowing {
        MusicFollowing {
            bas_fact: self.bas_fact,
            bas_bailando: self.bas_bailando,
            energy_following: self.energy_following,
            groove_alignment: self.groove_alignment,
        }
    }
}

/// Teacher-forced held-out loss (nats per coordinate) of the model with each window's own music
/// and with another window's music.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MusicGain {
    pub with_own_music: f64,
    pub with_other_music: f64,
    /// The same on the onset frames only (the 5 % largest loudness rises of each window's own
    /// music and the 3 frames after each), where only the music announces what comes next.
    #[serde(default)]
    pub at_onsets: Option<OnsetGain>,
}

/// [`MusicGain`] on the onset frames.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OnsetGain {
    pub with_own_music: f64,
    pub with_other_music: f64,
}

impl MusicGain {
    /// Loss saved by hearing the right music (positive when the model listens).
    pub fn gain(&self) -> f64 {
        self.with_other_music - self.with_own_music
    }
}

/// The whole report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub ground_truth: Row,
    pub model: Row,
    pub generated_dances: usize,
    pub ground_truth_dances: usize,
    pub seconds_per_dance: f64,
    pub classifier: Option<ClassifierInfo>,
    /// Teacher-forced held-out loss with the right and with other music (`choreo eval
    /// --music-gain`); absent when not measured.
    #[serde(default)]
    pub music_gain: Option<MusicGain>,
    /// The shuffled-music control: the ground-truth dances scored against the music of their
    /// [`shuffled_partner`]; absent in reports written before it existed.
    #[serde(default)]
    pub ground_truth_shuffled: Option<MusicFollowing>,
    /// Standard deviation of every model metric over runs with different sampling seeds
    /// ([`seed_spread`]), so "clearly above" has a scale; absent for a single run.
    #[serde(default)]
    pub model_spread: Option<SeedSpread>,
    /// Free-form provenance lines (model, corpus, split, seed) shown under the tables.
    pub notes: Vec<String>,
}

/// The model row's run-to-run spread: the mean and the sample standard deviation of each
/// metric over `seeds` runs that differ only in the sampling seed (the model row itself is the
/// first run).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeedSpread {
    /// Runs measured.
    pub seeds: usize,
    /// Per-metric mean over the runs (absent in reports written before it was kept).
    #[serde(default)]
    pub mean: Option<Row>,
    /// Per-metric standard deviation (n - 1), in the metric's own unit.
    pub sd: Row,
}

/// The field-wise mean and sample standard deviation of `rows` (at least 2); a metric that is
/// absent in any row is absent in both.
pub fn seed_spread(rows: &[Row]) -> Result<SeedSpread, EvalError> {
    let invalid = |message: String| EvalError::Invalid {
        what: "seed spread".into(),
        message,
    };
    if rows.len() < 2 {
        return Err(invalid(format!("needs 2 or more runs, got {}", rows.len())));
    }
    let values: Vec<serde_json::Value> = rows
        .iter()
        .map(|r| serde_json::to_value(r).map_err(|e| invalid(e.to_string())))
        .collect::<Result<_, _>>()?;
    let (mut mean, mut sd) = (serde_json::Map::new(), serde_json::Map::new());
    if let Some(first) = values[0].as_object() {
        for key in first.keys() {
            let xs: Option<Vec<f64>> = values.iter().map(|v| v[key].as_f64()).collect();
            let (m, d) = match xs {
                Some(xs) => {
                    let n = xs.len() as f64;
                    let m = xs.iter().sum::<f64>() / n;
                    let var = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
                    (serde_json::json!(m), serde_json::json!(var.sqrt()))
                }
                None => (serde_json::Value::Null, serde_json::Value::Null),
            };
            mean.insert(key.clone(), m);
            sd.insert(key.clone(), d);
        }
    }
    let row = |map| -> Result<Row, EvalError> {
        serde_json::from_value(serde_json::Value::Object(map)).map_err(|e| invalid(e.to_string()))
    };
    Ok(SeedSpread {
        seeds: rows.len(),
        mean: Some(row(mean)?),
        sd: row(sd)?,
    })
}

/// Stages reported to the progress callback, with (done, total) counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    Motions,
    Classifier,
}

/// Per-dance measurements, computed once per sample.
struct PerDance {
    coherence: f64,
    authenticity: f64,
    beats: Vec<usize>,
    bone_drift: f64,
    kinetic: Vec<f64>,
    geometric: Vec<f64>,
    /// What the music-dependent scores need of the motion, to score it against any music.
    music: MotionSide,
    /// The music-dependent scores against the dance's own music.
    own: MusicFollowing,
    feet: FootStats,
}

/// The motion's side of every music-dependent score: its FACT and Bailando motion beats, its
/// pelvis-height minima and its speed envelope.
struct MotionSide {
    fps: f64,
    frames: usize,
    fact_beats: Vec<usize>,
    bailando_beats: Vec<usize>,
    pelvis_minima: Vec<usize>,
    speed: Vec<f64>,
}

impl MotionSide {
    fn new(m: &Motion) -> Result<Self, EvalError> {
        Ok(MotionSide {
            fps: m.fps().get(),
            frames: m.num_frames(),
            fact_beats: bas::fact_motion_beats(m)?,
            bailando_beats: bas::bailando_motion_beats(m)?,
            pelvis_minima: music_following::pelvis_minima(m)?,
            speed: music_following::speed_envelope(m),
        })
    }

    /// The scores against music with these beats (seconds) and loudness (per frame); the
    /// same values as [`bas::bas_fact`], [`bas::bas_bailando`],
    /// [`music_following::energy_following`] and [`music_following::groove_alignment`].
    fn score(&self, beats: &[f64], loudness: &[f32]) -> Result<MusicFollowing, EvalError> {
        let (fps, frames) = (self.fps, self.frames);
        Ok(MusicFollowing {
            bas_fact: bas::fact_score(&self.fact_beats, beats, fps, frames),
            bas_bailando: bas::bailando_score(&self.bailando_beats, beats, fps, frames),
            energy_following: music_following::energy_following_of(&self.speed, loudness, fps)?,
            groove_alignment: bas::fact_score(&self.pelvis_minima, beats, fps, frames),
        })
    }
}

fn in_sample(set: &str, index: usize, key: &str, e: EvalError) -> EvalError {
    EvalError::Invalid {
        what: format!("{set} dance {index} (music `{key}`)"),
        message: e.to_string(),
    }
}

fn measure(
    set: &str,
    samples: &[Sample],
    progress: &mut dyn FnMut(Stage, usize, usize),
    done: &mut usize,
    total: usize,
) -> Result<Vec<PerDance>, EvalError> {
    let mut out = Vec::with_capacity(samples.len());
    for (i, s) in samples.iter().enumerate() {
        let m = &s.motion;
        let d = (|| {
            let music = MotionSide::new(m)?;
            let own = music.score(&s.music_beats, &s.music_loudness)?;
            Ok::<_, EvalError>(PerDance {
                coherence: plausibility::coherence(m)?,
                authenticity: plausibility::authenticity(m)?,
                beats: motion_beats(m)?,
                bone_drift: bones::bone_length_drift(m)?,
                kinetic: kinetic::kinetic_features(m)?,
                geometric: geometric::geometric_features(m)?,
                music,
                own,
                feet: foot_stats(m).map_err(|e| EvalError::Invalid {
                    what: "foot contacts".into(),
                    message: e.to_string(),
                })?,
            })
        })()
        .map_err(|e| in_sample(set, i, &s.key, e))?;
        out.push(d);
        *done += 1;
        progress(Stage::Motions, *done, total);
    }
    Ok(out)
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

/// Classifier features of whole dances and of their chunks.
struct Embedded {
    whole: Vec<Vec<f64>>,
    chunks: Vec<Vec<Vec<f64>>>,
}

fn embed_set(embedder: &dyn Embedder, samples: &[Sample]) -> Result<Embedded, EvalError> {
    let motions: Vec<&Motion> = samples.iter().map(|s| &s.motion).collect();
    let (whole, chunks) = embedder.embed_with_chunks(&motions)?;
    if whole.len() != samples.len() || chunks.len() != samples.len() {
        return Err(EvalError::Invalid {
            what: "style features".into(),
            message: format!(
                "the embedder returned {} / {} feature sets for {} dances",
                whole.len(),
                chunks.len(),
                samples.len()
            ),
        });
    }
    Ok(Embedded { whole, chunks })
}

fn groups_by_key(samples: &[Sample], features: &[Vec<f64>]) -> Vec<Vec<Vec<f64>>> {
    let mut g: BTreeMap<&str, Vec<Vec<f64>>> = BTreeMap::new();
    for (s, f) in samples.iter().zip(features) {
        g.entry(s.key.as_str()).or_default().push(f.clone());
    }
    g.into_values().collect()
}

fn row(
    samples: &[Sample],
    per: &[PerDance],
    gt_samples: &[Sample],
    gt: &[PerDance],
    emb: Option<(&Embedded, &Embedded)>,
) -> Result<Row, EvalError> {
    // Beat P/R/F against the ground-truth dance of the same music.
    let gt_by_key: BTreeMap<&str, &PerDance> = gt_samples
        .iter()
        .zip(gt)
        .map(|(s, d)| (s.key.as_str(), d))
        .collect();
    let mut prf = Vec::new();
    for (i, (s, d)) in samples.iter().zip(per).enumerate() {
        let reference = gt_by_key
            .get(s.key.as_str())
            .ok_or_else(|| EvalError::Invalid {
                what: format!("dance {i}"),
                message: format!("no ground-truth dance for music `{}`", s.key),
            })?;
        prf.push(beat_prf(&reference.beats, &d.beats, BEAT_TOLERANCE_FRAMES));
    }
    let kin: Vec<Vec<f64>> = per.iter().map(|d| d.kinetic.clone()).collect();
    let geo: Vec<Vec<f64>> = per.iter().map(|d| d.geometric.clone()).collect();
    let gt_kin: Vec<Vec<f64>> = gt.iter().map(|d| d.kinetic.clone()).collect();
    let gt_geo: Vec<Vec<f64>> = gt.iter().map(|d| d.geometric.clone()).collect();
    let (gk, k, _) = normalize_by_reference(&gt_kin, &kin)?;
    let (gg, g, _) = normalize_by_reference(&gt_geo, &geo)?;
    let motions: Vec<&Motion> = samples.iter().map(|s| &s.motion).collect();
    let (fid_style, a_seq_d, i_seq_d, s_music_d) = match emb {
        Some((e, gt_e)) => (
            Some(fid::fid(&e.whole, &gt_e.whole)?),
            Some(mean_pairwise_distance(&e.whole, "A-seq-D")?),
            intra_sequence_diversity(&e.chunks).ok(),
            same_music_diversity(&groups_by_key(samples, &e.whole)).ok(),
        ),
        None => (None, None, None, None),
    };
    Ok(Row {
        coherence: mean(per.iter().map(|d| d.coherence)),
        authenticity: mean(per.iter().map(|d| d.authenticity)),
        beat_precision: mean(prf.iter().map(|s| s.precision)),
        beat_recall: mean(prf.iter().map(|s| s.recall)),
        beat_f: mean(prf.iter().map(|s| s.f_score)),
        fid: fid_style,
        a_seq_d,
        i_seq_d,
        s_music_d,
        fid_k: fid::fid(&k, &gk)?,
        fid_g: fid::fid(&g, &gg)?,
        div_k: mean_pairwise_distance(&k, "Div_k")?,
        div_g: mean_pairwise_distance(&g, "Div_g")?,
        bas_fact: mean(per.iter().map(|d| d.own.bas_fact)),
        bas_bailando: mean(per.iter().map(|d| d.own.bas_bailando)),
        pfc: pfc::pfc(&motions)?,
        bone_drift: mean(per.iter().map(|d| d.bone_drift)),
        energy_following: mean(per.iter().map(|d| d.own.energy_following)),
        groove_alignment: mean(per.iter().map(|d| d.own.groove_alignment)),
        foot_skating: mean(per.iter().map(|d| d.feet.foot_skating)),
        root_travel_per_min: mean(per.iter().map(|d| d.feet.root_travel_per_min)),
        jumps_per_min: mean(per.iter().map(|d| d.feet.jumps_per_min)),
    })
}

/// The mean of each music-dependent score.
fn mean_following(scores: &[MusicFollowing]) -> MusicFollowing {
    MusicFollowing {
        bas_fact: mean(scores.iter().map(|s| s.bas_fact)),
        bas_bailando: mean(scores.iter().map(|s| s.bas_bailando)),
        energy_following: mean(scores.iter().map(|s| s.energy_following)),
        groove_alignment: mean(scores.iter().map(|s| s.groove_alignment)),
    }
}

/// The shuffled-music control: every ground-truth dance against its [`shuffled_partner`]'s
/// music.
fn shuffled_control(samples: &[Sample], per: &[PerDance]) -> Result<MusicFollowing, EvalError> {
    let n = samples.len();
    let mut scores = Vec::with_capacity(n);
    for (i, (s, d)) in samples.iter().zip(per).enumerate() {
        let partner = &samples[shuffled_partner(i, n)];
        let score = d
            .music
            .score(&partner.music_beats, &partner.music_loudness)
            .map_err(|e| {
                in_sample(
                    "ground-truth",
                    i,
                    &s.key,
                    EvalError::Invalid {
                        what: format!("with the music `{}` (shuffled control)", partner.key),
                        message: e.to_string(),
                    },
                )
            })?;
        scores.push(score);
    }
    Ok(mean_following(&scores))
}

/// Computes every metric for `generated` and `ground_truth` (≥ 2 dances each).
///
/// `embedder` supplies the style-classifier features; without one the classifier columns are
/// `None`. `progress(stage, done, total)` is called after each dance and each embedding batch.
pub fn evaluate(
    ground_truth: &[Sample],
    generated: &[Sample],
    embedder: Option<&dyn Embedder>,
    progress: &mut dyn FnMut(Stage, usize, usize),
) -> Result<Report, EvalError> {
    check_count("generated", generated)?;
    let total = ground_truth.len() + generated.len();
    let mut done = 0;
    let reference = Reference::score(ground_truth, embedder, progress, &mut done, total)?;
    reference.report(generated, embedder, progress, &mut done, total)
}

/// The ground truth, scored once: every generated set is compared with it, so a report over
/// several sampling runs scores it once, not once per run.
pub struct Reference<'a> {
    samples: &'a [Sample],
    per: Vec<PerDance>,
    embedded: Option<Embedded>,
    /// The ground truth's own row.
    pub row: Row,
    /// The shuffled-music control.
    pub shuffled: MusicFollowing,
}

impl<'a> Reference<'a> {
    /// Scores `ground_truth` (≥ 2 dances); `progress(stage, done, total)` after each dance.
    pub fn new(
        ground_truth: &'a [Sample],
        embedder: Option<&dyn Embedder>,
        progress: &mut dyn FnMut(Stage, usize, usize),
    ) -> Result<Self, EvalError> {
        let mut done = 0;
        Self::score(
            ground_truth,
            embedder,
            progress,
            &mut done,
            ground_truth.len(),
        )
    }

    /// The whole report of `generated` (≥ 2 dances) against this ground truth, as
    /// [`evaluate`] makes it; `done` and `total` carry on the progress count.
    pub fn report(
        &self,
        generated: &[Sample],
        embedder: Option<&dyn Embedder>,
        progress: &mut dyn FnMut(Stage, usize, usize),
        done: &mut usize,
        total: usize,
    ) -> Result<Report, EvalError> {
        let model = self.model_row(generated, embedder, progress, done, total)?;
        Ok(Report {
            ground_truth: self.row.clone(),
            model,
            generated_dances: generated.len(),
            ground_truth_dances: self.samples.len(),
            seconds_per_dance: mean(generated.iter().map(|s| s.motion.duration_seconds())),
            classifier: embedder.and_then(|e| e.accuracy()),
            music_gain: None,
            ground_truth_shuffled: Some(self.shuffled),
            model_spread: None,
            notes: Vec::new(),
        })
    }

    fn score(
        ground_truth: &'a [Sample],
        embedder: Option<&dyn Embedder>,
        progress: &mut dyn FnMut(Stage, usize, usize),
        done: &mut usize,
        total: usize,
    ) -> Result<Self, EvalError> {
        check_count("ground truth", ground_truth)?;
        let per = measure("ground-truth", ground_truth, progress, done, total)?;
        let embedded = match embedder {
            Some(e) => {
                progress(Stage::Classifier, 0, 2);
                let gt_e = embed_set(e, ground_truth)?;
                progress(Stage::Classifier, 1, 2);
                Some(gt_e)
            }
            None => None,
        };
        let row = row(
            ground_truth,
            &per,
            ground_truth,
            &per,
            embedded.as_ref().map(|g| (g, g)),
        )?;
        let shuffled = shuffled_control(ground_truth, &per)?;
        Ok(Self {
            samples: ground_truth,
            per,
            embedded,
            row,
            shuffled,
        })
    }

    /// The model row of `generated` (≥ 2 dances) against this ground truth; `embedder` must be
    /// the one the reference was scored with.
    pub fn model_row(
        &self,
        generated: &[Sample],
        embedder: Option<&dyn Embedder>,
        progress: &mut dyn FnMut(Stage, usize, usize),
        done: &mut usize,
        total: usize,
    ) -> Result<Row, EvalError> {
        check_count("generated", generated)?;
        let per = measure("generated", generated, progress, done, total)?;
        let embedded = match (embedder, &self.embedded) {
            (Some(e), Some(gt)) => {
                let gen_e = embed_set(e, generated)?;
                progress(Stage::Classifier, 2, 2);
                Some((gen_e, gt))
            }
            _ => None,
        };
        row(
            generated,
            &per,
            self.samples,
            &self.per,
            embedded.as_ref().map(|(m, g)| (m, *g)),
        )
    }
}

fn check_count(set: &str, samples: &[Sample]) -> Result<(), EvalError> {
    if samples.len() < 2 {
        return Err(EvalError::TooFew {
            what: format!("{set} dances"),
            needed: 2,
            got: samples.len(),
        });
    }
    Ok(())
}

/// A Markdown table: a blank corner, then `columns`; one row per `(name, cells)`.
fn push_table(
    s: &mut String,
    columns: &[&str],
    rows: impl Iterator<Item = (String, Vec<Option<f64>>)>,
) {
    s.push_str(&format!("| | {} |\n", columns.join(" | ")));
    s.push_str(&format!("|---|{}\n", "---|".repeat(columns.len())));
    for (name, cells) in rows {
        let cells: Vec<String> = cells.into_iter().map(cell).collect();
        s.push_str(&format!("| {name} | {} |\n", cells.join(" | ")));
    }
}

fn cell(v: Option<f64>) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.4}"),
        _ => "n/a".to_string(),
    }
}

impl Report {
    /// The three tables (paper, AIST++, music following) in Markdown.
    /// The rows of the tables: ground truth, model, and the model's seed spread if measured.
    fn rows(&self) -> Vec<(String, &Row)> {
        let mut rows = vec![
            ("Ground truth".to_string(), &self.ground_truth),
            ("Model".to_string(), &self.model),
        ];
        if let Some(spread) = &self.model_spread {
            if let Some(mean) = &spread.mean {
                rows.push((self.mean_name(), mean));
            }
            rows.push((self.spread_name(), &spread.sd));
        }
        rows
    }

    fn spread_name(&self) -> String {
        self.model_spread.as_ref().map_or(String::new(), |s| {
            format!("Model, sd over {} seeds", s.seeds)
        })
    }

    fn mean_name(&self) -> String {
        self.model_spread.as_ref().map_or(String::new(), |s| {
            format!("Model, mean over {} seeds", s.seeds)
        })
    }

    pub fn to_markdown(&self) -> String {
        let mut s = String::from("# choreo evaluation\n\n");
        s.push_str(&format!(
            "{} generated dances vs {} ground-truth dances, {:.1} s each on average.\n\n",
            self.generated_dances, self.ground_truth_dances, self.seconds_per_dance
        ));
        s.push_str("## Paper metrics (Li et al. 2020, \"Learning to Generate Diverse Dance Motions with Transformer\", §5.1)\n\n");
        push_table(
            &mut s,
            &[
                "Coherence↑",
                "Authenticity↑",
                "Beat P↑",
                "Beat R↑",
                "Beat F↑",
                "FID↓",
                "A-seq-D↑",
                "I-seq-D↑",
                "S-music-D↑",
            ],
            self.rows().into_iter().map(|(name, r)| {
                let cells = vec![
                    Some(r.coherence),
                    Some(r.authenticity),
                    Some(r.beat_precision),
                    Some(r.beat_recall),
                    Some(r.beat_f),
                    r.fid,
                    r.a_seq_d,
                    r.i_seq_d,
                    r.s_music_d,
                ];
                (name, cells)
            }),
        );
        s.push_str("\n## AIST++ protocol\n\n");
        push_table(
            &mut s,
            &[
                "FID_k↓",
                "FID_g↓",
                "Div_k↑",
                "Div_g↑",
                "BAS (FACT)↑",
                "BAS (Bailando)↑",
                "PFC↓",
                "Bone drift↓",
            ],
            self.rows().into_iter().map(|(name, r)| {
                let cells = [
                    r.fid_k,
                    r.fid_g,
                    r.div_k,
                    r.div_g,
                    r.bas_fact,
                    r.bas_bailando,
                    r.pfc,
                    r.bone_drift,
                ];
                (name, cells.map(Some).to_vec())
            }),
        );
        s.push('\n');
        match &self.classifier {
            Some(c) => s.push_str(&format!(
                "Style classifier ({} classes: {}): top-1 {:.1} %, top-2 {:.1} % on {} held-out windows. \
                 FID, A-seq-D, I-seq-D and S-music-D use its penultimate features.\n\n",
                c.classes.len(),
                c.classes.join(", "),
                100.0 * c.top1,
                100.0 * c.top2,
                c.validation_windows
            )),
            None => s.push_str(
                "No style classifier was given: FID, A-seq-D, I-seq-D and S-music-D are n/a.\n\n",
            ),
        }
        s.push_str(
            "Beat P/R/F: Kim et al. motion beats of each dance against those of the ground-truth \
             dance for the same music, ±2 frames. BAS (FACT) scores motion beats against music \
             beats, BAS (Bailando) music beats against motion beats (σ = 3 frames @ 60 fps). \
             FID_k/FID_g/Div use features z-scored by the ground truth. PFC ×10⁴ (EDGE). Bone \
             drift: mean |bone length / its median over the dance − 1| (0 for rigid bones).\n",
        );
        s.push_str("\n## Feet and path\n\n");
        push_table(
            &mut s,
            &[
                "Foot skating (m/s)↓",
                "Root travel (m/min)",
                "Jumps per min",
            ],
            self.rows().into_iter().map(|(name, r)| {
                let cells = [r.foot_skating, r.root_travel_per_min, r.jumps_per_min];
                (name, cells.map(Some).to_vec())
            }),
        );
        s.push_str(
            "\nFoot skating: mean horizontal speed of an ankle while it is within 4 cm of the \
             floor (hysteresis to 7 cm), so feet brushing the floor mid-swing count too. Root \
             travel: the pelvis's horizontal path length. Jumps: spans of 0.125 s or more with \
             both ankles over 10 cm above the floor.\n",
        );
        s.push_str("\n## Music following\n\n");
        let mut rows = vec![("Ground truth", self.ground_truth.music_following())];
        if let Some(c) = self.ground_truth_shuffled {
            rows.push(("Ground truth, shuffled music (control)", c));
        }
        rows.push(("Model", self.model.music_following()));
        let (spread_name, mean_name) = (self.spread_name(), self.mean_name());
        if let Some(spread) = &self.model_spread {
            if let Some(mean) = &spread.mean {
                rows.push((mean_name.as_str(), mean.music_following()));
            }
            rows.push((spread_name.as_str(), spread.sd.music_following()));
        }
        push_table(
            &mut s,
            &[
                "BAS (FACT)↑",
                "BAS (Bailando)↑",
                "Energy following↑",
                "Groove alignment↑",
            ],
            rows.into_iter().map(|(name, r)| {
                let cells = [
                    r.bas_fact,
                    r.bas_bailando,
                    r.energy_following,
                    r.groove_alignment,
                ];
                (name.to_string(), cells.map(Some).to_vec())
            }),
        );
        s.push_str(
            "\nEnergy following: Pearson r between the mean joint speed and the music's loudness \
             (MFCC 0), both smoothed by a Gaussian of 2 s FWHM. Groove alignment: BAS (FACT) of \
             the pelvis-height minima. The control scores each ground-truth dance against the \
             music of the window half the list away: the ground truth's drop from its own \
             music to the control is how much each score depends on the music.\n",
        );
        if let Some(g) = &self.music_gain {
            s.push_str(&format!(
                "\nListening (teacher-forced held-out loss, nats per coordinate): {:.4} with each \
                 window's own music, {:.4} with another window's music; music gain {:.4}.\n",
                g.with_own_music,
                g.with_other_music,
                g.gain()
            ));
            if let Some(o) = &g.at_onsets {
                s.push_str(&format!(
                    "At the onsets (each window's 5 % largest loudness rises and the 3 frames after \
                     each): {:.4} with its own music, {:.4} with another's; music gain {:.4}.\n",
                    o.with_own_music,
                    o.with_other_music,
                    o.with_other_music - o.with_own_music
                ));
            }
        }
        if self.ground_truth_dances <= crate::kinetic::KINETIC_DIMS {
            s.push_str(&format!(
                "\nCaution: {} ground-truth dances for {} kinetic and {} geometric dimensions: the \
                 covariances behind FID_k/FID_g are rank-deficient and those FIDs are unreliable.\n",
                self.ground_truth_dances,
                crate::kinetic::KINETIC_DIMS,
                crate::geometric::GEOMETRIC_DIMS
            ));
        }
        for n in &self.notes {
            s.push_str(&format!("\n- {n}"));
        }
        if !self.notes.is_empty() {
            s.push('\n');
        }
        s
    }

    /// Writes the Markdown to `markdown_path` and the JSON beside it (same stem, `.json`),
    /// each atomically (temporary file in the same folder, then rename).
    pub fn write(&self, markdown_path: &Path) -> Result<PathBuf, EvalError> {
        let json_path = markdown_path.with_extension("json");
        let json = serde_json::to_string_pretty(self).map_err(|source| EvalError::Json {
            path: json_path.clone(),
            source,
        })?;
        write_atomic(markdown_path, self.to_markdown().as_bytes())?;
        write_atomic(&json_path, json.as_bytes())?;
        Ok(json_path)
    }
}

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), EvalError> {
    choreo_atomic::write(path, bytes).map_err(|source| EvalError::Io {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{dance, noise};

    fn set(n: usize, seed: u64, make: fn(usize, u64) -> Motion) -> Vec<Sample> {
        (0..n)
            .map(|i| Sample {
                key: format!("song{i}"),
                motion: make(240, seed * 1000 + i as u64),
                music_beats: (1..20).map(|k| k as f64 * 0.5).collect(),
                music_loudness: loudness(240, i),
            })
            .collect()
    }

    /// A loudness envelope (dB) that rises and falls once over the window, at a phase that
    /// differs between songs.
    fn loudness(frames: usize, song: usize) -> Vec<f32> {
        (0..frames)
            .map(|t| {
                let x = 2.0 * std::f64::consts::PI * (t as f64 / frames as f64 + song as f64 * 0.3);
                (-30.0 + 10.0 * x.sin()) as f32
            })
            .collect()
    }

    fn dance_at(frames: usize, seed: u64) -> Motion {
        dance(frames, 12.0, seed)
    }

    /// A deterministic stand-in for the classifier: mean and spread of each joint coordinate.
    struct Stats;
    impl Embedder for Stats {
        fn chunk_frames(&self) -> usize {
            60
        }
        fn embed(&self, motions: &[&Motion]) -> Result<Vec<Vec<f64>>, EvalError> {
            Ok(motions
                .iter()
                .map(|m| {
                    let n = m.num_frames() as f64;
                    let mut f = vec![0.0; 17 * 3];
                    for fr in m.frames() {
                        for (j, p) in fr.iter().enumerate() {
                            for a in 0..3 {
                                f[3 * j + a] += p[a] as f64 / n;
                            }
                        }
                    }
                    f
                })
                .collect())
        }
    }

    #[test]
    fn synthetic_dances_are_plausible() {
        for seed in 0..5 {
            let m = dance_at(240, seed);
            let a = plausibility::authenticity_detail(&m).unwrap();
            let c = plausibility::coherence_detail(&m).unwrap();
            assert_eq!(a.authenticity, 1.0, "{a:?}");
            assert_eq!(c.coherence, 1.0, "{c:?}");
        }
    }

    /// The spread is the sample standard deviation per metric; a metric missing in one run is
    /// missing in the spread; the Markdown shows it as its own row.
    #[test]
    fn seed_spread_is_the_per_metric_standard_deviation() {
        let gt = set(12, 1, dance_at);
        let r = evaluate(&gt, &gt, Some(&Stats), &mut |_, _, _| {}).unwrap();
        let (mut a, mut b) = (r.model.clone(), r.model.clone());
        a.bas_fact = 0.2;
        b.bas_fact = 0.4;
        b.fid = None;
        let spread = seed_spread(&[a.clone(), b]).unwrap();
        assert_eq!(spread.seeds, 2);
        assert!((spread.sd.bas_fact - 0.2f64 / 2f64.sqrt()).abs() < 1e-12);
        assert_eq!(spread.sd.coherence, 0.0);
        assert!(spread.sd.fid.is_none());
        let mean = spread.mean.clone().unwrap();
        assert!((mean.bas_fact - 0.3).abs() < 1e-12);
        assert_eq!(mean.coherence, r.model.coherence);
        assert!(mean.fid.is_none());
        assert!(seed_spread(&[a]).is_err());
        let mut shown = r.clone();
        shown.model_spread = Some(spread);
        assert!(shown.to_markdown().contains("| Model, sd over 2 seeds |"));
        assert!(shown.to_markdown().contains("| Model, mean over 2 seeds |"));
    }

    #[test]
    fn ground_truth_against_itself() {
        let gt = set(12, 1, dance_at);
        let mut progress_calls = 0;
        let r = evaluate(&gt, &gt, Some(&Stats), &mut |_, _, _| progress_calls += 1).unwrap();
        assert_eq!(r.model, r.ground_truth);
        let g = &r.ground_truth;
        assert_eq!(g.beat_f, 1.0);
        assert!(
            g.fid.unwrap() < 1e-9 && g.fid_k < 1e-9 && g.fid_g < 1e-9,
            "{g:?}"
        );
        assert_eq!((g.coherence, g.authenticity), (1.0, 1.0));
        // The dances also pause on half-beats, which FACT (motion → music) counts against them.
        assert!(g.bas_fact > 0.3 && g.bas_bailando > 0.4, "{g:?}");
        assert!(g.a_seq_d.unwrap() > 0.0 && g.i_seq_d.unwrap() > 0.0);
        assert!(g.s_music_d.is_none(), "one dance per song");
        assert_eq!(progress_calls, 24 + 3);
    }

    #[test]
    fn a_reference_scored_once_gives_every_run_the_row_evaluate_gives() {
        let gt = set(10, 1, dance_at);
        let generated = set(10, 2, noise);
        let whole = evaluate(&gt, &generated, Some(&Stats), &mut |_, _, _| {}).unwrap();
        let reference = Reference::new(&gt, Some(&Stats), &mut |_, _, _| {}).unwrap();
        let mut done = 0;
        let row = reference
            .model_row(&generated, Some(&Stats), &mut |_, _, _| {}, &mut done, 0)
            .unwrap();
        assert_eq!(row, whole.model);
        assert_eq!(reference.row, whole.ground_truth);
        assert_eq!(done, generated.len());
    }

    #[test]
    fn noise_scores_badly_and_the_report_is_written() {
        let gt = set(10, 1, dance_at);
        let mut generated = set(10, 2, noise);
        // Two noise dances per song give S-music-D.
        for s in generated.iter_mut().skip(5) {
            s.key = format!(
                "song{}",
                s.key.trim_start_matches("song").parse::<usize>().unwrap() - 5
            );
        }
        let r = evaluate(&gt, &generated, Some(&Stats), &mut |_, _, _| {}).unwrap();
        let m = &r.model;
        assert!(m.authenticity < 0.1 && m.coherence < 0.1, "{m:?}");
        assert!(m.fid_k > 100.0 && m.fid.unwrap() > 0.1, "{m:?}");
        assert!(m.s_music_d.unwrap() > 0.0);

        let dir = tempfile::tempdir().unwrap();
        let md = dir.path().join("report.md");
        let json = r.write(&md).unwrap();
        let text = std::fs::read_to_string(&md).unwrap();
        assert!(text.contains("| Model |") && text.contains("BAS (Bailando)"));
        let text = std::fs::read_to_string(json).unwrap();
        let back: Report = serde_json::from_str(&text).unwrap();
        assert_eq!(back.model.authenticity, r.model.authenticity);
        assert!(back.ground_truth_shuffled.is_some());
        assert!((back.model.groove_alignment - r.model.groove_alignment).abs() < 1e-12);
        // A report written before the music-following columns still loads, with 0 and None.
        let mut old: serde_json::Value = serde_json::from_str(&text).unwrap();
        for row in ["ground_truth", "model"] {
            for key in ["energy_following", "groove_alignment"] {
                assert!(old[row].as_object_mut().unwrap().remove(key).is_some());
            }
        }
        assert!(
            old.as_object_mut()
                .unwrap()
                .remove("ground_truth_shuffled")
                .is_some()
        );
        let back_old: Report = serde_json::from_value(old).unwrap();
        assert_eq!(back_old.model.energy_following, 0.0);
        assert!(back_old.ground_truth_shuffled.is_none());
        // No temporary files are left behind, and a missing folder is an error naming the file.
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 2);
        let missing = dir.path().join("no/such/folder/report.md");
        let e = r.write(&missing).unwrap_err();
        assert!(e.to_string().contains("no/such/folder/report.md"), "{e}");
    }

    #[test]
    fn shifting_dances_against_their_music_lowers_beat_scores() {
        let gt = set(6, 1, dance_at);
        let shifted: Vec<Sample> = gt
            .iter()
            .map(|s| Sample {
                motion: s.motion.slice(3..s.motion.num_frames()),
                ..s.clone()
            })
            .collect();
        let r = evaluate(&gt, &shifted, None, &mut |_, _, _| {}).unwrap();
        let (g, m) = (&r.ground_truth, &r.model);
        assert!(m.beat_f < 0.5, "{m:?}");
        assert!(m.bas_fact < g.bas_fact - 0.2, "{m:?} vs {g:?}");
        assert!(m.bas_bailando < g.bas_bailando - 0.2, "{m:?} vs {g:?}");
        assert!(m.fid.is_none());
    }

    /// Song `song` of `songs`: beats every 0.5 s from frame `song`, loudness rising and
    /// falling once over the window, half a cycle out of phase with the song `songs / 2` away.
    fn song(song: usize, songs: usize, frames: usize) -> (Vec<f64>, Vec<f32>) {
        let beats = (0..frames / 12)
            .map(|k| (song + 12 * k) as f64 / 24.0)
            .collect();
        let loud = (0..frames)
            .map(|t| {
                let x = 2.0 * std::f64::consts::PI * (t as f64 / frames as f64)
                    + 2.0 * std::f64::consts::PI * song as f64 / songs as f64;
                (-30.0 + 10.0 * x.sin()) as f32
            })
            .collect();
        (beats, loud)
    }

    /// A body that bounces with its pelvis lowest a quarter frame after every beat of `song`
    /// and sways sideways in step, both the more the louder the music.
    fn following(song: usize, songs: usize, frames: usize) -> Sample {
        let (beats, loud) = self::song(song, songs, frames);
        let rest = crate::testutil::rest_pose();
        let f: Vec<_> = (0..frames)
            .map(|t| {
                let a = 0.2 + 0.8 * (f64::from(loud[t]) + 40.0) / 20.0;
                let x = 2.0 * std::f64::consts::PI * (t as f64 - song as f64 - 0.25) / 12.0;
                let y = -0.03 * a * (1.0 + x.cos());
                let sway = 0.05 * a * x.cos();
                rest.map(|v| v + glam::DVec3::new(sway, y, 0.0))
            })
            .collect();
        Sample {
            key: format!("song{song}"),
            motion: crate::testutil::motion_from(&f, 24.0),
            music_beats: beats,
            music_loudness: loud,
        }
    }

    #[test]
    fn dances_that_follow_their_music_beat_the_shuffled_control() {
        let gt: Vec<Sample> = (0..8).map(|i| following(i, 8, 480)).collect();
        let r = evaluate(&gt, &gt, None, &mut |_, _, _| {}).unwrap();
        let own = r.ground_truth.music_following();
        let control = r.ground_truth_shuffled.unwrap();
        assert!(own.energy_following > 0.95, "{own:?}");
        assert!(own.groove_alignment > 0.95, "{own:?}");
        // The partner's loudness is half a cycle away and its beats 4 frames off.
        assert!(control.energy_following < -0.9, "{control:?}");
        assert!(control.groove_alignment < 0.05, "{control:?}");
        // The body also stops at the top of each bounce, on the half-beats, which FACT counts
        // against it.
        assert!(
            own.bas_fact > control.bas_fact + 0.1 && own.bas_bailando > control.bas_bailando + 0.5,
            "{own:?} vs {control:?}"
        );
        // The control uses the same formulas as the rows: each dance against its partner's
        // music, scored as a generated set of its own, gives the same means.
        let swapped: Vec<Sample> = (0..8)
            .map(|i| Sample {
                music_beats: gt[shuffled_partner(i, 8)].music_beats.clone(),
                music_loudness: gt[shuffled_partner(i, 8)].music_loudness.clone(),
                ..gt[i].clone()
            })
            .collect();
        let r2 = evaluate(&gt, &swapped, None, &mut |_, _, _| {}).unwrap();
        assert_eq!(r2.model.music_following(), control);
        let md = r.to_markdown();
        assert!(
            md.contains("| Ground truth, shuffled music (control) |")
                && md.contains("Energy following↑")
                && md.contains("Groove alignment↑"),
            "{md}"
        );
    }

    #[test]
    fn shuffled_partner_is_half_the_list_away() {
        assert_eq!(
            (0..5).map(|i| shuffled_partner(i, 5)).collect::<Vec<_>>(),
            [2, 3, 4, 0, 1]
        );
        for n in 2..20 {
            assert!((0..n).all(|i| shuffled_partner(i, n) != i && shuffled_partner(i, n) < n));
        }
    }

    #[test]
    fn errors_name_the_dance() {
        let gt = set(3, 1, dance_at);
        let mut generated = set(3, 2, dance_at);
        generated[1].key = "unknown".into();
        let e = evaluate(&gt, &generated, None, &mut |_, _, _| {}).unwrap_err();
        assert!(e.to_string().contains("unknown"), "{e}");
        let e = evaluate(&gt[..1], &generated, None, &mut |_, _, _| {}).unwrap_err();
        assert!(matches!(e, EvalError::TooFew { .. }));
    }
}
