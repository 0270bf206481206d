//! BVH forward kinematics versus an independent implementation (numpy + scipy rotations):
//! `tools/oracles/bvh_fk.py`, run by this test, on the real CMU and Boxing files.

use std::path::Path;

use choreo_motion::io::bvh;

/// `tools/oracles/bvh_fk.py FILE FRAME...`: the oracle's JSON answer.
fn run_fk(file: &Path, frames: &[usize]) -> String {
    let mut args = vec![file.as_os_str().to_owned()];
    args.extend(frames.iter().map(|f| f.to_string().into()));
    choreo_testdata::oracle::run("bvh_fk.py", &args).unwrap_or_else(|e| panic!("{e}"))
}

#[derive(serde::Deserialize)]
struct Oracle {
    joints: Vec<String>,
    frames: std::collections::BTreeMap<String, Vec<[f64; 3]>>,
}

#[test]
fn fk_matches_scipy_on_real_files() {
    for name in ["01_01.bvh", "Boxing_Toes.bvh"] {
        let path = choreo_testdata::path(&format!("bvh/{name}"));
        let parsed = bvh::parse(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let frames = [0, 1, 777, parsed.num_frames() - 1];
        let out = run_fk(&path, &frames);
        let oracle: Oracle = serde_json::from_str(&out).unwrap();
        let names: Vec<&str> = parsed.joints.iter().map(|j| j.name.as_str()).collect();
        assert_eq!(oracle.joints, names);
        let nc = parsed.num_channels();
        let mut ours = Vec::new();
        let mut worst = 0.0f64;
        for f in frames {
            parsed.forward_kinematics(&parsed.values[f * nc..(f + 1) * nc], &mut ours);
            for (a, b) in ours.iter().zip(&oracle.frames[&f.to_string()]) {
                let d = (*a - glam::DVec3::from_array(*b)).length();
                worst = worst.max(d);
            }
        }
        eprintln!("{name}: FK max difference to scipy {worst:e} file units");
        assert!(worst < 1e-9, "{name}: {worst}");
    }
}

#[test]
fn written_bvh_means_the_same_to_the_independent_reader() {
    // choreo's writer output, read by the scipy oracle, gives back the H36M positions: the
    // file follows standard BVH semantics, not just choreo's own reader.
    let cmu = choreo_motion::io::read(&choreo_testdata::path("bvh/01_01.bvh")).unwrap();
    let h = choreo_motion::retarget::to_h36m(&cmu)
        .unwrap()
        .slice(0..400);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("h36m.bvh");
    choreo_motion::io::write(&path, &h).unwrap();
    let frames = [0usize, 137, 399];
    let out = run_fk(&path, &frames);
    let oracle: Oracle = serde_json::from_str(&out).unwrap();
    let mut worst = 0.0f64;
    for f in frames {
        let theirs = &oracle.frames[&f.to_string()];
        for (j, name) in choreo_motion::h36m::NAMES.iter().enumerate() {
            let k = oracle.joints.iter().position(|n| n == name).unwrap();
            let ours = glam::DVec3::from_array(h.frame(f)[j].map(f64::from));
            worst = worst.max((ours - glam::DVec3::from_array(theirs[k])).length());
        }
    }
    eprintln!(
        "choreo BVH read by the scipy oracle: max joint error {:.4} mm",
        worst * 1e3
    );
    assert!(worst < 1e-3, "{worst} m");
}
