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
type Shaped<T> = (Vec<u64>, Vec<T>);

/// The shape an NPY header declares, read without trusting it: `None` when the header is not
/// one we can read (npyz then reports why). npyz multiplies the shape unchecked, so a shape
/// like `(2**62, 2**62, 3)` must be refused before it gets there.
fn declared_shape(bytes: &[u8]) -> Option<Vec<u64>> {
    let rest = bytes.strip_prefix(b"\x93NUMPY")?;
    let (&major, rest) = rest.split_first()?;
    let (_minor, rest) = rest.split_first()?;
    let (len, rest) = if major == 1 {
        let (l, r) = rest.split_at_checked(2)?;
        (usize::from(u16::from_le_bytes([l[0], l[1]])), r)
    } else {
        let (l, r) = rest.split_at_checked(4)?;
        (
            usize::try_from(u32::from_le_bytes([l[0], l[1], l[2], l[3]])).ok()?,
            r,
        )
    };
    let header = std::str::from_utf8(rest.get(..len)?).ok()?;
    let after = &header[header.find("'shape'")? + "'shape'".len()..];
    let tuple = &after[after.find('(')? + 1..];
    let tuple = &tuple[..tuple.find(')')?];
    tuple
        .split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
        .map(|d| d.parse::<u64>().ok())
        .collect()
}

/// Opens one NPY array held in `bytes`, refusing a shape larger than `max_values` elements
/// or than the bytes could hold, before anything is allocated from it.
fn open_array<'a>(
    path: &Path,
    name: &str,
    bytes: &'a [u8],
    max_values: u64,
) -> Result<npyz::NpyFile<&'a [u8]>, MotionError> {
    if let Some(shape) = declared_shape(bytes) {
        choreo_limits::product_at_most(&format!("the shape of `{name}`"), &shape, max_values)
            .map_err(|e| format_err(path, e.to_string()))?;
    }
    let file = npyz::NpyFile::new(bytes)
        .map_err(|e| format_err(path, format!("`{name}` is not an NPY array: {e}")))?;
    let item = file.dtype().num_bytes().unwrap_or(1) as u64;
    if file.len().saturating_mul(item) > bytes.len() as u64 {
        return Err(format_err(
            path,
            format!(
                "`{name}` declares shape {:?} but holds only {} bytes (truncated?)",
                file.shape(),
                bytes.len()
            ),
        ));
    }
    Ok(file)
}

/// Reads a float array (float32 or float64) and its shape, converting each value.
fn read_floats<R: Read, T>(
    path: &Path,
    name: &str,
    file: npyz::NpyFile<R>,
    from_f32: fn(f32) -> T,
    from_f64: fn(f64) -> T,
) -> Result<Shaped<T>, MotionError> {
    let shape = file.shape().to_vec();
    let failed = |e: std::io::Error| format_err(path, format!("{name}: {e}"));
    let values = match file.try_data::<f32>() {
        Ok(r) => r
            .map(|v| v.map(from_f32))
            .collect::<std::io::Result<Vec<T>>>()
            .map_err(failed)?,
        Err(file) => file
            .data::<f64>()
            .map_err(|e| format_err(path, format!("{name}: expected float32 or float64 ({e})")))?
            .map(|v| v.map(from_f64))
            .collect::<std::io::Result<Vec<T>>>()
            .map_err(failed)?,
    };
    Ok((shape, values))
}

fn f32s<R: Read>(
    path: &Path,
    name: &str,
    file: npyz::NpyFile<R>,
) -> Result<Shaped<f32>, MotionError> {
    read_floats(path, name, file, |v| v, |v| v as f32)
}

/// Reads at most [`choreo_limits::MAX_ARCHIVE_MEMBER_BYTES`] from `reader` to its end (for a
/// zip member, reaching the end is what verifies its CRC).
fn read_capped(path: &Path, name: &str, reader: impl Read) -> Result<Vec<u8>, MotionError> {
    let cap = choreo_limits::MAX_ARCHIVE_MEMBER_BYTES;
    let mut bytes = Vec::new();
    reader.take(cap + 1).read_to_end(&mut bytes).map_err(|e| {
        // The zip crate reports a CRC mismatch as an untyped "Invalid checksum".
        let why = if e.to_string().contains("checksum") {
            "its CRC does not match: the archive is damaged".to_string()
        } else {
            e.to_string()
        };
        format_err(path, format!("`{name}`: {why}"))
    })?;
    if bytes.len() as u64 > cap {
        return Err(format_err(
            path,
            format!("`{name}` holds more than the limit of {cap} bytes"),
        ));
    }
    Ok(bytes)
}

