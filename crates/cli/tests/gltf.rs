//! `choreo generate -o dance.glb`: the Khronos glTF validator finds nothing to report, and an
//! independent reader (`tools/oracles/gltf_fk.py`, pygltflib plus its own forward kinematics and
//! skinning) plays the animation to the joints choreo's NPZ of the same dance holds, with the
//! body staying on its bones.

mod common;

use std::process::Command;

use common::{repo, sample_song, succeeds};

fn run(cmd: &mut Command, what: &str) -> Vec<u8> {
    let o = cmd
        .output()
        .unwrap_or_else(|e| panic!("{what} runs (scripts/test installs it): {e}"));
    assert!(
        o.status.success(),
        "{what} failed:\n{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o.stdout
}

#[derive(serde::Deserialize)]
struct Issues {
    #[serde(rename = "numErrors")]
    errors: usize,
    #[serde(rename = "numWarnings")]
    warnings: usize,
    messages: Vec<serde_json::Value>,
}

#[derive(serde::Deserialize)]
struct Played {
    joints: Vec<String>,
    frames: Vec<Vec<[f64; 3]>>,
    times: Vec<f64>,
    skin_reach_m: f64,
}

#[test]
fn the_glb_validates_and_plays_back_as_the_dance() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let song = sample_song();
    for ext in ["glb", "npz"] {
        let out = format!("d.{ext}");
        let args = [
            "generate",
            song.to_str().unwrap(),
            "--dancers",
            "2",
            "--seconds",
            "20",
        ];
        succeeds(&[&args[..], &["--seed", "3", "-o", &out]].concat(), d);
    }
    for dancer in ["01", "02"] {
        let glb = d.join(format!("d_{dancer}.glb"));
        let report = run(
            Command::new("node")
                .arg(repo().join("tools/oracles/gltf_validate.mjs"))
                .arg(&glb),
            "node with gltf-validator",
        );
        let issues: Issues = serde_json::from_slice(&report).unwrap();
        assert_eq!(
            (issues.errors, issues.warnings),
            (0, 0),
            "dancer {dancer}: {:?}",
            issues.messages
        );
        let out = d.join(format!("played_{dancer}.json"));
        run(
            Command::new("python3")
                .arg(repo().join("tools/oracles/gltf_fk.py"))
                .args([&glb, &out]),
            "python3 with pygltflib",
        );
        let played: Played = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
        let npz = choreo_motion::io::read(&d.join(format!("d_{dancer}.npz"))).unwrap();
        assert_eq!(played.frames.len(), npz.num_frames());
        let last = (npz.num_frames() - 1) as f64 / 24.0;
        assert!((played.times.last().copied().unwrap_or(0.0) - last).abs() < 1e-4);
        let sk = npz.skeleton();
        let (mut sum, mut worst, mut n) = (0.0, 0.0f64, 0usize);
        for (t, joints) in played.frames.iter().enumerate() {
            for j in 0..sk.len() {
                let c = played.joints.iter().position(|n| n == sk.name(j)).unwrap();
                let ours = npz.frame(t)[j];
                let e = (0..3)
                    .map(|k| (joints[c][k] - f64::from(ours[k])).powi(2))
                    .sum::<f64>()
                    .sqrt();
                (sum, worst, n) = (sum + e, worst.max(e), n + 1);
            }
        }
        eprintln!(
            "dancer {dancer}: GLB vs NPZ mean {:.4} mm, max {:.4} mm; body within {:.3} m of its bones",
            sum / n as f64 * 1e3,
            worst * 1e3,
            played.skin_reach_m
        );
        let mean = sum / n as f64;
        assert!(
            mean < 1e-3 && worst < 2e-3,
            "dancer {dancer}: {mean} / {worst} m"
        );
        // A foot's end (15 cm) plus the body's radius: anything more is a skin off its bones.
        assert!(
            played.skin_reach_m < 0.25,
            "dancer {dancer}: {}",
            played.skin_reach_m
        );
    }
}
