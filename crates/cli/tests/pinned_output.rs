//! Same seed, same bytes: `choreo generate assets/sample-song.flac --seed 1 --precision f32` in
//! every output format is pinned to the SHA-256 of what the code wrote before the pipeline moved from the
//! binary into the `choreo` library (retaken when the BVH root began to carry the pelvis's
//! rotation, limbs lost their twist, feet got toes, every format was written from one rigid
//! skeleton and its pelvis became rigid, when the default model became one that listens,
//! when it began to hear the song-level loudness and to be sampled with music guidance 3, and
//! when it learned the hits that land on the beat, and when it and `generate` moved to the
//! learned tracker's beats;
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
        &["b0d9b2a89d654fa0c22628157e5d25fe23efa073bfe2089c54e857d05295b4c7"],
    ),
    (
        "dance.npz",
        &["--precision", "f32", "--path", "fixed"],
        &["7292a77f7d4bc87adfeb48e2ea8b854a4906a67f20a1521efcf522c559ab7a01"],
    ),
    (
        "dance.json",
        &["--precision", "f32", "--path", "fixed"],
        &["858a904d48c67621b34ffcb92c6a4f8ad8b034434ccb3668284984f842294e59"],
    ),
    (
        "dance.vrma",
        &["--precision", "f32", "--path", "fixed"],
        &["3e4202c5e09414d451c06066863ea8bbe071267a2e13f0705eb6202190e09d9f"],
    ),
    (
        "dance.vmd",
        &["--precision", "f32", "--path", "fixed"],
        &["a2dd389a306a081cf83467b3d4b770ee067436287165497ed5dbeca0fa49d87d"],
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
            "f71277718bb27f5bc2a1d766e64a45887653f1d0a6c1df8f40d8754546c72225",
            "e67c777e2312a10443ce86321d3106362b9b526c1317f336d1e28987d52d730b",
        ],
    ),
    // `--precision auto`, which on this tier samples in int8 (the AVX2 kernels), pinned when
    // auto became the default, on one spot.
    (
        "int8.bvh",
        &["--precision", "int8", "--path", "fixed"],
        &["685aa2df9a012962f633387d1e946fd4bff6d2ddd5bd3171d4b8ef2eb03dd63c"],
    ),
    (
        "fixed-crowd.bvh",
        &["--dancers", "2", "--seconds", "10", "--path", "fixed"],
        &[
            "36a14eaa46539ef69302e44d89f2e69ae3297c99466b8802f2c73147c1dbdfd1",
            "42a9d5b875324c4c7ccb3e6648ebe23e34107de68415abe59b6848e5c5c70d1d",
        ],
    ),
    // What users get: auto precision and the root path anchored on the planted feet, pinned
    // when the anchored path became the default.
    (
        "auto.bvh",
        &[],
        &["37730dac8ab9ef0700c2d6f874a06845bf0affefab8a37b6fbe8daa54a505723"],
    ),
    (
        "anchored.npz",
        &["--precision", "f32"],
        &["2dfc1f43d06aefa7a407f1facb34430fa7e04b878ae1093b67b11a2c11fcdb72"],
    ),
    (
        "auto-crowd.bvh",
        &["--dancers", "2", "--seconds", "10"],
        &[
            "2efde5a8c862ac65c983fc5a242c1af6c0b64ebc60cff0a4ce6a19887102f356",
            "d7e736ae235594d4dc2f421ad03836cf83543257424c343aa66db2dfc8a55f63",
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
