//! Parity with librosa 0.11 on real music (nexuiz OGG, sonic-pi FLAC loops, a rendered
//! openmsx MIDI song) and synthetic signals. The test runs `tools/oracles/audio_features.py`
//! on *our* prepared 44.1 kHz signal, so only the feature code is compared.
//!
//! Acceptance bounds (what "librosa-exact" means for this crate): mel dB and MFCC max abs error
//! <= 1e-3, onset envelope correlation >= 0.999, beats identical within +-1 frame for >= 95% of
//! beats.

mod common;

use choreo_audio::features::{FeatureConfig, analyze_detailed};
use choreo_audio::{Audio, prepare};
use common::*;

fn inputs() -> Vec<(String, Audio)> {
    let mut v = Vec::new();
    for name in ["brokenlight", "chaos-fog"] {
        let p = choreo_testdata::path(&format!("music/nexuiz/{name}.ogg"));
        v.push((name.to_string(), excerpt(&prepare(&p).unwrap(), 30.0, 25.0)));
    }
    for name in ["loop_amen_full", "loop_compus", "loop_tabla"] {
        let p = choreo_testdata::path(&format!("loops/{name}.flac"));
        v.push((name.to_string(), prepare(&p).unwrap()));
    }
    let (midi, _) = choreo_audio::midi::render(
        &choreo_testdata::path("music/openmsx/keep_on_rolling.mid"),
        &choreo_testdata::path("music/TimGM6mb.sf2"),
        44_100,
    )
    .unwrap();
    v.push(("keep_on_rolling".into(), excerpt(&midi, 10.0, 25.0)));
    v.push(("synthetic_128bpm".into(), synthetic_song(128.0, 20.0)));
    v
}

fn max_abs(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

fn check(fps: f64, frames: &str) {
    let dir = tempfile::tempdir().unwrap();
    let inputs = inputs();
    let mut args = vec![
        "--out".to_string(),
        dir.path().display().to_string(),
        "--fps".into(),
        fps.to_string(),
        "--frames".into(),
        frames.into(),
    ];
    for (name, audio) in &inputs {
        let p = dir.path().join(format!("{name}.f32"));
        write_f32(&p, &audio.samples);
        args.push(p.display().to_string());
    }
    run_oracle("audio_features.py", &args);
    let cfg = FeatureConfig::new(fps);
    let mut failures = Vec::new();
    for (name, audio) in &inputs {
        let npz = dir.path().join(format!("{name}.npz"));
        let (feats, detail) = analyze_detailed(audio, &cfg).unwrap();
        let (mel, shape) = npz_f32(&npz, "mel_db");
        assert_eq!(shape[0] as usize, feats.num_frames, "{name}: frame count");
        let (mfcc, _) = npz_f32(&npz, "mfcc");
        let (delta, _) = npz_f32(&npz, "delta");
        let (onset, _) = npz_f32(&npz, "onset");
        let (beat_onset, _) = npz_f32(&npz, "beat_onset");
        let tempo = npz_f64(&npz, "tempo")[0];
        let beats = npz_i64(&npz, "beats");
        let ours_mfcc: Vec<f32> = feats.mfcc.iter().flatten().copied().collect();
        let ours_delta: Vec<f32> = feats.mfcc_delta.iter().flatten().copied().collect();
        let e_mel = max_abs(&detail.mel_db, &mel);
        let e_mfcc = max_abs(&ours_mfcc, &mfcc);
        let e_delta = max_abs(&ours_delta, &delta);
        let c_onset = correlation(&feats.onset, &onset);
        let c_beat_onset = correlation(&detail.beat_onset, &beat_onset);
        let agree = beat_agreement(&detail.beat_grid_frames, &beats, 1);
        println!(
            "{name:>18} @{fps} fps: mel {e_mel:.2e} dB, mfcc {e_mfcc:.2e}, delta {e_delta:.2e}, \
             onset r={c_onset:.6}, beat-onset r={c_beat_onset:.6}, tempo {:.2}/{tempo:.2}, \
             beats {}/{} agree {:.1}%",
            feats.tempo_bpm,
            detail.beat_grid_frames.len(),
            beats.len(),
            100.0 * agree
        );
        if e_mel > 1e-3 || e_mfcc > 1e-3 || e_delta > 1e-3 {
            failures.push(format!("{name}: mel {e_mel} mfcc {e_mfcc} delta {e_delta}"));
        }
        if c_onset < 0.999 || c_beat_onset < 0.999 {
            failures.push(format!("{name}: onset r {c_onset} / {c_beat_onset}"));
        }
        if agree < 0.95 || (feats.tempo_bpm - tempo).abs() > 1e-6 {
            failures.push(format!(
                "{name}: beats agree {agree}, tempo {} vs {tempo}",
                feats.tempo_bpm
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "parity failures:\n{}",
        failures.join("\n")
    );
}

#[test]
fn librosa_parity_integer_hop_100fps() {
    check(100.0, "librosa");
}

#[test]
fn librosa_parity_exact_grid_24fps() {
    check(24.0, "exact");
}
