//! Shared helpers of the CLI's end-to-end tests: running the real binary and reading what it
//! said.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository's root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The CC0 sample song.
pub fn sample_song() -> PathBuf {
    repo().join("assets/sample-song.flac")
}

/// `choreo ARGS` in `cwd`, with the embedded default model (a user's `CHOREO_MODEL` ignored).
pub fn choreo(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_choreo"))
        .args(args)
        .current_dir(cwd)
        .env_remove("CHOREO_MODEL")
        .env("RUST_BACKTRACE", "0")
        .output()
        .expect("choreo runs")
}

/// What a run printed, stdout then stderr.
pub fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// `choreo ARGS` in `cwd`, which must succeed (else the test fails with what it printed).
pub fn succeeds(args: &[&str], cwd: &Path) -> Output {
    let o = choreo(args, cwd);
    assert!(o.status.success(), "choreo {args:?}:\n{}", text(&o));
    o
}
