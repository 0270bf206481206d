//! Checkpoints: a folder holding `config.json` (the [`TsmtConfig`]), `preprocessing.json` (the
//! caller's opaque quantizer + feature normalisation), `weights.safetensors` (f32, parameter names
//! as in the layout) and, for training checkpoints, `train_state.json` + `optimizer.safetensors`
//! (Adam moments, step, data order position and loss history), enough to resume exactly.
//!
//! A checkpoint folder is replaced atomically: the new one is written to a sibling temporary
//! folder, the old one is renamed to `<name>.old`, the new one renamed into place, the old one
//! removed. A kill between the two renames leaves `<name>.old`, which [`Checkpoint::load`] falls
//! back to.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::layout::Layout;
use crate::store::{TensorFile, to_safetensors, write_atomic};
use crate::train_config::TrainConfig;
use crate::{ModelError, TsmtConfig};

/// Training progress stored next to the weights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// The training configuration of the run (resume refuses a different one).
    pub train_config: TrainConfig,
    /// Epoch in progress (0-based).
    pub epoch: usize,
    /// Batches of `epoch` already taken.
    pub batch_in_epoch: usize,
    /// Optimizer steps taken in total.
    pub global_step: u64,
    /// Training loss of every step so far.
    pub losses: Vec<f32>,
    /// Validation loss after every finished epoch.
    pub val_losses: Vec<f32>,
}

/// Adam first moments, second moments (layout order) and step count.
pub type OptimizerState = (Vec<Vec<f32>>, Vec<Vec<f32>>, u64);

/// A saved model: configuration, preprocessing blob, weights, and optional training state.
#[derive(Clone, Debug)]
pub struct Checkpoint {
    /// Model hyper-parameters.
    pub config: TsmtConfig,
    /// Opaque preprocessing (quantizer, feature normalisation) supplied by the caller of training.
    pub preprocessing: serde_json::Value,
    /// Weights in layout order.
    pub weights: Vec<Vec<f32>>,
    /// Training state (present in checkpoints written by the training loop).
    pub train_state: Option<TrainState>,
    /// Adam first and second moments in layout order, with the Adam step count.
    pub optimizer: Option<OptimizerState>,
}

const CONFIG: &str = "config.json";
const PREPROCESSING: &str = "preprocessing.json";
const WEIGHTS: &str = "weights.safetensors";
const STATE: &str = "train_state.json";
const OPTIMIZER: &str = "optimizer.safetensors";

fn format_err(path: &Path, e: impl std::fmt::Display) -> ModelError {
    ModelError::Format {
        path: path.into(),
        message: e.to_string(),
    }
}

impl Checkpoint {
    /// A checkpoint of fresh weights (used by tests and by training before the first step).
    pub fn new(
        config: TsmtConfig,
        preprocessing: serde_json::Value,
        weights: Vec<Vec<f32>>,
    ) -> Result<Self, ModelError> {
        let layout = Layout::checked(&config)?;
        if weights.len() != layout.specs.len()
            || layout
                .specs
                .iter()
                .zip(&weights)
                .any(|(s, w)| w.len() != s.shape[0] * s.shape[1])
        {
            return Err(ModelError::Config(
                "weights do not match the configuration's layout".into(),
            ));
        }
        Ok(Checkpoint {
            config,
            preprocessing,
            weights,
            train_state: None,
            optimizer: None,
        })
    }

    /// Number of scalar weights.
    pub fn num_params(&self) -> usize {
        self.weights.iter().map(Vec::len).sum()
    }

