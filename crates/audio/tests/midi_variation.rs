//! MIDI ground truth for the learned beat tracker: downbeats from time signatures, and song
//! variations (tempo, instruments) whose beat grid stays exact.

use choreo_audio::midi::{self, MidiRenderer, Variation, beat_grid, read_midi, vary};

#[test]
fn downbeats_are_bar_starts_among_the_beats() {
    let mid = choreo_testdata::path("music/openmsx/no_work_song_redfarn.mid");
    let grid = beat_grid(&mid).unwrap();
    assert!(grid.downbeats.len() > 10);
    assert!(grid.downbeats.iter().all(|d| grid.beats.contains(d)));
    // 4/4: a bar every 4 quarter notes from the first beat.
    let every_fourth: Vec<f64> = grid.beats.iter().copied().step_by(4).collect();
    assert_eq!(grid.downbeats, every_fourth);
}

#[test]
fn a_tempo_variation_scales_every_beat_and_keeps_the_bars() {
    let mid = choreo_testdata::path("music/openmsx/keep_on_rolling.mid");
    let bytes = read_midi(&mid).unwrap();
    let original = beat_grid(&mid).unwrap();
    let faster = Variation {
        tempo_scale: 1.25,
        program_seed: Some(3),
    };
    let dir = tempfile::tempdir().unwrap();
    let varied = dir.path().join("varied.mid");
    std::fs::write(&varied, vary(&mid, &bytes, &faster).unwrap()).unwrap();
    let grid = beat_grid(&varied).unwrap();
    assert_eq!(grid.beats.len(), original.beats.len());
    assert_eq!(grid.downbeats.len(), original.downbeats.len());
    for (a, b) in original.beats.iter().zip(&grid.beats) {
        // Tempos are whole microseconds per beat: rounding drifts by far less than a frame.
        assert!((a / 1.25 - b).abs() < 1e-3, "{a} / 1.25 vs {b}");
    }
    // The instruments change, the notes and their timing do not.
    let same_tempo = Variation {
        tempo_scale: 1.0,
        program_seed: Some(3),
    };
    let swapped = vary(&mid, &bytes, &same_tempo).unwrap();
    assert_ne!(swapped, bytes);
    std::fs::write(&varied, &swapped).unwrap();
    assert_eq!(beat_grid(&varied).unwrap(), original);
    // As written, the song re-encodes to the same grid.
    std::fs::write(&varied, vary(&mid, &bytes, &Variation::ORIGINAL).unwrap()).unwrap();
    assert_eq!(beat_grid(&varied).unwrap(), original);
}

#[test]
fn a_rendered_variation_is_shorter_by_its_tempo() {
    let mid = choreo_testdata::path("music/openmsx/no_work_song_redfarn.mid");
    let renderer = MidiRenderer::new(&choreo_testdata::path("music/TimGM6mb.sf2")).unwrap();
    let bytes = read_midi(&mid).unwrap();
    let (slow, g_slow) = renderer
        .render_bytes(&mid, &bytes, 22_050)
        .expect("original");
    let fast_bytes = vary(
        &mid,
        &bytes,
        &Variation {
            tempo_scale: 1.5,
            program_seed: None,
        },
    )
    .unwrap();
    let (fast, g_fast) = renderer.render_bytes(&mid, &fast_bytes, 22_050).unwrap();
    let ratio = (slow.duration_s() - 1.0) / (fast.duration_s() - 1.0);
    assert!((ratio - 1.5).abs() < 0.05, "duration ratio {ratio}");
    assert!((g_slow.beats[8] / g_fast.beats[8] - 1.5).abs() < 1e-3);
    let (_, old) =
        midi::render(&mid, &choreo_testdata::path("music/TimGM6mb.sf2"), 22_050).unwrap();
    assert_eq!(old, g_slow.beats);
}

#[test]
fn impossible_variations_are_refused() {
    let mid = choreo_testdata::path("music/openmsx/no_work_song_redfarn.mid");
    let bytes = read_midi(&mid).unwrap();
    for scale in [0.0, f64::NAN, 10.0, -1.0] {
        let v = Variation {
            tempo_scale: scale,
            program_seed: None,
        };
        let e = vary(&mid, &bytes, &v).unwrap_err();
        assert!(e.to_string().contains("tempo scale"), "{e}");
    }
    let e = vary(&mid, b"MThd nonsense", &Variation::ORIGINAL).unwrap_err();
    assert!(e.to_string().contains("no_work_song_redfarn"), "{e}");
}
