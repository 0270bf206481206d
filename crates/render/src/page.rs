//! `choreo view`'s page: one self-contained HTML file that plays the dancers in sync with the
//! song in any browser, offline. It inlines three.js (vendored from the npm `three` package by
//! `scripts/vendor-three`), the viewer script, the motion at 24 fps as JSON and the song as a
//! base64 data URL.

use std::path::{Path, PathBuf};

use base64::Engine;

use crate::painter::{Figure, Side};
use crate::{DancerInput, FPS, RenderError, check_dancers, pose_at};

const TEMPLATE: &str = include_str!("viewer.html");
const VIEWER: &str = include_str!("viewer.js");
/// The stage and figures the viewer and the live page share.
const STAGE: &str = include_str!("figures.js");
const LIVE_TEMPLATE: &str = include_str!("live.html");
const LIVE: &str = include_str!("live.js");
const THREE: &str = include_str!("../vendor/three.min.js");
/// Largest song a page embeds (base64 makes it a third larger).
const MAX_SONG_BYTES: u64 = 256 << 20;

/// The song a page plays.
#[derive(Clone, Debug)]
pub struct PageSong {
    pub path: PathBuf,
    /// Its duration in seconds.
    pub seconds: f64,
}

fn mime(path: &Path) -> Result<&'static str, RenderError> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    Ok(match ext.as_str() {
        "flac" => "audio/flac",
        "mp3" => "audio/mpeg",
        "ogg" | "oga" | "opus" => "audio/ogg",
        "wav" => "audio/wav",
        "m4a" | "mp4" | "aac" => "audio/mp4",
        "webm" => "audio/webm",
        _ => {
            return Err(RenderError::Input {
                path: path.to_path_buf(),
                message: "a page plays FLAC, MP3, OGG/Opus, WAV, M4A/AAC or WebM audio".into(),
            });
        }
    })
}

fn side_name(side: Side) -> &'static str {
    match side {
        Side::Left => "left",
        Side::Right => "right",
        Side::Centre => "centre",
    }
}

/// Writes the viewer page for `dancers` (and `song`) to `out`, all or nothing.
pub fn write_page(
    dancers: &[DancerInput],
    song: Option<&PageSong>,
    out: &Path,
) -> Result<(), RenderError> {
    let longest = check_dancers(dancers)?;
    let frames = crate::frames_for(longest)?;
    let audio = match song {
        Some(song) => {
            crate::check_song(&song.path, song.seconds, longest)?;
            let mime = mime(&song.path)?;
            let io = |source| RenderError::Input {
                path: song.path.clone(),
                message: format!("cannot read it: {source}"),
            };
            let len = std::fs::metadata(&song.path).map_err(io)?.len();
            if len > MAX_SONG_BYTES {
                return Err(RenderError::Input {
                    path: song.path.clone(),
                    message: format!("{len} bytes is more than a page embeds (256 MiB)"),
                });
            }
            let bytes = std::fs::read(&song.path).map_err(io)?;
            format!(
                "<audio id=\"song\" preload=\"auto\" src=\"data:{mime};base64,{}\"></audio>",
                base64::engine::general_purpose::STANDARD.encode(bytes)
            )
        }
        None => String::new(),
    };
    // Every dancer must share the first one's skeleton: one figure description serves all.
    let skeleton = dancers[0].motion.skeleton();
    if let Some(other) = dancers
        .iter()
        .find(|d| d.motion.skeleton().len() != skeleton.len())
    {
        return Err(RenderError::Input {
            path: other.path.clone(),
            message: format!(
                "has {} joints where {} has {}: a page shows dancers of one skeleton",
                other.motion.skeleton().len(),
                dancers[0].path.display(),
                skeleton.len()
            ),
        });
    }
    let mut lows = Vec::new();
    let (mut sx, mut sz, mut n) = (0.0f64, 0.0f64, 0usize);
    let tracks: Vec<Vec<f32>> = dancers
        .iter()
        .map(|d| {
            let mut flat = Vec::with_capacity(frames * skeleton.len() * 3);
            for t in 0..frames {
                let pose = pose_at(&d.motion, t as f64 / FPS);
                lows.push(pose.iter().map(|p| p[1]).fold(f32::MAX, f32::min));
                for p in pose {
                    sx += f64::from(p[0]);
                    sz += f64::from(p[2]);
                    n += 1;
                    // Millimetres are plenty and keep the page small.
                    flat.extend(p.map(|v| (v * 1000.0).round() / 1000.0));
                }
            }
            flat
        })
        .collect();
    let floor = crate::floor_height(&mut lows);
    let names: Vec<&str> = (0..skeleton.len()).map(|j| skeleton.name(j)).collect();
    let mut data = figure_json(skeleton);
    for (key, value) in [
        ("fps", serde_json::json!(FPS)),
        ("frames", serde_json::json!(frames)),
        ("names", serde_json::json!(names)),
        ("floor", serde_json::json!(floor)),
        ("centre", serde_json::json!([sx / n as f64, sz / n as f64])),
        ("dancers", serde_json::json!(tracks)),
    ] {
        data.insert(key.into(), value);
    }
    let json = script_json(data);
    let title = format!(
        "choreo: {}",
        dancers[0]
            .path
            .file_name()
            .map_or_else(|| "dance".into(), |n| n.to_string_lossy().into_owned())
    );
    let dancer_count = format!(
        "{} dancer{}",
        dancers.len(),
        if dancers.len() == 1 { "" } else { "s" }
    );
    let page = fill(TEMPLATE, &|name| match name {
        "TITLE" => Some(html_escape(&title)),
        "DANCERS" => Some(dancer_count.clone()),
        "AUDIO" => Some(audio.clone()),
        "DATA" => Some(json.clone()),
        "VIEWER" => Some(VIEWER.to_string()),
        "STAGE" => Some(STAGE.to_string()),
        "THREE" => Some(THREE.to_string()),
        _ => None,
    });
    choreo_atomic::write(out, page.as_bytes()).map_err(|source| RenderError::Output {
        path: out.to_path_buf(),
        source,
    })
}