    /// Loads a checkpoint folder, or the `checkpoint/` folder inside a training run folder.
    /// Falls back to `<dir>.old` when a kill interrupted the replacement of `dir`.
    pub fn load(dir: &Path) -> Result<Checkpoint, ModelError> {
        let dir = resolve(dir)?;
        let read = |name: &str| {
            let p = dir.join(name);
            std::fs::read_to_string(&p).map_err(|e| ModelError::io(&p, e))
        };
        let cpath = dir.join(CONFIG);
        let config: TsmtConfig =
            serde_json::from_str(&read(CONFIG)?).map_err(|e| format_err(&cpath, e))?;
        let layout = Layout::checked(&config).map_err(|e| format_err(&cpath, e))?;
        let ppath = dir.join(PREPROCESSING);
        let preprocessing: serde_json::Value =
            serde_json::from_str(&read(PREPROCESSING)?).map_err(|e| format_err(&ppath, e))?;
        let wfile = TensorFile::read(&dir.join(WEIGHTS))?;
        let weights = layout
            .specs
            .iter()
            .map(|s| wfile.get(&s.name, s.shape))
            .collect::<Result<Vec<_>, _>>()?;
        let spath = dir.join(STATE);
        let (train_state, optimizer) = if spath.exists() {
            let state: TrainState =
                serde_json::from_str(&read(STATE)?).map_err(|e| format_err(&spath, e))?;
            let opath = dir.join(OPTIMIZER);
            let ofile = TensorFile::read(&opath)?;
            let get = |prefix: &str| {
                layout
                    .specs
                    .iter()
                    .map(|s| ofile.get(&format!("{prefix}.{}", s.name), s.shape))
                    .collect::<Result<Vec<_>, _>>()
            };
            let (m, v) = (get("m")?, get("v")?);
            let step = ofile.get("adam_step", [1, 2])?;
            // The step count is stored as two f32 halves to stay exact beyond 2^24 steps.
            let step = (step[0] as u64) * (1 << 24) + step[1] as u64;
            (Some(state), Some((m, v, step)))
        } else {
            (None, None)
        };
        Ok(Checkpoint {
            config,
            preprocessing,
            weights,
            train_state,
            optimizer,
        })
    }

    /// Writes config, preprocessing and weights (no training state) to `dir`, each file atomically.
    ///
    /// Unlike [`Checkpoint::save`], this writes its files into `dir` one by one (each atomically)
    /// and never removes the folder: an export folder may hold the user's own files (a model card).
    pub fn save_final(&self, dir: &Path) -> Result<(), ModelError> {
        let stripped = Checkpoint {
            train_state: None,
            optimizer: None,
            ..self.clone()
        };
        std::fs::create_dir_all(dir).map_err(|e| ModelError::io(dir, e))?;
        stripped.write_files(dir)
    }

    /// Writes everything this checkpoint holds to `dir`, atomically replacing any previous one.
    pub fn save(&self, dir: &Path) -> Result<(), ModelError> {
        let parent = dir.parent().unwrap_or(Path::new("."));
        std::fs::create_dir_all(parent).map_err(|e| ModelError::io(parent, e))?;
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "checkpoint".into());
        let tmp = parent.join(format!(".{name}.tmp-{}", std::process::id()));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(|e| ModelError::io(&tmp, e))?;
        }
        std::fs::create_dir_all(&tmp).map_err(|e| ModelError::io(&tmp, e))?;
        self.write_files(&tmp)?;
        let old = parent.join(format!("{name}.old"));
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(|e| ModelError::io(&old, e))?;
        }
        if dir.exists() {
            std::fs::rename(dir, &old).map_err(|e| ModelError::io(dir, e))?;
        }
        std::fs::rename(&tmp, dir).map_err(|e| ModelError::io(dir, e))?;
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(|e| ModelError::io(&old, e))?;
        }
        Ok(())
    }

    /// Writes config, preprocessing, weights and (when present) training state into `dir`.
    fn write_files(&self, dir: &Path) -> Result<(), ModelError> {
        let layout = Layout::new(&self.config);
        let json = |v: &dyn erased::Json, p: &Path| v.to_json().map_err(|e| format_err(p, e));
        write_atomic(
            &dir.join(CONFIG),
            json(&self.config, &dir.join(CONFIG))?.as_bytes(),
        )?;
        write_atomic(
            &dir.join(PREPROCESSING),
            json(&self.preprocessing, &dir.join(PREPROCESSING))?.as_bytes(),
        )?;
        let named: Vec<(String, [usize; 2], &[f32])> = layout
            .specs
            .iter()
            .zip(&self.weights)
            .map(|(s, w)| (s.name.clone(), s.shape, w.as_slice()))
            .collect();
        let meta = HashMap::from([("format".to_string(), "choreo-tsmt".to_string())]);
        let wpath = dir.join(WEIGHTS);
        write_atomic(&wpath, &to_safetensors(&named, meta.clone(), &wpath)?)?;
        if let (Some(state), Some((m, v, step))) = (&self.train_state, &self.optimizer) {
            write_atomic(&dir.join(STATE), json(state, &dir.join(STATE))?.as_bytes())?;
            let step_halves = [(step >> 24) as f32, (step & ((1 << 24) - 1)) as f32];
            let mut named: Vec<(String, [usize; 2], &[f32])> = Vec::new();
            for (prefix, moments) in [("m", m), ("v", v)] {
                for (s, w) in layout.specs.iter().zip(moments) {
                    named.push((format!("{prefix}.{}", s.name), s.shape, w.as_slice()));
                }
            }
            named.push(("adam_step".into(), [1, 2], &step_halves));
            let opath = dir.join(OPTIMIZER);
            write_atomic(&opath, &to_safetensors(&named, meta, &opath)?)?;
        }
        Ok(())
    }
}

