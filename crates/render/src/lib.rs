//! Preview renders of dances, so a user sees what `choreo generate` made without installing a
//! 3D package: every dancer as shaded capsules on a floor with soft contact shadows, seen by a
//! camera that frames the group and follows it ([`camera`], [`painter`]).
//!
//! - [`render_video`]: MP4 (H.264, with the song muxed in as AAC) or GIF, frames streamed to
//!   ffmpeg one at a time, never all in memory;
//! - [`render_sheet`]: a PNG contact sheet of evenly spaced frames;
//! - [`write_page`]: a self-contained HTML page that plays the dancers with the song in a
//!   browser (three.js inlined, the audio clock driving the animation).
//!
//! Outputs are all-or-nothing: they are written to a temporary sibling and renamed.

#![forbid(unsafe_code)]

pub mod camera;
mod error;
mod page;
pub mod painter;
mod video;

use std::path::{Path, PathBuf};

use choreo_motion::Motion;
use tiny_skia::Pixmap;

pub use error::RenderError;
pub use page::{PageSong, live_page, write_page};
pub use video::{VideoFormat, ffmpeg_available, stop_encoders};

use camera::CameraPath;
use painter::{Figure, Painter};

/// Frame rate of every render.
pub const FPS: f64 = 24.0;
/// Largest image side accepted (pixels): 8K.
const MAX_SIDE: u32 = 7680;
/// Longest render accepted (frames): two hours at 24 fps.
const MAX_FRAMES: usize = 2 * 3600 * 24;
/// How long a beat flash lasts (seconds).
const FLASH_SECONDS: f64 = 0.15;

/// A dancer to draw: its motion and the file it came from (for error messages).
#[derive(Clone, Debug)]
pub struct DancerInput {
    pub path: PathBuf,
    pub motion: Motion,
}

/// The song a video carries.
#[derive(Clone, Debug)]
pub struct Soundtrack {
    pub path: PathBuf,
    /// Its duration in seconds.
    pub seconds: f64,
    /// Beat times (seconds) to flash on, empty for none.
    pub beats: Vec<f64>,
}

/// Image size of a render.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Size {
    pub width: u32,
    pub height: u32,
}

impl Default for Size {
    fn default() -> Self {
        Size {
            width: 1280,
            height: 720,
        }
    }
}

impl Size {
    /// Parses `WIDTHxHEIGHT`, both even (H.264 in 4:2:0 needs even sides) and at most 7680.
    pub fn parse(text: &str) -> Result<Size, RenderError> {
        let bad = || {
            RenderError::Settings(format!(
                "size {text:?} is not WIDTHxHEIGHT with even sides from 16 to {MAX_SIDE} (e.g. 1280x720)"
            ))
        };
        let (w, h) = text.split_once(['x', 'X']).ok_or_else(bad)?;
        let (width, height) = (
            w.trim().parse::<u32>().map_err(|_| bad())?,
            h.trim().parse::<u32>().map_err(|_| bad())?,
        );
        let size = Size { width, height };
        size.check().map_err(|_| bad())?;
        Ok(size)
    }

    fn check(self) -> Result<(), RenderError> {
        let ok = |v: u32| (16..=MAX_SIDE).contains(&v) && v.is_multiple_of(2);
        if ok(self.width) && ok(self.height) {
            Ok(())
        } else {
            Err(RenderError::Settings(format!(
                "image size {}x{} must have even sides from 16 to {MAX_SIDE}",
                self.width, self.height
            )))
        }
    }
}

/// A dance ready to draw at 24 fps: every dancer resampled, the floor found, the camera path
/// laid out.
pub struct Scene {
    /// The dancers' motions, sampled at 24 fps as frames are drawn.
    motions: Vec<Motion>,
    frames: usize,
    painter: Painter,
    cameras: CameraPath,
    flashes: Vec<f64>,
    size: Size,
}

