//! Streaming frames to ffmpeg: raw RGBA on its stdin, H.264 + AAC in MP4 (or a GIF with a
//! palette taken from the dance's own frames) into a temporary sibling of the output, renamed
//! over it only when ffmpeg succeeds.

use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

use crate::{RenderError, Scene, Soundtrack};

/// What a video output is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VideoFormat {
    /// H.264 in MP4, the song as AAC.
    Mp4,
    /// An animated GIF (silent).
    Gif,
}

impl VideoFormat {
    /// From the output's extension.
    pub fn from_path(out: &Path) -> Result<VideoFormat, RenderError> {
        match out
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .as_deref()
        {
            Some("mp4") => Ok(VideoFormat::Mp4),
            Some("gif") => Ok(VideoFormat::Gif),
            _ => Err(RenderError::Settings(format!(
                "{}: a video is .mp4 or .gif (a .png is a contact sheet)",
                out.display()
            ))),
        }
    }

    fn ext(self) -> &'static str {
        match self {
            VideoFormat::Mp4 => ".mp4",
            VideoFormat::Gif => ".gif",
        }
    }
}

/// Whether an `ffmpeg` runs on this machine.
pub fn ffmpeg_available() -> bool {
    Command::new("ffmpeg")
        .arg("-version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

fn spawn_err(e: std::io::Error) -> RenderError {
    if e.kind() == std::io::ErrorKind::NotFound {
        RenderError::Ffmpeg(
            "not found on PATH; install it (Debian/Ubuntu: apt install ffmpeg, macOS: brew install ffmpeg)"
                .into(),
        )
    } else {
        RenderError::Ffmpeg(format!("cannot start it: {e}"))
    }
}

/// A temporary file next to `out` with `out`'s kind of extension (ffmpeg picks by name too).
fn temp_beside(out: &Path, suffix: &str) -> Result<tempfile::NamedTempFile, RenderError> {
    choreo_atomic::temp_beside(out, suffix).map_err(|source| RenderError::Output {
        path: out.to_path_buf(),
        source,
    })
}

/// The ffmpeg processes encoding right now, so an interrupt can stop them before their
/// temporary outputs are removed (an orphaned ffmpeg would finish writing one).
static ENCODERS: std::sync::Mutex<Vec<std::process::Child>> = std::sync::Mutex::new(Vec::new());

/// Kills every running encoder: for a SIGINT/SIGTERM handler, before
/// `choreo_atomic::remove_temporaries`.
pub fn stop_encoders() {
    let mut running = match ENCODERS.lock() {
        Ok(r) => r,
        Err(poisoned) => poisoned.into_inner(),
    };
    for mut child in running.drain(..) {
        let _ = child.kill();
        let _ = child.wait();
    }
}

/// Runs ffmpeg with `args`, feeding it every frame of `scene` as raw RGBA.
fn stream_frames(
    scene: &Scene,
    args: &[String],
    progress: &mut dyn FnMut(usize, usize),
) -> Result<(), RenderError> {
    let mut child = Command::new("ffmpeg")
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(spawn_err)?;
    let (stdin, stderr) = (child.stdin.take(), child.stderr.take());
    // Read ffmpeg's log on the side, so a chatty ffmpeg never blocks on a full pipe.
    let log = std::thread::spawn(move || {
        let mut log = String::new();
        if let Some(mut e) = stderr {
            let _ = std::io::Read::read_to_string(&mut e, &mut log);
        }
        log
    });
    let id = child.id();
    if let Ok(mut running) = ENCODERS.lock() {
        running.push(child);
    }
    let mut pixmap = scene.pixmap()?;
    let mut write_error = None;
    if let Some(mut stdin) = stdin {
        for t in 0..scene.frames() {
            scene.draw(t, &mut pixmap);
            // Every pixel is opaque, so tiny-skia's premultiplied RGBA is plain RGBA.
            if let Err(e) = stdin.write_all(pixmap.data()) {
                write_error = Some(e);
                break;
            }
            progress(t + 1, scene.frames());
        }
    }
    let child = ENCODERS.lock().ok().and_then(|mut running| {
        let at = running.iter().position(|c| c.id() == id)?;
        Some(running.swap_remove(at))
    });
    let Some(mut child) = child else {
        return Err(RenderError::Ffmpeg("stopped by an interrupt".into()));
    };
    let status = child
        .wait()
        .map_err(|e| RenderError::Ffmpeg(format!("waiting for it: {e}")))?;
    let log = log.join().unwrap_or_default();
    if !status.success() {
        let tail: Vec<&str> = log.lines().rev().take(6).collect();
        let tail: Vec<&str> = tail.into_iter().rev().collect();
        return Err(RenderError::Ffmpeg(format!(
            "exited with {status}: {}",
            tail.join(" | ")
        )));
    }
    if let Some(e) = write_error {
        return Err(RenderError::Ffmpeg(format!("stopped reading frames: {e}")));
    }
    Ok(())
}

fn raw_input(scene: &Scene) -> Vec<String> {
    let s = &scene.size;
    [
        "-hide_banner",
        "-loglevel",
        "error",
        "-nostdin",
        "-y",
        "-f",
        "rawvideo",
        "-pix_fmt",
        "rgba",
        "-s",
        &format!("{}x{}", s.width, s.height),
        "-framerate",
        "24",
        "-i",
        "pipe:0",
    ]
    .iter()
    .map(|a| a.to_string())
    .collect()
}

pub(crate) fn encode(
    scene: &Scene,
    soundtrack: Option<&Soundtrack>,
    format: VideoFormat,
    out: &Path,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<(), RenderError> {
    let tmp = temp_beside(out, format.ext())?;
    let tmp_path = tmp.path().to_string_lossy().into_owned();
    let mut args = raw_input(scene);
    // Kept alive until ffmpeg is done with it.
    let mut _palette = None;
    match format {
        VideoFormat::Mp4 => {
            if let Some(song) = soundtrack {
                // `file:` keeps a name like `concat:x` or `http:x` a local file to ffmpeg.
                args.extend(["-i".into(), format!("file:{}", song.path.to_string_lossy())]);
                args.extend(
                    [
                        "-map", "0:v:0", "-map", "1:a:0", "-c:a", "aac", "-b:a", "192k",
                    ]
                    .map(String::from),
                );
            }
            args.extend(
                [
                    "-c:v",
                    "libx264",
                    "-preset",
                    "veryfast",
                    "-crf",
                    "20",
                    "-pix_fmt",
                    "yuv420p",
                    "-movflags",
                    "+faststart",
                    "-f",
                    "mp4",
                ]
                .map(String::from),
            );
            // The song stops with the dance.
            args.extend(["-t".into(), format!("{:.4}", scene.seconds())]);
        }
        VideoFormat::Gif => {
            // A palette from a contact sheet of the dance itself: `paletteuse` then streams,
            // where a `palettegen` pass over the video would hold every frame.
            let palette = temp_beside(out, ".png")?;
            crate::render_sheet(scene, 16.min(scene.frames()), palette.path())?;
            args.extend([
                "-i".into(),
                format!("file:{}", palette.path().to_string_lossy()),
            ]);
            args.extend(
                [
                    "-lavfi",
                    "[1:v]palettegen=max_colors=255[p];[0:v][p]paletteuse=dither=bayer:bayer_scale=3",
                    "-loop",
                    "0",
                    "-f",
                    "gif",
                ]
                .map(String::from),
            );
            _palette = Some(palette);
        }
    }
    args.push(format!("file:{tmp_path}"));
    stream_frames(scene, &args, progress)?;
    tmp.persist(out).map_err(|e| RenderError::Output {
        path: out.to_path_buf(),
        source: e.error,
    })?;
    Ok(())
}
