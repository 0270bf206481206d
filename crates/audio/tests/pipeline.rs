//! End-to-end checks of the pipeline on real files: streaming equals in-memory, MIDI ground
//! truth is what the tempo map says, and the F-measure equals mir_eval's.

mod common;

use choreo_audio::beat_eval::f_measure;
use choreo_audio::{analyze_file, features, midi, prepare};

#[test]
fn streaming_analysis_equals_prepare_then_analyze() {
    for rel in ["loops/loop_amen_full.flac", "music/nexuiz/thunder.ogg"] {
        let p = choreo_testdata::path(rel);
        let streamed = analyze_file(&p, 24.0).unwrap();
        let audio = prepare(&p).unwrap();
        assert_eq!(audio.sample_rate, 44_100);
        let mem = features::analyze(&audio, 24.0).unwrap();
        assert_eq!(streamed.num_frames, mem.num_frames, "{rel}");
        // The gain is applied to samples in one path and to mel power in the other: equal up
        // to float rounding.
        let err = streamed
            .mfcc
            .iter()
            .flatten()
            .zip(mem.mfcc.iter().flatten())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(err < 1e-3, "{rel}: mfcc differs by {err}");
        assert_eq!(streamed.beat_times, mem.beat_times, "{rel}");
        assert_eq!(streamed.tempo_bpm, mem.tempo_bpm, "{rel}");
    }
}

#[test]
fn prepared_audio_is_at_minus_23_lufs() {
    let p = choreo_testdata::path("music/nexuiz/thunder.ogg"); // 11.025 kHz source
    let a = prepare(&p).unwrap();
    let l = choreo_audio::loudness::measure(&a.samples, a.sample_rate).unwrap();
    // Either at the target or held below it by the true-peak ceiling.
    assert!(l.integrated_lufs <= -23.0 + 0.05, "{l:?}");
    assert!(
        l.integrated_lufs > -23.05 || l.true_peak_dbtp() > -2.1,
        "{l:?}"
    );
    assert!(l.true_peak_dbtp() <= -2.0 + 0.1, "{l:?}");
}

#[test]
fn midi_render_and_tempo_map() {
    let mid = choreo_testdata::path("music/openmsx/no_work_song_redfarn.mid");
    let sf = choreo_testdata::path("music/TimGM6mb.sf2");
    let beats = midi::beat_times(&mid).unwrap();
    assert_eq!(beats[0], 0.0);
    // 110 BPM throughout (the report's ground truth for this song).
    for w in beats.windows(2) {
        assert!((w[1] - w[0] - 60.0 / 110.0).abs() < 1e-3, "{:?}", &w);
    }
    let (audio, beats2) = midi::render(&mid, &sf, 22_050).unwrap();
    assert_eq!(beats, beats2);
    assert_eq!(audio.sample_rate, 22_050);
    let last = *beats.last().unwrap();
    assert!(
        audio.duration_s() > last && audio.duration_s() < last + 3.0,
        "{}",
        audio.duration_s()
    );
    assert!(audio.samples.iter().any(|s| s.abs() > 0.01));
    let err =
        midi::render(&choreo_testdata::path("loops/loop_amen.flac"), &sf, 44_100).unwrap_err();
    assert!(err.to_string().contains("loop_amen.flac"), "{err}");
}

#[test]
fn f_measure_equals_mir_eval() {
    // Deterministic pseudo-random beat lists with jitter, extra and missing beats.
    let mut state = 12345u64;
    let mut rnd = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut cases = Vec::new();
    for k in 0..20 {
        let period = 0.3 + 0.4 * rnd();
        let reference: Vec<f64> = (0..40).map(|i| 1.0 + i as f64 * period).collect();
        let mut estimated = Vec::new();
        for t in &reference {
            if rnd() > 0.1 {
                estimated.push(t + (rnd() - 0.5) * 0.2);
            }
        }
        if k % 3 == 0 {
            estimated.extend((0..10).map(|_| 1.0 + rnd() * 40.0 * period));
        }
        estimated.sort_by(f64::total_cmp);
        cases.push((reference, estimated, if k % 2 == 0 { 0.07 } else { 0.05 }));
    }
    let json = format!(
        "[{}]",
        cases
            .iter()
            .map(|(r, e, w)| format!(
                "{{\"reference\": {r:?}, \"estimated\": {e:?}, \"window\": {w}}}"
            ))
            .collect::<Vec<_>>()
            .join(",")
    );
    let text =
        choreo_testdata::oracle::run_with_stdin::<&str>("audio_mir_eval.py", &[], json.as_bytes())
            .unwrap_or_else(|e| panic!("{e}"));
    let theirs: Vec<f64> = text
        .trim_matches(|c| c == '[' || c == ']')
        .split(',')
        .map(|v| v.trim().parse().unwrap())
        .collect();
    for ((r, e, w), t) in cases.iter().zip(&theirs) {
        let ours = f_measure(r, e, *w);
        assert!((ours - t).abs() < 1e-12, "ours {ours} mir_eval {t}");
    }
}
