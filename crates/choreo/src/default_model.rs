//! The shipped default model (`models/default`, about 2 MB), compiled into the library so that
//! a program using it dances from any folder and any install location.

use std::path::PathBuf;

use crate::ChoreoError;

/// Where a [`crate::Dancer`] takes its model from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ModelSource {
    /// `$CHOREO_MODEL` when set, else the embedded default model.
    Default,
    /// A model folder (`config.json`, `preprocessing.json`, `weights.safetensors`): an export
    /// of `choreo train` or a run's checkpoint.
    Dir(PathBuf),
}

impl ModelSource {
    /// The folder to load: [`ModelSource::Dir`] as given, the default unpacked if needed.
    pub fn resolve(&self) -> Result<PathBuf, ChoreoError> {
        match self {
            ModelSource::Dir(dir) => Ok(dir.clone()),
            ModelSource::Default => default_model_dir(),
        }
    }
}

/// The default model's files.
const EMBEDDED: [(&str, &[u8]); 4] = [
    (
        "config.json",
        include_bytes!("../../../models/default/config.json"),
    ),
    (
        "preprocessing.json",
        include_bytes!("../../../models/default/preprocessing.json"),
    ),
    (
        "weights.safetensors",
        include_bytes!("../../../models/default/weights.safetensors"),
    ),
    (
        "sampling.json",
        include_bytes!("../../../models/default/sampling.json"),
    ),
];

/// `$CHOREO_MODEL` when set, else the embedded default model, unpacked once into a folder of the
/// system temp dir named by its content hash (written to a temporary name, then renamed, so a
/// concurrent or interrupted run never sees a partial model).
fn default_model_dir() -> Result<PathBuf, ChoreoError> {
    if let Some(dir) = std::env::var_os("CHOREO_MODEL") {
        return Ok(PathBuf::from(dir));
    }
    // FNV-1a: a stable name per model content, so a new model never reuses an old folder.
    let hash = EMBEDDED
        .iter()
        .fold(0xcbf2_9ce4_8422_2325u64, |h, (_, bytes)| {
            bytes
                .iter()
                .fold(h, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
        });
    let dir = std::env::temp_dir().join(format!("choreo-default-model-{hash:016x}"));
    if dir.join("config.json").is_file() {
        return Ok(dir);
    }
    let tmp = dir.with_extension(format!("tmp-{}", std::process::id()));
    let unpack = |source| ChoreoError::Unpack {
        path: tmp.clone(),
        source,
    };
    std::fs::create_dir_all(&tmp).map_err(unpack)?;
    for (name, bytes) in EMBEDDED {
        std::fs::write(tmp.join(name), bytes).map_err(unpack)?;
    }
    if std::fs::rename(&tmp, &dir).is_err() {
        // Another process unpacked it first; use theirs.
        let _ = std::fs::remove_dir_all(&tmp);
    }
    if !dir.join("config.json").is_file() {
        return Err(ChoreoError::Unpack {
            path: dir,
            source: std::io::Error::other("the unpacked model has no config.json"),
        });
    }
    Ok(dir)
}
