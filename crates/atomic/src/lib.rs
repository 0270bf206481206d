//! Atomic file writes: a reader never sees a half-written output, and a failed write leaves the
//! previous file untouched (user data is never lost or overwritten by a partial result).
//!
//! The bytes go to a temporary file in the destination's own folder (so the final rename stays
//! on one filesystem and is atomic), are synced to disk, and the file is renamed over the target.
//! On any error the temporary file is removed.
//!
//! ```
//! let dir = tempfile::tempdir().unwrap();
//! let out = dir.path().join("dance.json");
//! choreo_atomic::write(&out, b"{}").unwrap();
//! assert_eq!(std::fs::read(&out).unwrap(), b"{}");
//! ```

#![forbid(unsafe_code)]

use std::fs::File;
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Writes through `fill` into a temporary sibling of `path`, syncs, then renames it over `path`.
pub fn write_with(path: &Path, fill: impl FnOnce(&mut File) -> io::Result<()>) -> io::Result<()> {
    commit_all(vec![stage(path, fill)?]).map_err(|(_, e)| e)
}

/// A temporary file in `path`'s folder (so the final rename is atomic), with the mode the
/// output should end up with. Its name, `.choreo-<pid>-XXXXXX<suffix>`, says which process
/// made it: temporaries left by a killed run are swept by the next one ([`sweep_stale`]), and
/// those of this process are removed on SIGINT/SIGTERM ([`remove_temporaries`]).
pub fn temp_beside(path: &Path, suffix: &str) -> io::Result<tempfile::NamedTempFile> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if path.file_name().is_none() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            "the output path names no file",
        ));
    }
    sweep_stale_once(dir);
    let prefix = format!("{PREFIX}{}-", std::process::id());
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(suffix);
    // A temporary file is private (0600); the output should get the mode a plain `File::create`
    // gives (0666 less the umask), or keep the mode of the file it replaces.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let tmp = builder.tempfile_in(dir)?;
    if let Ok(old) = std::fs::metadata(path) {
        tmp.as_file().set_permissions(old.permissions())?;
    }
    if let Ok(mut live) = LIVE.lock() {
        live.push(tmp.path().to_path_buf());
    }
    Ok(tmp)
}

const PREFIX: &str = ".choreo-";

/// Every temporary this process made (persisted or dropped ones are simply gone by now).
static LIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// Removes this process's temporaries: called from a SIGINT/SIGTERM handler just before exit,
/// when no destructor will run.
pub fn remove_temporaries() {
    let live = match LIVE.lock() {
        Ok(l) => l.clone(),
        Err(poisoned) => poisoned.into_inner().clone(),
    };
    for p in live {
        let _ = std::fs::remove_file(p);
    }
}

/// Folders already swept by this process: a run that writes many files into one folder (a
/// corpus, a music cache) lists it once, not once per file.
static SWEPT: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// [`sweep_stale`] the first time this process writes into `dir`.
fn sweep_stale_once(dir: &Path) {
    let first = match SWEPT.lock() {
        Ok(mut swept) if !swept.iter().any(|d| d == dir) => {
            swept.push(dir.to_path_buf());
            true
        }
        Ok(_) => false,
        Err(_) => true,
    };
    if first {
        sweep_stale(dir);
    }
}

