//! The fused KV-cached decoder against full recomputation with the burn model.

use burn::tensor::Device;
use choreo_model::sample::window_start;
use choreo_model::{AudioFeatures, Checkpoint, HeadKind, Sampler, Sequence, Streams, TsmtConfig};
use choreo_train::{Batch, Tsmt};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_sequence(cfg: &TsmtConfig, frames: usize, seed: u64) -> Sequence {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Sequence {
        tokens: (0..frames * cfg.pose_dims)
            .map(|_| rng.random_range(0..cfg.n_bins as u16))
            .collect(),
        mfcc: (0..frames * cfg.mfcc_dims)
            .map(|_| rng.random_range(-2.0..2.0))
            .collect(),
        beats: (0..frames).map(|_| rng.random_bool(0.2)).collect(),
    }
}

/// Max |engine - burn| over all predicted frames; burn recomputes each window from scratch.
fn max_diff(cfg: &TsmtConfig, frames: usize) -> f32 {
    let device = Device::flex();
    let model = Tsmt::new(cfg, 11, &device).unwrap();
    let ck = Checkpoint::new(cfg.clone(), serde_json::json!({}), model.weights().unwrap()).unwrap();
    let seq = random_sequence(cfg, frames, 5);
    let fused = Sampler::new(&ck)
        .unwrap()
        .teacher_forced_logits(&seq)
        .unwrap();
    assert_eq!(fused.len(), frames - 1);
    // The burn forward is causal, so one pass over the longest window that shares a start gives
    // the recomputed logits of every frame predicted from that start.
    let mut worst = 0.0f32;
    let mut t = 1;
    while t < frames {
        let s = window_start(t, cfg.window);
        let mut end = t;
        while end + 1 < frames && window_start(end + 1, cfg.window) == s {
            end += 1;
        }
        let batch = Batch::from_windows(cfg, &[(&seq, s)], end - s + 1).unwrap();
        let logits: Vec<f32> = model
            .logits(&batch)
            .unwrap()
            .into_data()
            .try_to_vec()
            .unwrap();
        let row = cfg.pose_dims * cfg.n_bins;
        for u in t..=end {
            let i = u - s - 1;
            let burn_row = &logits[i * row..(i + 1) * row];
            for (a, b) in fused[u - 1].iter().zip(burn_row) {
                worst = worst.max((a - b).abs());
            }
        }
        t = end + 1;
    }
    worst
}

#[test]
fn kv_cached_decoding_equals_full_recomputation_over_600_frames() {
    // Tiny model, 64-frame window: 600 frames slide the window 17 times.
    let cfg = TsmtConfig::tiny();
    let d = max_diff(&cfg, 600);
    eprintln!("max abs logit difference over 600 frames: {d:e}");
    assert!(d <= 1e-4, "max abs logit difference {d}");
}

#[test]
fn every_variant_decodes_like_the_burn_forward() {
    let base = TsmtConfig {
        window: 16,
        ..TsmtConfig::tiny()
    };
    let variants = [
        TsmtConfig {
            head: HeadKind::Official { rank: 10 },
            ..base.clone()
        },
        TsmtConfig {
            streams: Streams::Single,
            ..base.clone()
        },
        TsmtConfig {
            audio_features: AudioFeatures::None,
            ..base.clone()
        },
        TsmtConfig {
            audio_features: AudioFeatures::Beat,
            audio_conv_kernel: 1,
            ..base.clone()
        },
        TsmtConfig {
            audio_features: AudioFeatures::Mfcc,
            ..base.clone()
        },
        TsmtConfig {
            head: HeadKind::Official { rank: 10 },
            audio_lookahead: 5,
            ..base.clone()
        },
        TsmtConfig {
            streams: Streams::Single,
            audio_lookahead: 3,
            ..base.clone()
        },
        // A conv that spans the predicted frame: taps on both sides of it (lookahead 5, 11
        // taps), longer than the first frames of each window have behind them.
        TsmtConfig {
            head: HeadKind::Official { rank: 10 },
            audio_lookahead: 5,
            audio_conv_kernel: 11,
            ..base.clone()
        },
    ];
    for cfg in variants {
        let d = max_diff(&cfg, 60);
        assert!(
            d <= 1e-4,
            "{:?}/{:?}/{:?}: {d}",
            cfg.head,
            cfg.streams,
            cfg.audio_features
        );
    }
}

#[test]
fn audio_lookahead_hears_exactly_that_far_ahead() {
    // With a lookahead of L, the prediction of frame t depends on the music up to frame t + L
    // and not beyond: change one beat and see which predictions move.
    let changed_rows = |lookahead: usize| -> Vec<usize> {
        let cfg = TsmtConfig {
            audio_lookahead: lookahead,
            ..TsmtConfig::tiny()
        };
        let model = Tsmt::new(&cfg, 3, &Device::flex()).unwrap();
        let ck =
            Checkpoint::new(cfg.clone(), serde_json::json!({}), model.weights().unwrap()).unwrap();
        let sampler = Sampler::new(&ck).unwrap();
        let mut seq = random_sequence(&cfg, 40, 9);
        let before = sampler.teacher_forced_logits(&seq).unwrap();
        seq.beats[30] = !seq.beats[30];
        let after = sampler.teacher_forced_logits(&seq).unwrap();
        (1..40).filter(|&t| before[t - 1] != after[t - 1]).collect()
    };
    assert_eq!(changed_rows(0), (30..40).collect::<Vec<_>>());
    assert_eq!(changed_rows(6), (24..40).collect::<Vec<_>>());
}
