//! The sampler's reduced precisions on the shipped default model and the CC0 sample song: f16
//! and int8 must predict nearly the same next-frame distributions as f32. The history is a
//! dance the f32 sampler made to the song, so the model sees the inputs it sees in use.

use std::path::Path;

use choreo_data::prep::Preprocessing;
use choreo_model::{Checkpoint, GenerateRequest, Precision, Sampler, Sequence};

const FRAMES: usize = 480;

/// Mean KL divergence (nats) of `other`'s per-coordinate softmax from `reference`'s, and the
/// share of coordinates whose most likely bin agrees.
fn compare(reference: &[Vec<f32>], other: &[Vec<f32>], bins: usize) -> (f64, f64) {
    let softmax = |l: &[f32]| {
        let max = l.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
        let e: Vec<f64> = l.iter().map(|&v| f64::from(v - max).exp()).collect();
        let sum: f64 = e.iter().sum();
        e.into_iter().map(|v| v / sum).collect::<Vec<f64>>()
    };
    let (mut kl, mut same, mut rows) = (0.0, 0usize, 0usize);
    for (a, b) in reference.iter().zip(other) {
        for (ra, rb) in a.chunks_exact(bins).zip(b.chunks_exact(bins)) {
            let (pa, pb) = (softmax(ra), softmax(rb));
            kl += pa
                .iter()
                .zip(&pb)
                .filter(|(p, _)| **p > 0.0)
                .map(|(p, q)| p * (p / q.max(1e-300)).ln())
                .sum::<f64>();
            let arg = |p: &[f64]| (0..p.len()).max_by(|&i, &j| p[i].total_cmp(&p[j]));
            same += usize::from(arg(&pa) == arg(&pb));
            rows += 1;
        }
    }
    (kl / rows as f64, same as f64 / rows as f64)
}

#[test]
fn reduced_precisions_predict_what_f32_predicts() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let ck = Checkpoint::load(&root.join("models/default")).unwrap();
    let prep = Preprocessing::from_json(&ck.preprocessing).unwrap();
    let song = choreo_audio::analyze_file(&root.join("assets/sample-song.flac"), 24.0).unwrap();
    assert!(song.num_frames >= FRAMES);
    let mfcc26: Vec<[f32; 26]> = (0..FRAMES).map(|k| song.mfcc26(k)).collect();
    let mut beats = song.beat_flags();
    beats.resize(FRAMES, false);
    let mfcc = prep.normalise_mfcc(&mfcc26);
    let reference = Sampler::with_precision(&ck, Precision::F32).unwrap();
    let request = GenerateRequest {
        seed_tokens: prep.seed_tokens(1),
        mfcc: mfcc.clone(),
        beats: beats.clone(),
        frames: FRAMES,
        dancers: 1,
        temperature: 0.7,
        top_k: None,
        top_p: None,
        seed: 1,
        bones: None,
    };
    let tokens = reference.generate(&request, &mut |_| {}).unwrap().remove(0);
    let seq = Sequence {
        tokens,
        mfcc,
        beats,
    };
    let want = reference.teacher_forced_logits(&seq).unwrap();
    let bins = ck.config.n_bins;
    for (precision, max_kl, min_same) in
        [(Precision::F16, 1e-4, 0.99), (Precision::Int8, 2e-3, 0.9)]
    {
        let got = Sampler::with_precision(&ck, precision)
            .unwrap()
            .teacher_forced_logits(&seq)
            .unwrap();
        let (kl, same) = compare(&want, &got, bins);
        eprintln!(
            "{precision:?}: mean KL from f32 {kl:.2e} nats, most likely bin agrees {:.2} %",
            same * 100.0
        );
        assert!(kl <= max_kl, "{precision:?}: mean KL {kl}");
        assert!(same >= min_same, "{precision:?}: argmax agreement {same}");
    }
}
