//! End-to-end `choreo generate` with the embedded default model: the CC0 sample song to a BVH
//! that choreo_motion reads back, several dancers, and bad inputs (corrupt file, 0.5 s clip,
//! silence) that end in a clear message or a sensible dance, never a panic or a damaged output.

mod common;

use choreo_audio::{Audio, wav::write_wav};
use common::{choreo, sample_song, succeeds, text};
use std::path::Path;

/// `choreo generate <sample song> -o out <extra>` in `dir`; panics with the output on failure.
fn generate(dir: &Path, out: &str, extra: &[&str]) -> String {
    let song = sample_song();
    let mut args = vec!["generate", song.to_str().unwrap(), "-o", out];
    args.extend_from_slice(extra);
    let o = succeeds(&args, dir);
    text(&o)
}

/// `path` holds `frames` frames at 24 fps of a standing dancer: head above hips above ankles,
/// feet near the floor (checked at frame 100).
fn assert_standing_dance(path: &Path, frames: usize) {
    let motion = choreo_motion::io::read(path).unwrap();
    assert_eq!(motion.num_frames(), frames);
    assert!((motion.fps().get() - 24.0).abs() < 1e-6);
    let h36m = choreo_motion::retarget::to_h36m(&motion).unwrap();
    let f = h36m.frame(100);
    let (hip, head, ankle) = (f[0][1], f[10][1], f[3][1].min(f[6][1]));
    assert!(
        head > hip && hip > ankle,
        "head {head} hip {hip} ankle {ankle}"
    );
    assert!(ankle.abs() < 0.4, "ankle at {ankle} m");
}

#[test]
fn sample_song_to_bvh_from_any_folder() {
    let dir = tempfile::tempdir().unwrap();
    // Run from an unrelated folder: the default model is inside the binary.
    let said = generate(dir.path(), "dance.bvh", &["--seconds", "10", "--seed", "3"]);
    assert!(
        said.contains("dance.bvh") && said.contains("240 frames"),
        "{said}"
    );
    assert!(said.contains("BPM"), "{said}");
    assert_standing_dance(&dir.path().join("dance.bvh"), 240);

    // Same seed, same dance; another seed, another dance.
    generate(dir.path(), "again.bvh", &["--seconds", "10", "--seed", "3"]);
    generate(dir.path(), "other.bvh", &["--seconds", "10", "--seed", "4"]);
    let read = |f: &str| std::fs::read(dir.path().join(f)).unwrap();
    assert_eq!(read("dance.bvh"), read("again.bvh"));
    assert_ne!(read("dance.bvh"), read("other.bvh"));
}

#[test]
fn reduced_precision_sampling_dances_too_and_is_reproducible() {
    let dir = tempfile::tempdir().unwrap();
    for precision in ["f16", "int8"] {
        let args = ["--seconds", "10", "--seed", "3", "--precision", precision];
        let (first, again) = (format!("{precision}.bvh"), format!("{precision}-again.bvh"));
        generate(dir.path(), &first, &args);
        generate(dir.path(), &again, &args);
        let read = |f: &str| std::fs::read(dir.path().join(f)).unwrap();
        assert_eq!(read(&first), read(&again), "{precision}");
        assert_standing_dance(&dir.path().join(&first), 240);
    }
}

#[test]
fn every_kernel_tier_dances_in_every_precision_and_auto_names_its_pick() {
    // CHOREO_SIMD caps the kernels, so the portable and AVX2 ones run here whatever the CPU.
    let dir = tempfile::tempdir().unwrap();
    let song = sample_song();
    let run = |tier: &str, precision: &str, out: &str| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_choreo"))
            .args(["generate", song.to_str().unwrap(), "-o", out])
            .args(["--seconds", "5", "--seed", "5", "--precision", precision])
            .current_dir(dir.path())
            .env_remove("CHOREO_MODEL")
            .env("CHOREO_SIMD", tier)
            .output()
            .unwrap();
        assert!(o.status.success(), "{tier} {precision}: {}", text(&o));
        text(&o)
    };
    let read = |f: &str| std::fs::read(dir.path().join(f)).unwrap();
    for tier in ["portable", "avx2", "native"] {
        for precision in ["f32", "f16", "int8"] {
            let out = format!("{tier}-{precision}.bvh");
            run(tier, precision, &out);
            assert_standing_dance(&dir.path().join(&out), 120);
        }
        let out = format!("{tier}-auto.bvh");
        let said = run(tier, "auto", &out);
        let picked = ["F32", "F16", "Int8"]
            .into_iter()
            .find(|p| said.contains(&format!("in {p})")))
            .unwrap_or_else(|| panic!("auto did not say what it sampled in: {said}"));
        let named = format!("{tier}-{}.bvh", picked.to_lowercase());
        assert_eq!(read(&out), read(&named), "{tier}: auto is {picked}");
    }
}

