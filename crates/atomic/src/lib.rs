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
use std::path::Path;

/// Writes through `fill` into a temporary sibling of `path`, syncs, then renames it over `path`.
pub fn write_with(path: &Path, fill: impl FnOnce(&mut File) -> io::Result<()>) -> io::Result<()> {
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
    let mut builder = tempfile::Builder::new();
    builder.prefix(".choreo-").suffix(".tmp");
    // A temporary file is private (0600); the output should get the mode a plain `File::create`
    // gives (0666 less the umask), or keep the mode of the file it replaces.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let mut tmp = builder.tempfile_in(dir)?;
    if let Ok(old) = std::fs::metadata(path) {
        tmp.as_file().set_permissions(old.permissions())?;
    }
    fill(tmp.as_file_mut())?;
    tmp.as_file_mut().sync_all()?;
    // On failure `persist` hands the temporary file back; dropping it deletes it.
    tmp.persist(path).map_err(|e| e.error)?;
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
