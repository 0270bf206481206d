//! Same seed, same bytes: `choreo generate assets/sample-song.flac --seed 1` in every output
//! format is pinned to the SHA-256 of what the code wrote before the pipeline moved from the
//! binary into the `choreo` library (retaken when the BVH root began to carry the pelvis's
//! rotation, limbs lost their twist, feet got toes and every format was written from one rigid
//! skeleton). A refactor that changes a single sample, a float's last bit or the file layout
//! fails here.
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
        &["2a6af169d0dee39ef66bf3c9bdc6b9b4661b78f1f117f229179396c629ab2783"],
    ),
    (
        "dance.npz",
        &[],
        &["bf7fd5544542a1830e1adcb8e8ce6994d5b679258a16ad152979e685989208cf"],
    ),
    (
        "dance.json",
        &[],
        &["b008ddee9170f565c67423f2dd0bef848e224919ed8222c22dd6a83fefdb486f"],
    ),
    (
        "crowd.bvh",
        &["--dancers", "2", "--seconds", "10"],
        &[
            "5f6e91a399b86e656a75648ac23a64610ed87d908fd5b0f038609c034873e138",
            "ab624e5902b3b1a9d60c164e2a1cc0c43ddbd96c750afbd1de80621c415e5a30",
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
