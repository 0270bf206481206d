//! Training recipes: a TOML file naming the corpus, the run folder, the export folder, a model
//! preset with overrides and the training settings (`configs/default.toml` is the shipped
//! default model's). [`TrainRecipe::prepare`] fits the preprocessing and encodes the corpus;
//! [`PreparedRun::train`] trains, checkpoints and keeps `progress.csv`, resumable after a kill.

use std::io::Write;
use std::path::{Path, PathBuf};

use choreo_data::prep::Preprocessing;
use choreo_data::{Corpus, Split};
use choreo_model::{Checkpoint, Sequence, TsmtConfig};
use choreo_train::train::{TrainConfig, TrainProgress, TrainSummary, train};
use serde::Deserialize;

use crate::sampling::SamplingDefaults;
use crate::{ChoreoError, sequences};

/// A training recipe as read from its TOML file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecipeFile {
    /// Corpus folder (from `choreo data build`).
    pub corpus: PathBuf,
    /// Run folder: checkpoints and `progress.csv`.
    pub run_dir: PathBuf,
    /// Where the final model is exported.
    #[serde(default)]
    pub export: Option<PathBuf>,
    /// Starting point of the model config: `paper`, `official` or `tiny`.
    #[serde(default = "default_preset")]
    pub preset: String,
    /// Overrides of the preset's fields (any subset, nested tables merge).
    #[serde(default)]
    pub model: Option<toml::Table>,
    /// Training settings.
    #[serde(default)]
    pub train: TrainConfig,
    /// How the exported model is meant to be sampled (written to its `sampling.json`).
    #[serde(default)]
    pub sampling: Option<SamplingDefaults>,
}

fn default_preset() -> String {
    "official".into()
}

/// A recipe with its model configuration resolved.
#[derive(Clone, Debug)]
pub struct TrainRecipe {
    /// The file's settings.
    pub file: RecipeFile,
    /// The preset with the file's `[model]` table merged over it.
    pub model: TsmtConfig,
}

impl TrainRecipe {
    /// Reads and checks a recipe file.
    pub fn load(path: &Path) -> Result<TrainRecipe, ChoreoError> {
        let text = std::fs::read_to_string(path).map_err(|e| ChoreoError::Recipe {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        TrainRecipe::parse_from(&text, path)
    }

    /// A recipe from its TOML text (errors name no file).
    pub fn parse(text: &str) -> Result<TrainRecipe, ChoreoError> {
        TrainRecipe::parse_from(text, Path::new(""))
    }

    /// A recipe from the TOML text of the file `path` (named in errors).
    fn parse_from(text: &str, path: &Path) -> Result<TrainRecipe, ChoreoError> {
        let fail = |message: String| ChoreoError::Recipe {
            path: path.to_path_buf(),
            message,
        };
        let file: RecipeFile = toml::from_str(text).map_err(|e| fail(e.to_string()))?;
        let base = TsmtConfig::preset(&file.preset).ok_or_else(|| {
            fail(format!(
                "unknown preset `{}` (use paper, official or tiny)",
                file.preset
            ))
        })?;
        let mut value = toml::Table::try_from(&base).map_err(|e| fail(e.to_string()))?;
        if let Some(over) = &file.model {
            merge(&mut value, over);
        }
        let model: TsmtConfig = toml::Value::Table(value).try_into().map_err(|e| {
            fail(format!(
                "the [model] table does not describe a valid TSMT config: {e}"
            ))
        })?;
        choreo_model::layout::Layout::checked(&model)?;
        Ok(TrainRecipe { file, model })
    }

    /// Loads the corpus, fits the preprocessing on its training split and encodes both splits.
    pub fn prepare(&self) -> Result<PreparedRun<'_>, ChoreoError> {
        let corpus = Corpus::load(&self.file.corpus).map_err(|source| ChoreoError::Corpus {
            path: self.file.corpus.clone(),
            source,
        })?;
        let prep = Preprocessing::fit(&corpus)?.for_music_dims(self.model.mfcc_dims)?;
        let train = sequences(&prep, corpus.windows(Split::Train))?;
        let val = sequences(&prep, corpus.windows(Split::Test))?;
        Ok(PreparedRun {
            recipe: self,
            prep,
            train,
            val,
        })
    }
}

/// Nested tables merge key by key; any other value of `over` replaces `base`'s.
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

/// A recipe whose corpus is encoded, ready to train.
pub struct PreparedRun<'a> {
    /// The recipe.
    pub recipe: &'a TrainRecipe,
    /// The preprocessing fitted on the training split (it travels inside every checkpoint).
    pub prep: Preprocessing,
    /// Training windows.
    pub train: Vec<Sequence>,
    /// Held-out windows.
    pub val: Vec<Sequence>,
}

/// The header of `progress.csv`.
const LOG_HEADER: &str = "unix_time,epoch,step,loss,val_loss,lr,grad_norm,frames_per_s";

