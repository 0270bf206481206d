//! What the file-based fuzz targets share: choreo's readers take paths (the format comes from
//! the extension), so each input is written to a scratch file of this process first.

use std::path::PathBuf;
use std::sync::OnceLock;

/// This process's scratch folder (removed when the fuzzer exits normally).
pub fn scratch() -> &'static tempfile::TempDir {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        // Prefer memory-backed storage: a fuzzer writes every input.
        let base = std::path::Path::new("/dev/shm");
        let made = if base.is_dir() {
            tempfile::Builder::new().prefix("choreo-fuzz-").tempdir_in(base)
        } else {
            tempfile::Builder::new().prefix("choreo-fuzz-").tempdir()
        };
        made.expect("a scratch folder for fuzz inputs")
    })
}

/// Splits an input into the extension its first byte picks and the file's bytes, and writes
/// them to `input.<ext>` in the scratch folder.
pub fn write_input(extensions: &[&str], data: &[u8]) -> Option<PathBuf> {
    let (&pick, bytes) = data.split_first()?;
    let ext = extensions[usize::from(pick) % extensions.len()];
    let path = scratch().path().join(format!("input.{ext}"));
    std::fs::write(&path, bytes).expect("the scratch folder is writable");
    Some(path)
}
