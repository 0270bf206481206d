//! Same seed, same bytes: `choreo generate assets/sample-song.flac --seed 1 --precision f32` in
//! every output format is pinned to the SHA-256 of what the code wrote before the pipeline moved from the
//! binary into the `choreo` library (retaken when the BVH root began to carry the pelvis's
//! rotation, limbs lost their twist, feet got toes, every format was written from one rigid
//! skeleton and its pelvis became rigid, when the default model became one that listens,
//! when it began to hear the song-level loudness and to be sampled with music guidance 3, and
//! when it learned the hits that land on the beat;
//! VRMA and VMD pinned when they were added), with `--path fixed` since the root path became
//! anchored on the feet; the defaults, `--precision auto` and the anchored path, are pinned too. A
//! refactor that changes a single sample, a float's last bit or the file layout fails here.
//!
//! Floating-point sums differ in their last bits between instruction sets (FMA or not, 8 or 16
//! lanes), so the pins hold for the x86-64 AVX2 + FMA tier (without AVX-512) they were taken
//! on. On any other CPU the test checks what still holds there: two runs write the same bytes.
//! An AVX-512 machine can retake them by running each pin's `choreo generate` under
//! `qemu-x86_64 -cpu Haswell` (AVX2 + FMA), which reproduces this tier's bytes exactly.

use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The pinned outputs: (file name, extra arguments, SHA-256 of each file written).
const PINS: &[(&str, &[&str], &[&str])] = &[
    (
        "dance.bvh",
        &["--precision", "f32", "--path", "fixed"],
        &["f6a2c6ad40376f47dcd6ccf4b70c1215e5497bdb0f9fab5fa3ff3cadad973549"],
    ),
    (
        "dance.npz",
        &["--precision", "f32", "--path", "fixed"],
        &["b1ada2239876d699843bd84575a3f6279787e7a7f80fb3945ecb3e387b6d7651"],
    ),
    (
        "dance.json",
        &["--precision", "f32", "--path", "fixed"],
        &["2de21e5457207c49838154b5419ce6788b21f19cc35194ce7a2ec44f423f15d5"],
    ),
    (
        "dance.vrma",
        &["--precision", "f32", "--path", "fixed"],
        &["59b63a1b4915bbe40d6bb067c4ecfbdd1f33c7eb0a6fee680cdb0bb23609f568"],
    ),
    (
        "dance.vmd",
        &["--precision", "f32", "--path", "fixed"],
        &["0d9d53a83b58707cc75b6d206162e6967317f696db7a01d1aecc942c622d6170"],
    ),
    (
        "crowd.bvh",
        &[
            "--dancers",
            "2",
            "--seconds",
            "10",
            "--precision",
            "f32",
            "--path",
            "fixed",
        ],
        &[
            "a197269ec75d570ad088adcbb92c2f9ecf5229bf43d9ea10dd92ba9566af30aa",
            "79e3ff609a98ef192e6582b4bee6b7a352d8c0cf65b87a70ce6159dd682ddb81",
        ],
    ),
    // `--precision auto`, which on this tier samples in int8 (the AVX2 kernels), pinned when
    // auto became the default, on one spot.
    (
        "int8.bvh",
        &["--precision", "int8", "--path", "fixed"],
        &["19d38904e9edfc79e11dff3d1401dfaed5665ad06e42bdc78b5e02555afec0a1"],
    ),
    (
        "fixed-crowd.bvh",
        &["--dancers", "2", "--seconds", "10", "--path", "fixed"],
        &[
            "2edef6779d7db40cde5647ecced0d0ad5827390ac642569c16955f1035786c1a",
            "80e2485d26e12c9fd78f83c92fa1d4209f2f610fb4513cc676d6c245bad530a5",
        ],
    ),
    // What users get: auto precision and the root path anchored on the planted feet, pinned
    // when the anchored path became the default.
    (
        "auto.bvh",
        &[],
        &["1cec83585333cd05b128ea805cc075b97abd912b8edac0b9761218a36776d728"],
    ),
    (
        "anchored.npz",
        &["--precision", "f32"],
        &["4eef4635353b780b854cdfcb69cadd7392dcbc4a3344701626a5be2f4ea4843e"],
    ),
    (
        "auto-crowd.bvh",
        &["--dancers", "2", "--seconds", "10"],
        &[
            "bef200faf623354c033b50f71554c85bc43c9c709416b0e085db5cb5981d6738",
            "92fdf76ff82120d303b757a8f295f62655eee53f81e273de33d6b1a76c04d6e4",
        ],
    ),
];

/// The instruction-set tier the pins were taken on.
fn pinned_tier() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        is_x86_feature_detected!("avx2")
            && is_x86_feature_detected!("fma")
            && !is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Runs `choreo generate` for one pin in a fresh folder; the hex SHA-256 of each file written.
fn generate(out: &str, extra: &[&str]) -> Vec<String> {
    let song = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/sample-song.flac");
    let dir = tempfile::tempdir().unwrap();
    let mut args = vec![
        "generate".to_string(),
        song.display().to_string(),
        "-o".into(),
        out.into(),
        "--seed".into(),
        "1".into(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    let o = Command::new(env!("CARGO_BIN_EXE_choreo"))
        .args(&args)
        .current_dir(dir.path())
        .env_remove("CHOREO_MODEL")
        .env_remove("CHOREO_SIMD")
        .output()
        .expect("choreo runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut written: Vec<PathBuf> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    written.sort();
    written
        .iter()
        .map(|p| {
            let digest = Sha256::digest(std::fs::read(p).unwrap());
            digest.iter().map(|b| format!("{b:02x}")).collect()
        })
        .collect()
}

#[test]
fn generate_writes_the_pinned_bytes_for_seed_1() {
    for (out, extra, pins) in PINS {
        let got = generate(out, extra);
        eprintln!("{out} {extra:?}: {got:?}");
        if pinned_tier() {
            assert_eq!(&got, pins, "{out} {extra:?} changed");
        } else {
            assert_eq!(got.len(), pins.len(), "{out}: files written");
            assert_eq!(got, generate(out, extra), "{out}: two runs differ");
        }
    }
}
