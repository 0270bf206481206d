//! `cargo xtask following-plot`: the figure of docs/ that shows whether a model's dance follows
//! the music's loudness. One song is danced twice by the same model and seeds: hearing its own
//! music, and hearing another song's (the shuffled-music control). The SVG plots the song's
//! loudness envelope over the dance-energy envelope (mean joint speed) of both, each smoothed
//! like the energy-following metric (2 s FWHM), with the Pearson r of each dance against both
//! songs' loudness: a dance that follows what it hears correlates more with the loudness it
//! heard than with the other one, even when the two songs rise and fall alike.

use std::path::PathBuf;

use anyhow::Context;
use choreo::{DanceOptions, Dancer, ModelSource, Precision};
use choreo_eval::music_following::{pearson, smooth_envelope, speed_envelope};
use plotters::prelude::*;

#[derive(clap::Args)]
pub struct Args {
    /// Model folder (an export or a run's checkpoint).
    #[arg(long)]
    model: PathBuf,
    /// The song danced to (ideally one with a quiet passage and a loud one).
    song: PathBuf,
    /// The song whose music the control hears instead.
    #[arg(long)]
    shuffled: PathBuf,
    /// Seconds of the song to dance.
    #[arg(long, default_value_t = 60.0)]
    seconds: f64,
    /// Dancers per condition; their energy envelopes are averaged.
    #[arg(long, default_value_t = 4)]
    dancers: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Classifier-free music guidance weight (1: off).
    #[arg(long, default_value_t = 1.0)]
    music_guidance: f32,
    /// Output SVG.
    #[arg(long, short)]
    out: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let dancer = Dancer::load(&ModelSource::Dir(args.model.clone()), Precision::F32)?;
    let fps = dancer.fps();
    let own = dancer.analyze(&args.song, &mut |_| {})?.features;
    let other = dancer.analyze(&args.shuffled, &mut |_| {})?.features;
    let frames = own
        .num_frames
        .min(other.num_frames)
        .min((args.seconds * fps).round() as usize);
    // Raw samples: no retiming, no smoothing, so the figure shows what the network does.
    let opts = DanceOptions {
        dancers: args.dancers,
        seed: args.seed,
        seconds: Some(frames as f64 / fps),
        smooth: 0.0,
        beat_sync: false,
        music_guidance: args.music_guidance,
        ..DanceOptions::default()
    };
    let energy = |features| -> anyhow::Result<Vec<f64>> {
        let dances = dancer.dance(features, &opts, &mut |_, _| {})?;
        let mut mean = vec![0.0; frames - 1];
        for motion in &dances.motions {
            for (m, v) in mean.iter_mut().zip(speed_envelope(motion)) {
                *m += v / dances.motions.len() as f64;
            }
        }
        Ok(smooth_envelope(&mean, fps))
    };
    let heard_own = energy(&own)?;
    let heard_other = energy(&other)?;
    let loud = |f: &choreo_audio::SongFeatures| -> Vec<f64> {
        let x: Vec<f64> = (1..frames).map(|k| f64::from(f.mfcc[k][0])).collect();
        smooth_envelope(&x, fps)
    };
    let (loud_own, loud_other) = (loud(&own), loud(&other));
    // The dance starts from a calm real seed pose and takes a few seconds to reach its level,
    // which a quiet intro rewards whatever the model hears: r is also given past that start.
    let settled = ((SETTLE_SECONDS * fps) as usize).min(loud_own.len() / 2);
    // r[dance][loudness]: [whole song, past the settling time], dance 0 heard the song.
    let r = |energy: &[f64], loud: &[f64]| {
        [
            pearson(energy, loud),
            pearson(&energy[settled..], &loud[settled..]),
        ]
    };
    let r = [
        [r(&heard_own, &loud_own), r(&heard_own, &loud_other)],
        [r(&heard_other, &loud_own), r(&heard_other, &loud_other)],
    ];
    let (own, other) = (name(&args.song), name(&args.shuffled));
    for (dance, heard) in [(0, &own), (1, &other)] {
        println!(
            "hearing {heard}: r = {:.3} with the loudness of {own}, {:.3} with that of {other}; \
             after {SETTLE_SECONDS} s: {:.3} and {:.3}",
            r[dance][0][0], r[dance][1][0], r[dance][0][1], r[dance][1][1],
        );
    }
    draw(
        &args,
        fps,
        [&loud_own, &loud_other],
        [&heard_own, &heard_other],
        r,
    )
    .with_context(|| format!("drawing {}", args.out.display()))
}

