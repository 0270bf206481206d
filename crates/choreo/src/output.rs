//! Where the dances of one song go: one file per dancer, in a format chosen by name.

use std::path::{Path, PathBuf};

use crate::ChoreoError;

/// The motion formats a dance is written in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// Biovision hierarchy: Blender, MotionBuilder, Unity and Unreal import it.
    Bvh,
    /// NumPy archive of joint positions.
    Npz,
    /// JSON joint positions.
    Json,
    /// glTF 2.0 binary: a skinned, animated rig with a simple body (three.js, Blender, Unity,
    /// Godot, any glTF viewer).
    Glb,
    /// VRM Animation: the dance on the VRM humanoid bones, for any VRM avatar (three-vrm,
    /// UniVRM and the VTuber tools built on them).
    Vrma,
    /// MikuMikuDance motion: the dance on an MMD model's standard bones (MikuMikuDance,
    /// MikuMikuMoving, Blender's MMD Tools, three.js).
    Vmd,
}

impl Format {
    /// The file extension (without the dot).
    pub fn ext(self) -> &'static str {
        match self {
            Format::Bvh => "bvh",
            Format::Npz => "npz",
            Format::Json => "json",
            Format::Glb => "glb",
            Format::Vrma => "vrma",
            Format::Vmd => "vmd",
        }
    }

    /// Every format, in the order the help texts list them.
    pub const ALL: [Format; 6] = [
        Format::Bvh,
        Format::Npz,
        Format::Json,
        Format::Glb,
        Format::Vrma,
        Format::Vmd,
    ];

    /// The format whose extension is `ext` (lower case, without the dot).
    pub fn from_ext(ext: &str) -> Option<Format> {
        Format::ALL.into_iter().find(|f| f.ext() == ext)
    }

    /// The media type a server sends the format as.
    pub fn media_type(self) -> &'static str {
        match self {
            Format::Json => "application/json",
            Format::Glb | Format::Vrma => "model/gltf-binary",
            Format::Bvh | Format::Npz | Format::Vmd => "application/octet-stream",
        }
    }
}

/// `out` for one dancer, else `out`'s stem with `_01`, `_02`, ... before the extension. The
/// format comes from `format`, else from `out`'s extension, else BVH; the two must agree, and
/// `out`'s folder must exist.
pub fn dancer_paths(
    out: &Path,
    format: Option<Format>,
    dancers: usize,
) -> Result<Vec<PathBuf>, ChoreoError> {
    let fail = |message: String| ChoreoError::Output {
        path: out.to_path_buf(),
        message,
    };
    let ext = out
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    let format = match (format, ext.as_deref()) {
        (Some(f), None) => f,
        (Some(f), Some(e)) if e == f.ext() => f,
        (Some(f), Some(e)) => {
            return Err(fail(format!(
                "has extension .{e} but the format asked for is {}",
                f.ext()
            )));
        }
        (None, None) => Format::Bvh,
        (None, Some(e)) => Format::from_ext(e).ok_or_else(|| {
            fail(format!(
                "cannot write .{e} files: use .bvh, .npz, .json or .glb (or name a format)"
            ))
        })?,
    };
    // The user's own spelling of a matching extension is kept (`X.NPZ` stays `X.NPZ`).
    let ext = match out.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case(format.ext()) => e.to_string(),
        _ => format.ext().to_string(),
    };
    if let Ok(meta) = std::fs::metadata(out)
        && !meta.is_file()
    {
        let what = if meta.is_dir() {
            "is a folder: name a file in it, e.g. dance.bvh"
        } else {
            "is a device or pipe, not a file choreo can replace"
        };
        return Err(fail(what.into()));
    }
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .filter(|s| !s.is_empty())
        .ok_or_else(|| fail("the output path has no file name".into()))?;
    let dir = out.parent().unwrap_or(Path::new(""));
    if !dir.as_os_str().is_empty() && !dir.is_dir() {
        return Err(fail(format!(
            "the output folder {} does not exist",
            dir.display()
        )));
    }
    Ok(numbered_names(&stem, &ext, dancers)
        .into_iter()
        .map(|name| dir.join(name))
        .collect())
}

/// `STEM.EXT` for one dancer, else `STEM_01.EXT`, `STEM_02.EXT`, ...: the file name of each
/// dancer's dance.
pub fn numbered_names(stem: &str, ext: &str, dancers: usize) -> Vec<String> {
    if dancers == 1 {
        return vec![format!("{stem}.{ext}")];
    }
    // Numbers padded to the count's width, so the files sort in dancer order.
    let width = dancers.to_string().len().max(2);
    (1..=dancers)
        .map(|d| format!("{stem}_{d:0width$}.{ext}"))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn output_names_follow_format_and_dancers() {
        let one = dancer_paths(Path::new("dance.bvh"), None, 1).unwrap();
        assert_eq!(one, vec![PathBuf::from("dance.bvh")]);
        let many = dancer_paths(Path::new("dance"), Some(Format::Npz), 3).unwrap();
        assert_eq!(many[2], PathBuf::from("dance_03.npz"));
        let upper = dancer_paths(Path::new("dance.JSON"), None, 1).unwrap();
        assert_eq!(upper, vec![PathBuf::from("dance.JSON")]);
        let crowd = dancer_paths(Path::new("d.npz"), None, 1000).unwrap();
        assert_eq!(crowd[0], PathBuf::from("d_0001.npz"));
        assert_eq!(crowd[999], PathBuf::from("d_1000.npz"));
        let folder = tempfile::tempdir().unwrap();
        let e = dancer_paths(folder.path(), None, 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("is a folder"), "{e}");
        let e = dancer_paths(Path::new("/dev/null"), None, 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("/dev/null") && e.contains("device"), "{e}");
        assert!(dancer_paths(Path::new("dance.bvh"), Some(Format::Json), 1).is_err());
        let mp4 = dancer_paths(Path::new("dance.mp4"), None, 1).unwrap_err();
        assert!(mp4.to_string().contains(".mp4"), "{mp4}");
        assert!(dancer_paths(Path::new("/no/such/folder/dance.bvh"), None, 1).is_err());
    }
}
