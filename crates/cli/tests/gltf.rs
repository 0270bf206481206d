//! `choreo generate -o dance.glb`: the Khronos glTF validator finds nothing to report, and an
//! independent reader (`tools/oracles/gltf_fk.py`, pygltflib plus its own forward kinematics and
//! skinning) plays the animation to the joints choreo's NPZ of the same dance holds, with the
//! body staying on its bones. `-o dance.vrma` validates too, and three-vrm's VRM Animation
//! loader (`tools/oracles/vrma_fk.mjs`) plays it on the file's T-pose skeleton to within 1 mm of
//! the NPZ's joints. `-o dance.vmd`, read by mmd-parser (`tools/oracles/vmd_fk.mjs`) and posed on
//! the reference MMD model, does the same at MMD's 30 fps.

mod common;

use std::path::Path;
use std::process::Command;

use common::{Gaps, repo, sample_song, succeeds};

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

/// The Khronos validator reports no error and no warning on `file`.
fn assert_validates(file: &Path, dancer: &str) {
    let report = run(
        Command::new("node")
            .arg(repo().join("tools/oracles/gltf_validate.mjs"))
            .arg(file),
        "node with gltf-validator",
    );
    let issues: Issues = serde_json::from_slice(&report).unwrap();
    assert_eq!(
        (issues.errors, issues.warnings),
        (0, 0),
        "dancer {dancer}: {:?}",
        issues.messages
    );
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
        assert_validates(&glb, dancer);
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
        let mut gaps = Gaps::default();
        for (t, joints) in played.frames.iter().enumerate() {
            for j in 0..sk.len() {
                let c = played.joints.iter().position(|n| n == sk.name(j)).unwrap();
                gaps.add(joints[c], npz.frame(t)[j]);
            }
        }
        eprintln!(
            "dancer {dancer}: body within {:.3} m of its bones",
            played.skin_reach_m
        );
        gaps.assert_below(&format!("dancer {dancer}: GLB vs NPZ"), 1e-3, 2e-3);
        // A foot's end (15 cm) plus the body's radius: anything more is a skin off its bones.
        assert!(
            played.skin_reach_m < 0.25,
            "dancer {dancer}: {}",
            played.skin_reach_m
        );
    }
}

#[derive(serde::Deserialize)]
struct VrmPlayed {
    times: Vec<f64>,
    frames: Vec<std::collections::BTreeMap<String, [f64; 3]>>,
}

#[test]
fn the_vrma_validates_and_a_vrm_reader_plays_it_as_the_dance() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let song = sample_song();
    for ext in ["vrma", "npz"] {
        let out = format!("d.{ext}");
        let args = ["generate", song.to_str().unwrap(), "--dancers", "2"];
        succeeds(&[&args[..], &["--seed", "4", "-o", &out]].concat(), d);
    }
    for dancer in ["01", "02"] {
        let vrma = d.join(format!("d_{dancer}.vrma"));
        assert_validates(&vrma, dancer);
        let played = run(
            Command::new("node")
                .arg(repo().join("tools/oracles/vrma_fk.mjs"))
                .arg(&vrma),
            "node with three-vrm-animation",
        );
        let played: VrmPlayed = serde_json::from_slice(&played).unwrap();
        let npz = choreo_motion::io::read(&d.join(format!("d_{dancer}.npz"))).unwrap();
        assert_eq!(played.frames.len(), npz.num_frames());
        let last = (npz.num_frames() - 1) as f64 / 24.0;
        assert!((played.times.last().copied().unwrap_or(0.0) - last).abs() < 1e-4);
        let mut gaps = Gaps::default();
        for (t, bones) in played.frames.iter().enumerate() {
            let vrma = choreo_motion::io::vrma::VRM_BONES
                .iter()
                .enumerate()
                .filter_map(|(j, bone)| Some(((*bone)?, j)));
            // The bones between (spine, neck, shoulders) start where the H36M parent joint is.
            let between = choreo_motion::io::vrma::BONES_ABOVE
                .iter()
                .map(|&(child, bone)| {
                    (
                        bone,
                        npz.skeleton()
                            .parent(child)
                            .expect("a joint above the root"),
                    )
                });
            for (bone, j) in vrma.chain(between) {
                gaps.add(bones[bone], npz.frame(t)[j]);
            }
        }
        assert_eq!(
            gaps.n,
            20 * npz.num_frames(),
            "every VRM bone in every frame"
        );
        gaps.assert_below(&format!("dancer {dancer}: VRMA vs NPZ"), 1e-4, 1e-3);
    }
}

#[derive(serde::Deserialize)]
struct MmdPlayed {
    fps: f64,
    frames: Vec<std::collections::BTreeMap<String, [f64; 3]>>,
    ik: std::collections::BTreeMap<String, bool>,
    model: String,
}

#[test]
fn the_vmd_poses_an_mmd_model_as_the_dance_with_leg_ik_off() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let song = sample_song();
    for ext in ["vmd", "npz"] {
        let out = format!("d.{ext}");
        succeeds(
            &[
                "generate",
                song.to_str().unwrap(),
                "--seed",
                "4",
                "-o",
                &out,
            ],
            d,
        );
    }
    let npz = choreo_motion::io::read(&d.join("d.npz")).unwrap();
    let model = choreo_motion::io::vmd::reference_model(&npz).unwrap();
    let model_json: Vec<serde_json::Value> = model
        .iter()
        .map(|b| serde_json::json!({ "name": b.name, "parent": b.parent, "position": b.position.to_array() }))
        .collect();
    std::fs::write(
        d.join("model.json"),
        serde_json::to_vec(&model_json).unwrap(),
    )
    .unwrap();
    let played = run(
        Command::new("node")
            .arg(repo().join("tools/oracles/vmd_fk.mjs"))
            .arg(d.join("d.vmd"))
            .arg(d.join("model.json")),
        "node with mmd-parser",
    );
    let played: MmdPlayed = serde_json::from_slice(&played).unwrap();
    assert_eq!(played.model, "d");
    assert_eq!(played.fps, 30.0);
    let ik: Vec<(&str, bool)> = played.ik.iter().map(|(k, v)| (k.as_str(), *v)).collect();
    assert_eq!(
        ik,
        [
            ("右つま先ＩＫ", false),
            ("右足ＩＫ", false),
            ("左つま先ＩＫ", false),
            ("左足ＩＫ", false)
        ]
    );
    // Every key, at 30 fps, up to the dance's last 24 fps frame.
    assert_eq!(played.frames.len(), (npz.num_frames() - 1) * 30 / 24 + 1);
    let mut gaps = Gaps::default();
    // Frames 5k at 30 fps are frames 4k at 24 fps.
    for (k, bones) in played.frames.iter().enumerate().step_by(5) {
        let ours = npz.frame(k / 5 * 4);
        for bone in &model {
            gaps.add(bones[bone.name], ours[bone.joint]);
        }
    }
    gaps.assert_below("VMD vs NPZ", 1e-4, 1e-3);
}
