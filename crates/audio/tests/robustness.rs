//! Bad and unusual input: every case gives a result or a clear error that names the file.
//! Fixtures are synthetic, generated at test time by `tools/oracles/audio_fixtures.py`.

mod common;

use std::path::{Path, PathBuf};

use choreo_audio::decode::{self, AudioStream};
use choreo_audio::features::{FeatureConfig, FeatureExtractor};
use choreo_audio::{AudioError, analyze_file, prepare};
use common::*;

fn fixtures() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().to_path_buf();
    run_oracle("audio_fixtures.py", &[p.display().to_string()]);
    (dir, p)
}

/// Beats of a 120 BPM click train must sit on the 0.5 s grid (phase free).
fn assert_120_bpm(path: &Path) {
    let f = analyze_file(path, 24.0).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        (f.tempo_bpm - 120.0).abs() < 2.0,
        "{}: tempo {}",
        path.display(),
        f.tempo_bpm
    );
    assert!(
        f.beat_times.len() >= 12,
        "{}: {:?}",
        path.display(),
        f.beat_times
    );
    for w in f.beat_times.windows(2) {
        assert!(
            (w[1] - w[0] - 0.5).abs() <= 0.021,
            "{}: {:?}",
            path.display(),
            f.beat_times
        );
    }
    assert_eq!(f.num_frames, f.mfcc.len());
    assert_eq!(
        f.beat_flags().iter().filter(|&&b| b).count(),
        f.beat_frames.len()
    );
}

#[test]
fn formats_channels_and_rates() {
    let (_d, dir) = fixtures();
    let cases = [
        ("clicks_120bpm_stereo.mp3", "mp3", 44_100, 2),
        ("clicks_120bpm_6ch.wav", "pcm_s16le", 48_000, 6),
        ("clicks_120bpm_8k.wav", "pcm_s16le", 8_000, 1),
        ("clicks_120bpm_96k.flac", "flac", 96_000, 2),
        ("clicks_120bpm.aiff", "pcm_s16be", 22_050, 1),
        ("clicks_120bpm.ogg", "vorbis", 44_100, 2),
        ("clicks_120bpm.opus", "opus", 48_000, 2),
    ];
    for (name, codec, rate, channels) in cases {
        let p = dir.join(name);
        let info = decode::probe(&p).unwrap();
        assert_eq!(
            (info.sample_rate, info.channels),
            (rate, channels),
            "{name}: {info:?}"
        );
        assert!(
            info.codec.contains(codec) || codec.contains(&info.codec),
            "{name}: codec {}",
            info.codec
        );
        let a = decode::load(&p).unwrap();
        assert!(
            (a.duration_s() - 8.0).abs() < 0.1,
            "{name}: {} s",
            a.duration_s()
        );
        let prepared = prepare(&p).unwrap();
        assert_eq!(prepared.sample_rate, 44_100);
        assert!((prepared.duration_s() - a.duration_s()).abs() < 1e-3);
        assert_120_bpm(&p);
    }
}

