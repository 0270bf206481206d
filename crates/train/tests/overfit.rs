//! End-to-end on real data: two real DeepMimic dance clips (retargeted to H36M, 24 fps,
//! quantised to 300 bins) paired with two real CC0 drum loops (MFCC + beats). Training must cut
//! the loss at least 5x and greedy sampling from each clip's first frame must reproduce the clip
//! within the quantisation error + 1 cm (MPJPE).

use choreo_model::{Checkpoint, GenerateRequest, Sampler, Sequence, StreamConfig, TsmtConfig};
use choreo_motion::quantize::Quantizer;
use choreo_motion::{Fps, pose};
use choreo_train::train::{TrainConfig, train};

const FRAMES: usize = 36;

fn clip(name: &str) -> Vec<[f32; 48]> {
    let path = choreo_testdata::path(&format!("deepmimic/{name}"));
    let m = choreo_motion::io::read(&path).unwrap();
    let m = choreo_motion::retarget::to_h36m(&m).unwrap();
    let m = choreo_motion::resample::resample(&m, Fps::new(24.0).unwrap());
    let (_, poses) = pose::to_root_relative(&m).unwrap();
    assert!(poses.len() >= FRAMES, "{name}: {} frames", poses.len());
    poses[..FRAMES].to_vec()
}

/// Per-dimension standardised MFCC + beat flags of the first FRAMES frames of a loop.
fn music(name: &str) -> (Vec<f32>, Vec<bool>) {
    let f =
        choreo_audio::analyze_file(&choreo_testdata::path(&format!("loops/{name}")), 24.0).unwrap();
    assert!(f.num_frames >= FRAMES);
    let rows: Vec<[f32; 26]> = (0..FRAMES).map(|t| f.mfcc26(t)).collect();
    let mut out = vec![0.0; FRAMES * 26];
    for d in 0..26 {
        let mean = rows.iter().map(|r| r[d]).sum::<f32>() / FRAMES as f32;
        let var = rows.iter().map(|r| (r[d] - mean).powi(2)).sum::<f32>() / FRAMES as f32;
        for (t, r) in rows.iter().enumerate() {
            out[t * 26 + d] = (r[d] - mean) / (var.sqrt() + 1e-3);
        }
    }
    let mut beats = f.beat_flags();
    beats.resize(FRAMES, false);
    (out, beats)
}

fn mpjpe(a: &[f32], b: &[f32]) -> f32 {
    let joints = a.len() / 3;
    (0..joints)
        .map(|j| {
            let d: f32 = (0..3).map(|c| (a[j * 3 + c] - b[j * 3 + c]).powi(2)).sum();
            d.sqrt()
        })
        .sum::<f32>()
        / joints as f32
}

#[test]
fn overfits_two_real_clips_and_greedy_sampling_reproduces_them() {
    let clips = [
        clip("humanoid3d_dance_a.txt"),
        clip("humanoid3d_dance_b.txt"),
    ];
    let songs = [music("loop_amen.flac"), music("loop_compus.flac")];
    let flat: Vec<f32> = clips.iter().flatten().flatten().copied().collect();
    let q = Quantizer::fit(&flat, 48, 300, 0.05).unwrap();
    let seqs: Vec<Sequence> = clips
        .iter()
        .zip(&songs)
        .map(|(c, (mfcc, beats))| {
            let data: Vec<f32> = c.iter().flatten().copied().collect();
            Sequence {
                tokens: q.encode_all(&data).unwrap(),
                mfcc: mfcc.clone(),
                beats: beats.clone(),
            }
        })
        .collect();
    let model = TsmtConfig {
        pose: StreamConfig {
            d_model: 64,
            n_blocks: 2,
            n_heads: 2,
            d_head: 32,
            d_inner: 128,
        },
        ..TsmtConfig::tiny()
    };
    let cfg = TrainConfig {
        epochs: 150,
        batch_size: 2,
        window: 64,
        lr: 3e-3,
        checkpoint_every_steps: 100,
        seed: 1,
        ..TrainConfig::default()
    };
    let dir = std::env::temp_dir().join(format!("choreo-overfit-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let prep = serde_json::to_value(&q).unwrap();
    let summary = train(&model, &cfg, &seqs, &seqs, &dir, prep, false, &mut |_| {}).unwrap();
    let first = summary.losses[0];
    let last = *summary.losses.last().unwrap();
    eprintln!("loss {first} -> {last}, val {:?}", summary.final_val_loss);
    assert!(last * 5.0 <= first, "loss only went from {first} to {last}");

    let ck = Checkpoint::load(&dir).unwrap();
    let q2: Quantizer = serde_json::from_value(ck.preprocessing.clone()).unwrap();
    let sampler = Sampler::new(&ck).unwrap();
    for (i, seq) in seqs.iter().enumerate() {
        let req = GenerateRequest {
            seed_tokens: seq.tokens[..48].to_vec(),
            mfcc: seq.mfcc.clone(),
            beats: seq.beats.clone(),
            frames: FRAMES,
            dancers: 1,
            temperature: 0.0,
            top_k: None,
            top_p: None,
            seed: 0,
            bones: None,
        };
        let out = sampler.generate(&req, &mut |_| {}).unwrap().remove(0);
        let decoded = q2.decode_all(&out).unwrap();
        let quantised = q2.decode_all(&seq.tokens).unwrap();
        let truth: Vec<f32> = clips[i].iter().flatten().copied().collect();
        let err = mpjpe(&decoded, &truth);
        let quant_err = mpjpe(&quantised, &truth);
        eprintln!(
            "clip {i}: MPJPE {:.2} cm (quantisation {:.2} cm)",
            err * 100.0,
            quant_err * 100.0
        );
        assert!(
            err <= quant_err + 0.01,
            "clip {i}: MPJPE {err} m vs quantisation {quant_err} m"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
