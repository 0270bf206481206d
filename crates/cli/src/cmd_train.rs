//! `choreo train --config train.toml [--resume] [--export DIR]`: TSMT on a corpus, by the
//! recipe in the file (`choreo::recipe`).

use anyhow::bail;
use choreo::ChoreoError;
use choreo::recipe::{TrainRecipe, export_model};
use choreo_train::train::TrainProgress;
use std::path::{Path, PathBuf};

use crate::args::bar;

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

pub fn run(args: Args) -> anyhow::Result<()> {
    let recipe = TrainRecipe::load(&args.config)?;
    let export_dir = args.export.clone().or_else(|| recipe.file.export.clone());
    if args.export_only {
        let Some(dir) = export_dir else {
            bail!("--export-only needs --export DIR or `export` in the config");
        };
        return export(&recipe, &dir);
    }
    let corpus = &recipe.file.corpus;
    let run = recipe.prepare().map_err(|e| match e {
        ChoreoError::Corpus { .. } => anyhow::Error::new(e).context(format!(
            "no corpus for this recipe (build it with `choreo data build --out {}`)",
            corpus.display()
        )),
        other => other.into(),
    })?;
    println!(
        "corpus {}: {} train / {} held-out windows ({:.1} / {:.1} min of music)",
        corpus.display(),
        run.train.len(),
        run.val.len(),
        run.prep.corpus_train_minutes,
        run.prep.corpus_test_minutes
    );
    let bar = bar(
        recipe.file.train.epochs as u64,
        "[{elapsed_precise}] epoch {pos}/{len} {bar:25} {msg}",
        None,
    );
    let summary = run.train(args.resume, &mut |p: &TrainProgress| {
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
    })?;
    bar.finish_and_clear();
    let loss = |v: Option<f32>| v.map_or("-".into(), |v| format!("{v:.4}"));
    println!(
        "trained {} steps; final train loss {}, held-out loss {}; checkpoint {}",
        summary.steps,
        loss(summary.final_train_loss),
        loss(summary.final_val_loss),
        summary.checkpoint.display()
    );
    if let Some(dir) = export_dir {
        export(&recipe, &dir)?;
    }
    Ok(())
}

fn export(recipe: &TrainRecipe, dir: &Path) -> anyhow::Result<()> {
    let run_dir = &recipe.file.run_dir;
    let ck = export_model(run_dir, dir, recipe.file.sampling.as_ref())?;
    println!(
        "exported {} ({} parameters) to {}",
        run_dir.display(),
        ck.num_params(),
        dir.display()
    );
    Ok(())
}