#[test]
fn opus_in_ogg_and_webm_decodes_like_libopus_through_librosa() {
    // librosa (libsndfile over libopus) decodes the same Ogg Opus file: the samples must agree,
    // which checks the pre-skip (a misaligned start would differ by whole clicks) and the gain.
    let (_d, dir) = fixtures();
    let ours = decode::load(&dir.join("clicks_120bpm.opus")).unwrap();
    assert_eq!(ours.sample_rate, 48_000);
    let bytes = std::fs::read(dir.join("clicks_120bpm_opus.f32")).unwrap();
    let theirs: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    // libsndfile also drops the end padding (under 20 ms); we keep it, as silence.
    assert!(
        ours.samples.len() >= theirs.len() && ours.samples.len() - theirs.len() < 960,
        "{} vs {} samples",
        ours.samples.len(),
        theirs.len()
    );
    let n = theirs.len();
    let diff = ours.samples[..n]
        .iter()
        .zip(&theirs)
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    eprintln!("Opus vs libopus (librosa): max sample difference {diff:.1e} over {n} samples");
    assert!(diff < 1e-5, "max sample difference {diff}");
    // The same Opus stream in WebM (Matroska), as browsers and downloaders save it.
    let webm = dir.join("clicks_120bpm.webm");
    let made = std::process::Command::new("ffmpeg")
        .args(["-hide_banner", "-loglevel", "error", "-y", "-i"])
        .arg(dir.join("clicks_120bpm.opus"))
        .args(["-c:a", "copy"])
        .arg(&webm)
        .status()
        .expect("ffmpeg (installed by scripts/test) remuxes the fixture");
    assert!(made.success());
    let info = decode::probe(&webm).unwrap();
    assert_eq!(
        (info.container.as_str(), info.codec.as_str()),
        ("matroska", "opus")
    );
    let from_webm = decode::load(&webm).unwrap();
    let m = from_webm.samples.len().min(n);
    assert!(from_webm.samples.len().abs_diff(ours.samples.len()) < 960);
    let diff = from_webm.samples[..m]
        .iter()
        .zip(&theirs)
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    assert!(diff < 1e-5, "WebM: max sample difference {diff}");
    assert_120_bpm(&webm);
}

#[test]
fn six_channels_are_averaged() {
    let (_d, dir) = fixtures();
    let a = decode::load(&dir.join("clicks_120bpm_6ch.wav")).unwrap();
    // Channels: 2 x click + 4 x hum (0.01 amplitude) -> the mean has the click at 1/3.
    let peak = a.samples.iter().fold(0f32, |m, s| m.max(s.abs()));
    assert!(peak > 0.15 && peak < 0.2, "peak {peak}");
}

#[test]
fn silence_has_no_beats() {
    let (_d, dir) = fixtures();
    let f = analyze_file(&dir.join("silence.wav"), 24.0).unwrap();
    assert!(f.beat_times.is_empty() && f.beat_frames.is_empty());
    assert_eq!(f.tempo_bpm, 0.0);
    assert_eq!(f.num_frames, 241);
    assert!(f.onset.iter().all(|&v| v == 0.0));
    assert!(f.mfcc.iter().flatten().all(|v| v.is_finite()));
}

fn assert_names_file(err: &AudioError, path: &Path) {
    let msg = err.to_string();
    assert!(
        msg.contains(&path.display().to_string()),
        "error does not name the file: {msg}"
    );
}

#[test]
fn empty_garbage_and_misnamed_files() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty.mp3");
    std::fs::write(&empty, b"").unwrap();
    let e = analyze_file(&empty, 24.0).unwrap_err();
    assert!(matches!(e, AudioError::Empty { .. }), "{e}");
    assert_names_file(&e, &empty);

    let text = dir.path().join("notes.wav");
    std::fs::write(&text, "this is not audio at all\n".repeat(100)).unwrap();
    let e = decode::load(&text).unwrap_err();
    assert!(matches!(e, AudioError::UnknownFormat { .. }), "{e}");
    assert_names_file(&e, &text);

    // A folder and a FIFO are named for what they are (and the FIFO is not opened: that
    // would wait for a writer forever).
    let e = decode::load(dir.path()).unwrap_err();
    assert!(
        e.to_string().ends_with("is a folder, not an audio file"),
        "{e}"
    );
    let fifo = dir.path().join("live.wav");
    let made = std::process::Command::new("mkfifo").arg(&fifo).status();
    if made.is_ok_and(|s| s.success()) {
        let e = decode::load(&fifo).unwrap_err();
        assert!(e.to_string().contains("is a device, pipe or socket"), "{e}");
        assert_names_file(&e, &fifo);
    }

    // A WAV header claiming 40 000 channels is refused before symphonia multiplies it.
    let mut many = std::fs::read(fixtures().1.join("clicks_120bpm_8k.wav")).unwrap();
    let fmt = many.windows(4).position(|w| w == b"fmt ").unwrap();
    many[fmt + 10..fmt + 12].copy_from_slice(&40_000u16.to_le_bytes());
    let crowd = dir.path().join("crowd.wav");
    std::fs::write(&crowd, many).unwrap();
    let e = decode::load(&crowd).unwrap_err().to_string();
    assert!(e.contains("channel count is 40000"), "{e}");

    let missing = dir.path().join("missing.ogg");
    let e = prepare(&missing).unwrap_err();
    assert!(matches!(e, AudioError::Io { .. }), "{e}");
    assert_names_file(&e, &missing);

    // A real OGG named .mp3 still decodes: the content decides, not the extension.
    let (_d, fx) = fixtures();
    let renamed = dir.path().join("actually_ogg.mp3");
    std::fs::copy(fx.join("clicks_120bpm.ogg"), &renamed).unwrap();
    assert_eq!(decode::probe(&renamed).unwrap().codec, "vorbis");
    assert_120_bpm(&renamed);
}

