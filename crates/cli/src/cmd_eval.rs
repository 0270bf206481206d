//! `choreo eval`: generate dances for held-out music and score them against the ground truth with
//! every metric of the paper and of the AIST++ protocol (`choreo_eval`).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use choreo_data::prep::Preprocessing;
use choreo_data::retime::{RetimeParams, beat_sync};
use choreo_data::{Corpus, Split, Window};
use choreo_eval::EvalError;
use choreo_eval::report::{ClassifierInfo, Embedder, Sample, Stage, WithChunks, evaluate};
use choreo_model::classifier::{ClassifierConfig, LabeledPoses, StyleClassifier};
use choreo_model::{Checkpoint, GenerateRequest, Sampler};
use choreo_motion::{Fps, Motion, Skeleton, pose};
use indicatif::{ProgressBar, ProgressStyle};

/// Evaluate a trained model on the held-out split of a corpus.
///
/// For every held-out window (cycled until `--n` dances exist) the model dances `--dancers`
/// times to the window's music, seeded with the window's first real frame. Each dance is scored
/// with Coherence and Authenticity (joint limits of the DeepMimic humanoid), motion-beat
/// precision/recall/F against the real dance (Kim et al., ±2 frames), FID / A-seq-D / I-seq-D /
/// S-music-D on style-classifier features, and the AIST++ columns (FID_k, FID_g, Div_k, Div_g,
/// BAS in the FACT and Bailando variants, PFC). The same metrics are computed for the real
/// dances. Writes the tables as Markdown to `-o` and as JSON beside it.
///
/// The style classifier (a 2-block transformer, paper §5.1.3) is trained on the corpus's
/// training split and style labels unless `--classifier DIR` holds one; a freshly trained one is
/// saved to `--classifier DIR` when given.
///
/// Example: `choreo eval --model runs/tsmt --data corpus --split val --n 1000 -o report.md`
#[derive(clap::Args)]
pub struct Args {
    /// Model checkpoint folder (from `choreo train`).
    #[arg(long)]
    model: PathBuf,
    /// Corpus folder (from `choreo data build`).
    #[arg(long)]
    data: PathBuf,
    /// Held-out split to evaluate on: `val` (= `test`, the 20 % of songs never trained on) or `train`.
    #[arg(long, default_value = "val")]
    split: String,
    /// Number of generated dances.
    #[arg(long, default_value_t = 1000)]
    n: usize,
    /// Dances per piece of music (S-music-D needs at least 2).
    #[arg(long, default_value_t = 2)]
    dancers: usize,
    /// Seed of generation and of the classifier's training.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Sampling temperature (1.0 as in the paper's code).
    #[arg(long, default_value_t = 1.0)]
    temperature: f32,
    /// Style-classifier folder: loaded if it holds one, else the trained classifier is saved there.
    #[arg(long)]
    classifier: Option<PathBuf>,
    /// Training steps of a freshly trained classifier.
    #[arg(long, default_value_t = 600)]
    classifier_steps: usize,
    /// Smooth each generated dance with the Hodrick-Prescott trend of this lambda before
    /// scoring, as `choreo generate --smooth` does (0: score the raw samples).
    #[arg(long, default_value_t = 0.0)]
    smooth: f64,
    /// Retime each generated dance so its motion beats land on the beats of the music it heard,
    /// as `choreo generate` does by default (`choreo_data::retime`); applied after `--smooth`.
    #[arg(long)]
    beat_sync: bool,
    /// Control run: each dance is generated to the music of another held-out window (half the
    /// split away) but scored against the music of its own window, so beat alignment that does
    /// not depend on the music shows up as the level to beat.
    #[arg(long)]
    shuffle_music: bool,
    /// Number format of the sampler (see `choreo generate --help`), to check that a reduced
    /// precision dances as well as f32.
    #[arg(long, value_enum, default_value_t = crate::cmd_generate::PrecisionArg::F32)]
    precision: crate::cmd_generate::PrecisionArg,
    #[command(flatten)]
    bones: crate::cmd_generate::BoneArgs,
    /// Also measure whether the model listens: its teacher-forced loss on the split's windows
    /// with their own music and with another window's music (about 30 s more). A gain near 0
    /// means the music does not change what the model predicts.
    #[arg(long)]
    music_gain: bool,
    /// Markdown report path (JSON is written beside it with the extension `.json`).
    #[arg(long, short)]
    output: PathBuf,
}

