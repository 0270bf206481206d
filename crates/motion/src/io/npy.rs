//! NPY and NPZ: joint positions as a `[T, J, 3]` array (metres).
//!
//! `.npy` holds only the positions; on reading, 17 joints mean the H36M skeleton and any
//! other count a flat skeleton (every joint a child of joint 0), at [`DEFAULT_FPS`].
//! `.npz` holds `positions` (`[T, J, 3]` float32) plus `fps` (`[1]` float64), `parents`
//! (`[J]` int64, -1 for the root), `offsets` (`[J, 3]` float32) and `joint_names` (UTF-8
//! bytes, names separated by `\n`; in Python `bytes(z["joint_names"]).decode().split("\n")`).
//! Every array but `positions` is optional on reading.

use std::io::{Read, Seek, Write};
use std::path::Path;

use npyz::WriterBuilder;

use crate::{Fps, Joint, Motion, MotionError, Skeleton};

/// Frame rate assumed for arrays that do not store one (the canonical 24 fps).
pub const DEFAULT_FPS: f64 = 24.0;

fn format_err(path: &Path, message: impl Into<String>) -> MotionError {
    MotionError::Format {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// An array's shape and values.
type Shaped = (Vec<u64>, Vec<f64>);

/// Reads a float array (float32 or float64) and its shape.
fn read_floats<R: Read>(
    path: &Path,
    name: &str,
    file: npyz::NpyFile<R>,
) -> Result<Shaped, MotionError> {
    let shape = file.shape().to_vec();
    let values = match file.try_data::<f32>() {
        Ok(r) => r
            .map(|v| v.map(f64::from))
            .collect::<std::io::Result<Vec<f64>>>()
            .map_err(|e| format_err(path, format!("{name}: {e}")))?,
        Err(file) => file
            .into_vec::<f64>()
            .map_err(|e| format_err(path, format!("{name}: expected float32 or float64 ({e})")))?,
    };
    Ok((shape, values))
}

fn positions_from(
    path: &Path,
    shape: &[u64],
    values: Vec<f64>,
) -> Result<(usize, Vec<[f32; 3]>), MotionError> {
    let &[t, j, 3] = shape else {
        return Err(format_err(
            path,
            format!("positions have shape {shape:?}, expected [T, J, 3]"),
        ));
    };
    if t == 0 || j == 0 {
        return Err(format_err(
            path,
            format!("positions have shape {shape:?}: no frames or joints"),
        ));
    }
    let positions = values
        .chunks_exact(3)
        .map(|c| [c[0] as f32, c[1] as f32, c[2] as f32])
        .collect();
    usize::try_from(j)
        .map(|j| (j, positions))
        .map_err(|_| format_err(path, "too many joints"))
}

/// A skeleton for bare positions: H36M for 17 joints, else every joint a child of joint 0
/// with its first-frame offset.
fn default_skeleton(joints: usize, first: &[[f32; 3]]) -> Result<Skeleton, MotionError> {
    if joints == crate::h36m::NUM_JOINTS {
        return Ok(Skeleton::h36m());
    }
    let root = first.first().copied().unwrap_or([0.0; 3]);
    Skeleton::new(
        (0..joints)
            .map(|j| {
                let p = first.get(j).copied().unwrap_or([0.0; 3]);
                Joint {
                    name: format!("joint{j}"),
                    parent: (j > 0).then_some(0),
                    offset: if j == 0 {
                        p
                    } else {
                        [p[0] - root[0], p[1] - root[1], p[2] - root[2]]
                    },
                }
            })
            .collect(),
    )
}

/// Reads a `.npy` `[T, J, 3]` array.
pub fn read_npy(path: &Path) -> Result<Motion, MotionError> {
    let f = std::fs::File::open(path).map_err(|source| MotionError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let npy = npyz::NpyFile::new(std::io::BufReader::new(f))
        .map_err(|e| format_err(path, format!("not an NPY file: {e}")))?;
    let (shape, values) = read_floats(path, "array", npy)?;
    let (j, positions) = positions_from(path, &shape, values)?;
    let skeleton = default_skeleton(j, &positions)?;
    Motion::new(Fps::new(DEFAULT_FPS)?, skeleton, positions)
}

/// Reads a `.npz` archive as written by [`write_npz`] (only `positions` is required).
pub fn read_npz(path: &Path) -> Result<Motion, MotionError> {
    let mut npz = npyz::npz::NpzArchive::open(path)
        .map_err(|e| format_err(path, format!("not an NPZ archive: {e}")))?;
    let mut array = |name: &str| -> Result<Option<Shaped>, MotionError> {
        match npz.by_name(name) {
            Ok(Some(f)) => read_floats(path, name, f).map(Some),
            Ok(None) => Ok(None),
            Err(e) => Err(format_err(path, format!("{name}: {e}"))),
        }
    };
    let (shape, values) =
        array("positions")?.ok_or_else(|| format_err(path, "no `positions` array"))?;
    let (j, positions) = positions_from(path, &shape, values)?;
    let fps = match array("fps")? {
        Some((_, v)) => *v
            .first()
            .ok_or_else(|| format_err(path, "empty `fps` array"))?,
        None => DEFAULT_FPS,
    };
    let offsets = array("offsets")?;
    let parents: Option<Vec<i64>> = match npz.by_name("parents") {
        Ok(Some(f)) => Some(
            f.into_vec::<i64>()
                .map_err(|e| format_err(path, format!("parents: expected int64 ({e})")))?,
        ),
        Ok(None) => None,
        Err(e) => return Err(format_err(path, format!("parents: {e}"))),
    };
    let names: Option<String> = match npz.by_name("joint_names") {
        Ok(Some(f)) => {
            let bytes = f
                .into_vec::<u8>()
                .map_err(|e| format_err(path, format!("joint_names: expected uint8 ({e})")))?;
            Some(String::from_utf8(bytes).map_err(|_| format_err(path, "joint_names: not UTF-8"))?)
        }
        Ok(None) => None,
        Err(e) => return Err(format_err(path, format!("joint_names: {e}"))),
    };
    let skeleton = match parents {
        None => default_skeleton(j, &positions)?,
        Some(parents) => {
            if parents.len() != j {
                return Err(format_err(
                    path,
                    format!("{} parents for {j} joints", parents.len()),
                ));
            }
            let names: Vec<String> = match &names {
                Some(n) => n.split('\n').map(str::to_string).collect(),
                None => (0..j).map(|i| format!("joint{i}")).collect(),
            };
            if names.len() != j {
                return Err(format_err(
                    path,
                    format!("{} joint names for {j} joints", names.len()),
                ));
            }
            let offsets = match offsets {
                Some((s, v)) if s == [j as u64, 3] => v,
                Some((s, _)) => {
                    return Err(format_err(
                        path,
                        format!("offsets have shape {s:?}, expected [{j}, 3]"),
                    ));
                }
                None => vec![0.0; j * 3],
            };
            let joints = names
                .into_iter()
                .zip(parents)
                .zip(offsets.chunks_exact(3))
                .map(|((name, p), o)| Joint {
                    name,
                    parent: usize::try_from(p).ok(),
                    offset: [o[0] as f32, o[1] as f32, o[2] as f32],
                })
                .collect();
            Skeleton::new(joints)?
        }
    };
    Motion::new(Fps::new(fps)?, skeleton, positions)
}

fn flat_positions(motion: &Motion) -> Vec<f32> {
    motion.positions().iter().flatten().copied().collect()
}

fn shape(motion: &Motion) -> [u64; 3] {
    [motion.num_frames() as u64, motion.num_joints() as u64, 3]
}

/// Writes the positions as one `[T, J, 3]` float32 `.npy` array.
pub fn write_npy<W: Write>(w: &mut W, motion: &Motion) -> std::io::Result<()> {
    let mut out = npyz::WriteOptions::new()
        .default_dtype()
        .shape(&shape(motion))
        .writer(w)
        .begin_nd()?;
    out.extend(flat_positions(motion))?;
    out.finish()
}

/// Writes positions and skeleton as a `.npz` archive (see the module docs for the arrays).
pub fn write_npz<W: Write + Seek>(w: &mut W, motion: &Motion) -> std::io::Result<()> {
    let mut npz = npyz::npz::NpzWriter::new(w);
    // A fixed entry time (the zip epoch, 1980-01-01) instead of the clock's: the same dance
    // gives the same bytes, as every other output format does.
    let opts = || {
        zip::write::FileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated)
            .last_modified_time(zip::DateTime::default())
    };
    let sk = motion.skeleton();
    {
        let mut a = npz
            .array::<f32>("positions", opts())?
            .default_dtype()
            .shape(&shape(motion))
            .begin_nd()?;
        a.extend(flat_positions(motion))?;
        a.finish()?;
    }
    {
        let mut a = npz
            .array::<f64>("fps", opts())?
            .default_dtype()
            .shape(&[1])
            .begin_nd()?;
        a.push(&motion.fps().get())?;
        a.finish()?;
    }
    {
        let parents: Vec<i64> = sk
            .joints()
            .iter()
            .map(|j| j.parent.map_or(-1, |p| p as i64))
            .collect();
        let mut a = npz
            .array::<i64>("parents", opts())?
            .default_dtype()
            .shape(&[parents.len() as u64])
            .begin_nd()?;
        a.extend(parents)?;
        a.finish()?;
    }
    {
        let offsets: Vec<f32> = sk.joints().iter().flat_map(|j| j.offset).collect();
        let mut a = npz
            .array::<f32>("offsets", opts())?
            .default_dtype()
            .shape(&[sk.len() as u64, 3])
            .begin_nd()?;
        a.extend(offsets)?;
        a.finish()?;
    }
    {
        let names: Vec<u8> = sk
            .joints()
            .iter()
            .map(|j| j.name.as_str())
            .collect::<Vec<_>>()
            .join("\n")
            .into_bytes();
        let mut a = npz
            .array::<u8>("joint_names", opts())?
            .default_dtype()
            .shape(&[names.len() as u64])
            .begin_nd()?;
        a.extend(names)?;
        a.finish()?;
    }
    npz.zip_writer().finish()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_float64_npy_and_gives_bare_arrays_a_skeleton() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.npy");
        let values: Vec<f64> = (0..2 * 5 * 3).map(|i| i as f64 * 0.1).collect();
        let mut f = std::fs::File::create(&p).unwrap();
        let mut w = npyz::WriteOptions::new()
            .default_dtype()
            .shape(&[2, 5, 3])
            .writer(&mut f)
            .begin_nd()
            .unwrap();
        w.extend(values.iter().copied()).unwrap();
        w.finish().unwrap();
        let m = read_npy(&p).unwrap();
        assert_eq!((m.num_frames(), m.num_joints()), (2, 5));
        assert_eq!(m.fps().get(), DEFAULT_FPS);
        assert_eq!(m.skeleton().parent(4), Some(0));
        assert!((m.frame(1)[4][2] - 2.9).abs() < 1e-6);
    }

    #[test]
    fn wrong_shapes_and_garbage_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.npy");
        let mut f = std::fs::File::create(&p).unwrap();
        let mut w = npyz::WriteOptions::new()
            .default_dtype()
            .shape(&[4, 2])
            .writer(&mut f)
            .begin_nd()
            .unwrap();
        w.extend([0f32; 8]).unwrap();
        w.finish().unwrap();
        let e = read_npy(&p).unwrap_err().to_string();
        assert!(e.contains("[T, J, 3]"), "{e}");
        std::fs::write(&p, b"not numpy").unwrap();
        assert!(read_npy(&p).is_err());
        let z = dir.path().join("m.npz");
        std::fs::write(&z, b"PK garbage").unwrap();
        assert!(read_npz(&z).is_err());
    }
}