/// The live page (`choreo serve` at `/`): it sends a song to the server's `/v1/live`
/// WebSocket on the same host and draws the dancers of `skeleton` it streams back, frame by
/// frame, while the song plays in the browser. Self-contained like the viewer (three.js
/// inlined), so it needs nothing but the server.
pub fn live_page(skeleton: &choreo_motion::Skeleton) -> String {
    let json = script_json(figure_json(skeleton));
    fill(LIVE_TEMPLATE, &|name| match name {
        "FIGURE" => Some(json.clone()),
        "THREE" => Some(THREE.to_string()),
        "STAGE" => Some(STAGE.to_string()),
        "LIVE" => Some(LIVE.to_string()),
        _ => None,
    })
}

/// The figure of `skeleton` as both pages' stage reads it (`figures.js`): its joints, its
/// bones as `[parent, child, side, radius]`, its head joint and the head's radius.
fn figure_json(skeleton: &choreo_motion::Skeleton) -> serde_json::Map<String, serde_json::Value> {
    let figure = Figure::of(skeleton);
    let bones: Vec<serde_json::Value> = figure
        .bones()
        .iter()
        .map(|&(p, c, side, r)| serde_json::json!([p, c, side_name(side), r]))
        .collect();
    let mut map = serde_json::Map::new();
    map.insert("joints".into(), skeleton.len().into());
    map.insert("bones".into(), bones.into());
    map.insert("head".into(), figure.head().into());
    map.insert("head_radius".into(), crate::painter::HEAD_RADIUS.into());
    map
}

/// JSON for a `<script type="application/json">` element. In JSON a `<` can only be inside
/// a string, where `\u003c` means the same; the element then holds no `</script` or `<!--`
/// whatever the joint names say.
fn script_json(data: serde_json::Map<String, serde_json::Value>) -> String {
    serde_json::Value::Object(data)
        .to_string()
        .replace('<', "\\u003c")
}

/// `template` with each `{{NAME}}` replaced by `value(NAME)`, in one pass, so a value that
/// contains a placeholder's text stays as it is.
fn fill(template: &str, value: &dyn Fn(&str) -> Option<String>) -> String {
    let mut out = String::with_capacity(template.len() + THREE.len() + VIEWER.len());
    let mut rest = template;
    while let Some(start) = rest.find("{{") {
        out.push_str(&rest[..start]);
        let after = &rest[start + 2..];
        match after
            .find("}}")
            .and_then(|end| value(&after[..end]).map(|v| (end, v)))
        {
            Some((end, v)) => {
                out.push_str(&v);
                rest = &after[end + 2..];
            }
            None => {
                out.push_str("{{");
                rest = after;
            }
        }
    }
    out.push_str(rest);
    out
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn placeholders_are_filled_once_and_values_stay_as_they_are() {
        let v = |n: &str| match n {
            "A" => Some("{{B}}".to_string()),
            "B" => Some("b".to_string()),
            _ => None,
        };
        assert_eq!(
            fill("x{{A}}y{{B}}z{{C}}", &v),
            "x{{B}}yb".to_string() + "z{{C}}"
        );
    }
}