impl Scene {
    /// Lays out a render of `dancers` of `size`, as long as the longest dancer (the others
    /// hold their last pose). A soundtrack shorter than the dance by more than a frame is
    /// refused; a longer one is cut to the dance.
    pub fn new(
        dancers: &[DancerInput],
        soundtrack: Option<&Soundtrack>,
        size: Size,
    ) -> Result<Scene, RenderError> {
        size.check()?;
        let longest = check_dancers(dancers)?;
        if let Some(song) = soundtrack {
            check_song(&song.path, song.seconds, longest)?;
        }
        let frames = frames_for(longest)?;
        let motions: Vec<Motion> = dancers.iter().map(|d| d.motion.clone()).collect();
        let poses_at = |t: usize| -> Vec<Vec<[f32; 3]>> {
            motions.iter().map(|m| pose_at(m, t as f64 / FPS)).collect()
        };
        // One pass for the floor and the grid's centre, one for the camera path.
        let mut lows = Vec::with_capacity(frames * motions.len());
        let (mut sx, mut sz, mut n) = (0.0f64, 0.0f64, 0usize);
        for t in 0..frames {
            for pose in poses_at(t) {
                lows.push(pose.iter().map(|p| p[1]).fold(f32::MAX, f32::min));
                for p in &pose {
                    sx += f64::from(p[0]);
                    sz += f64::from(p[2]);
                    n += 1;
                }
            }
        }
        let floor = floor_height(&mut lows);
        let centre = [(sx / n as f64) as f32, (sz / n as f64) as f32];
        let cameras = CameraPath::framing(frames, poses_at, floor, size.width, size.height);
        let figures = dancers
            .iter()
            .map(|d| Figure::of(d.motion.skeleton()))
            .collect();
        Ok(Scene {
            motions,
            frames,
            painter: Painter::new(figures, floor, centre),
            cameras,
            flashes: soundtrack.map(|s| s.beats.clone()).unwrap_or_default(),
            size,
        })
    }

    /// Duration in seconds.
    pub fn seconds(&self) -> f64 {
        self.frames as f64 / FPS
    }

    /// Output frames (24 fps).
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The camera of frame `t`.
    pub fn camera(&self, t: usize) -> &camera::Camera {
        self.cameras.at(t)
    }

    /// Dancer `d`'s joints at frame `t`.
    pub fn pose(&self, d: usize, t: usize) -> Vec<[f32; 3]> {
        pose_at(&self.motions[d], t.min(self.frames - 1) as f64 / FPS)
    }

    /// Draws frame `t` into `pixmap` (of the scene's size, or any size: the camera scales).
    pub fn draw(&self, t: usize, pixmap: &mut Pixmap) {
        let t = t.min(self.frames - 1);
        let owned: Vec<Vec<[f32; 3]>> = self
            .motions
            .iter()
            .map(|m| pose_at(m, t as f64 / FPS))
            .collect();
        let poses: Vec<&[[f32; 3]]> = owned.iter().map(|p| &p[..]).collect();
        let time = t as f64 / FPS;
        let flash = self
            .flashes
            .iter()
            .filter(|&&b| b <= time + 0.5 / FPS && time - b < FLASH_SECONDS)
            .map(|&b| 1.0 - ((time - b).max(0.0) / FLASH_SECONDS))
            .fold(0.0f64, f64::max);
        let camera = if (pixmap.width(), pixmap.height()) == (self.size.width, self.size.height) {
            *self.cameras.at(t)
        } else {
            self.cameras
                .at(t)
                .resized(self.size, pixmap.width(), pixmap.height())
        };
        self.painter.paint(pixmap, &poses, &camera, flash as f32);
    }

    /// A blank image of the scene's size.
    pub fn pixmap(&self) -> Result<Pixmap, RenderError> {
        Pixmap::new(self.size.width, self.size.height)
            .ok_or_else(|| RenderError::Settings("cannot allocate the image".into()))
    }
}

/// Checks that there are dancers and each has finite frames; returns the longest duration (s).
pub(crate) fn check_dancers(dancers: &[DancerInput]) -> Result<f64, RenderError> {
    if dancers.is_empty() {
        return Err(RenderError::Settings("no dancer to render".into()));
    }
    for d in dancers {
        if d.motion.num_frames() == 0 {
            return Err(RenderError::Input {
                path: d.path.clone(),
                message: "the dance has no frames".into(),
            });
        }
        if let Some(bad) = d
            .motion
            .positions()
            .iter()
            .position(|p| p.iter().any(|v| !v.is_finite()))
        {
            let joints = d.motion.num_joints();
            return Err(RenderError::Input {
                path: d.path.clone(),
                message: format!(
                    "joint {} of frame {} is not a finite position",
                    bad % joints,
                    bad / joints
                ),
            });
        }
    }
    let longest = dancers
        .iter()
        .map(|d| d.motion.duration_seconds())
        .fold(0.0f64, f64::max);
    Ok(longest)
}

