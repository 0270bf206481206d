//! choreo JSON: a self-describing motion file.
//!
//! ```json
//! { "format": "choreo-motion", "version": 1, "fps": 24.0,
//!   "joints": [ { "name": "hip", "parent": null, "offset": [0.0, 0.95, 0.0] }, ... ],
//!   "frames": [ [ [x, y, z], ... one per joint ], ... one per frame ] }
//! ```
//! Positions and offsets in metres, y-up.

use serde::{Deserialize, Serialize};

use crate::{Fps, Joint, Motion, Skeleton};

const FORMAT: &str = "choreo-motion";

#[derive(Serialize, Deserialize)]
struct JointRepr {
    name: String,
    parent: Option<usize>,
    offset: [f32; 3],
}

#[derive(Serialize, Deserialize)]
struct MotionRepr {
    format: String,
    version: u32,
    fps: f64,
    joints: Vec<JointRepr>,
    frames: Vec<Vec<[f32; 3]>>,
}

/// Serialises a motion as choreo JSON.
pub fn to_string(motion: &Motion) -> Result<String, String> {
    let repr = MotionRepr {
        format: FORMAT.into(),
        version: 1,
        fps: motion.fps().get(),
        joints: motion
            .skeleton()
            .joints()
            .iter()
            .map(|j| JointRepr {
                name: j.name.clone(),
                parent: j.parent,
                offset: j.offset,
            })
            .collect(),
        frames: motion.frames().map(<[_]>::to_vec).collect(),
    };
    serde_json::to_string(&repr).map_err(|e| format!("cannot serialise motion: {e}"))
}

/// Parses choreo JSON; the message says what is wrong.
pub fn from_str(text: &str) -> Result<Motion, String> {
    let repr: MotionRepr =
        serde_json::from_str(text).map_err(|e| format!("not choreo motion JSON: {e}"))?;
    if repr.format != FORMAT {
        return Err(format!("format is `{}`, expected `{FORMAT}`", repr.format));
    }
    if repr.version != 1 {
        return Err(format!("unsupported choreo JSON version {}", repr.version));
    }
    let skeleton = Skeleton::new(
        repr.joints
            .into_iter()
            .map(|j| Joint {
                name: j.name,
                parent: j.parent,
                offset: j.offset,
            })
            .collect(),
    )
    .map_err(|e| e.to_string())?;
    let fps = Fps::new(repr.fps).map_err(|e| e.to_string())?;
    if let Some(t) = repr.frames.iter().position(|f| f.len() != skeleton.len()) {
        return Err(format!(
            "frame {t} has {} joints, the skeleton {}",
            repr.frames[t].len(),
            skeleton.len()
        ));
    }
    if repr.frames.is_empty() {
        return Err("no frames".into());
    }
    let positions = repr.frames.into_iter().flatten().collect();
    Motion::new(fps, skeleton, positions).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn malformed_json_is_explained() {
        assert!(from_str("{").unwrap_err().contains("not choreo"));
        let wrong = r#"{"format":"x","version":1,"fps":24,"joints":[],"frames":[]}"#;
        assert!(from_str(wrong).unwrap_err().contains("format"));
        let ragged = r#"{"format":"choreo-motion","version":1,"fps":24,
            "joints":[{"name":"a","parent":null,"offset":[0,0,0]}],"frames":[[[0,0,0]],[]]}"#;
        assert!(from_str(ragged).unwrap_err().contains("frame 1"));
        let bad_fps = ragged.replace("24", "-1");
        assert!(from_str(&bad_fps).is_err());
    }
}
