//! What an animator gets: `choreo generate` -> BVH or GLB -> Blender's own importers (headless,
//! Debian's Blender, driven by `tools/oracles/blender_import.py`). The rig Blender builds must
//! put every joint where choreo's NPZ of the same dance puts it, turn its root bone with the
//! pelvis, bend no knee backwards and twist no bone about itself beyond 90 degrees, over whole
//! dances of two dancers. `--rig mixamo` gives a BVH whose bones carry Mixamo's names, and
//! Blender puts each named bone where the NPZ has its joint.

mod common;

use std::path::Path;
use std::process::Command;

use choreo_motion::h36m;
use common::{Gaps, repo, sample_song, succeeds};
use glam::{DMat3, DVec3};

/// Blender's view of a BVH (see the oracle script for the fields).
#[derive(serde::Deserialize)]
struct Imported {
    fps: f64,
    joints: Vec<String>,
    frames: Vec<Vec<[f64; 3]>>,
    root_rotation: Vec<[[f64; 3]; 3]>,
    twist_deg: std::collections::HashMap<String, f64>,
}

fn blender_import(file: &Path, out: &Path) -> Imported {
    let bin = std::env::var("CHOREO_BLENDER").unwrap_or_else(|_| "blender".into());
    let o = Command::new(bin)
        .args([
            "-b",
            "--factory-startup",
            "--python-exit-code",
            "1",
            "--python",
        ])
        .arg(repo().join("tools/oracles/blender_import.py"))
        .arg("--")
        .args([file, out])
        .output()
        .expect("blender runs (scripts/test installs it; CHOREO_BLENDER names another)");
    assert!(
        o.status.success(),
        "blender failed:\n{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&std::fs::read(out).unwrap()).unwrap()
}

#[test]
fn blender_imports_the_bvh_and_the_glb_as_the_dance_choreo_wrote() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let song = sample_song();
    for ext in ["bvh", "glb", "npz"] {
        let out = format!("d.{ext}");
        let args = [
            "generate",
            song.to_str().unwrap(),
            "--dancers",
            "2",
            "--seed",
            "1",
        ];
        succeeds(&[&args[..], &["-o", &out]].concat(), d);
    }
    for (number, format) in [("01", "bvh"), ("02", "bvh"), ("01", "glb"), ("02", "glb")] {
        let dancer = &format!("{number} ({format})");
        let npz = choreo_motion::io::read(&d.join(format!("d_{number}.npz"))).unwrap();
        let rig = blender_import(
            &d.join(format!("d_{number}.{format}")),
            &d.join(format!("blender_{number}_{format}.json")),
        );
        assert_eq!(rig.fps, 24.0);
        assert_eq!(
            rig.frames.len(),
            npz.num_frames(),
            "dancer {dancer}: frames"
        );
        let sk = npz.skeleton();
        let column: Vec<usize> = (0..sk.len())
            .map(|j| {
                rig.joints
                    .iter()
                    .position(|n| n == sk.name(j))
                    .unwrap_or_else(|| panic!("no bone {}", sk.name(j)))
            })
            .collect();
        // Joint world positions: Blender's bone heads against choreo's NPZ.
        let mut gaps = Gaps::default();
        for (t, bones) in rig.frames.iter().enumerate() {
            for (j, &c) in column.iter().enumerate() {
                gaps.add(bones[c], npz.frame(t)[j]);
            }
        }
        gaps.assert_below(&format!("dancer {dancer}: Blender vs NPZ"), 0.01, 0.02);
        // The root bone faces where the pelvis faces (its rest pose faces +z).
        let mut facing = 0.0f64;
        for (t, r) in rig.root_rotation.iter().enumerate() {
            let rot = DMat3::from_cols_array_2d(r).transpose();
            let f = npz.frame(t);
            let v = |j: usize| DVec3::from_array(f[j].map(f64::from));
            let pelvis = (v(h36m::LHIP) - v(h36m::RHIP)).cross(v(h36m::SPINE) - v(h36m::HIP));
            let heading = |d: DVec3| d.x.atan2(d.z);
            let e = heading(rot * DVec3::Z) - heading(pelvis);
            let e =
                (e + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
            facing = facing.max(e.abs().to_degrees());
        }
        eprintln!("dancer {dancer}: root heading within {facing:.3} deg of the pelvis");
        assert!(facing < 5.0, "dancer {dancer}: facing error {facing} deg");
        // Knees bend forwards in the rig too.
        let rig_motion = choreo_motion::Motion::new(
            npz.fps(),
            sk.clone(),
            rig.frames
                .iter()
                .flat_map(|bones| column.iter().map(|&c| bones[c].map(|x| x as f32)))
                .collect(),
        )
        .unwrap();
        let (_, backwards) = choreo_motion::rigid::knees_forward(&rig_motion).unwrap();
        assert_eq!(
            backwards, 0,
            "dancer {dancer}: knees bent backwards in Blender"
        );
        // No bone twists about its own axis. Left out: joints whose children all start where
        // they do (the root, whose turn is its facing, and the thorax), as Blender makes up
        // their bones' axes (see the oracle script).
        let bvh = std::fs::read_to_string(d.join(format!("d_{number}.bvh"))).unwrap();
        let parsed = choreo_motion::io::bvh::parse(&bvh).unwrap();
        let axis_less: Vec<&str> = (0..parsed.joints.len())
            .filter(|&i| {
                let mut kids = parsed
                    .joints
                    .iter()
                    .filter(|c| c.parent == Some(i))
                    .peekable();
                kids.peek().is_some() && kids.all(|c| c.offset == [0.0; 3])
            })
            .map(|i| parsed.joints[i].name.as_str())
            .collect();
        assert_eq!(axis_less, ["hip", "thorax"], "dancer {dancer}");
        let (bone, twist) = rig
            .twist_deg
            .iter()
            .filter(|(name, _)| !axis_less.contains(&name.as_str()))
            .fold(
                ("", 0.0f64),
                |m, (name, &t)| if t > m.1 { (name, t) } else { m },
            );
        eprintln!("dancer {dancer}: largest twist {twist:.2} deg ({bone})");
        assert!(twist < 90.0, "dancer {dancer}: {bone} twisted {twist} deg");
    }
}

#[test]
fn the_mixamo_bvh_puts_every_mixamo_bone_on_its_joint_in_blender_and_in_choreo() {
    use choreo_motion::io::bvh_write::{MIXAMO_NAMES, MIXAMO_NAMES_ABOVE, MIXAMO_PREFIX};
    use choreo_motion::io::rig::HUMANOID_HELPERS;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let song = sample_song();
    let args = ["generate", song.to_str().unwrap(), "--seed", "2"];
    succeeds(
        &[&args[..], &["-o", "m.bvh", "--rig", "mixamo"]].concat(),
        d,
    );
    succeeds(&[&args[..], &["-o", "m.npz"]].concat(), d);
    let npz = choreo_motion::io::read(&d.join("m.npz")).unwrap();
    // Each Mixamo bone and the H36M joint it starts at.
    let bones: Vec<(String, usize)> = MIXAMO_NAMES
        .iter()
        .enumerate()
        .map(|(j, n)| (format!("{MIXAMO_PREFIX}{n}"), j))
        .chain(
            HUMANOID_HELPERS
                .iter()
                .zip(MIXAMO_NAMES_ABOVE)
                .map(|(&c, n)| {
                    let parent = npz.skeleton().parent(c).expect("a joint above the root");
                    (format!("{MIXAMO_PREFIX}{n}"), parent)
                }),
        )
        .collect();
    let rig = blender_import(&d.join("m.bvh"), &d.join("blender_m.json"));
    assert_eq!(rig.frames.len(), npz.num_frames());
    let mut gaps = Gaps::default();
    for (name, j) in &bones {
        let c = rig
            .joints
            .iter()
            .position(|b| b == name)
            .unwrap_or_else(|| panic!("no bone {name} in {:?}", rig.joints));
        for (t, frame) in rig.frames.iter().enumerate() {
            gaps.add(frame[c], npz.frame(t)[*j]);
        }
    }
    gaps.assert_below("Mixamo BVH in Blender vs NPZ", 0.01, 0.02);
    // choreo reads it back onto H36M (the Mixamo retargeting table) as the same dance.
    let back =
        choreo_motion::retarget::to_h36m(&choreo_motion::io::read(&d.join("m.bvh")).unwrap())
            .unwrap();
    let worst = (0..npz.num_frames())
        .flat_map(|t| (0..h36m::NUM_JOINTS).map(move |j| (t, j)))
        .map(|(t, j)| {
            let a = DVec3::from_array(back.frame(t)[j].map(f64::from));
            a.distance(DVec3::from_array(npz.frame(t)[j].map(f64::from)))
        })
        .fold(0.0f64, f64::max);
    assert!(worst < 1e-3, "read back: {worst} m");
    // The names are a BVH's: another format is refused, and nothing is written.
    let o = common::choreo(
        &[&args[..], &["-o", "m.glb", "--rig", "mixamo"]].concat(),
        d,
    );
    assert!(!o.status.success());
    assert!(
        common::text(&o).contains("--rig mixamo"),
        "{}",
        common::text(&o)
    );
    assert!(!d.join("m.glb").exists());
}