fn positions_from(
    path: &Path,
    shape: &[u64],
    values: Vec<f32>,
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
    choreo_limits::at_most("the joint count", j, choreo_limits::MAX_JOINTS as u64)
        .map_err(|e| format_err(path, e.to_string()))?;
    if Some(values.len() as u64) != t.checked_mul(j * 3) {
        return Err(format_err(
            path,
            format!("positions have shape {shape:?} but {} values", values.len()),
        ));
    }
    let positions = values.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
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
    let bytes = read_capped(path, "array", f)?;
    let npy = open_array(path, "array", &bytes, choreo_limits::MAX_MOTION_VALUES)?;
    let (shape, values) = f32s(path, "array", npy)?;
    let (j, positions) = positions_from(path, &shape, values)?;
    let skeleton = default_skeleton(j, &positions)?;
    Motion::new(Fps::new(DEFAULT_FPS)?, skeleton, positions)
}

/// Reads a `.npz` archive as written by [`write_npz`] (only `positions` is required).
/// Every member is read whole, bounded and CRC-checked before it is parsed.
pub fn read_npz(path: &Path) -> Result<Motion, MotionError> {
    let f = std::fs::File::open(path).map_err(|source| MotionError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut zip = zip::ZipArchive::new(std::io::BufReader::new(f))
        .map_err(|e| format_err(path, format!("not an NPZ archive: {e}")))?;
    let mut member = |name: &str| -> Result<Option<Vec<u8>>, MotionError> {
        let file_name = format!("{name}.npy");
        match zip.by_name(&file_name) {
            Ok(m) => {
                let cap = choreo_limits::MAX_ARCHIVE_MEMBER_BYTES;
                if m.size() > cap {
                    return Err(format_err(
                        path,
                        format!(
                            "`{name}` unpacks to {} bytes, more than the limit of {cap}",
                            m.size()
                        ),
                    ));
                }
                read_capped(path, name, m).map(Some)
            }
            Err(zip::result::ZipError::FileNotFound) => Ok(None),
            Err(e) => Err(format_err(path, format!("`{name}`: {e}"))),
        }
    };
    let max = choreo_limits::MAX_MOTION_VALUES;
    let bytes = member("positions")?.ok_or_else(|| format_err(path, "no `positions` array"))?;
    let (shape, values) = f32s(
        path,
        "positions",
        open_array(path, "positions", &bytes, max)?,
    )?;
    drop(bytes);
    let (j, positions) = positions_from(path, &shape, values)?;
    let joints_max = choreo_limits::MAX_JOINTS as u64 * 3;
    let fps = match member("fps")? {
        Some(b) => {
            let file = open_array(path, "fps", &b, 16)?;
            let (_, v) = read_floats(path, "fps", file, f64::from, |v| v)?;
            *v.first()
                .ok_or_else(|| format_err(path, "empty `fps` array"))?
        }
        None => DEFAULT_FPS,
    };
    let offsets = match member("offsets")? {
        Some(b) => Some(f32s(
            path,
            "offsets",
            open_array(path, "offsets", &b, joints_max)?,
        )?),
        None => None,
    };
    let parents: Option<Vec<i64>> = match member("parents")? {
        Some(b) => Some(
            open_array(path, "parents", &b, joints_max)?
                .into_vec::<i64>()
                .map_err(|e| format_err(path, format!("parents: expected int64 ({e})")))?,
        ),
        None => None,
    };
    let names: Option<String> = match member("joint_names")? {
        Some(b) => {
            let bytes = open_array(path, "joint_names", &b, joints_max * 256)?
                .into_vec::<u8>()
                .map_err(|e| format_err(path, format!("joint_names: expected uint8 ({e})")))?;
            Some(String::from_utf8(bytes).map_err(|_| format_err(path, "joint_names: not UTF-8"))?)
        }
        None => None,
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
                    offset: [o[0], o[1], o[2]],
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
///
/// The archive is assembled in memory and then written in one go: the zip writer can then
/// never meet a full disk half-way (its destructor would print "ZipWriter drop failed").
pub fn write_npz<W: Write + Seek>(w: &mut W, motion: &Motion) -> std::io::Result<()> {
    let mut archive = std::io::Cursor::new(Vec::new());
    build_npz(&mut archive, motion)?;
    w.write_all(archive.get_ref())
}

fn build_npz(w: &mut std::io::Cursor<Vec<u8>>, motion: &Motion) -> std::io::Result<()> {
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
