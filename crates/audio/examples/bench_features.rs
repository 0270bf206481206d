//! Times choreo's features + beats on one song, stage by stage, without building the CLI (and
//! burn): `cargo run --release -p choreo-audio --example bench_features -- SONG [REPEAT]`.
//! `cargo xtask bench-audio --librosa` prints the librosa comparison; this example exists so the
//! audio crate's speed can be measured in a release build in about a minute.

use std::path::PathBuf;
use std::time::Instant;

use choreo_audio::features::{FeatureConfig, FeatureExtractor};
use choreo_audio::mel::MelFilterbank;
use choreo_audio::stft::{FrameGrid, Spectrum, SpectrumPrecision, StreamingStft};

fn best<T>(repeat: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut out = None;
    for _ in 0..repeat.max(1) {
        let t = Instant::now();
        let v = f();
        best = best.min(t.elapsed().as_secs_f64());
        out = Some(v);
    }
    (best, out.unwrap_or_else(|| unreachable!()))
}

/// One grid's STFT + mel power, the way the extractor runs it (frames in parallel).
fn stft_mel(samples: &[f32], fps: f64, precision: SpectrumPrecision) -> usize {
    let grid = FrameGrid::new(44_100, fps).unwrap_or_else(|e| panic!("{e}"));
    let fb = MelFilterbank::slaney(44_100, 2048, 128, 0.0, 22_050.0);
    let mut stft =
        StreamingStft::with_precision(grid, 2048, precision).unwrap_or_else(|e| panic!("{e}"));
    let mut rows = Vec::new();
    let row = |p: Spectrum<'_>, out: &mut [f32]| fb.apply_spectrum(p, out);
    stft.push_rows(samples, 128, &mut rows, &row)
        .unwrap_or_else(|e| panic!("{e}"));
    rows.len() / 128
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = PathBuf::from(args.next().ok_or("usage: bench_features SONG [REPEAT]")?);
    let repeat: usize = args.next().map_or(Ok(3), |s| s.parse())?;
    let (t_prep, audio) = best(1, || choreo_audio::prepare(&path));
    let audio = audio?;
    let secs = audio.duration_s();
    println!(
        "song: {} ({secs:.1} s), prepare {t_prep:.3} s",
        path.display()
    );
    let cfg = FeatureConfig::new(24.0);
    let (t_feat, f) = best(repeat, || -> Result<_, choreo_audio::AudioError> {
        let mut fx = FeatureExtractor::new(cfg, audio.sample_rate)?;
        for c in audio.samples.chunks(1 << 14) {
            fx.push(c)?;
        }
        fx.finish(1.0)
    });
    let f = f?;
    println!(
        "features+beats (in memory): {t_feat:.3} s, {} frames, {:.1} BPM, {} beats",
        f.num_frames,
        f.tempo_bpm,
        f.beat_times.len()
    );
    let (t, n) = best(repeat, || {
        stft_mel(&audio.samples, 24.0, SpectrumPrecision::F64)
    });
    println!("  stage: 24 fps STFT+mel f64 ({n} frames, before the tail): {t:.3} s");
    let (t, n) = best(repeat, || {
        stft_mel(&audio.samples, 100.0, SpectrumPrecision::F32)
    });
    println!("  stage: 100 fps STFT+mel f32 ({n} frames, before the tail): {t:.3} s");
    let (t, _) = best(repeat, || -> Result<_, choreo_audio::AudioError> {
        let mut fx = FeatureExtractor::new(cfg, audio.sample_rate)?;
        fx.push(&audio.samples)?;
        fx.finish(1.0)
    });
    println!("features+beats, one push (as `choreo bench audio`): {t:.3} s");
    let mut finish = f64::INFINITY;
    for _ in 0..repeat {
        let mut fx = FeatureExtractor::new(cfg, audio.sample_rate)?;
        fx.push(&audio.samples)?;
        let t = Instant::now();
        std::hint::black_box(fx.finish(1.0)?);
        finish = finish.min(t.elapsed().as_secs_f64());
    }
    println!("  stage: finish (dB, MFCC, onsets, tempo, DP): {finish:.3} s");
    let (t, _) = best(repeat, || -> Result<_, choreo_audio::AudioError> {
        let mut fx = FeatureExtractor::new(cfg, audio.sample_rate)?;
        fx.push(&audio.samples)?;
        Ok(fx)
    });
    println!("  stage: push only (both grids, 2 threads): {t:.3} s");
    let mut fx = FeatureExtractor::new(cfg, audio.sample_rate)?;
    fx.push(&audio.samples)?;
    let (_, detail) = fx.finish_detailed(1.0)?;
    let env = &detail.beat_onset;
    let beat_db: Vec<f32> = {
        // The beat grid's dB mel spectrogram, rebuilt for timing the onset stage alone.
        let grid = FrameGrid::new(44_100, 100.0)?;
        let fb = MelFilterbank::slaney(44_100, 2048, 128, 0.0, 22_050.0);
        let mut stft = StreamingStft::with_precision(grid, 2048, SpectrumPrecision::F32)?;
        let mut mel = Vec::new();
        let mut row = vec![0.0; 128];
        let mut sink = |_: usize, p: &[f64]| {
            fb.apply(p, &mut row);
            mel.extend(row.iter().map(|&v| choreo_audio::mel::db_f32(v as f32)));
        };
        stft.push(&audio.samples, &mut sink)?;
        stft.finish(&mut sink)?;
        mel
    };
    let (t, _) = best(repeat, || {
        choreo_audio::onset::onset_strength(
            &beat_db,
            128,
            2048,
            441.0,
            choreo_audio::onset::Aggregate::Median,
        )
    });
    println!("  stage: median onset envelope: {t:.3} s");
    let (t, _) = best(repeat, || {
        choreo_audio::tempo::tempo(env, 44_100, 441.0, &Default::default())
    });
    println!(
        "  stage: tempo (tempogram of {} frames): {t:.3} s",
        env.len()
    );
    let (t, _) = best(repeat, || {
        choreo_audio::beat::track_with_tempo(env, 100.0, f.tempo_bpm, 100.0, true)
    });
    println!("  stage: beat DP: {t:.3} s");
    let learned = FeatureConfig {
        tracker: choreo_audio::features::BeatTracker::Learned,
        ..cfg
    };
    let (t, _) = best(repeat, || -> Result<_, choreo_audio::AudioError> {
        let mut fx = FeatureExtractor::new(learned, audio.sample_rate)?;
        fx.push(&audio.samples)?;
        fx.finish(1.0)
    });
    println!("features + learned beats, one push: {t:.3} s");
    let input = choreo_audio::beat_input::from_mel_db(&beat_db, 128)?;
    let net = choreo_audio::beat_net::shipped()?;
    let (t, act) = best(repeat, || net.activation(&input));
    println!(
        "  stage: beat network ({} frames): {t:.3} s",
        input.num_frames
    );
    let dbn = choreo_audio::beat_net::dbn_config();
    let (t, beats) = best(repeat, || choreo_audio::beat_dbn::decode(&act.beat, &dbn));
    println!("  stage: beat DBN ({} beats): {t:.3} s", beats?.len());
    Ok(())
}
