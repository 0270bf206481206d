//! `choreo train --config train.toml [--resume] [--export DIR]`: TSMT on a corpus.
//!
//! The CLI only wires libraries together: `choreo_data::prep` fits the 300-bin quantizer and the
//! MFCC normalisation on the training split and encodes the windows, `choreo_model::train`
//! trains and checkpoints, and the preprocessing travels inside every checkpoint.

use anyhow::{Context, bail};
use choreo_data::prep::Preprocessing;
use choreo_data::{Corpus, Split, Window};
use choreo_model::train::{TrainConfig, TrainProgress, train};
use choreo_model::{Checkpoint, Sequence, TsmtConfig};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Deserialize;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Train a TSMT model on a corpus built by `choreo data build`.
///
/// The config file (TOML) names the corpus, the run folder, the model and the training
/// settings; see `configs/default.toml` (the shipped default model) for every key:
///
///   corpus = "runs/corpus"        # from `choreo data build --out runs/corpus`
///   run_dir = "runs/default"      # checkpoints, progress.csv
///   export = "models/default"     # final weights for `--export`
///   preset = "official"           # paper | official | tiny, then [model] overrides
///   [model.pose]
///   d_model = 128
///   [train]
///   epochs = 40
///
/// Training checkpoints into RUN_DIR/checkpoint every `checkpoint_every_steps` steps and at
/// each epoch end; after a kill, `--resume` continues exactly where the checkpoint left off.
/// `--export` (after training, or alone with `--export-only`) writes the final weights,
/// config and preprocessing (no optimizer state) for `choreo generate --model DIR`.
#[derive(clap::Args)]
pub struct Args {
    /// Training config (TOML).
    #[arg(long)]
    config: PathBuf,
    /// Continue from RUN_DIR/checkpoint if it exists.
    #[arg(long)]
    resume: bool,
    /// After training, write the final model here (default: `export` of the config).
    #[arg(long)]
    export: Option<PathBuf>,
    /// Only export the latest checkpoint of the run; do not train.
    #[arg(long)]
    export_only: bool,
}

/// The TOML file.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TrainFile {
    corpus: PathBuf,
    run_dir: PathBuf,
    #[serde(default)]
    export: Option<PathBuf>,
    /// Starting point of the model config: `paper`, `official` or `tiny`.
    #[serde(default = "default_preset")]
    preset: String,
    /// Overrides of the preset's fields (any subset, nested tables merge).
    #[serde(default)]
    model: Option<toml::Table>,
    #[serde(default)]
    train: TrainConfig,
}

fn default_preset() -> String {
    "official".into()
}

/// Preset, then the file's `[model]` table merged over it key by key.
fn model_config(file: &TrainFile) -> anyhow::Result<TsmtConfig> {
    let preset = match file.preset.as_str() {
        "paper" => TsmtConfig::paper(),
        "official" => TsmtConfig::official(),
        "tiny" => TsmtConfig::tiny(),
        other => bail!("unknown preset `{other}` (use paper, official or tiny)"),
    };
    let mut value = toml::Table::try_from(&preset).context("serialising the preset")?;
    if let Some(over) = &file.model {
        merge(&mut value, over);
    }
    let cfg: TsmtConfig = toml::Value::Table(value)
        .try_into()
        .context("the [model] table does not describe a valid TSMT config")?;
    cfg.validate()?;
    Ok(cfg)
}

