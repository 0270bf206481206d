//! Same seed, same bytes: `choreo generate assets/sample-song.flac --seed 1` in every output
//! format is pinned to the SHA-256 of what the code wrote before the pipeline moved from the
//! binary into the `choreo` library (retaken when the BVH root began to carry the pelvis's
//! rotation, limbs lost their twist, feet got toes, every format was written from one rigid
//! skeleton and its pelvis became rigid; VRMA and VMD pinned when they were added). A refactor
//! that changes a single sample, a float's last bit or the file layout fails here.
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
        &[],
        &["4561c729e65f759a87bbfe79e25d86e905b1fd698463aaf64b490f511285e212"],
    ),
    (
        "dance.npz",
        &[],
        &["6c16d8f41ae7d5e1666b5deb2b4845b551f960b83046b5636356262e0c0fbc42"],
    ),
    (
        "dance.json",
        &[],
        &["00db856d46bfa02b4b8c71f2eaac6e10fc874e1f453c17f1127a436b5695de7d"],
    ),
    (
        "dance.vrma",
        &[],
        &["03b86593b70031dee48a82d02cc168ae7e02ef4b2c871f8cdb2670587d4549b6"],
    ),
    (
        "dance.vmd",
        &[],
        &["e129a18b0514c9e3511133ed01055eded7c78391e8650b6a13548984a2304cf0"],
    ),
    (
        "crowd.bvh",
        &["--dancers", "2", "--seconds", "10"],
        &[
            "b669ff04e91e1b7ec651492d8b7d2927a322454bde5b7f41c9a2aaf32de09bb8",
            "0dc32618988ce1fc501f27a76e9e2cf16ef915d9a3832e4a82a5fab1d0eedf72",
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
