//! `choreo audio beats` (the learned tracker by default), `beat-train` and `beat-eval` end to
//! end: the shipped beat network on the sample song, a tiny network trained on two rendered
//! MIDI songs and scored, and the errors a user meets.

mod common;

use common::{choreo, sample_song, succeeds, text};

#[test]
fn learned_beats_by_default_of_the_sample_song_with_downbeats_and_a_click_track() {
    let dir = tempfile::tempdir().unwrap();
    let song = sample_song();
    let o = succeeds(
        &[
            "audio",
            "beats",
            song.to_str().unwrap(),
            "--click",
            "click.wav",
        ],
        dir.path(),
    );
    let out = String::from_utf8_lossy(&o.stdout);
    let header = out.lines().next().unwrap_or_default();
    assert!(header.contains("(learned tracker)"), "{out}");
    let rows: Vec<(f64, i64, u8)> = out
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            (
                f[0].parse().unwrap(),
                f[1].parse().unwrap(),
                f[2].parse().unwrap(),
            )
        })
        .collect();
    // A 32 s song of steady loops: dozens of beats, increasing, a bar every 3 or 4 of them.
    assert!(rows.len() > 30, "{out}");
    assert!(rows.windows(2).all(|w| w[1].0 > w[0].0), "{out}");
    let downbeats = rows.iter().filter(|r| r.2 == 1).count();
    assert!(
        downbeats * 3 <= rows.len() + 3 && downbeats * 5 >= rows.len() - 5,
        "{out}"
    );
    assert!(
        rows.iter().all(|r| (r.0 * 24.0).round() as i64 == r.1),
        "{out}"
    );
    assert!(dir.path().join("click.wav").metadata().unwrap().len() > 1000);
}

#[test]
fn a_tiny_network_trains_on_two_songs_and_is_scored_per_fold() {
    let dir = tempfile::tempdir().unwrap();
    let midi = |name: &str| choreo_testdata::path(&format!("music/openmsx/{name}.mid"));
    let (a, b) = (midi("no_work_song_redfarn"), midi("city_blues_redfarn"));
    let extra = midi("moo_redfarn");
    let sf = choreo_testdata::path("music/TimGM6mb.sf2");
    let trained = succeeds(
        &[
            "audio",
            "beat-train",
            a.to_str().unwrap(),
            b.to_str().unwrap(),
            "--extra",
            extra.to_str().unwrap(),
            "--soundfont",
            sf.to_str().unwrap(),
            "--folds",
            "2",
            "--steps",
            "4",
            "--channels",
            "4",
            "-o",
            "nets",
        ],
        dir.path(),
    );
    // Each fold network hears the other song's five versions and the extra song; the
    // network on all songs both songs' ten and the extra song.
    let log = String::from_utf8_lossy(&trained.stdout);
    for (name, renders) in [("fold0", 6), ("fold1", 6), ("all", 11)] {
        assert!(
            dir.path()
                .join(format!("nets/{name}.safetensors"))
                .is_file()
        );
        assert!(
            log.lines().any(|l| l.starts_with(&format!("{name}: "))
                && l.contains(&format!(", {renders} renders -> "))),
            "{log}"
        );
    }
    let o = succeeds(
        &[
            "audio",
            "beat-eval",
            a.to_str().unwrap(),
            b.to_str().unwrap(),
            "--soundfont",
            sf.to_str().unwrap(),
            "--weights-dir",
            "nets",
            "--folds",
            "2",
        ],
        dir.path(),
    );
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("| no_work_song_redfarn "), "{out}");
    assert!(out.contains("| city_blues_redfarn "), "{out}");
    assert!(
        out.contains("mean over 2 songs (each scored by the fold network that never heard it)"),
        "{out}"
    );
    // The librosa-equivalent column is the tracker's known score on these two songs.
    assert!(out.contains("librosa-equivalent tracker: F 0.998"), "{out}");
}

#[test]
fn the_shipped_network_tracks_a_song_it_was_trained_on() {
    let dir = tempfile::tempdir().unwrap();
    let song = choreo_testdata::path("music/openmsx/mighty_giant_run.mid");
    let sf = choreo_testdata::path("music/TimGM6mb.sf2");
    let weights = common::repo().join("models/beats/weights.safetensors");
    let o = succeeds(
        &[
            "audio",
            "beat-eval",
            song.to_str().unwrap(),
            "--soundfont",
            sf.to_str().unwrap(),
            "--weights",
            weights.to_str().unwrap(),
        ],
        dir.path(),
    );
    let out = String::from_utf8_lossy(&o.stdout);
    // librosa's tracker hears this 160 BPM song at 2/3 of its tempo (F 0.395); the network
    // keeps it (a training song: a regression check, not a held-out score).
    let row = out
        .lines()
        .find(|l| l.starts_with("| mighty_giant_run"))
        .unwrap_or_default();
    let cells: Vec<f64> = row
        .split('|')
        .filter_map(|c| c.trim().parse().ok())
        .collect();
    assert!(
        cells.len() == 9 && cells[2] > 0.9 && cells[6] < 0.5,
        "{out}"
    );
}

#[test]
fn bad_inputs_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("fake.safetensors"), b"not a weight file").unwrap();
    let song = choreo_testdata::path("music/openmsx/mighty_giant_run.mid");
    let sf = choreo_testdata::path("music/TimGM6mb.sf2");
    let o = choreo(
        &[
            "audio",
            "beat-eval",
            song.to_str().unwrap(),
            "--soundfont",
            sf.to_str().unwrap(),
            "--weights",
            "fake.safetensors",
        ],
        dir.path(),
    );
    assert!(!o.status.success());
    assert!(text(&o).contains("fake.safetensors"), "{}", text(&o));
    let o = choreo(
        &["audio", "beats", "missing.ogg", "--tracker", "learned"],
        dir.path(),
    );
    assert!(!o.status.success());
    assert!(text(&o).contains("missing.ogg"), "{}", text(&o));
}