fn merge(base: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

fn load_file(path: &Path) -> anyhow::Result<TrainFile> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// Corpus windows as the model reads them: quantized poses, normalised MFCCs, beat flags.
pub(crate) fn sequences<'a>(
    prep: &Preprocessing,
    windows: impl Iterator<Item = &'a Window>,
) -> anyhow::Result<Vec<Sequence>> {
    windows
        .map(|w| {
            let e = prep
                .encode(w)
                .with_context(|| format!("encoding a window of {}", w.song))?;
            Ok(Sequence {
                tokens: e.tokens,
                mfcc: e.mfcc,
                beats: e.beats,
            })
        })
        .collect()
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let file = load_file(&args.config)?;
    let model = model_config(&file)?;
    let export = args.export.clone().or_else(|| file.export.clone());
    if args.export_only {
        let Some(dir) = export else {
            bail!("--export-only needs --export DIR or `export` in the config");
        };
        return export_model(&file.run_dir, &dir);
    }
    let corpus = Corpus::load(&file.corpus).with_context(|| {
        format!(
            "loading the corpus {} (build it with `choreo data build --out {}`)",
            file.corpus.display(),
            file.corpus.display()
        )
    })?;
    let prep = Preprocessing::fit(&corpus)?;
    let (train_seqs, val_seqs) = (
        sequences(&prep, corpus.windows(Split::Train))?,
        sequences(&prep, corpus.windows(Split::Test))?,
    );
    println!(
        "corpus {}: {} train / {} held-out windows ({:.1} / {:.1} min of music)",
        file.corpus.display(),
        train_seqs.len(),
        val_seqs.len(),
        prep.corpus_train_minutes,
        prep.corpus_test_minutes
    );
    std::fs::create_dir_all(&file.run_dir)
        .with_context(|| format!("creating {}", file.run_dir.display()))?;
    let log_path = file.run_dir.join("progress.csv");
    if args.resume {
        forget_steps_after_checkpoint(&log_path, &file.run_dir)?;
    }
    let new_log = !log_path.exists() || !args.resume;
    let mut log = std::fs::OpenOptions::new()
        .create(true)
        .append(args.resume)
        .write(true)
        .truncate(!args.resume)
        .open(&log_path)
        .with_context(|| format!("opening {}", log_path.display()))?;
    if new_log {
        writeln!(
            log,
            "unix_time,epoch,step,loss,val_loss,lr,grad_norm,frames_per_s"
        )?;
    }
    let bar = ProgressBar::new(file.train.epochs as u64);
    bar.set_style(
        ProgressStyle::with_template("[{elapsed_precise}] epoch {pos}/{len} {bar:25} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut on_progress = |p: &TrainProgress| {
        bar.set_position(p.epoch as u64);
        bar.set_message(format!(
            "step {} loss {:.3}{} {:.0} frames/s",
            p.global_step,
            p.loss,
            p.val_loss
                .map(|v| format!(" val {v:.3}"))
                .unwrap_or_default(),
            p.frames_per_s
        ));
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        // A failed log line must not stop a long run; the checkpoint holds the losses too.
        let _ = writeln!(
            log,
            "{now},{},{},{},{},{},{},{:.1}",
            p.epoch,
            p.global_step,
            p.loss,
            p.val_loss.map(|v| v.to_string()).unwrap_or_default(),
            p.lr,
            p.grad_norm,
            p.frames_per_s
        );
    };
    let summary = train(
        &model,
        &file.train,
        &train_seqs,
        &val_seqs,
        &file.run_dir,
        prep.to_json(),
        args.resume,
        &mut on_progress,
    )?;
    bar.finish_and_clear();
    println!(
        "trained {} steps; final train loss {}, held-out loss {}; checkpoint {}",
        summary.steps,
        summary
            .final_train_loss
            .map_or("-".into(), |v| format!("{v:.4}")),
        summary
            .final_val_loss
            .map_or("-".into(), |v| format!("{v:.4}")),
        summary.checkpoint.display()
    );
    if let Some(dir) = export {
        export_model(&file.run_dir, &dir)?;
    }
    Ok(())
}

fn export_model(run_dir: &Path, dir: &Path) -> anyhow::Result<()> {
    let ck = Checkpoint::load(run_dir)
        .with_context(|| format!("loading the checkpoint of {}", run_dir.display()))?;
    Preprocessing::from_json(&ck.preprocessing)
        .context("the checkpoint's preprocessing is not choreo's")?;
    ck.save_final(dir)
        .with_context(|| format!("writing {}", dir.display()))?;
    println!(
        "exported {} ({} parameters) to {}",
        run_dir.display(),
        ck.num_params(),
        dir.display()
    );
    Ok(())
}

/// After a kill, the log holds steps the checkpoint never saw; resuming redoes them, so drop
/// their rows to keep one row per step.
fn forget_steps_after_checkpoint(log_path: &Path, run_dir: &Path) -> anyhow::Result<()> {
    let Ok(text) = std::fs::read_to_string(log_path) else {
        return Ok(()); // no log yet
    };
    let Some(step) = Checkpoint::load(run_dir)
        .ok()
        .and_then(|ck| ck.train_state.map(|st| st.global_step))
    else {
        return Ok(()); // nothing to resume from: train() reports that
    };
    let kept = log_rows_up_to_step(&text, step);
    if kept.len() != text.len() {
        choreo_atomic::write(log_path, kept.as_bytes())
            .with_context(|| format!("rewriting {}", log_path.display()))?;
    }
    Ok(())
}

/// The header and every row of a progress log whose `step` column is at most `step`.
fn log_rows_up_to_step(text: &str, step: u64) -> String {
    text.lines()
        .enumerate()
        .filter(|(i, line)| {
            *i == 0
                || line
                    .split(',')
                    .nth(2)
                    .and_then(|v| v.parse::<u64>().ok())
                    .is_some_and(|s| s <= step)
        })
        .map(|(_, line)| format!("{line}\n"))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resumed_log_drops_the_steps_after_the_checkpoint() {
        let log = "unix_time,epoch,step,loss\n1,0,1,5.7\n2,0,2,5.6\n3,0,3,5.5\n";
        assert_eq!(
            log_rows_up_to_step(log, 2),
            "unix_time,epoch,step,loss\n1,0,1,5.7\n2,0,2,5.6\n"
        );
        assert_eq!(log_rows_up_to_step(log, 9), log);
    }

    #[test]
    fn model_overrides_merge_into_the_preset() {
        let file: TrainFile = toml::from_str(
            "corpus = 'c'\nrun_dir = 'r'\npreset = 'official'\n[model.pose]\nd_model = 64\nd_head = 16\n[train]\nepochs = 3\n",
        )
        .unwrap();
        let cfg = model_config(&file).unwrap();
        assert_eq!(cfg.pose.d_model, 64);
        assert_eq!(cfg.pose.n_blocks, TsmtConfig::official().pose.n_blocks);
        assert_eq!(file.train.epochs, 3);
        assert_eq!(file.train.batch_size, 32);
    }

    #[test]
    fn bad_configs_are_explained() {
        let bad: Result<TrainFile, _> = toml::from_str("corpus = 'c'\nrun_dir = 'r'\nepoch = 3\n");
        assert!(bad.is_err());
        let file: TrainFile =
            toml::from_str("corpus = 'c'\nrun_dir = 'r'\npreset = 'huge'\n").unwrap();
        assert!(
            model_config(&file)
                .unwrap_err()
                .to_string()
                .contains("huge")
        );
    }

    #[test]
    fn the_shipped_configs_parse() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let mut seen = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                let file = load_file(&path).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
                model_config(&file).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
                seen += 1;
            }
        }
        assert!(
            seen >= 3,
            "configs/ holds the default model's recipe and its control"
        );
    }
}
