//! Same seed, same bytes: `choreo generate assets/sample-song.flac --seed 1 --precision f32` in
//! every output format is pinned to the SHA-256 of what the code wrote before the pipeline moved from the
//! binary into the `choreo` library (retaken when the BVH root began to carry the pelvis's
//! rotation, limbs lost their twist, feet got toes, every format was written from one rigid
//! skeleton and its pelvis became rigid, and when the default model became one that listens;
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
        &["2e1c1d733c8d424a671bff7e037bfa5ea1145ad9915b7add0da5e6a5f673b4c5"],
    ),
    (
        "dance.npz",
        &["--precision", "f32", "--path", "fixed"],
        &["5d0a6ab2f3db1a6c9457a072763b73215eb22a3f9f13751a35aeaf05c993bf60"],
    ),
    (
        "dance.json",
        &["--precision", "f32", "--path", "fixed"],
        &["818623ce51e7c74c5d4fb0523a1424425d7a2be341244a84e4a2c13c138ff82e"],
    ),
    (
        "dance.vrma",
        &["--precision", "f32", "--path", "fixed"],
        &["f1099d5b9c1ca3077823f540ed3a8a8cadeb7e9a6efcb9c312cac4fb9c8d68e2"],
    ),
    (
        "dance.vmd",
        &["--precision", "f32", "--path", "fixed"],
        &["2aa3a63fc38ca10e6283570fa3d301a8ff7c76afb5d787e0bda330007e81109b"],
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
            "52515b021ef5d4252462e91d971eb4c8fe9e93e0a12374817275f66de029f858",
            "b95c583fd5ed162095d9337cd454dacf1ac31a050053ec2a8e774fb6e9f0a1fe",
        ],
    ),
    // `--precision auto`, which on this tier samples in int8 (the AVX2 kernels), pinned when
    // auto became the default, on one spot.
    (
        "int8.bvh",
        &["--precision", "int8", "--path", "fixed"],
        &["aba71fbb16544687a945dbf7765f717e4872f51dc8c563b5a4d09eeb9b187f63"],
    ),
    (
        "fixed-crowd.bvh",
        &["--dancers", "2", "--seconds", "10", "--path", "fixed"],
        &[
            "dde8d7cceafcfd3e2e9ed733dd5a77ac64704673952808fd652b205cc77454b1",
            "4004fb6a90d3648e4f9b287eb09aaf1f86ca10c44b2401b782580019789ad1dc",
        ],
    ),
    // What users get: auto precision and the root path anchored on the planted feet, pinned
    // when the anchored path became the default.
    (
        "auto.bvh",
        &[],
        &["9cb81d53f0e90a31e4bd2cc3487c7677dd6dedb3f1f0803a2fcf06aa0364ba2e"],
    ),
    (
        "anchored.npz",
        &["--precision", "f32"],
        &["ecb74be38ad1c8d2f12b9729a99ba71df5b22a3828a1f0cd8d7cd43d986f42b2"],
    ),
    (
        "auto-crowd.bvh",
        &["--dancers", "2", "--seconds", "10"],
        &[
            "f71d05dd7c4d1ec065615ea7ca12b49c78b611d40c0419c895236ce76f38c98a",
            "6430945a04c3faae8712ea68b3e6a3d96d81b9364e3dd9cd22fb5f54bdf2a6ce",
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
