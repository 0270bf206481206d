//! The audio stream carries information: when only the music says what the next frame is, the
//! model learns to read it. Here one coordinate jumps on every beat, and the beats fall at random,
//! so the pose history cannot predict them.

use choreo_model::{AudioFeatures, Checkpoint, Sampler, Sequence, TsmtConfig};
use choreo_train::train::{TrainConfig, listening, train};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const FRAMES: usize = 64;
const LOW: u16 = 100;
const HIGH: u16 = 200;

fn sequence(seed: u64) -> Sequence {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let beats: Vec<bool> = (0..FRAMES).map(|_| rng.random_bool(0.2)).collect();
    let mut tokens = vec![150u16; FRAMES * 48];
    for (t, &b) in beats.iter().enumerate() {
        tokens[t * 48] = if b { HIGH } else { LOW };
    }
    Sequence {
        tokens,
        mfcc: (0..FRAMES * 26)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect(),
        beats,
    }
}

/// Share of the beat frames of `seq` whose coordinate 0 the model predicts as HIGH (argmax).
fn beat_hits(dir: &std::path::Path, seq: &Sequence) -> f64 {
    let ck = Checkpoint::load(dir).unwrap();
    let logits = Sampler::new(&ck)
        .unwrap()
        .teacher_forced_logits(seq)
        .unwrap();
    let nb = ck.config.n_bins;
    let (mut hits, mut beats) = (0, 0);
    for t in 1..FRAMES {
        if seq.beats[t] {
            let row = &logits[t - 1][..nb];
            let best = (0..nb).max_by(|&a, &b| row[a].total_cmp(&row[b])).unwrap();
            hits += usize::from(best == HIGH as usize);
            beats += 1;
        }
    }
    hits as f64 / beats as f64
}

#[test]
fn a_beat_only_the_music_announces_is_learned_with_audio_and_not_without() {
    let data: Vec<Sequence> = (0..8).map(sequence).collect();
    let held_out = sequence(100);
    let cfg = TrainConfig {
        // 17 overlapping windows per sequence: 17 steps per epoch (one checkpoint each).
        epochs: 15,
        batch_size: 8,
        lr: 3e-3,
        window: 32,
        hop: Some(2),
        decay_every_epochs: 1000,
        seed: 1,
        ..TrainConfig::default()
    };
    let run = |model: &TsmtConfig, name: &str| {
        let dir = tempfile::tempdir().unwrap();
        let run_dir = dir.path().join(name);
        let summary = train(
            model,
            &cfg,
            &data,
            &data[..1],
            &run_dir,
            serde_json::json!({}),
            false,
            &mut |_| {},
        )
        .unwrap();
        eprintln!(
            "{name}: loss {:?} -> {:?}",
            summary.losses.first(),
            summary.final_train_loss
        );
        let hits = beat_hits(&run_dir.join("checkpoint"), &held_out);
        let ck = Checkpoint::load(&run_dir.join("checkpoint")).unwrap();
        let held_out_set: Vec<Sequence> = (100..104).map(sequence).collect();
        // Each held-out sequence hears the music of the one half the set away.
        let partners: Vec<&Sequence> = (0..4).map(|i| &held_out_set[(i + 2) % 4]).collect();
        let heard = listening(&ck, &held_out_set, &partners, FRAMES, 4)
            .unwrap()
            .unwrap();
        let (own, other) = (heard.own, heard.other);
        eprintln!("{name}: loss {own} with its own music, {other} with other music");
        (dir, hits, other - own)
    };
    let (_a, with_audio, gain_with_audio) = run(&TsmtConfig::tiny(), "audio");
    let no_audio_cfg = TsmtConfig {
        audio_features: AudioFeatures::None,
        ..TsmtConfig::tiny()
    };
    let (_b, without, gain_without) = run(&no_audio_cfg, "none");
    eprintln!("beat frames predicted: with audio {with_audio:.3}, without {without:.3}");
    assert!(
        with_audio >= 0.9,
        "with audio only {with_audio:.3} of beats predicted"
    );
    assert!(
        without <= 0.5,
        "without audio {without:.3} of beats predicted"
    );
    // The music gain tells the two apart: other music costs the listening model dearly (a
    // wrong beat flips coordinate 0 on a fifth of the frames) and a deaf model nothing.
    assert!(
        gain_with_audio > 0.01,
        "music gain with audio {gain_with_audio}"
    );
    assert_eq!(gain_without, 0.0);
}