impl PreparedRun<'_> {
    /// Trains into the recipe's run folder (continuing its checkpoint when `resume`), appending
    /// a row per step to `progress.csv`; `progress` sees every step.
    pub fn train(
        &self,
        resume: bool,
        progress: &mut dyn FnMut(&TrainProgress),
    ) -> Result<TrainSummary, ChoreoError> {
        let run_dir = &self.recipe.file.run_dir;
        let io = |path: &Path, e: std::io::Error| {
            ChoreoError::Model(choreo_model::ModelError::io(path, e))
        };
        std::fs::create_dir_all(run_dir).map_err(|e| io(run_dir, e))?;
        let log_path = run_dir.join("progress.csv");
        if resume {
            forget_steps_after_checkpoint(&log_path, run_dir)?;
        }
        let new_log = !log_path.exists() || !resume;
        let mut log = std::fs::OpenOptions::new()
            .create(true)
            .append(resume)
            .write(true)
            .truncate(!resume)
            .open(&log_path)
            .map_err(|e| io(&log_path, e))?;
        if new_log {
            writeln!(log, "{LOG_HEADER}").map_err(|e| io(&log_path, e))?;
        }
        let mut on_progress = |p: &TrainProgress| {
            progress(p);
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
        Ok(train(
            &self.recipe.model,
            &self.recipe.file.train,
            &self.train,
            &self.val,
            run_dir,
            self.prep.to_json(),
            resume,
            &mut on_progress,
        )?)
    }
}

/// Writes the run's latest weights, config and preprocessing (no optimizer state) to `dir`,
/// for `choreo generate --model DIR`, with the recipe's sampling settings (a stale
/// `sampling.json` is removed when it has none); returns the exported checkpoint.
pub fn export_model(
    run_dir: &Path,
    dir: &Path,
    sampling: Option<&SamplingDefaults>,
) -> Result<Checkpoint, ChoreoError> {
    let ck = Checkpoint::load(run_dir).map_err(|source| ChoreoError::LoadModel {
        path: run_dir.to_path_buf(),
        source,
    })?;
    Preprocessing::from_json(&ck.preprocessing).map_err(|source| ChoreoError::Preprocessing {
        path: run_dir.to_path_buf(),
        source,
    })?;
    ck.save_final(dir)?;
    match sampling {
        Some(s) => s.save(dir)?,
        None => {
            let stale = dir.join(crate::sampling::FILE);
            match std::fs::remove_file(&stale) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => {
                    return Err(ChoreoError::ModelFile {
                        path: stale,
                        message: e.to_string(),
                    });
                }
            }
        }
    }
    Ok(ck)
}

/// After a kill, the log holds steps the checkpoint never saw; resuming redoes them, so drop
/// their rows to keep one row per step.
fn forget_steps_after_checkpoint(log_path: &Path, run_dir: &Path) -> Result<(), ChoreoError> {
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
            .map_err(|e| ChoreoError::Model(choreo_model::ModelError::io(log_path, e)))?;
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
        let recipe = TrainRecipe::parse(
            "corpus = 'c'\nrun_dir = 'r'\npreset = 'official'\n[model.pose]\nd_model = 64\nd_head = 16\n[train]\nepochs = 3\n",
        )
        .unwrap();
        assert_eq!(recipe.model.pose.d_model, 64);
        assert_eq!(
            recipe.model.pose.n_blocks,
            TsmtConfig::official().pose.n_blocks
        );
        assert_eq!(recipe.file.train.epochs, 3);
        assert_eq!(recipe.file.train.batch_size, 32);
    }

    #[test]
    fn bad_recipes_are_explained() {
        let unknown_key = TrainRecipe::parse("corpus = 'c'\nrun_dir = 'r'\nepoch = 3\n");
        assert!(unknown_key.unwrap_err().to_string().contains("epoch"));
        let bad_preset = TrainRecipe::parse("corpus = 'c'\nrun_dir = 'r'\npreset = 'huge'\n");
        assert!(bad_preset.unwrap_err().to_string().contains("huge"));
        let missing = TrainRecipe::load(Path::new("no/such/recipe.toml")).unwrap_err();
        assert!(
            missing.to_string().contains("no/such/recipe.toml"),
            "{missing}"
        );
    }

    /// Every recipe in `configs/` parses, and the copies exported beside the default model are
    /// the same files (one recipe, two places: the model folder must say how it was made).
    #[test]
    fn the_shipped_recipes_parse_and_the_model_folder_holds_them_unchanged() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let mut seen = 0;
        for entry in std::fs::read_dir(root.join("configs")).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                TrainRecipe::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                seen += 1;
            }
        }
        assert!(
            seen >= 3,
            "configs/ holds the default model's recipe and its control"
        );
        for (config, copy) in [
            ("default-stage1.toml", "train-stage1.toml"),
            ("default-stage2.toml", "train-stage2.toml"),
            ("default-stage3.toml", "train-stage3.toml"),
            ("default-stage4.toml", "train-stage4.toml"),
            ("default-stage5.toml", "train-stage5.toml"),
            ("default.toml", "train.toml"),
        ] {
            let a = std::fs::read_to_string(root.join("configs").join(config)).unwrap();
            let b = std::fs::read_to_string(root.join("models/default").join(copy)).unwrap();
            assert_eq!(a, b, "configs/{config} and models/default/{copy} differ");
        }
        // The shipped model is sampled as its recipe says.
        let recipe = TrainRecipe::load(&root.join("configs/default.toml")).unwrap();
        let shipped = SamplingDefaults::load(&root.join("models/default")).unwrap();
        assert_eq!(recipe.file.sampling.unwrap_or_default(), shipped);
    }
}