#[test]
fn the_bone_constraint_keeps_limbs_their_length() {
    // Raw samples (no smoothing, no retiming, no rigid fit) written as joint positions, so
    // bone lengths are the sampled ones.
    let dir = tempfile::tempdir().unwrap();
    let raw = [
        "--seconds",
        "10",
        "--seed",
        "2",
        "--smooth",
        "0",
        "--no-beat-sync",
        "--no-rigid",
    ];
    let drift = |out: &str, extra: &[&str]| {
        let args: Vec<&str> = raw.iter().chain(extra).copied().collect();
        generate(dir.path(), out, &args);
        let m = choreo_motion::io::read(&dir.path().join(out)).unwrap();
        choreo_eval::bones::bone_length_drift(&m).unwrap()
    };
    let off = drift("off.npz", &["--bone-tolerance", "0"]);
    let on = drift("on.npz", &[]);
    assert!(
        on < 0.7 * off,
        "bone-length drift {on} with the constraint, {off} without"
    );
}

#[test]
fn dances_are_retimed_onto_the_beats_unless_asked_not_to() {
    let dir = tempfile::tempdir().unwrap();
    let song = sample_song();
    let run = |out: &str, extra: &[&str]| {
        let mut args = vec!["--seconds", "20", "--seed", "5", "--precision", "f32"];
        args.extend_from_slice(extra);
        let said = generate(dir.path(), out, &args);
        let motion = choreo_motion::io::read(&dir.path().join(out)).unwrap();
        (choreo_motion::retarget::to_h36m(&motion).unwrap(), said)
    };
    let (synced, said) = run("synced.bvh", &[]);
    let (raw, said_raw) = run("raw.bvh", &["--no-beat-sync"]);
    assert!(said.contains("motion beats retimed"), "{said}");
    assert!(!said_raw.contains("retimed"), "{said_raw}");
    let music = choreo_audio::analyze_file(&song, 24.0).unwrap().beat_times;
    // Share of motion beats within ±2 frames of a music beat (the paper's beat tolerance;
    // chance is about 5 in 12 at this song's 120 BPM).
    let on_beat = |m: &choreo_motion::Motion| {
        let beats = choreo_data::speed_minima::motion_beats(
            m,
            &choreo_data::speed_minima::BeatParams::default(),
        );
        assert!(beats.len() >= 5, "{beats:?}");
        let near = beats
            .iter()
            .filter(|&&f| music.iter().any(|b| (b * 24.0 - f as f64).abs() <= 2.0))
            .count();
        near as f64 / beats.len() as f64
    };
    let (synced, raw) = (on_beat(&synced), on_beat(&raw));
    eprintln!("motion beats on a music beat: {synced:.2} retimed, {raw:.2} raw");
    assert!(
        synced >= 0.6 && synced >= raw + 0.25,
        "motion beats on a music beat: {synced:.2} retimed, {raw:.2} raw"
    );
}

#[test]
fn several_dancers_in_npz() {
    let dir = tempfile::tempdir().unwrap();
    generate(
        dir.path(),
        "crowd",
        &["--format", "npz", "--dancers", "3", "--seconds", "4"],
    );
    let a = choreo_motion::io::read(&dir.path().join("crowd_01.npz")).unwrap();
    let c = choreo_motion::io::read(&dir.path().join("crowd_03.npz")).unwrap();
    assert_eq!(a.num_frames(), 96);
    // Dancers stand apart on the floor and dance differently.
    let (ra, rc) = (a.frame(0)[0], c.frame(0)[0]);
    assert!(((ra[0] - rc[0]).powi(2) + (ra[2] - rc[2]).powi(2)).sqrt() > 1.0);
    assert_ne!(a.positions()[17 * 50 + 13], c.positions()[17 * 50 + 13]);
}

/// Horizontal root positions `[x, z]` of every frame of a dance file.
fn root_path(path: &Path) -> Vec<[f32; 2]> {
    let m = choreo_motion::retarget::to_h36m(&choreo_motion::io::read(path).unwrap()).unwrap();
    m.frames().map(|f| [f[0][0], f[0][2]]).collect()
}

