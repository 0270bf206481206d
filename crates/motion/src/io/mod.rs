//! Motion file formats, chosen by extension in one place ([`read`], [`write`]).
//!
//! | extension | read | write |
//! |---|---|---|
//! | `.bvh` | any hierarchy, FK to joint positions ([`bvh`]) | canonical skeleton with solved rotations ([`bvh_write`]) |
//! | `.txt`, `.json` with a `"Frames"` array | DeepMimic humanoid clips ([`deepmimic`]) | — |
//! | `.json` | choreo JSON ([`json`]) | choreo JSON |
//! | `.npy` | `[T, J, 3]` float32/float64 ([`npy`]) | `[T, J, 3]` float32 |
//! | `.npz` | `positions` `[T, J, 3]` plus optional skeleton arrays | the same |
//! | `.glb` | — | glTF 2.0 binary: the rig as skinned nodes with a simple body, one animation ([`glb`]) |
//! | `.vrma` | — | VRM Animation: the H36M joints as VRM humanoid bones, T-pose rest ([`vrma`]) |
//! | `.vmd` | — | MikuMikuDance motion: MMD's standard bones at 30 fps, A-pose rest, leg IK off ([`vmd`]) |
//!
//! Every writer is atomic: it writes a temporary file in the destination folder and renames it
//! over the destination, so a crash never leaves a half-written motion file.

pub mod bvh;
pub mod bvh_write;
pub mod deepmimic;
pub mod glb;
pub mod json;
pub mod npy;
pub mod rig;
pub mod vmd;
pub mod vrma;

use std::io::Write;
use std::path::Path;

use crate::{Motion, MotionError};

/// Largest motion file read (text formats are read whole): 1 GiB.
const MAX_FILE_BYTES: u64 = 1 << 30;

fn extension(path: &Path) -> String {
    path.extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase()
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> MotionError + '_ {
    move |source| MotionError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Reads a text file whole, refusing files over 1 GiB.
fn read_text(path: &Path) -> Result<String, MotionError> {
    let meta = std::fs::metadata(path).map_err(io_err(path))?;
    if meta.len() > MAX_FILE_BYTES {
        return Err(MotionError::Format {
            path: path.to_path_buf(),
            message: format!("{} bytes is larger than the 1 GiB limit", meta.len()),
        });
    }
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    String::from_utf8(bytes).map_err(|e| MotionError::Format {
        path: path.to_path_buf(),
        message: format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
    })
}

/// Reads a motion file; the format comes from the extension (see the module table).
pub fn read(path: &Path) -> Result<Motion, MotionError> {
    match extension(path).as_str() {
        "bvh" => {
            let text = read_text(path)?;
            let parsed = bvh::parse(&text).map_err(|source| MotionError::Bvh {
                path: path.to_path_buf(),
                source,
            })?;
            parsed.to_motion()
        }
        ext @ ("txt" | "json") => {
            let text = read_text(path)?;
            if deepmimic::looks_like_deepmimic(&text) {
                deepmimic::parse(&text).map_err(|message| MotionError::Format {
                    path: path.to_path_buf(),
                    message,
                })
            } else if ext == "json" {
                json::from_str(&text).map_err(|message| MotionError::Format {
                    path: path.to_path_buf(),
                    message,
                })
            } else {
                Err(MotionError::UnsupportedFormat {
                    path: path.to_path_buf(),
                })
            }
        }
        "npy" => npy::read_npy(path),
        "npz" => npy::read_npz(path),
        _ => Err(MotionError::UnsupportedFormat {
            path: path.to_path_buf(),
        }),
    }
}

/// Choices a writer offers beyond the format.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WriteOptions {
    /// How a BVH names its joints (choreo's or Mixamo's); other formats ignore it.
    pub bvh_names: bvh_write::BoneNames,
}

/// Writes a motion file atomically; the format comes from the extension (`.bvh`, `.json`,
/// `.npy`, `.npz`, `.glb`, `.vrma`, `.vmd`).
pub fn write(path: &Path, motion: &Motion) -> Result<(), MotionError> {
    choreo_atomic::commit_all(vec![stage(path, motion)?]).map_err(|(_, e)| io_err(path)(e))
}

