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

/// Distances between where another program puts joints and where choreo's NPZ has them.
#[derive(Debug, Default)]
pub struct Gaps {
    sum: f64,
    /// The largest distance (metres).
    pub worst: f64,
    /// Points compared.
    pub n: usize,
}

impl Gaps {
    /// Adds the distance from `theirs` to choreo's `ours`.
    pub fn add(&mut self, theirs: [f64; 3], ours: [f32; 3]) {
        let e = (0..3)
            .map(|k| (theirs[k] - f64::from(ours[k])).powi(2))
            .sum::<f64>()
            .sqrt();
        self.sum += e;
        self.worst = self.worst.max(e);
        self.n += 1;
    }

    /// The mean distance (metres).
    pub fn mean(&self) -> f64 {
        self.sum / self.n.max(1) as f64
    }

    /// Logs the gaps, then fails unless the mean and the largest are below the limits (metres).
    pub fn assert_below(&self, what: &str, mean: f64, worst: f64) {
        eprintln!(
            "{what}: mean {:.4} mm, max {:.4} mm over {} points",
            self.mean() * 1e3,
            self.worst * 1e3,
            self.n
        );
        assert!(
            self.mean() < mean && self.worst < worst,
            "{what}: mean {} m, max {} m",
            self.mean(),
            self.worst
        );
    }
}