#[test]
fn dancers_travel_on_their_planted_feet_and_keep_their_distance() {
    let dir = tempfile::tempdir().unwrap();
    let args = ["--dancers", "3", "--seconds", "20", "--seed", "5"];
    generate(dir.path(), "d.npz", &args);
    generate(dir.path(), "d.bvh", &args);
    let mut fixed_args = args.to_vec();
    fixed_args.extend(["--path", "fixed"]);
    generate(dir.path(), "f.npz", &fixed_args);
    let paths: Vec<_> = ["01", "02", "03"]
        .map(|d| root_path(&dir.path().join(format!("d_{d}.npz"))))
        .into();
    for (d, path) in paths.iter().enumerate() {
        let name = format!("d_0{}.npz", d + 1);
        let stats = |f: &str| {
            choreo_motion::contact::foot_stats(
                &choreo_motion::io::read(&dir.path().join(f)).unwrap(),
            )
            .unwrap()
        };
        let (anchored, fixed) = (stats(&name), stats(&format!("f_0{}.npz", d + 1)));
        // On one spot a standing foot slides with the body; anchored, it stays put while
        // the dancer travels.
        assert!(
            fixed.foot_skating > 0.2 && fixed.root_travel_per_min == 0.0,
            "{fixed:?}"
        );
        assert!(
            anchored.foot_skating < fixed.foot_skating / 5.0 && anchored.root_travel_per_min > 3.0,
            "{name}: {anchored:?} vs fixed {fixed:?}"
        );
        // The BVH root carries the same path.
        let bvh = root_path(&dir.path().join(format!("d_0{}.bvh", d + 1)));
        let worst = bvh
            .iter()
            .zip(path)
            .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
            .fold(0f32, f32::max);
        assert!(worst < 1e-3, "{name}: BVH root off by {worst} m");
    }
    // No two dancers ever come closer than the formation's minimum.
    for (a, pa) in paths.iter().enumerate() {
        for pb in &paths[a + 1..] {
            for (t, (p, q)) in pa.iter().zip(pb).enumerate() {
                let gap = (p[0] - q[0]).hypot(p[1] - q[1]);
                assert!(
                    gap >= choreo::formation::MIN_DISTANCE_M,
                    "frame {t}: {gap} m"
                );
            }
        }
    }
}

#[test]
fn a_stage_keeps_every_dancer_on_it_or_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    generate(
        dir.path(),
        "s.npz",
        &["--dancers", "4", "--seconds", "12", "--stage", "2.5x2"],
    );
    let mut lo = [f32::INFINITY; 2];
    let mut hi = [f32::NEG_INFINITY; 2];
    for d in 1..=4 {
        for p in root_path(&dir.path().join(format!("s_0{d}.npz"))) {
            for c in 0..2 {
                lo[c] = lo[c].min(p[c]);
                hi[c] = hi[c].max(p[c]);
            }
        }
    }
    let margin = choreo::formation::STAGE_MARGIN_M;
    assert!(
        hi[0] - lo[0] <= 2.5 - 2.0 * margin + 1e-4,
        "x {lo:?}..{hi:?}"
    );
    assert!(
        hi[1] - lo[1] <= 2.0 - 2.0 * margin + 1e-4,
        "z {lo:?}..{hi:?}"
    );
    let song = sample_song();
    let out = choreo(
        &[
            "generate",
            song.to_str().unwrap(),
            "-o",
            "x.bvh",
            "--dancers",
            "16",
            "--stage",
            "1.5x1.5",
        ],
        dir.path(),
    );
    assert!(!out.status.success());
    assert!(
        text(&out).contains("stage of 1.5 x 1.5 m cannot hold 16 dancers"),
        "{}",
        text(&out)
    );
    assert!(!dir.path().join("x_01.bvh").exists());
}