/// Writes `motion` to a finished temporary file beside `path` without replacing `path` yet:
/// a set of outputs is staged one by one and put in place with [`choreo_atomic::commit_all`],
/// so a failure half-way leaves every old file as it was.
pub fn stage(path: &Path, motion: &Motion) -> Result<choreo_atomic::Staged, MotionError> {
    stage_with(path, motion, &WriteOptions::default())
}

/// [`stage`] with the writer's options.
pub fn stage_with(
    path: &Path,
    motion: &Motion,
    options: &WriteOptions,
) -> Result<choreo_atomic::Staged, MotionError> {
    let bytes = to_bytes(path, motion, options)?;
    choreo_atomic::stage(path, |f: &mut std::fs::File| f.write_all(&bytes)).map_err(io_err(path))
}

/// The bytes of the file [`stage_with`] would write to `path` (the format from its extension,
/// a glTF's or VMD's inner name from its stem), kept in memory: what a server sends.
pub fn to_bytes(
    path: &Path,
    motion: &Motion,
    options: &WriteOptions,
) -> Result<Vec<u8>, MotionError> {
    let name = || {
        path.file_stem()
            .map_or("dance".into(), |s| s.to_string_lossy().into_owned())
    };
    let written = |fill: &dyn Fn(&mut std::io::Cursor<Vec<u8>>) -> std::io::Result<()>| {
        let mut out = std::io::Cursor::new(Vec::new());
        fill(&mut out).map_err(io_err(path))?;
        Ok(out.into_inner())
    };
    match extension(path).as_str() {
        "bvh" => Ok(bvh_write::to_string_named(motion, options.bvh_names)?.into_bytes()),
        "json" => json::to_string(motion)
            .map(String::into_bytes)
            .map_err(|message| MotionError::Format {
                path: path.to_path_buf(),
                message,
            }),
        "glb" => glb::to_bytes(motion, &name()),
        "vrma" => vrma::to_bytes(motion, &name()),
        "vmd" => vmd::to_bytes(motion, &name()),
        "npy" => written(&|f| npy::write_npy(f, motion)),
        "npz" => written(&|f| npy::write_npz(f, motion)),
        _ => Err(MotionError::UnsupportedFormat {
            path: path.to_path_buf(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Fps, Skeleton};

    /// The H36M rest pose turning about y and rising: rigid, so every format must keep it.
    fn sample() -> Motion {
        let rest: Vec<[f32; 3]> = crate::h36m::REST_OFFSETS.to_vec();
        let mut positions = Vec::new();
        for t in 0..4 {
            let turn = glam::Quat::from_rotation_y(0.4 * t as f32);
            let mut acc: Vec<glam::Vec3> = Vec::new();
            for (j, o) in rest.iter().enumerate() {
                let base = crate::h36m::PARENTS[j].map_or(glam::Vec3::ZERO, |p: usize| acc[p]);
                acc.push(base + glam::Vec3::from_array(*o));
            }
            let lift = glam::Vec3::new(0.0, 0.01 * t as f32, 0.0);
            positions.extend(acc.iter().map(|p| (turn * *p + lift).to_array()));
        }
        Motion::new(Fps::new(24.0).unwrap(), Skeleton::h36m(), positions).unwrap()
    }

    #[test]
    fn every_writable_format_reads_back() {
        let dir = tempfile::tempdir().unwrap();
        let m = sample();
        for ext in ["json", "npy", "npz", "bvh"] {
            let p = dir.path().join(format!("m.{ext}"));
            write(&p, &m).unwrap();
            let back = read(&p).unwrap();
            assert_eq!(back.num_frames(), 4, "{ext}");
            assert!(back.skeleton().is_h36m(), "{ext}");
            let err = back
                .positions()
                .iter()
                .zip(m.positions())
                .map(|(a, b)| (0..3).map(|c| (a[c] - b[c]).abs()).fold(0.0, f32::max))
                .fold(0.0, f32::max);
            assert!(err < 1e-4, "{ext}: max error {err}");
        }
        // No temporary files are left behind.
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 4);
    }

    #[test]
    fn unknown_and_missing_files_are_errors() {
        assert!(matches!(
            read(Path::new("x.fbx")),
            Err(MotionError::UnsupportedFormat { .. })
        ));
        assert!(matches!(
            read(Path::new("/nonexistent/x.bvh")),
            Err(MotionError::Io { .. })
        ));
        assert!(write(Path::new("x.fbx"), &sample()).is_err());
    }
}
