//! `choreo render DANCE... -o OUT`: a look at a dance without a 3D package; the drawing is
//! `choreo_render`, the song analysis `choreo::preview`.

use std::path::PathBuf;

use choreo::preview::{PreviewOptions, PreviewProgress, Size, preview};

use crate::args::bar;

/// Draw dances as a video with their song, or as a contact sheet.
///
/// Every dancer (one file each, as `choreo generate` writes them: dance_01.bvh, dance_02.bvh,
/// ...) is drawn as shaded capsules, left limbs blue and right limbs orange, on a floor grid
/// with soft contact shadows; the camera frames all dancers from the front, a little to their
/// left, and follows the group. The extension of OUT picks what is written:
///
/// `.mp4`: H.264 at 24 fps with the song as AAC (cut to the dance's length).
///
/// `.gif`: silent and looping, with a palette taken from the dance's own frames.
///
/// `.png`: a contact sheet of `--sheet-frames` evenly spaced frames, four to a row.
///
/// Videos need `ffmpeg` on PATH. Frames are streamed to it one at a time, and OUT appears
/// only when it is complete.
///
/// Example: `choreo render dance_01.bvh dance_02.bvh --music song.flac -o preview.mp4`
#[derive(clap::Args)]
pub struct Args {
    /// Dance files (BVH, NPZ, NPY, JSON, DeepMimic), one per dancer.
    #[arg(required = true)]
    dances: Vec<PathBuf>,
    /// The song: the video's sound, and what `--show-beats` flashes on. It must last at least
    /// as long as the dance.
    #[arg(long)]
    music: Option<PathBuf>,
    /// Output: .mp4, .gif or .png.
    #[arg(short, long)]
    out: PathBuf,
    /// Image size WIDTHxHEIGHT (even sides; a contact sheet's tiles are half of it).
    #[arg(long, default_value = "1280x720", value_parser = parse_size)]
    size: Size,
    /// Flash the frame's border on every beat of the song.
    #[arg(long, requires = "music")]
    show_beats: bool,
    /// Frames on a .png contact sheet.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u8).range(1..=64))]
    sheet_frames: u8,
}

/// clap value parser for `--size`.
pub fn parse_size(text: &str) -> Result<Size, String> {
    Size::parse(text).map_err(|e| e.to_string())
}

/// Draws `dances` to `out` with a progress bar (shared with `choreo generate --preview`).
pub fn draw(
    dances: &[PathBuf],
    music: Option<&std::path::Path>,
    out: &std::path::Path,
    opts: &PreviewOptions,
) -> anyhow::Result<()> {
    let bar = bar(
        1000,
        "{spinner} {msg:12} {bar:30} {pos}/{len} [{elapsed}<{eta}]",
        None,
    );
    bar.set_message("song");
    preview(dances, music, out, opts, &mut |p| match p {
        PreviewProgress::Song(f) => bar.set_position((f * 1000.0) as u64),
        PreviewProgress::Frames(done, total) => {
            if done == 1 {
                bar.set_message("drawing");
                bar.set_length(total as u64);
            }
            bar.set_position(done as u64);
        }
    })?;
    bar.finish_and_clear();
    Ok(())
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let opts = PreviewOptions {
        size: args.size,
        show_beats: args.show_beats,
        sheet_frames: usize::from(args.sheet_frames),
    };
    draw(&args.dances, args.music.as_deref(), &args.out, &opts)?;
    println!("{}", args.out.display());
    Ok(())
}

/// Time preview rendering: draw, then encode an MP4 with the song.
///
/// Samples dancers with the default model for the first `--seconds` of the song, then times
/// drawing every frame alone and the whole `.mp4` (drawing, H.264 and AAC, muxing; needs
/// ffmpeg). The target: 30 s of one dancer in under 30 s on 2 cores.
///
/// Example: `choreo bench render assets/sample-song.flac --dancers 4`
#[derive(clap::Args)]
pub struct BenchArgs {
    /// The song (e.g. assets/sample-song.flac, 32 s); it must last at least `--seconds`.
    song: PathBuf,
    /// Seconds of dance.
    #[arg(long, default_value_t = 30.0, value_parser = crate::args::positive)]
    seconds: f64,
    /// Dancers drawn together.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=64))]
    dancers: u16,
    /// Image size WIDTHxHEIGHT.
    #[arg(long, default_value = "1280x720", value_parser = parse_size)]
    size: Size,
}

pub fn bench(args: BenchArgs) -> anyhow::Result<()> {
    let r = choreo::preview::bench(
        &args.song,
        args.seconds,
        usize::from(args.dancers),
        args.size,
    )?;
    let (w, h) = (args.size.width, args.size.height);
    let seconds = r.frames as f64 / 24.0;
    println!(
        "render {} dancer{} x {} frames ({seconds:.1} s) at {w}x{h}, {} threads",
        r.dancers,
        if r.dancers == 1 { "" } else { "s" },
        r.frames,
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    println!(
        "  draw only:        {:6.2} s  {:7.1} frames/s  {:5.1}x real time",
        r.draw_s,
        r.frames as f64 / r.draw_s,
        seconds / r.draw_s
    );
    println!(
        "  mp4 with song:    {:6.2} s  {:7.1} frames/s  {:5.1}x real time",
        r.video_s,
        r.frames as f64 / r.video_s,
        seconds / r.video_s
    );
    Ok(())
}
