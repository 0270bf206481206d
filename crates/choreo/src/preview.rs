//! Previews of dance files: the dancers drawn as a video with their song (MP4, or a silent
//! GIF) or as a PNG contact sheet, by the output's extension ([`preview`]), or a web page
//! that plays them with the song ([`view`]). The song is analysed here for
//! its length (the video lasts the song) and, when asked, its beats (a flash on each).

use std::path::{Path, PathBuf};

use choreo_audio::{FeatureConfig, NormalizeConfig};
use choreo_render::{DancerInput, Scene, Soundtrack};

pub use choreo_render::Size;

use crate::ChoreoError;

/// How a preview looks.
#[derive(Clone, Debug)]
pub struct PreviewOptions {
    /// Image size (1280x720).
    pub size: Size,
    /// Flash the frame's border on every beat of the song.
    pub show_beats: bool,
    /// Frames on a PNG contact sheet (8).
    pub sheet_frames: usize,
}

impl Default for PreviewOptions {
    fn default() -> Self {
        PreviewOptions {
            size: Size::default(),
            show_beats: false,
            sheet_frames: 8,
        }
    }
}

/// What [`preview`] reports while it works.
pub enum PreviewProgress {
    /// Decoding the song (fraction done).
    Song(f64),
    /// Frames drawn and encoded of the total.
    Frames(usize, usize),
}

/// Draws the dancers of `dances` (one file each: BVH, NPZ, JSON...) to `out` (`.mp4`, `.gif`
/// or `.png`), with `song` as the MP4's sound and clock. All-or-nothing: `out` appears only
/// when complete.
pub fn preview(
    dances: &[PathBuf],
    song: Option<&Path>,
    out: &Path,
    opts: &PreviewOptions,
    progress: &mut dyn FnMut(PreviewProgress),
) -> Result<(), ChoreoError> {
    refuse_input_as_output(dances, song, out)?;
    let sheet = out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if !sheet {
        // Refuse a wrong extension before any decoding.
        choreo_render::VideoFormat::from_path(out)?;
    }
    let dancers = read_dancers(dances)?;
    let soundtrack = match song {
        Some(path) => {
            let analysis = analyze(path, &mut |f| progress(PreviewProgress::Song(f)))?;
            Some(Soundtrack {
                path: path.to_path_buf(),
                seconds: analysis.duration_s,
                beats: if opts.show_beats {
                    analysis.features.beat_times.clone()
                } else {
                    Vec::new()
                },
            })
        }
        None => None,
    };
    let scene = Scene::new(&dancers, soundtrack.as_ref(), opts.size)?;
    if sheet {
        choreo_render::render_sheet(&scene, opts.sheet_frames, out)?;
    } else {
        choreo_render::render_video(&scene, soundtrack.as_ref(), out, &mut |done, total| {
            progress(PreviewProgress::Frames(done, total))
        })?;
    }
    Ok(())
}

/// Speed figures of [`bench`].
#[derive(Clone, Debug)]
pub struct RenderBench {
    /// Frames of the dance (24 fps).
    pub frames: usize,
    /// Dancers drawn.
    pub dancers: usize,
    /// Seconds to draw every frame, without encoding.
    pub draw_s: f64,
    /// Seconds for the whole MP4 with the song (drawing, H.264 and AAC encoding, muxing).
    pub video_s: f64,
}

/// Times a preview of `dancers` dancers sampled by the default model for the first `seconds`
/// of `song`: drawing alone, then the whole MP4 (written into a temporary folder).
pub fn bench(
    song: &Path,
    seconds: f64,
    dancers: usize,
    size: Size,
) -> Result<RenderBench, ChoreoError> {
    use crate::{DanceOptions, Dancer, ModelSource, Precision};
    let dancer = Dancer::load(&ModelSource::Default, Precision::F32)?;
    let analysis = dancer.analyze(song, &mut |_| {})?;
    let opts = DanceOptions {
        dancers,
        seconds: Some(seconds),
        ..DanceOptions::default()
    };
    let dances = dancer.dance(&analysis.features, &opts, &mut |_, _| {})?;
    let tmp = tempfile::tempdir().map_err(|source| choreo_render::RenderError::Output {
        path: std::env::temp_dir(),
        source,
    })?;
    let dir = tmp.path();
    let paths = crate::output::dancer_paths(&dir.join("dance.npz"), None, dancers)?;
    dances.write(&paths)?;
    let inputs = read_dancers(&paths)?;
    let scene = Scene::new(&inputs, None, size)?;
    let mut pixmap = scene.pixmap()?;
    let started = std::time::Instant::now();
    for t in 0..scene.frames() {
        scene.draw(t, &mut pixmap);
    }
    let draw_s = started.elapsed().as_secs_f64();
    let started = std::time::Instant::now();
    let out = dir.join("preview.mp4");
    let opts = PreviewOptions {
        size,
        ..PreviewOptions::default()
    };
    preview(&paths, Some(song), &out, &opts, &mut |_| {})?;
    let video_s = started.elapsed().as_secs_f64();
    Ok(RenderBench {
        frames: scene.frames(),
        dancers,
        draw_s,
        video_s,
    })
}

/// Writes the web viewer page of `dances` (one file per dancer) to `out`: one self-contained
/// HTML file that plays them with `song` in a browser, offline.
pub fn view(dances: &[PathBuf], song: Option<&Path>, out: &Path) -> Result<(), ChoreoError> {
    refuse_input_as_output(dances, song, out)?;
    let dancers = read_dancers(dances)?;
    let song = match song {
        Some(path) => {
            let analysis = analyze(path, &mut |_| {})?;
            Some(choreo_render::PageSong {
                path: path.to_path_buf(),
                seconds: analysis.duration_s,
            })
        }
        None => None,
    };
    choreo_render::write_page(&dancers, song.as_ref(), out)?;
    Ok(())
}

/// Writing over an input would lose it (a song in an .mp4, say).
fn refuse_input_as_output(
    dances: &[PathBuf],
    song: Option<&Path>,
    out: &Path,
) -> Result<(), ChoreoError> {
    let same = |a: &Path| match (a.canonicalize(), out.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if let Some(input) = dances
        .iter()
        .map(PathBuf::as_path)
        .chain(song)
        .find(|p| same(p))
    {
        return Err(ChoreoError::Output {
            path: out.to_path_buf(),
            message: format!(
                "is also an input ({}); name another output",
                input.display()
            ),
        });
    }
    Ok(())
}

/// Reads one dance file per dancer.
fn read_dancers(dances: &[PathBuf]) -> Result<Vec<DancerInput>, ChoreoError> {
    dances
        .iter()
        .map(|path| {
            choreo_motion::io::read(path)
                .map(|motion| DancerInput {
                    path: path.clone(),
                    motion,
                })
                .map_err(|source| ChoreoError::Dance {
                    path: path.clone(),
                    source,
                })
        })
        .collect()
}

/// The song's length and beats on the 24 fps grid of the renders.
fn analyze(
    path: &Path,
    progress: &mut dyn FnMut(f64),
) -> Result<choreo_audio::FileAnalysis, ChoreoError> {
    choreo_audio::analyze_file_with(
        path,
        &FeatureConfig::new(choreo_render::FPS),
        &NormalizeConfig::default(),
        progress,
    )
    .map_err(|source| ChoreoError::Song {
        path: path.to_path_buf(),
        source,
    })
}