/// Refuses a song (of `seconds`) that ends before a dance of `longest` seconds.
pub(crate) fn check_song(path: &Path, seconds: f64, longest: f64) -> Result<(), RenderError> {
    let fail = |message: String| {
        Err(RenderError::Input {
            path: path.to_path_buf(),
            message,
        })
    };
    if !(seconds.is_finite() && seconds > 0.0) {
        return fail(format!("the song lasts {seconds} s"));
    }
    if longest > seconds + 1.0 / FPS {
        return fail(format!(
            "the song ({seconds:.2} s) is shorter than the dance ({longest:.2} s): trim the dance or pick the song it was made for"
        ));
    }
    Ok(())
}

/// Output frames at 24 fps for a dance of `seconds`, at most two hours' worth.
pub(crate) fn frames_for(seconds: f64) -> Result<usize, RenderError> {
    let frames = ((seconds * FPS).round() as usize).max(1);
    if frames > MAX_FRAMES {
        return Err(RenderError::Settings(format!(
            "{seconds:.0} s is longer than the two hours a render or page may last"
        )));
    }
    Ok(frames)
}

/// Dancer's joints at time `t` (seconds): linear between frames, the last frame past the end.
pub(crate) fn pose_at(m: &Motion, t: f64) -> Vec<[f32; 3]> {
    let f = t * m.fps().get();
    let last = m.num_frames() - 1;
    let i = (f.floor() as usize).min(last);
    let j = (i + 1).min(last);
    let w = (f - i as f64).clamp(0.0, 1.0) as f32;
    m.frame(i)
        .iter()
        .zip(m.frame(j))
        .map(|(a, b)| {
            [
                a[0] + w * (b[0] - a[0]),
                a[1] + w * (b[1] - a[1]),
                a[2] + w * (b[2] - a[2]),
            ]
        })
        .collect()
}

/// The floor from every frame's lowest joint: their 2nd percentile, so a stray frame does not
/// sink it.
pub(crate) fn floor_height(lows: &mut [f32]) -> f32 {
    lows.sort_by(f32::total_cmp);
    lows[lows.len() / 50] - 0.02
}

/// Writes the scene as MP4 or GIF (by `out`'s extension), with the soundtrack muxed into an
/// MP4; `progress(done, frames)` follows the frames.
pub fn render_video(
    scene: &Scene,
    soundtrack: Option<&Soundtrack>,
    out: &Path,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<(), RenderError> {
    let format = VideoFormat::from_path(out)?;
    video::encode(scene, soundtrack, format, out, progress)
}

/// Writes a PNG contact sheet of `count` evenly spaced frames, four to a row, each half the
/// scene's size.
pub fn render_sheet(scene: &Scene, count: usize, out: &Path) -> Result<(), RenderError> {
    if !(1..=64).contains(&count) {
        return Err(RenderError::Settings(format!(
            "a contact sheet holds 1 to 64 frames, not {count}"
        )));
    }
    let (tw, th) = (scene.size.width / 2, scene.size.height / 2);
    let cols = count.min(4) as u32;
    let rows = count.div_ceil(4) as u32;
    let mut sheet = Pixmap::new(tw * cols, th * rows)
        .ok_or_else(|| RenderError::Settings("cannot allocate the contact sheet".into()))?;
    let mut tile = Pixmap::new(tw, th)
        .ok_or_else(|| RenderError::Settings("cannot allocate a tile".into()))?;
    for k in 0..count {
        let t = if count == 1 {
            0
        } else {
            k * (scene.frames - 1) / (count - 1)
        };
        scene.draw(t, &mut tile);
        let (x, y) = ((k as u32 % cols) * tw, (k as u32 / cols) * th);
        sheet.draw_pixmap(
            x as i32,
            y as i32,
            tile.as_ref(),
            &tiny_skia::PixmapPaint::default(),
            tiny_skia::Transform::identity(),
            None,
        );
    }
    let png = sheet
        .encode_png()
        .map_err(|e| RenderError::Settings(format!("encoding the PNG: {e}")))?;
    choreo_atomic::write(out, &png).map_err(|source| RenderError::Output {
        path: out.to_path_buf(),
        source,
    })
}
