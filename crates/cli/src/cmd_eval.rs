//! `choreo eval`: generate dances for held-out music and score them against the ground truth with
//! every metric of the paper and of the AIST++ protocol (`choreo::evaluate`).

use std::path::PathBuf;

use anyhow::{Context, bail};
use choreo::evaluate::{EvalOptions, EvalProgress, evaluate};
use choreo_data::Split;

use crate::args::{BoneArgs, PrecisionArg, bar};

/// Evaluate a trained model on the held-out split of a corpus.
///
/// For every held-out window (cycled until `--n` dances exist) the model dances `--dancers`
/// times to the window's music, seeded with the window's first real frame. Each dance is scored
/// with Coherence and Authenticity (joint limits of the DeepMimic humanoid), motion-beat
/// precision/recall/F against the real dance (Kim et al., ±2 frames), FID / A-seq-D / I-seq-D /
/// S-music-D on style-classifier features, and the AIST++ columns (FID_k, FID_g, Div_k, Div_g,
/// BAS in the FACT and Bailando variants, PFC, bone drift). The same metrics are computed for
/// the real dances. Writes the tables as Markdown to `-o` and as JSON beside it.
///
/// A third table asks whether the dances follow the music: BAS (FACT), BAS (Bailando),
/// energy following (Pearson r between the mean joint speed and the music's loudness, MFCC 0,
/// both smoothed by a Gaussian of 2 s FWHM; -1 to 1) and groove alignment (BAS FACT of the
/// pelvis-height minima: is the body lowest on the beat; 0 to 1). Besides the real and the
/// generated dances it has a control row: the real dances scored against the music of the
/// window half the split away. The real dances' drop from their own music to that control is
/// how much each score depends on the music at all; a model should beat the control.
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
    /// Root path of each generated dance, applied after `--beat-sync`: `fixed` scores the
    /// samples on their one spot; `anchored` moves the root as `choreo generate` does (by what
    /// keeps the planted feet still, those feet held by inverse kinematics).
    #[arg(long, value_enum, default_value_t = crate::cmd_generate::PathArg::Fixed)]
    path: crate::cmd_generate::PathArg,
    /// Control run: each dance is generated to the music of another held-out window (half the
    /// split away) but scored against the music of its own window, so beat alignment that does
    /// not depend on the music shows up as the level to beat.
    #[arg(long)]
    shuffle_music: bool,
    /// Number format of the sampler (see `choreo generate --help`), to check that a reduced
    /// precision dances as well as f32.
    #[arg(long, value_enum, default_value_t = PrecisionArg::F32)]
    precision: PrecisionArg,
    #[command(flatten)]
    bones: BoneArgs,
    /// Also measure whether the model listens: its teacher-forced loss on the split's windows
    /// with their own music and with another window's music (about 30 s more), over all
    /// frames and over the onset frames alone (each window's 5 % largest loudness rises and
    /// the 3 frames after each, where only the music announces what comes next). A gain near
    /// 0 means the music does not change what the model predicts.
    #[arg(long)]
    music_gain: bool,
    /// Sampling runs with different seeds: with 2 or more the report adds the model metrics'
    /// standard deviation over them, so a gap between two models can be read against it.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=32))]
    seeds: u16,
    /// Classifier-free music guidance of the sampler (see `choreo generate --help`; 1 = off).
    #[arg(long, default_value_t = 1.0)]
    music_guidance: f32,
    /// Markdown report path (JSON is written beside it with the extension `.json`).
    #[arg(long, short)]
    output: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let split = match args.split.as_str() {
        "val" | "test" => Split::Test,
        "train" => Split::Train,
        other => bail!("unknown split `{other}`: use `val` (held-out songs) or `train`"),
    };
    let opts = EvalOptions {
        split,
        n: args.n,
        dancers: args.dancers,
        seed: args.seed,
        temperature: args.temperature,
        classifier: args.classifier.clone(),
        classifier_steps: args.classifier_steps,
        smooth: args.smooth,
        beat_sync: args.beat_sync,
        path: args.path.into(),
        shuffle_music: args.shuffle_music,
        precision: args.precision.policy(),
        bones: args.bones.options(0.0),
        music_gain: args.music_gain,
        music_guidance: args.music_guidance,
        seeds: usize::from(args.seeds),
        ..EvalOptions::new(args.model.clone(), args.data.clone())
    };
    let template = "{msg:>12} [{bar:40}] {pos}/{len} ({eta})";
    let pb = bar(0, template, Some("=> "));
    let mut stage = "";
    let report = evaluate(&opts, &mut |p| {
        let (name, done, total) = match p {
            EvalProgress::Generating(d, t) => ("generating", d, t),
            EvalProgress::Classifier(d, t) => ("classifier", d, t),
            EvalProgress::Scoring(d, t) => ("scoring", d, t),
            EvalProgress::StyleFeatures => {
                pb.set_message("style features");
                return;
            }
        };
        if name != stage {
            stage = name;
            pb.reset();
            pb.set_message(name);
        }
        pb.set_length(total as u64);
        pb.set_position(done as u64);
    })?;
    pb.finish_and_clear();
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
    use choreo_data::prep::Preprocessing;
    use choreo_model::TsmtConfig;
    use choreo_train::train::{TrainConfig, train};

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
        let seqs = |split| choreo::sequences(&prep, corpus.windows(split)).unwrap();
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
            path: crate::cmd_generate::PathArg::Fixed,
            shuffle_music: false,
            precision: PrecisionArg::F32,
            bones: BoneArgs {
                bone_tolerance: None,
                bone_redraws: 8,
            },
            music_gain: false,
            music_guidance: 1.0,
            seeds: 1,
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
        // Music following on real music and mocap: energy following is a correlation, groove
        // alignment a BAS, for both rows and for the ground truth's shuffled-music control.
        assert!(md.contains("## Music following") && md.contains("shuffled music (control)"));
        for scores in [
            &json["ground_truth"],
            &json["model"],
            &json["ground_truth_shuffled"],
        ] {
            let r = scores["energy_following"].as_f64().unwrap();
            let g = scores["groove_alignment"].as_f64().unwrap();
            assert!(
                (-1.0..=1.0).contains(&r) && (0.0..=1.0).contains(&g),
                "{scores}"
            );
            assert!(scores["bas_fact"].as_f64().unwrap() >= 0.0, "{scores}");
        }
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
        assert_eq!(
            post_json["ground_truth_shuffled"],
            raw_json["ground_truth_shuffled"]
        );
        assert!(raw_json.get("music_gain").is_none_or(|g| g.is_null()));

        // The listening measurement: the tiny model's teacher-forced loss with the right and with
        // other music, both finite, in the report and its JSON.
        let mut listen = args(0);
        listen.music_gain = true;
        run(listen).unwrap();
        let md4 = std::fs::read_to_string(&output).unwrap();
        assert!(md4.contains("music gain"), "{md4}");
        assert!(md4.contains("At the onsets"), "{md4}");
        let listen_json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(output.with_extension("json")).unwrap())
                .unwrap();
        for key in ["with_own_music", "with_other_music"] {
            for gain in [
                &listen_json["music_gain"],
                &listen_json["music_gain"]["at_onsets"],
            ] {
                let v = gain[key].as_f64().unwrap();
                assert!(v.is_finite() && v > 0.0, "{key} = {v}");
            }
        }

        // Two sampling seeds: the report adds the model's run-to-run spread.
        let mut spread = args(0);
        spread.seeds = 2;
        run(spread).unwrap();
        let spread_json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(output.with_extension("json")).unwrap())
                .unwrap();
        assert_eq!(spread_json["model_spread"]["seeds"], 2);
        let sd = spread_json["model_spread"]["sd"]["bas_fact"]
            .as_f64()
            .unwrap();
        assert!(sd.is_finite() && sd >= 0.0, "{sd}");

        let mut bad = args(0);
        bad.split = "holdout".into();
        assert!(run(bad).unwrap_err().to_string().contains("unknown split"));
    }
}