/// Every output format of one dance holds the same joints (one rigid skeleton: a bone keeps
/// its length in every frame), whether read from BVH rotations or NPZ/JSON positions, no knee
/// bends backwards, no joint folds flat and no joint is under the floor.
#[test]
fn every_format_holds_the_same_rigid_dance() {
    let dir = tempfile::tempdir().unwrap();
    let args = ["--dancers", "2", "--seconds", "12", "--seed", "7"];
    for ext in ["bvh", "npz", "json"] {
        generate(dir.path(), &format!("d.{ext}"), &args);
    }
    let read = |name: &str| {
        choreo_motion::retarget::to_h36m(&choreo_motion::io::read(&dir.path().join(name)).unwrap())
            .unwrap()
    };
    for d in ["01", "02"] {
        let [bvh, npz, json] = ["bvh", "npz", "json"].map(|e| read(&format!("d_{d}.{e}")));
        for (what, other) in [("npz", &npz), ("json", &json)] {
            let worst = bvh
                .positions()
                .iter()
                .zip(other.positions())
                .map(|(a, b)| (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f32>().sqrt())
                .fold(0f32, f32::max);
            assert!(
                worst < 1e-3,
                "dancer {d}: BVH and {what} differ by {worst} m"
            );
        }
        // Knees are hinges: none is left bent backwards.
        let (_, backwards) = choreo_motion::rigid::knees_forward(&npz).unwrap();
        let (_, folded) = choreo_motion::rigid::limit_flexion(&npz).unwrap();
        assert_eq!((backwards, folded), (0, 0), "dancer {d}");
        // Fixing a stretched shin must not push a foot through the floor.
        let lowest = npz
            .positions()
            .iter()
            .map(|p| p[1])
            .fold(f32::INFINITY, f32::min);
        assert!(
            lowest > -0.01,
            "dancer {d}: a joint at {lowest} m, under the floor"
        );
        let sk = npz.skeleton();
        let lengths = choreo_motion::retarget::median_bone_lengths(&npz);
        for f in npz.frames() {
            for j in 1..sk.len() {
                let p = sk.parent(j).unwrap();
                let len = (0..3)
                    .map(|c| (f[j][c] - f[p][c]).powi(2))
                    .sum::<f32>()
                    .sqrt();
                assert!(
                    (len - lengths[j]).abs() < 1e-4,
                    "dancer {d}: {} is {len} m, its median {} m",
                    sk.name(j),
                    lengths[j]
                );
            }
        }
    }
}

#[test]
fn bad_music_fails_cleanly_and_keeps_the_old_output() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("broken.mp3");
    std::fs::write(&junk, b"ID3\x03\x00\x00\x00 definitely not audio").unwrap();
    let existing = dir.path().join("keep.bvh");
    std::fs::write(&existing, b"previous dance").unwrap();
    let out = choreo(&["generate", "broken.mp3", "-o", "keep.bvh"], dir.path());
    assert!(!out.status.success());
    let said = text(&out);
    assert!(
        said.contains("broken.mp3") && !said.contains("panicked"),
        "{said}"
    );
    assert_eq!(std::fs::read(&existing).unwrap(), b"previous dance");
    let missing = choreo(&["generate", "nope.ogg", "-o", "x.bvh"], dir.path());
    assert!(!missing.status.success() && text(&missing).contains("nope.ogg"));
}

#[test]
fn half_second_clip_and_silence_give_short_and_still_dances() {
    let dir = tempfile::tempdir().unwrap();
    let rate = 44_100;
    let tone: Vec<f32> = (0..rate / 2)
        .map(|i| (i as f32 * 440.0 * std::f32::consts::TAU / rate as f32).sin() * 0.3)
        .collect();
    write_wav(
        &dir.path().join("short.wav"),
        &Audio {
            samples: tone,
            sample_rate: rate,
        },
    )
    .unwrap();
    write_wav(
        &dir.path().join("silence.wav"),
        &Audio {
            samples: vec![0.0; rate as usize * 5],
            sample_rate: rate,
        },
    )
    .unwrap();
    for (song, frames) in [("short.wav", 12), ("silence.wav", 120)] {
        let out = choreo(&["generate", song, "-o", "d.json"], dir.path());
        let said = text(&out);
        assert!(!said.contains("panicked"), "{song}: {said}");
        if out.status.success() {
            let m = choreo_motion::io::read(&dir.path().join("d.json")).unwrap();
            assert!(
                m.num_frames().abs_diff(frames) <= 1,
                "{song}: {} frames",
                m.num_frames()
            );
        } else {
            assert!(said.contains(song), "{song}: {said}");
        }
    }
}

#[test]
fn bad_arguments_are_explained() {
    let dir = tempfile::tempdir().unwrap();
    let song = sample_song();
    let s = song.to_str().unwrap();
    for (args, needle) in [
        (vec!["generate", s, "-o", "x.mp4"], ".mp4"),
        (
            vec!["generate", s, "-o", "x.bvh", "--dancers", "0"],
            "--dancers",
        ),
        (
            vec!["generate", s, "-o", "x.bvh", "--seconds", "0"],
            "--seconds",
        ),
        (
            vec!["generate", s, "-o", "x.bvh", "--model", "no-model-here"],
            "no-model-here",
        ),
        (
            vec!["generate", s, "-o", "x.bvh", "--bone-tolerance", "-0.1"],
            "--bone-tolerance",
        ),
        (
            vec![
                "generate",
                s,
                "-o",
                "x.bvh",
                "--dancers",
                "2",
                "--spacing",
                "0.3",
            ],
            "spacing must be at least 0.6 m",
        ),
        (
            vec!["generate", s, "-o", "x.bvh", "--stage", "4 by 3"],
            "WIDTHxDEPTH",
        ),
    ] {
        let out = choreo(&args, dir.path());
        assert!(!out.status.success(), "{args:?}");
        assert!(text(&out).contains(needle), "{args:?}: {}", text(&out));
    }
}
