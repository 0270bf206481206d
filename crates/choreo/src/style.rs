//! The style classifier (paper §5.1.3) as the evaluation's feature extractor: FID, A-seq-D,
//! I-seq-D and S-music-D compare dances by its embeddings.

use std::collections::BTreeSet;
use std::path::Path;

use choreo_data::{Corpus, Split};
use choreo_eval::EvalError;
use choreo_eval::report::{ClassifierInfo, Embedder, WithChunks};
use choreo_motion::{Motion, pose};
use choreo_train::classifier::{
    ClassifierConfig, ClassifierProgress, LabeledPoses, StyleClassifier,
};

use crate::ChoreoError;

/// A trained [`StyleClassifier`] behind the eval crate's [`Embedder`].
pub struct StyleEmbedder {
    /// The classifier.
    pub classifier: StyleClassifier,
}

/// A dance as the classifier reads it: root-relative joint positions, frame-major.
fn flat_poses(m: &Motion) -> Result<Vec<f32>, choreo_motion::MotionError> {
    let (_, rel) = pose::to_root_relative(m)?;
    Ok(rel.iter().flatten().copied().collect())
}

fn invalid(dance: usize, message: String) -> EvalError {
    EvalError::Invalid {
        what: format!("style features of dance {dance}"),
        message,
    }
}

impl Embedder for StyleEmbedder {
    fn chunk_frames(&self) -> usize {
        self.classifier.window()
    }

    fn embed(&self, motions: &[&Motion]) -> Result<Vec<Vec<f64>>, EvalError> {
        motions
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let poses = flat_poses(m).map_err(|e| invalid(i, e.to_string()))?;
                let e = self
                    .classifier
                    .embed(&poses)
                    .map_err(|e| invalid(i, e.to_string()))?;
                Ok(e.into_iter().map(f64::from).collect())
            })
            .collect()
    }

    /// One classifier pass per dance: its windows are the I-seq-D chunks and their mean is the
    /// dance's feature (the quantity `embed` computes, averaged in f64).
    fn embed_with_chunks(&self, motions: &[&Motion]) -> Result<WithChunks, EvalError> {
        let mut whole = Vec::with_capacity(motions.len());
        let mut chunks = Vec::with_capacity(motions.len());
        for (i, m) in motions.iter().enumerate() {
            let poses = flat_poses(m).map_err(|e| invalid(i, e.to_string()))?;
            let w = self
                .classifier
                .embed_windows(&poses)
                .map_err(|e| invalid(i, e.to_string()))?;
            let d = self.classifier.embed_dim();
            let mut mean = vec![0f64; d];
            for row in &w {
                for (o, v) in mean.iter_mut().zip(row) {
                    *o += f64::from(*v) / w.len() as f64;
                }
            }
            whole.push(mean);
            chunks.push(
                w.into_iter()
                    .map(|r| r.into_iter().map(f64::from).collect())
                    .collect(),
            );
        }
        Ok((whole, chunks))
    }

    fn accuracy(&self) -> Option<ClassifierInfo> {
        self.classifier
            .meta
            .accuracy
            .as_ref()
            .map(|a| ClassifierInfo {
                classes: self.classifier.classes().to_vec(),
                top1: a.top1,
                top2: a.top2,
                validation_windows: a.windows,
            })
    }
}

/// A motion with a style label, as the classifier trains on it.
pub fn labeled(motion: &Motion, label: usize) -> Result<LabeledPoses, ChoreoError> {
    Ok(LabeledPoses {
        poses: flat_poses(motion)?,
        label,
    })
}

fn labeled_windows(
    corpus: &Corpus,
    split: Split,
    classes: &[String],
) -> Result<Vec<LabeledPoses>, ChoreoError> {
    corpus
        .windows(split)
        .filter_map(|w| classes.iter().position(|c| *c == w.style).map(|l| (w, l)))
        .map(|(w, label)| labeled(&w.motion()?, label))
        .collect()
}

/// Where the evaluation's style classifier came from.
pub enum StyleSource {
    /// Loaded from this folder.
    Loaded,
    /// Trained on this many windows of the corpus's training split.
    Trained {
        /// Training windows.
        windows: usize,
    },
    /// The corpus has fewer than two style labels in its training split.
    TooFewStyles {
        /// Labels found.
        styles: usize,
    },
}

/// The classifier in `dir` when it holds one; else one trained on the corpus's training split
/// (classes = its style labels, held-out split for the accuracy), saved to `dir` when given.
pub fn style_embedder(
    corpus: &Corpus,
    dir: Option<&Path>,
    cfg: &ClassifierConfig,
    progress: &mut dyn FnMut(&ClassifierProgress),
) -> Result<(Option<StyleEmbedder>, StyleSource), ChoreoError> {
    if let Some(dir) = dir
        && dir.join("classifier.json").exists()
    {
        let classifier = StyleClassifier::load(dir)?;
        return Ok((Some(StyleEmbedder { classifier }), StyleSource::Loaded));
    }
    let classes: Vec<String> = corpus
        .windows(Split::Train)
        .map(|w| w.style.clone())
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    if classes.len() < 2 {
        let styles = classes.len();
        return Ok((None, StyleSource::TooFewStyles { styles }));
    }
    let train = labeled_windows(corpus, Split::Train, &classes)?;
    let val = labeled_windows(corpus, Split::Test, &classes)?;
    let classifier = StyleClassifier::train(cfg, classes, &train, &val, progress)?;
    if let Some(dir) = dir {
        classifier.save(dir)?;
    }
    let windows = train.len();
    Ok((
        Some(StyleEmbedder { classifier }),
        StyleSource::Trained { windows },
    ))
}

/// Style following: the share of the classifier's windows over `dances` that it gives the style
/// the corpus chose for each dance's own window (`labels`, one per dance). When the corpus
/// picks the style from the music, a dance that follows its music scores near the classifier's
/// accuracy and one that hears other music lower. `None` without a label the classifier knows.
pub fn style_following(
    embedder: &StyleEmbedder,
    dances: &[&Motion],
    labels: &[&str],
) -> Result<Option<f64>, ChoreoError> {
    let classes = embedder.classifier.classes();
    let mut seqs = Vec::new();
    for (m, style) in dances.iter().zip(labels) {
        if let Some(label) = classes.iter().position(|c| c == style) {
            seqs.push(labeled(m, label)?);
        }
    }
    if seqs.is_empty() {
        return Ok(None);
    }
    Ok(Some(embedder.classifier.accuracy(&seqs)?.top1))
}
