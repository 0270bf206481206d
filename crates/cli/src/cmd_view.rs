//! `choreo view DANCE... -o dance.html`: the dance in a browser; the page is
//! `choreo_render::write_page`, reached through `choreo::preview::view`.

use std::path::PathBuf;

/// Write a web page that plays dances with their song.
///
/// One self-contained HTML file (three.js, the viewer, the motion and the song are all inside
/// it, so it opens offline, from disk or any web server): the dancers as lit capsules on a
/// floor, play/pause (or the space bar), a scrub bar, playback speed, and an orbit camera
/// (drag to turn, wheel to zoom, right-drag to pan). The song's clock drives the animation, so
/// they stay together after pausing, scrubbing and speed changes.
///
/// Example: `choreo view dance_01.bvh dance_02.bvh --music song.flac -o dance.html`
#[derive(clap::Args)]
pub struct Args {
    /// Dance files (BVH, NPZ, NPY, JSON, DeepMimic), one per dancer, all of one skeleton.
    #[arg(required = true)]
    dances: Vec<PathBuf>,
    /// The song (FLAC, MP3, OGG/Opus, WAV, M4A): embedded in the page, it must last at least
    /// as long as the dance.
    #[arg(long)]
    music: Option<PathBuf>,
    /// Output page (.html).
    #[arg(short, long)]
    out: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    choreo::preview::view(&args.dances, args.music.as_deref(), &args.out)?;
    println!("{}", args.out.display());
    Ok(())
}
