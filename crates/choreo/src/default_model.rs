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
    unpack_into(&std::env::temp_dir(), hash)
}

/// The embedded model unpacked into `root/choreo-default-model-HASH` unless already there.
fn unpack_into(root: &std::path::Path, hash: u64) -> Result<PathBuf, ChoreoError> {
    let dir = root.join(format!("choreo-default-model-{hash:016x}"));
    if dir.join("config.json").is_file() {
        return Ok(dir);
    }
    // A fresh name per call: threads of one process (a server, a test binary) may unpack at
    // the same time, and must not write into each other's folder.
    let staging = tempfile::Builder::new()
        .prefix(&format!("choreo-default-model-{hash:016x}.tmp-"))
        .tempdir_in(root)
        .map_err(|source| ChoreoError::Unpack {
            path: root.to_path_buf(),
            source,
        })?;
    for (name, bytes) in EMBEDDED {
        std::fs::write(staging.path().join(name), bytes).map_err(|source| ChoreoError::Unpack {
            path: staging.path().to_path_buf(),
            source,
        })?;
    }
    // On failure another thread or process unpacked it first: use theirs (the staging folder
    // is removed when dropped).
    if std::fs::rename(staging.path(), &dir).is_ok() {
        let _ = staging.keep();
    }
    if !dir.join("config.json").is_file() {
        return Err(ChoreoError::Unpack {
            path: dir,
            source: std::io::Error::other("the unpacked model has no config.json"),
        });
    }
    Ok(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threads_unpacking_at_once_all_get_the_whole_model() {
        let root = tempfile::tempdir().unwrap();
        let dirs: Vec<PathBuf> = std::thread::scope(|s| {
            let workers: Vec<_> = (0..8)
                .map(|_| s.spawn(|| unpack_into(root.path(), 7).unwrap()))
                .collect();
            workers.into_iter().map(|w| w.join().unwrap()).collect()
        });
        assert!(dirs.iter().all(|d| d == &dirs[0]));
        for (name, bytes) in EMBEDDED {
            assert_eq!(std::fs::read(dirs[0].join(name)).unwrap(), bytes, "{name}");
        }
        // Nothing but the model's folder is left behind.
        assert_eq!(std::fs::read_dir(root.path()).unwrap().count(), 1);
    }
}
