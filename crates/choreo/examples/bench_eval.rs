//! Speed of the evaluation suite: 1000 dances of 20 s (480 frames at 24 fps) against 200
//! ground-truth dances, every metric, including style-classifier features (a classifier trained
//! briefly here; its accuracy is irrelevant to the timing). Generation is not included.
//!
//! `cargo run -p choreo --features train --example bench_eval` (dev profile; add `--release` for the
//! shipped binary's speed). Dances are 480-frame windows of the real CMU and boxing clips in
//! `.data` at varied offsets, retargeted to H36M.

use std::time::Instant;

use choreo::style::{StyleEmbedder, labeled};
use choreo_eval::report::{Sample, evaluate};
use choreo_motion::{Fps, Motion, io, resample, retarget};
use choreo_train::classifier::{ClassifierConfig, LabeledPoses, StyleClassifier};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let fps = Fps::new(24.0)?;
    let clips: Vec<Motion> = ["bvh/01_01.bvh", "bvh/01_03.bvh", "bvh/Boxing_Toes.bvh"]
        .iter()
        .map(|p| {
            let m = io::read(&choreo_testdata::path(p))?;
            Ok(resample::resample(&retarget::to_h36m(&m)?, fps))
        })
        .collect::<Result<_, Box<dyn std::error::Error>>>()?;
    let window = |i: usize| -> Motion {
        let c = &clips[i % clips.len()];
        let span = c.num_frames().saturating_sub(480).max(1);
        let start = (i * 37) % span;
        c.slice(start..start + 480)
    };
    let sample = |i: usize| Sample {
        key: format!("piece{}", i % 200),
        motion: window(i),
        music_beats: (0..40).map(|k| 0.25 + k as f64 * 0.5).collect(),
        music_loudness: (0..480)
            .map(|t| -30.0 + 10.0 * (t as f32 / 48.0).sin())
            .collect(),
    };
    let ground_truth: Vec<Sample> = (0..200).map(sample).collect();
    let generated: Vec<Sample> = (0..1000).map(|i| sample(i + 7)).collect();

    let train: Vec<LabeledPoses> = (0..30)
        .map(|i| labeled(&window(i), i % clips.len()))
        .collect::<Result<_, _>>()?;
    let cfg = ClassifierConfig {
        steps: 20,
        ..ClassifierConfig::default()
    };
    let names = (0..clips.len()).map(|c| format!("clip{c}")).collect();
    let clf = StyleEmbedder {
        classifier: StyleClassifier::train(&cfg, names, &train, &[], &mut |_| {})?,
    };

    let t0 = Instant::now();
    let report = evaluate(&ground_truth, &generated, None, &mut |_, _, _| {})?;
    let metrics_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let full = evaluate(&ground_truth, &generated, Some(&clf), &mut |_, _, _| {})?;
    let full_s = t1.elapsed().as_secs_f64();
    println!(
        "{} generated + {} ground-truth dances of 20 s: metrics without classifier {:.1} s, \
         all metrics incl. style features {:.1} s ({:.0} dances/s)",
        generated.len(),
        ground_truth.len(),
        metrics_s,
        full_s,
        (generated.len() + ground_truth.len()) as f64 / full_s
    );
    println!(
        "(model row: coherence {:.4}, authenticity {:.4}, FID {:.3}, FID_k {:.3})",
        full.model.coherence,
        full.model.authenticity,
        full.model.fid.unwrap_or(f64::NAN),
        report.model.fid_k
    );
    Ok(())
}
