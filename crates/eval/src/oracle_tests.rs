//! Cross-checks against the Python oracles in `tools/oracles/eval_*.py` (numpy, scipy,
//! mir_eval; installed by `scripts/test` from `tools/oracles/requirements.txt`). Inputs are
//! synthetic dances and noise generated here, written to a temporary JSON file.

use choreo_motion::Motion;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};

use crate::testutil::{dance, noise};
use crate::{bas, fid, geometric, kinetic, motion_beats, pfc};

fn oracle(script: &str, input: &Value) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("input.json");
    std::fs::write(&path, input.to_string()).unwrap();
    let out = choreo_testdata::oracle::run(script, &[&path]).unwrap_or_else(|e| panic!("{e}"));
    serde_json::from_str(&out).unwrap()
}

fn positions(m: &Motion) -> Value {
    json!(
        m.frames()
            .map(|f| f.iter().map(|p| p.to_vec()).collect::<Vec<_>>())
            .collect::<Vec<_>>()
    )
}

fn close(a: f64, b: f64, tol: f64, what: &str) {
    assert!(
        (a - b).abs() <= tol * (1.0 + b.abs()),
        "{what}: choreo {a} vs oracle {b}"
    );
}

/// Synthetic dances, noise, and 150-frame stretches of two real clips (CMU walk, DeepMimic
/// dance) retargeted to H36M at 24 fps.
fn motions() -> Vec<Motion> {
    let mut v: Vec<Motion> = (0..4).map(|s| dance(150, 10.0 + s as f64, s)).collect();
    v.push(noise(60, 9));
    for (rel, start) in [
        ("bvh/01_01.bvh", 100),
        ("deepmimic/humanoid3d_dance_b.txt", 0),
    ] {
        let m = choreo_motion::io::read(&choreo_testdata::path(rel)).unwrap();
        let m = choreo_motion::retarget::to_h36m(&m).unwrap();
        let m = choreo_motion::resample::resample(&m, choreo_motion::Fps::new(24.0).unwrap());
        let end = (start + 150).min(m.num_frames());
        v.push(m.slice(start..end));
    }
    v
}

#[test]
fn fid_matches_scipy_sqrtm() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    // Correlated features so that Σ₁Σ₂ is far from diagonal.
    let make = |rng: &mut ChaCha8Rng, n: usize, shift: f64| -> Vec<Vec<f64>> {
        (0..n)
            .map(|_| {
                let z: Vec<f64> = (0..6).map(|_| rng.random::<f64>() - 0.5).collect();
                (0..6)
                    .map(|k| shift + z[k] + 0.7 * z[(k + 1) % 6] * (k as f64 * 0.3))
                    .collect()
            })
            .collect()
    };
    for (n1, n2, shift) in [(40, 60, 0.3), (100, 25, 0.0), (12, 12, 2.0)] {
        let a = make(&mut rng, n1, 0.0);
        let b = make(&mut rng, n2, shift);
        let ours = fid::fid(&a, &b).unwrap();
        let theirs = oracle("eval_fid.py", &json!({"a": a, "b": b}))["fid"]
            .as_f64()
            .unwrap();
        close(ours, theirs, 1e-8, "FID");
    }
}

#[test]
fn bas_matches_reference_formulas() {
    for fps in [24.0, 60.0] {
        let ms: Vec<Motion> = motions()
            .into_iter()
            .map(|m| {
                let (_, sk, p) = m.into_parts();
                Motion::new(choreo_motion::Fps::new(fps).unwrap(), sk, p).unwrap()
            })
            .collect();
        let beats: Vec<f64> = (0..12).map(|k| 0.23 + k as f64 * 0.41).collect();
        let input = json!({
            "fps": fps,
            "sequences": ms.iter().map(|m| json!({"positions": positions(m), "music_beats": beats}))
                .collect::<Vec<_>>(),
        });
        let out = oracle("eval_bas.py", &input);
        for (m, o) in ms.iter().zip(out.as_array().unwrap()) {
            let fb: Vec<usize> = serde_json::from_value(o["fact_beats"].clone()).unwrap();
            let bb: Vec<usize> = serde_json::from_value(o["bailando_beats"].clone()).unwrap();
            assert_eq!(
                bas::fact_motion_beats(m).unwrap(),
                fb,
                "FACT beats at {fps}"
            );
            assert_eq!(bas::bailando_motion_beats(m).unwrap(), bb, "Bailando beats");
            let f = o["bas_fact"].as_f64().unwrap();
            let b = o["bas_bailando"].as_f64().unwrap();
            close(bas::bas_fact(m, &beats).unwrap(), f, 1e-9, "BAS FACT");
            close(
                bas::bas_bailando(m, &beats).unwrap(),
                b,
                1e-9,
                "BAS Bailando",
            );
        }
    }
}

#[test]
fn features_pfc_div_and_matching_match_reference() {
    let ms = motions();
    let beat_lists: Vec<Vec<usize>> = ms
        .iter()
        .map(|m| motion_beats::motion_beats(m).unwrap())
        .collect();
    let pairs: Vec<Value> = beat_lists
        .windows(2)
        .map(|w| json!({"reference": w[0], "estimated": w[1]}))
        .collect();
    let input = json!({
        "fps": 24.0,
        "sequences": ms.iter().map(positions).collect::<Vec<_>>(),
        "beat_pairs": pairs,
    });
    let out = oracle("eval_features.py", &input);
    let mut kin_all = Vec::new();
    for (i, m) in ms.iter().enumerate() {
        let k = kinetic::kinetic_features(m).unwrap();
        let ko: Vec<f64> = serde_json::from_value(out["kinetic"][i].clone()).unwrap();
        for (a, b) in k.iter().zip(&ko) {
            close(*a, *b, 1e-4, "kinetic feature");
        }
        let g = geometric::geometric_features(m).unwrap();
        let go: Vec<f64> = serde_json::from_value(out["manual"][i].clone()).unwrap();
        assert_eq!(g.len(), go.len());
        for (j, (a, b)) in g.iter().zip(&go).enumerate() {
            // Booleans near a threshold may flip between f32 and f64 arithmetic: allow one frame.
            assert!(
                (a - b).abs() <= 1.0 / 149.0 + 1e-9,
                "geometric {j} of {i}: {a} vs {b}"
            );
        }
        close(
            pfc::pfc_sequence(m).unwrap(),
            out["pfc"][i].as_f64().unwrap(),
            1e-6,
            "PFC",
        );
        kin_all.push(k);
    }
    close(
        crate::diversity::mean_pairwise_distance(&kin_all, "Div").unwrap(),
        out["div_kinetic"].as_f64().unwrap(),
        1e-4,
        "Div_k",
    );
    for (w, o) in beat_lists
        .windows(2)
        .zip(out["beat_matches"].as_array().unwrap())
    {
        let s = motion_beats::beat_prf(&w[0], &w[1], 2);
        let matched = o["matched"].as_u64().unwrap() as f64;
        if !w[1].is_empty() {
            close(
                s.precision,
                matched / w[1].len() as f64,
                1e-12,
                "beat precision",
            );
        }
    }
}
