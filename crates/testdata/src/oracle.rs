//! The one way tests and developer tools run a Python oracle of `tools/oracles/`.
//!
//! The oracles are independent reference implementations (librosa, mir_eval, numpy, scipy) that
//! choreo's results are compared against; they are never part of the product. `scripts/test`
//! installs their requirements (`pip install -r tools/oracles/requirements.txt`).
//!
//! ```no_run
//! let json = choreo_testdata::oracle::run("bvh_fk.py", &["01_01.bvh", "0"])?;
//! # Ok::<(), choreo_testdata::oracle::OracleError>(())
//! ```

use std::ffi::OsStr;
use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, ExitStatus, Stdio};

/// The interpreter the oracles run under.
const PYTHON: &str = "python3";

/// Why an oracle gave no answer. Every variant names the script.
#[derive(Debug, thiserror::Error)]
pub enum OracleError {
    /// `tools/oracles/<script>` does not exist (not run from a source checkout, or a typo).
    #[error("oracle {} not found (the oracles live in tools/oracles of the choreo checkout)", script.display())]
    NotFound { script: PathBuf },
    /// `python3` could not be started or fed.
    #[error("cannot run {PYTHON} {}: {source}", script.display())]
    Spawn {
        script: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The script exited with an error; `stderr` is what it printed.
    #[error(
        "oracle {} failed ({status}; pip install -r tools/oracles/requirements.txt):\n{stderr}",
        script.display()
    )]
    Failed {
        script: PathBuf,
        status: ExitStatus,
        stderr: String,
    },
    /// The script's standard output is not UTF-8 text.
    #[error("oracle {}: output is not UTF-8", script.display())]
    NotText { script: PathBuf },
}

/// The folder of the oracles: `tools/oracles` at the workspace root.
pub fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tools/oracles")
}

/// Path of the oracle `script` (a file name in `tools/oracles`, e.g. `"audio_beats.py"`).
pub fn script(script: &str) -> Result<PathBuf, OracleError> {
    let path = dir().join(script);
    if path.is_file() {
        Ok(path)
    } else {
        Err(OracleError::NotFound { script: path })
    }
}

/// Held while an oracle runs (see [`run_with_stdin`]).
static ORACLE_LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Runs `python3 tools/oracles/<script> args...` and returns its standard output.
pub fn run<S: AsRef<OsStr>>(script: &str, args: &[S]) -> Result<String, OracleError> {
    run_with_stdin(script, args, &[])
}

/// [`run`] with `stdin` written to the script's standard input (then closed).
pub fn run_with_stdin<S: AsRef<OsStr>>(
    script_name: &str,
    args: &[S],
    stdin: &[u8],
) -> Result<String, OracleError> {
    let script = script(script_name)?;
    // One oracle at a time per test process: librosa's numba kernels compile into a shared
    // on-disk cache, and two interpreters filling an empty cache at once crash (SIGSEGV).
    // Test binaries run one after another, so this serialises every oracle of a test run.
    let _one_at_a_time = ORACLE_LOCK
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let spawn_err = |source| OracleError::Spawn {
        script: script.clone(),
        source,
    };
    let mut child = Command::new(PYTHON)
        .arg(&script)
        .args(args)
        // Without input the script gets no stdin at all, as under `Command::output`.
        .stdin(if stdin.is_empty() {
            Stdio::null()
        } else {
            Stdio::piped()
        })
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(spawn_err)?;
    let pipe = child.stdin.take();
    // Feed stdin from another thread while this one drains stdout: a script that prints before
    // it has read all its input must not deadlock on a full pipe. Dropping the handle closes the
    // pipe, so the script sees end of input.
    let out = std::thread::scope(|scope| {
        let feeder = scope.spawn(move || match pipe {
            Some(mut pipe) => pipe.write_all(stdin),
            None => Ok(()),
        });
        let out = child.wait_with_output();
        let fed = feeder
            .join()
            .unwrap_or_else(|_| Err(std::io::Error::other("stdin writer panicked")));
        out.and_then(|out| fed.map(|()| out))
    })
    .map_err(spawn_err)?;
    if !out.status.success() {
        return Err(OracleError::Failed {
            script,
            status: out.status,
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        });
    }
    String::from_utf8(out.stdout).map_err(|_| OracleError::NotText { script })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_script_is_named() {
        let err = run::<&str>("no_such_oracle.py", &[]).unwrap_err();
        assert!(matches!(err, OracleError::NotFound { .. }), "{err}");
        assert!(err.to_string().contains("no_such_oracle.py"), "{err}");
    }

    #[test]
    fn runs_a_real_oracle_and_reports_its_failure() {
        // audio_mir_eval.py reads JSON cases from stdin and prints one F-measure per case.
        let out = run_with_stdin::<&str>(
            "audio_mir_eval.py",
            &[],
            br#"[{"reference": [1.0, 2.0], "estimated": [1.0, 2.0], "window": 0.07}]"#,
        )
        .unwrap();
        assert!(out.contains("1.0"), "{out}");
        let err = run_with_stdin::<&str>("audio_mir_eval.py", &[], b"not json").unwrap_err();
        let OracleError::Failed { stderr, .. } = &err else {
            panic!("expected a failure, got {err}");
        };
        assert!(!stderr.is_empty(), "{err}");
    }
}