fn bar(len: u64, what: &str) -> ProgressBar {
    let b = ProgressBar::new(len);
    b.set_style(
        ProgressStyle::with_template("{msg:>12} [{bar:40}] {pos}/{len} ({eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    b.set_message(what.to_string());
    b
}

fn window_motion(w: &Window) -> anyhow::Result<Motion> {
    Ok(Motion::new(
        Fps::new(choreo_data::corpus::FPS)?,
        Skeleton::h36m(),
        w.positions.clone(),
    )?)
}

fn beat_times(w: &Window) -> Vec<f64> {
    w.beats
        .iter()
        .enumerate()
        .filter(|(_, b)| **b)
        .map(|(f, _)| f as f64 / choreo_data::corpus::FPS)
        .collect()
}

fn flat_poses(m: &Motion) -> Result<Vec<f32>, choreo_motion::MotionError> {
    let (_, rel) = pose::to_root_relative(m)?;
    Ok(rel.iter().flatten().copied().collect())
}

/// The style classifier as the eval crate's [`Embedder`].
struct ClassifierEmbedder {
    clf: StyleClassifier,
}

impl Embedder for ClassifierEmbedder {
    fn chunk_frames(&self) -> usize {
        self.clf.window()
    }

    fn embed(&self, motions: &[&Motion]) -> Result<Vec<Vec<f64>>, EvalError> {
        motions
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let invalid = |message: String| EvalError::Invalid {
                    what: format!("style features of dance {i}"),
                    message,
                };
                let poses = flat_poses(m).map_err(|e| invalid(e.to_string()))?;
                let e = self.clf.embed(&poses).map_err(|e| invalid(e.to_string()))?;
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
            let invalid = |message: String| EvalError::Invalid {
                what: format!("style features of dance {i}"),
                message,
            };
            let poses = flat_poses(m).map_err(|e| invalid(e.to_string()))?;
            let w = self
                .clf
                .embed_windows(&poses)
                .map_err(|e| invalid(e.to_string()))?;
            let d = self.clf.embed_dim();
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
        self.clf.meta.accuracy.as_ref().map(|a| ClassifierInfo {
            classes: self.clf.classes().to_vec(),
            top1: a.top1,
            top2: a.top2,
            validation_windows: a.windows,
        })
    }
}

fn labeled(corpus: &Corpus, split: Split, classes: &[String]) -> anyhow::Result<Vec<LabeledPoses>> {
    corpus
        .windows(split)
        .filter_map(|w| classes.iter().position(|c| *c == w.style).map(|l| (w, l)))
        .map(|(w, label)| {
            Ok(LabeledPoses {
                poses: flat_poses(&window_motion(w)?)?,
                label,
            })
        })
        .collect()
}

/// Loads the classifier from `dir` or trains one on the corpus (None when it has < 2 styles).
fn classifier(
    args: &Args,
    corpus: &Corpus,
) -> anyhow::Result<(Option<ClassifierEmbedder>, Vec<String>)> {
    let mut notes = Vec::new();
    if let Some(dir) = &args.classifier
        && dir.join("classifier.json").exists()
    {
        let clf = StyleClassifier::load(dir)
            .with_context(|| format!("loading the style classifier from {}", dir.display()))?;
        notes.push(format!("style classifier loaded from {}", dir.display()));
        return Ok((Some(ClassifierEmbedder { clf }), notes));
    }
    let classes: Vec<String> = corpus
        .windows(Split::Train)
        .map(|w| w.style.clone())
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    if classes.len() < 2 {
        notes.push(format!(
            "the corpus has {} style label(s) in its training split; the style classifier needs 2 \
             or more, so FID, A-seq-D, I-seq-D and S-music-D are n/a",
            classes.len()
        ));
        return Ok((None, notes));
    }
    let train = labeled(corpus, Split::Train, &classes)?;
    let val = labeled(corpus, Split::Test, &classes)?;
    let cfg = ClassifierConfig {
        steps: args.classifier_steps,
        seed: args.seed,
        ..ClassifierConfig::default()
    };
    let pb = bar(cfg.steps as u64, "classifier");
    let t0 = Instant::now();
    let clf = StyleClassifier::train(&cfg, classes, &train, &val, &mut |p| {
        pb.set_position(p.step as u64)
    })
    .context("training the style classifier")?;
    pb.finish_and_clear();
    notes.push(format!(
        "style classifier trained on {} training windows in {:.1} s (classes = corpus style labels)",
        train.len(),
        t0.elapsed().as_secs_f64()
    ));
    if let Some(dir) = &args.classifier {
        clf.save(dir)
            .with_context(|| format!("saving the style classifier to {}", dir.display()))?;
    }
    Ok((Some(ClassifierEmbedder { clf }), notes))
}

fn generate_all(
    args: &Args,
    windows: &[&Window],
    model_dir: &Path,
) -> anyhow::Result<(Vec<Sample>, Vec<Sample>)> {
    let ck = Checkpoint::load(model_dir)
        .with_context(|| format!("loading the model checkpoint {}", model_dir.display()))?;
    let prep = Preprocessing::from_json(&ck.preprocessing)
        .context("the checkpoint's preprocessing is not a choreo corpus preprocessing")?;
    let sampler =
        Sampler::with_precision(&ck, args.precision.into()).context("building the sampler")?;
    let bones = args.bones.constraint(&prep, 0.0)?;
    let dancers = args.dancers.max(1);
    // Pieces of music beyond the window count reuse windows: more dancers for the same key.
    let pieces = args.n.div_ceil(dancers);
    let pb = bar(args.n as u64, "generating");
    let mut ground_truth = Vec::new();
    let mut generated = Vec::new();
    for k in 0..pieces {
        let index = k % windows.len();
        let w = windows[index];
        let key = format!("{}#{index}", w.song);
        let enc = prep
            .encode(w)
            .with_context(|| format!("encoding window of {}", w.song))?;
        let heard_window = if args.shuffle_music {
            windows[(index + windows.len() / 2) % windows.len()]
        } else {
            w
        };
        // The music the model hears; its own window's unless this is the shuffled control.
        let heard = if args.shuffle_music {
            prep.encode(heard_window)
                .with_context(|| format!("encoding window of {}", heard_window.song))?
        } else {
            enc.clone()
        };
        let heard_beats = beat_times(heard_window);
        let frames = w.num_frames().min(heard.beats.len());
        let req = GenerateRequest {
            // Seeded with the window's first real frame, as the public code does.
            seed_tokens: enc
                .tokens
                .get(..choreo_motion::pose::POSE_DIMS)
                .with_context(|| format!("window of {} has no frames", w.song))?
                .to_vec(),
            mfcc: heard.mfcc,
            beats: heard.beats,
            frames,
            dancers: dancers.min(args.n - generated.len()),
            temperature: args.temperature,
            top_k: None,
            top_p: None,
            seed: args.seed.wrapping_add(k as u64),
            bones: bones.clone(),
        };
        let dances = sampler
            .generate(&req, &mut |_| {})
            .with_context(|| format!("generating for {}", w.song))?;
        let root = w.positions.first().copied().unwrap_or([0.0; 3]);
        let beats = beat_times(w);
        for tokens in dances {
            let mut motion = prep.decode(&tokens, root[0], root[2])?;
            if args.smooth > 0.0 {
                motion = choreo_motion::filter::hp_filter_motion(&motion, args.smooth);
            }
            if args.beat_sync {
                motion = beat_sync(&motion, &heard_beats, &RetimeParams::default())?.0;
            }
            generated.push(Sample {
                key: key.clone(),
                motion,
                music_beats: beats.clone(),
            });
            pb.inc(1);
        }
    }
    // The ground truth is the whole split, whatever --n, so its row does not depend on --n.
    for (index, w) in windows.iter().enumerate() {
        ground_truth.push(Sample {
            key: format!("{}#{index}", w.song),
            motion: window_motion(w)?,
            music_beats: beat_times(w),
        });
    }
    pb.finish_and_clear();
    Ok((ground_truth, generated))
}

/// [`choreo_model::train::music_gain`] of the model on `windows`.
fn music_gain(
    model_dir: &Path,
    windows: &[&Window],
) -> anyhow::Result<Option<choreo_eval::report::MusicGain>> {
    let ck = Checkpoint::load(model_dir)
        .with_context(|| format!("loading the model checkpoint {}", model_dir.display()))?;
    let prep = Preprocessing::from_json(&ck.preprocessing)
        .context("the checkpoint's preprocessing is not a choreo corpus preprocessing")?;
    let seqs = crate::cmd_train::sequences(&prep, windows.iter().copied())?;
    let gain = choreo_model::train::music_gain(&ck, &seqs, ck.config.window, 16)
        .context("measuring the music gain")?;
    Ok(gain.map(|(own, other)| choreo_eval::report::MusicGain {
        with_own_music: f64::from(own),
        with_other_music: f64::from(other),
    }))
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let split = match args.split.as_str() {
        "val" | "test" => Split::Test,
        "train" => Split::Train,
        other => bail!("unknown split `{other}`: use `val` (held-out songs) or `train`"),
    };
    if args.n < 2 {
        bail!("--n must be at least 2 (diversity needs pairs)");
    }
    let corpus = Corpus::load(&args.data)
        .with_context(|| format!("loading the corpus {}", args.data.display()))?;
    let windows: Vec<&Window> = corpus.windows(split).collect();
    if windows.len() < 2 {
        bail!(
            "the corpus {} has {} window(s) in the {} split; evaluation needs at least 2",
            args.data.display(),
            windows.len(),
            args.split
        );
    }
    let t_gen = Instant::now();
    let (ground_truth, generated) = generate_all(&args, &windows, &args.model)?;
    let gen_s = t_gen.elapsed().as_secs_f64();
    let (embedder, mut notes) = classifier(&args, &corpus)?;

    let t_eval = Instant::now();
    let pb = bar((ground_truth.len() + generated.len()) as u64, "scoring");
    let report = evaluate(
        &ground_truth,
        &generated,
        embedder.as_ref().map(|e| e as &dyn Embedder),
        &mut |stage, done, _| match stage {
            Stage::Motions => pb.set_position(done as u64),
            Stage::Classifier => pb.set_message("style features"),
        },
    )
    .context("computing the metrics")?;
    pb.finish_and_clear();
    let eval_s = t_eval.elapsed().as_secs_f64();
    let mut report = report;
    notes.insert(
        0,
        format!(
            "model {}, corpus {} ({} split, {} windows), {} dance(s) per piece, seed {}, temperature {}",
            args.model.display(),
            args.data.display(),
            args.split,
            windows.len(),
            args.dancers,
            args.seed,
            args.temperature
        ) + &if args.smooth > 0.0 {
            format!(", HP-smoothed (lambda {})", args.smooth)
        } else {
            String::new()
        } + if args.beat_sync {
            ", retimed to the beat"
        } else {
            ""
        } + &format!(", {:?} sampler", args.precision)
            + &match args.bones.bone_tolerance {
                Some(t) if t > 0.0 => {
                    format!(", bone constraint {t} ({} redraws)", args.bones.bone_redraws)
                }
                _ => String::new(),
            }
            + if args.shuffle_music {
                "; control: each dance hears the music of another window"
            } else {
                ""
            },
    );
    notes.push(format!(
        "generation {gen_s:.1} s; metrics {eval_s:.1} s for {} + {} dances",
        generated.len(),
        ground_truth.len()
    ));
    if args.music_gain {
        report.music_gain = music_gain(&args.model, &windows)?;
    }
    report.notes = notes;
    let json = report
        .write(&args.output)
        .with_context(|| format!("writing {}", args.output.display()))?;
    print!("{}", report.to_markdown());
    eprintln!("wrote {} and {}", args.output.display(), json.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use choreo_data::build::{BuildConfig, build, default_sources};
    use choreo_model::TsmtConfig;
    use choreo_model::train::{TrainConfig, train};

    /// The whole path on real data: a small corpus from the fetched mocap and music, a tiny TSMT
    /// trained for two steps, then `choreo eval` writing both report files.
    #[test]
    fn evaluates_a_tiny_model_on_a_small_real_corpus() {
        let tmp = tempfile::tempdir().unwrap();
        let mut sources = default_sources(&choreo_testdata::root()).unwrap();
        let mut seen = std::collections::HashMap::<String, usize>::new();
        sources.songs.retain(|s| {
            let c = seen.entry(s.group.clone()).or_insert(0);
            *c += 1;
            *c <= 2
        });
        let cfg = BuildConfig {
            max_song_seconds: Some(30.0),
            ..BuildConfig::default()
        };
        let corpus = build(&sources, &cfg, &mut |_| {}).unwrap();
        let corpus_dir = tmp.path().join("corpus");
        corpus.save(&corpus_dir).unwrap();
        let prep = Preprocessing::fit(&corpus).unwrap();
        let seqs = |split| crate::cmd_train::sequences(&prep, corpus.windows(split)).unwrap();
        let run_dir = tmp.path().join("run");
        let tc = TrainConfig {
            epochs: 1,
            batch_size: 2,
            window: 64,
            max_steps: Some(2),
            ..TrainConfig::default()
        };
        train(
            &TsmtConfig::tiny(),
            &tc,
            &seqs(Split::Train),
            &seqs(Split::Test),
            &run_dir,
            prep.to_json(),
            false,
            &mut |_| {},
        )
        .unwrap();
        let output = tmp.path().join("report.md");
        let clf_dir = tmp.path().join("classifier");
        let args = |classifier_steps| Args {
            model: run_dir.join("checkpoint"),
            data: corpus_dir.clone(),
            split: "val".into(),
            n: 4,
            dancers: 2,
            seed: 3,
            temperature: 1.0,
            classifier: Some(clf_dir.clone()),
            classifier_steps,
            smooth: 0.0,
            beat_sync: false,
            shuffle_music: false,
            precision: crate::cmd_generate::PrecisionArg::F32,
            bones: crate::cmd_generate::BoneArgs {
                bone_tolerance: None,
                bone_redraws: 8,
            },
            music_gain: false,
            output: output.clone(),
        };
        run(args(20)).unwrap();
        let md = std::fs::read_to_string(&output).unwrap();
        assert!(
            md.contains("| Ground truth |") && md.contains("FID_k"),
            "{md}"
        );
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(output.with_extension("json")).unwrap())
                .unwrap();
        assert_eq!(json["generated_dances"], 4);
        assert_eq!(json["ground_truth"]["beat_f"], 1.0);
        assert!(json["ground_truth"]["fid_k"].as_f64().unwrap() < 1e-6);
        assert!(json["model"]["coherence"].as_f64().unwrap() >= 0.0);
        // The classifier was saved, and a second run loads it instead of training.
        assert!(clf_dir.join("classifier.json").exists());
        run(args(0)).unwrap();
        let md2 = std::fs::read_to_string(&output).unwrap();
        assert!(md2.contains("loaded from"), "{md2}");

        // The product's post-processing and the shuffled-music control change the dances and
        // say so in the report.
        let raw_json = std::fs::read_to_string(output.with_extension("json")).unwrap();
        let mut post = args(0);
        post.smooth = 1.0;
        post.beat_sync = true;
        post.shuffle_music = true;
        run(post).unwrap();
        let md3 = std::fs::read_to_string(&output).unwrap();
        assert!(
            md3.contains("HP-smoothed (lambda 1)")
                && md3.contains("retimed to the beat")
                && md3.contains("music of another window"),
            "{md3}"
        );
        let post_json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(output.with_extension("json")).unwrap())
                .unwrap();
        let raw_json: serde_json::Value = serde_json::from_str(&raw_json).unwrap();
        assert_ne!(post_json["model"]["fid_k"], raw_json["model"]["fid_k"]);
        assert_eq!(post_json["ground_truth"], raw_json["ground_truth"]);
        assert!(raw_json.get("music_gain").is_none_or(|g| g.is_null()));

        // The listening measurement: the tiny model's teacher-forced loss with the right and with
        // other music, both finite, in the report and its JSON.
        let mut listen = args(0);
        listen.music_gain = true;
        run(listen).unwrap();
        let md4 = std::fs::read_to_string(&output).unwrap();
        assert!(md4.contains("music gain"), "{md4}");
        let listen_json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(output.with_extension("json")).unwrap())
                .unwrap();
        for key in ["with_own_music", "with_other_music"] {
            let v = listen_json["music_gain"][key].as_f64().unwrap();
            assert!(v.is_finite() && v > 0.0, "{key} = {v}");
        }

        let mut bad = args(0);
        bad.split = "holdout".into();
        assert!(run(bad).unwrap_err().to_string().contains("unknown split"));
    }
}