/// Seconds after which the dance is taken to have left its seed pose behind.
const SETTLE_SECONDS: f64 = 20.0;

fn name(p: &std::path::Path) -> String {
    p.file_stem()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned())
}

fn draw(
    args: &Args,
    fps: f64,
    loud: [&Vec<f64>; 2],
    energy: [&Vec<f64>; 2],
    r: [[[f64; 2]; 2]; 2],
) -> anyhow::Result<()> {
    let root = SVGBackend::new(&args.out, (900, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, bottom) = root.split_vertically(260);
    let seconds = loud[0].len() as f64 / fps;
    let series = |x: &[f64]| -> Vec<(f64, f64)> {
        x.iter()
            .enumerate()
            .map(|(k, &v)| ((k + 1) as f64 / fps, v))
            .collect()
    };
    let span = |xs: &[&Vec<f64>]| {
        let lo = xs
            .iter()
            .flat_map(|x| x.iter())
            .copied()
            .fold(f64::INFINITY, f64::min);
        let hi = xs
            .iter()
            .flat_map(|x| x.iter())
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        let pad = 0.05 * (hi - lo).max(1e-6);
        (lo - pad)..(hi + pad)
    };
    let (own, other) = (name(&args.song), name(&args.shuffled));
    let mut chart = ChartBuilder::on(&top)
        .caption(
            format!("music loudness (MFCC 0, 2 s envelope): {own}"),
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..seconds, span(&loud))?;
    chart
        .configure_mesh()
        .x_desc("seconds")
        .y_desc("MFCC 0")
        .draw()?;
    chart
        .draw_series(LineSeries::new(series(loud[0]), BLACK.stroke_width(2)))?
        .label(format!("{own} (the song danced to)"))
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    chart
        .draw_series(LineSeries::new(series(loud[1]), RGBColor(150, 150, 150)))?
        .label(format!("{other} (what the control hears)"))
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RGBColor(150, 150, 150)));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;

    let mut chart = ChartBuilder::on(&bottom)
        .caption(
            format!(
                "dance energy (mean joint speed, 2 s envelope), {} dancers, guidance {}",
                args.dancers, args.music_guidance
            ),
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..seconds, span(&energy))?;
    chart
        .configure_mesh()
        .x_desc("seconds")
        .y_desc("m/s")
        .draw()?;
    let blue = RGBColor(30, 90, 200);
    let red = RGBColor(200, 60, 40);
    chart
        .draw_series(LineSeries::new(series(energy[0]), blue.stroke_width(2)))?
        .label(format!(
            "hearing {own}: r = {:.2} with its loudness, {:.2} with {other}'s \
             (after {SETTLE_SECONDS} s: {:.2}, {:.2})",
            r[0][0][0], r[0][1][0], r[0][0][1], r[0][1][1]
        ))
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], blue.stroke_width(2)));
    chart
        .draw_series(LineSeries::new(series(energy[1]), red.stroke_width(2)))?
        .label(format!(
            "hearing {other}: r = {:.2} with its loudness, {:.2} with {own}'s \
             (after {SETTLE_SECONDS} s: {:.2}, {:.2})",
            r[1][1][0], r[1][0][0], r[1][1][1], r[1][0][1]
        ))
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], red.stroke_width(2)));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}
