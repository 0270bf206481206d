//! End-to-end `choreo data build` (learned beats) -> `choreo train` (with a resume) ->
//! `--export-only` -> `choreo generate --model` on a small real corpus and the tiny model preset.

mod common;

use common::{sample_song, succeeds, text};

#[test]
fn build_train_resume_export_generate() {
    let dir = tempfile::tempdir().unwrap();
    let data = choreo_testdata::root();
    let built = text(&succeeds(
        &[
            "data",
            "build",
            "--out",
            "corpus",
            "--data",
            data.to_str().unwrap(),
            "--songs-per-source",
            "1",
            "--max-seconds",
            "30",
        ],
        dir.path(),
    ));
    assert!(
        built.contains("corpus:") && built.contains("min of music-dance pairs"),
        "{built}"
    );
    let info = text(&succeeds(&["data", "info", "corpus"], dir.path()));
    assert!(info.contains("3 songs"), "{info}");

    let config = "corpus = 'corpus'\nrun_dir = 'run'\nexport = 'model'\npreset = 'tiny'\n\
                  [train]\nepochs = 1\nbatch_size = 2\nwindow = 64\nmax_steps = 2\n\
                  checkpoint_every_steps = 1\n";
    std::fs::write(dir.path().join("train.toml"), config).unwrap();
    let first = text(&succeeds(&["train", "--config", "train.toml"], dir.path()));
    assert!(first.contains("trained 2 steps"), "{first}");
    // Resume with a larger step budget: continues from step 2 instead of starting over.
    let more = config.replace("max_steps = 2", "max_steps = 3");
    std::fs::write(dir.path().join("train.toml"), more).unwrap();
    let resumed = text(&succeeds(
        &["train", "--config", "train.toml", "--resume"],
        dir.path(),
    ));
    assert!(resumed.contains("trained 3 steps"), "{resumed}");
    let log = std::fs::read_to_string(dir.path().join("run/progress.csv")).unwrap();
    assert_eq!(log.lines().count(), 1 + 3, "{log}");
    assert!(dir.path().join("model/weights.safetensors").is_file());
    // `data build` takes the learned tracker's beats by default, and the model remembers it so
    // `generate` hears new songs' beats from the same tracker.
    let prep = std::fs::read_to_string(dir.path().join("model/preprocessing.json")).unwrap();
    assert!(prep.contains("\"beat_tracker\": \"learned\""), "{prep}");

    let song = sample_song();
    let generated = text(&succeeds(
        &[
            "generate",
            song.to_str().unwrap(),
            "-o",
            "d.bvh",
            "--model",
            "model",
            "--seconds",
            "3",
        ],
        dir.path(),
    ));
    assert!(generated.contains("72 frames"), "{generated}");
    assert!(generated.contains("(learned tracker)"), "{generated}");
    let m = choreo_motion::io::read(&dir.path().join("d.bvh")).unwrap();
    assert_eq!(m.num_frames(), 72);
}
