//! Same seed, same bytes: `choreo generate assets/sample-song.flac --seed 1 --precision f32` in
//! every output format is pinned to the SHA-256 of what the code wrote before the pipeline moved from the
//! binary into the `choreo` library (retaken when the BVH root began to carry the pelvis's
//! rotation, limbs lost their twist, feet got toes, every format was written from one rigid
//! skeleton and its pelvis became rigid, when the default model became one that listens, and
//! when it began to hear the song-level loudness and to be sampled with music guidance 3;
//! VRMA and VMD pinned when they were added), with `--path fixed` since the root path became
//! anchored on the feet; the defaults, `--precision auto` and the anchored path, are pinned too. A
//! refactor that changes a single sample, a float's last bit or the file layout fails here.
//!
//! Floating-point sums differ in their last bits between instruction sets (FMA or not, 8 or 16
//! lanes), so the pins hold for the x86-64 AVX2 + FMA tier (without AVX-512) they were taken
//! on. On any other CPU the test checks what still holds there: two runs write the same bytes.

use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The pinned outputs: (file name, extra arguments, SHA-256 of each file written).
const PINS: &[(&str, &[&str], &[&str])] = &[
    (
        "dance.bvh",
        &["--precision", "f32", "--path", "fixed"],
        &["0faa24ffffb5596b595f1968ca8c4d4e441e434bc81a2aff5f34ee0a6ed8f026"],
    ),
    (
        "dance.npz",
        &["--precision", "f32", "--path", "fixed"],
        &["30a6bb3937bacdf5cf5db2425625e34f46eeb8dfb05904561c63743490ee0d34"],
    ),
    (
        "dance.json",
        &["--precision", "f32", "--path", "fixed"],
        &["99f34e9ec8d7f215b1fd8880b3c25b9277291f18356b918c614ce8e2721acaa8"],
    ),
    (
        "dance.vrma",
        &["--precision", "f32", "--path", "fixed"],
        &["c33efe3ba67c5285e317596f33bad916f8a614fe7210642c5d66f058844dc1eb"],
    ),
    (
        "dance.vmd",
        &["--precision", "f32", "--path", "fixed"],
        &["ba5aff4f94d8d5ca80cac22ac156e19ffe57d04e9ab43c37e275a8e312e041d8"],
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
            "16372684044cb33f27864088737060f005212444f31ba20e7a3cf352f4957513",
            "1143fb918396ce3705f298c5cef14068bf385fa8e0a06928a0dfe0581bc0505a",
        ],
    ),
    // `--precision auto`, which on this tier samples in int8 (the AVX2 kernels), pinned when
    // auto became the default, on one spot.
    (
        "int8.bvh",
        &["--precision", "int8", "--path", "fixed"],
        &["90f2596b03c62a320bb04797c67bc0b019bfd508991c6b34301b34e2152ced21"],
    ),
    (
        "fixed-crowd.bvh",
        &["--dancers", "2", "--seconds", "10", "--path", "fixed"],
        &[
            "d4d2b55296f5ec406c836c6fc91fa517f24fff960db59a76e99d9eb2a26f59c6",
            "67ba47fee1a9a83cb777565379ab4089653b5f77a1e77039f0f334c7782e37b8",
        ],
    ),
    // What users get: auto precision and the root path anchored on the planted feet, pinned
    // when the anchored path became the default.
    (
        "auto.bvh",
        &[],
        &["b53ee566166f55cb374dabcc2ca01acf4f3e4d65828f03c4c9b70a4fcb91beb0"],
    ),
    (
        "anchored.npz",
        &["--precision", "f32"],
        &["d631eb3f3daf0ea1d48c88d0f8ae58826ce2e217e233192a7199c6865921ed10"],
    ),
    (
        "auto-crowd.bvh",
        &["--dancers", "2", "--seconds", "10"],
        &[
            "4e86c91fc036f62de4993a38650dbca0b546c51b11f1c084272590b6b5440485",
            "1ae20e9375727f5282d7de002daa0a54a874c0e141627cbe17a0f6290580766b",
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