#[test]
fn truncated_mp3_decodes_what_is_there_or_errors_clearly() {
    let (_d, fx) = fixtures();
    let bytes = std::fs::read(fx.join("clicks_120bpm_stereo.mp3")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    // Cut in the middle of a frame: the first ~half decodes.
    let half = dir.path().join("half.mp3");
    std::fs::write(&half, &bytes[..bytes.len() / 2 + 77]).unwrap();
    let mut s = AudioStream::open(&half).unwrap();
    let mut out = Vec::new();
    while s.next_chunk(&mut out).unwrap() {}
    let secs = out.len() as f64 / 44_100.0;
    assert!(secs > 3.0 && secs < 5.0, "{secs} s decoded");
    let f = analyze_file(&half, 24.0).unwrap();
    assert!(f.beat_times.len() >= 4);
    // Only a few header bytes: an error naming the file, never a panic.
    for cut in [10usize, 200] {
        let tiny = dir.path().join(format!("cut{cut}.mp3"));
        std::fs::write(&tiny, &bytes[..cut]).unwrap();
        match analyze_file(&tiny, 24.0) {
            Ok(f) => assert!(f.num_frames > 0),
            Err(e) => assert_names_file(&e, &tiny),
        }
    }
}

/// A cut AIFF decodes what is there and says it was cut, as a cut WAV does (its reader
/// would otherwise look for chunks past the sound data and fail at the header).
#[test]
fn truncated_aiff_decodes_what_is_there() {
    let (_d, fx) = fixtures();
    let bytes = std::fs::read(fx.join("clicks_120bpm.aiff")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let half = dir.path().join("half.aiff");
    std::fs::write(&half, &bytes[..bytes.len() / 2 + 1]).unwrap();
    let mut s = AudioStream::open(&half).unwrap();
    let mut out = Vec::new();
    while s.next_chunk(&mut out).unwrap() {}
    assert!(s.truncated());
    // 22.05 kHz, 16-bit mono: half of the 8 s file, less the header.
    let secs = out.len() as f64 / 22_050.0;
    assert!((secs - 4.0).abs() < 0.01, "{secs} s decoded");
    let whole = decode::load(&fx.join("clicks_120bpm.aiff")).unwrap();
    assert_eq!(out[..], whole.samples[..out.len()]);
    assert!(analyze_file(&half, 24.0).unwrap().beat_times.len() >= 6);
}

#[test]
fn too_short_and_non_finite_input_are_errors() {
    let audio = choreo_audio::Audio {
        samples: vec![0.1; 2_000],
        sample_rate: 44_100,
    };
    let e = choreo_audio::features::analyze(&audio, 24.0).unwrap_err();
    assert!(matches!(e, AudioError::TooShort { .. }), "{e}");
    let mut bad = vec![0.0f32; 44_100];
    bad[1234] = f32::NAN;
    let e = choreo_audio::features::analyze(
        &choreo_audio::Audio {
            samples: bad,
            sample_rate: 44_100,
        },
        24.0,
    )
    .unwrap_err();
    assert!(e.to_string().contains("1234"), "{e}");
    assert!(choreo_audio::features::analyze(&audio, 0.0).is_err());
}

/// A long stream (20 minutes, pushed second by second) keeps only mel frames: the extractor's
/// memory is 128 floats per frame and grid, independent of how the samples arrive.
#[test]
fn long_stream_memory_is_per_frame_not_per_sample() {
    let cfg = FeatureConfig::new(24.0);
    let mut fx = FeatureExtractor::new(cfg, 44_100).unwrap();
    // A 20 s song looped (pushed one second at a time) stands in for a long file.
    let song = synthetic_song(120.0, 20.0).samples;
    let minutes = 20;
    for _ in 0..minutes * 3 {
        for second in song.chunks(44_100) {
            fx.push(second).unwrap();
            assert!(
                fx.buffered_samples() <= FeatureExtractor::BATCH_SAMPLES + 2 * 2048,
                "{}",
                fx.buffered_samples()
            );
        }
    }
    let frames = minutes * 60 * 24 + 1;
    let beat_frames = minutes * 60 * 100 + 1;
    // Every frame whose window is complete is stored as 128 mel floats, nothing else grows
    // (the last batch of samples may still be waiting).
    let stored = fx.stored_floats();
    let waiting = FeatureExtractor::BATCH_SAMPLES * (24 + 100) / 44_100 + 1;
    assert!(stored <= (frames + beat_frames) * 128, "{stored}");
    assert!(
        stored >= (frames + beat_frames - 4 - waiting) * 128,
        "{stored}"
    );
    let f = fx.finish(1.0).unwrap();
    assert_eq!(f.num_frames, frames);
    assert!((f.tempo_bpm - 120.0).abs() < 1.5, "{}", f.tempo_bpm);
}

/// An analysis limit stops the decoder at an exact sample: the result is the analysis of
/// the file's start alone, and a damaged tail past the limit is never read.
#[test]
fn an_analysis_limit_decodes_only_the_start() {
    let dir = tempfile::tempdir().unwrap();
    let song = synthetic_song(120.0, 60.0);
    let long = dir.path().join("long.wav");
    choreo_audio::wav::write_wav(&long, &song).unwrap();
    // Cut the file at 50 s while its header still says 60 s: reading it all finds the cut.
    let bytes = std::fs::read(&long).unwrap();
    std::fs::write(&long, &bytes[..44 + 50 * 44_100 * 2]).unwrap();
    let start = dir.path().join("start.wav");
    let first = choreo_audio::Audio {
        samples: song.samples[..20 * 44_100].to_vec(),
        sample_rate: 44_100,
    };
    choreo_audio::wav::write_wav(&start, &first).unwrap();

    let norm = choreo_audio::NormalizeConfig::default();
    let analyse = |path: &Path, max_seconds| {
        let cfg = FeatureConfig {
            max_seconds,
            ..FeatureConfig::new(24.0)
        };
        choreo_audio::analyze_file_with(path, &cfg, &norm, &mut |_| {}).unwrap()
    };
    let whole = analyse(&long, None);
    assert!(whole.truncated);
    assert!(
        (whole.duration_s - 50.0).abs() < 1e-9,
        "{}",
        whole.duration_s
    );

    let limited = analyse(&long, Some(20.0));
    assert!(!limited.truncated, "the cut at 50 s must not be reached");
    assert_eq!(limited.duration_s, 20.0);
    let excerpt = analyse(&start, None);
    assert_eq!(limited.features, excerpt.features);
    assert_eq!(limited.gain, excerpt.gain);
    assert_eq!(limited.features.num_frames, 20 * 24 + 1);

    // The same limit on audio already in memory gives the same features.
    let in_memory = choreo_audio::features::analyze_with(
        &song,
        &FeatureConfig {
            max_seconds: Some(20.0),
            ..FeatureConfig::new(24.0)
        },
    )
    .unwrap();
    let first_only = choreo_audio::features::analyze(&first, 24.0).unwrap();
    assert_eq!(in_memory, first_only);
}