/// Removes `.choreo-<pid>-*` files in `dir` whose process no longer runs (a SIGKILL leaves
/// them). Only our own naming is touched, and only where the process is known to be gone.
pub fn sweep_stale(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(pid) = name
            .to_str()
            .and_then(|n| n.strip_prefix(PREFIX))
            .and_then(|rest| rest.split_once('-'))
            .and_then(|(pid, _)| pid.parse::<u32>().ok())
        else {
            continue;
        };
        if pid != std::process::id()
            && !process_runs(pid)
            && entry.file_type().is_ok_and(|t| t.is_file())
        {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// Whether process `pid` runs. Where that cannot be told (no `/proc`), assume it does, so
/// nothing of a live writer is ever removed.
fn process_runs(pid: u32) -> bool {
    let proc = Path::new("/proc");
    !proc.join("self").exists() || proc.join(pid.to_string()).exists()
}

/// A finished, synced temporary file waiting to be renamed over its target by [`commit_all`].
/// Dropping it deletes the temporary and leaves the target as it was.
pub struct Staged {
    tmp: tempfile::NamedTempFile,
    path: PathBuf,
}

/// Like [`write_with`], but stops before the rename: the output of a multi-file result is
/// staged file by file, and only when every file is complete are they all put in place.
pub fn stage(path: &Path, fill: impl FnOnce(&mut File) -> io::Result<()>) -> io::Result<Staged> {
    let mut tmp = temp_beside(path, ".tmp")?;
    fill(tmp.as_file_mut())?;
    tmp.as_file_mut().sync_all()?;
    Ok(Staged {
        tmp,
        path: path.to_path_buf(),
    })
}

/// Renames every staged file over its target. Writing is where a full disk or a bad path
/// fails, and that happened before this (every temporary is already complete), so a set of
/// outputs is replaced together or, when staging failed, not at all.
/// A failure names the file that could not be put in place.
pub fn commit_all(staged: Vec<Staged>) -> Result<(), (PathBuf, io::Error)> {
    for s in staged {
        let path = s.path;
        // On failure `persist` hands the temporary back, and dropping it deletes it.
        if let Err(e) = s.tmp.persist(&path) {
            return Err((path, e.error));
        }
    }
    Ok(())
}

/// Writes `bytes` to `path` atomically (see [`write_with`]).
pub fn write(path: &Path, bytes: &[u8]) -> io::Result<()> {
    write_with(path, |f| f.write_all(bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_fill_keeps_the_old_file_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out.bvh");
        write(&out, b"old").unwrap();
        let err = write_with(&out, |f| {
            f.write_all(b"partial")?;
            Err(io::Error::other("disk full"))
        })
        .unwrap_err();
        assert_eq!(err.to_string(), "disk full");
        assert_eq!(std::fs::read(&out).unwrap(), b"old");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1, "temporary file left behind");
    }

    #[test]
    fn a_set_of_files_is_replaced_only_when_every_one_was_written() {
        let dir = tempfile::tempdir().unwrap();
        let paths: Vec<_> = (0..3)
            .map(|i| dir.path().join(format!("d_{i}.bvh")))
            .collect();
        for p in &paths {
            write(p, b"old").unwrap();
        }
        // The third file fails to write (a full disk): the other two stay old.
        let staged: io::Result<Vec<Staged>> = paths
            .iter()
            .enumerate()
            .map(|(i, p)| {
                stage(p, |f| {
                    f.write_all(b"new")?;
                    if i == 2 {
                        Err(io::Error::other("disk full"))
                    } else {
                        Ok(())
                    }
                })
            })
            .collect();
        assert!(staged.is_err());
        for p in &paths {
            assert_eq!(std::fs::read(p).unwrap(), b"old");
        }
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            3,
            "temporaries left"
        );
        let staged: Vec<Staged> = paths
            .iter()
            .map(|p| stage(p, |f| f.write_all(b"new")).unwrap())
            .collect();
        assert_eq!(
            std::fs::read(&paths[0]).unwrap(),
            b"old",
            "nothing moves before commit"
        );
        commit_all(staged).unwrap();
        for p in &paths {
            assert_eq!(std::fs::read(p).unwrap(), b"new");
        }
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 3);
    }

    #[test]
    fn temporaries_of_dead_processes_are_swept_and_live_ones_kept() {
        let dir = tempfile::tempdir().unwrap();
        // PID 4194304 is above Linux's largest (2^22), so no process has it.
        let dead = dir.path().join(".choreo-4194304-abc123.tmp");
        let mine = dir
            .path()
            .join(format!(".choreo-{}-abc123.tmp", std::process::id()));
        let users = dir.path().join(".choreo-notes.tmp");
        for p in [&dead, &mine, &users] {
            std::fs::write(p, b"x").unwrap();
        }
        write(&dir.path().join("out.bvh"), b"new").unwrap();
        assert_eq!(dead.exists(), !Path::new("/proc/self").exists());
        assert!(mine.exists() && users.exists());
        // This process's own temporaries go when it is interrupted.
        let tmp = temp_beside(&dir.path().join("song.mp4"), ".mp4").unwrap();
        let path = tmp.path().to_path_buf();
        std::mem::forget(tmp);
        remove_temporaries();
        assert!(!path.exists());
    }

    #[test]
    fn replaces_an_existing_file() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("report.md");
        write(&out, b"one").unwrap();
        write(&out, b"two").unwrap();
        assert_eq!(std::fs::read(&out).unwrap(), b"two");
    }

    #[cfg(unix)]
    #[test]
    fn outputs_get_ordinary_permissions_and_replacements_keep_theirs() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("dance.bvh");
        write(&out, b"one").unwrap();
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        // The same mode as a file made by `File::create` (0666 less this process's umask).
        let plain = dir.path().join("plain");
        File::create(&plain).unwrap();
        assert_eq!(mode(&out), mode(&plain));
        std::fs::set_permissions(&out, std::fs::Permissions::from_mode(0o640)).unwrap();
        write(&out, b"two").unwrap();
        assert_eq!(mode(&out), 0o640);
    }

    #[test]
    fn missing_folder_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        assert!(write(&dir.path().join("no/such/dir/x.npz"), b"x").is_err());
    }
}