/// `dir` itself, `dir/checkpoint`, or the `.old` sibling left by an interrupted replacement.
fn resolve(dir: &Path) -> Result<PathBuf, ModelError> {
    let candidates = [dir.to_path_buf(), dir.join("checkpoint")];
    for c in candidates {
        if c.join(CONFIG).exists() {
            return Ok(c);
        }
        let name = c.file_name().map(|n| n.to_string_lossy().into_owned());
        if let (Some(parent), Some(name)) = (c.parent(), name) {
            let old = parent.join(format!("{name}.old"));
            if old.join(CONFIG).exists() {
                return Ok(old);
            }
        }
    }
    Err(ModelError::Format {
        path: dir.into(),
        message: format!("no checkpoint here (no {CONFIG} in it or in checkpoint/)"),
    })
}

mod erased {
    /// Object-safe JSON serialisation for the side files.
    pub trait Json {
        fn to_json(&self) -> Result<String, serde_json::Error>;
    }
    impl<T: serde::Serialize> Json for T {
        fn to_json(&self) -> Result<String, serde_json::Error> {
            serde_json::to_string_pretty(self)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny_checkpoint() -> Checkpoint {
        let cfg = TsmtConfig::tiny();
        let w = Layout::new(&cfg).init(1);
        Checkpoint::new(cfg, serde_json::json!({"quantizer": [1, 2]}), w).unwrap()
    }

    fn temp(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("choreo-ckpt-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn export_keeps_the_users_other_files() {
        let dir = temp("export");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("README.md"), "model card").unwrap();
        let ck = tiny_checkpoint();
        ck.save_final(&dir).unwrap();
        ck.save_final(&dir).unwrap();
        assert_eq!(
            std::fs::read_to_string(dir.join("README.md")).unwrap(),
            "model card"
        );
        assert_eq!(Checkpoint::load(&dir).unwrap().weights, ck.weights);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn save_load_round_trip_and_replacement_leave_no_temporaries() {
        let root = temp("rt");
        let dir = root.join("checkpoint");
        let ck = tiny_checkpoint();
        ck.save_final(&dir).unwrap();
        ck.save_final(&dir).unwrap(); // replaces the first one
        let back = Checkpoint::load(&root).unwrap(); // a run folder resolves to checkpoint/
        assert_eq!(back.config, ck.config);
        assert_eq!(back.preprocessing, ck.preprocessing);
        assert_eq!(back.weights, ck.weights);
        assert!(back.train_state.is_none());
        let names: Vec<_> = std::fs::read_dir(&root)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("checkpoint")]);
        // A kill between the two renames leaves only `checkpoint.old`: loading falls back to it.
        std::fs::rename(&dir, root.join("checkpoint.old")).unwrap();
        assert_eq!(Checkpoint::load(&dir).unwrap().weights, ck.weights);
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn corrupt_files_give_errors_naming_the_file() {
        let dir = temp("bad");
        tiny_checkpoint().save_final(&dir).unwrap();
        let w = dir.join(WEIGHTS);
        let bytes = std::fs::read(&w).unwrap();
        std::fs::write(&w, &bytes[..bytes.len() / 2]).unwrap();
        let e = Checkpoint::load(&dir).unwrap_err().to_string();
        assert!(e.contains("weights.safetensors"), "{e}");
        std::fs::write(dir.join(CONFIG), "{ not json").unwrap();
        let e = Checkpoint::load(&dir).unwrap_err().to_string();
        assert!(e.contains("config.json"), "{e}");
        assert!(Checkpoint::load(&dir.join("missing")).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
