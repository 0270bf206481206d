//! Training resumes exactly: a run killed with SIGKILL and resumed with `resume = true` gives
//! the same per-step loss curve, bit for bit, as an uninterrupted run with the same seed.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use choreo_model::{Checkpoint, Sequence, TsmtConfig};
use choreo_train::train::{TrainConfig, TrainSummary, train};

const CHILD_ENV: &str = "CHOREO_MODEL_RESUME_CHILD_DIR";

/// Two smooth synthetic dances (each coordinate a sinusoid over the bins) with beat-locked MFCCs.
fn data() -> Vec<Sequence> {
    (0..2)
        .map(|k| {
            let n = 80;
            let mut tokens = Vec::with_capacity(n * 48);
            for t in 0..n {
                for d in 0..48 {
                    let phase = (t as f32 * 0.2 * (1.0 + k as f32)) + d as f32 * 0.4;
                    tokens.push((150.0 + 100.0 * phase.sin()) as u16);
                }
            }
            Sequence {
                tokens,
                mfcc: (0..n * 26)
                    .map(|i| ((i / 26) as f32 * 0.5 + (i % 26) as f32).cos())
                    .collect(),
                beats: (0..n).map(|t| t % 12 == 0).collect(),
            }
        })
        .collect()
}

fn model() -> TsmtConfig {
    // Dropout on, so the test also covers the reproducibility of the dropout masks.
    TsmtConfig {
        dropout: 0.1,
        window: 32,
        ..TsmtConfig::tiny()
    }
}

fn config() -> TrainConfig {
    TrainConfig {
        epochs: 4,
        batch_size: 2,
        window: 32,
        hop: Some(8),
        lr: 1e-3,
        decay_every_epochs: 2,
        checkpoint_every_steps: 3,
        seed: 5,
        ..TrainConfig::default()
    }
}

fn run(dir: &Path, resume: bool, cfg: &TrainConfig, pause: Duration) -> TrainSummary {
    let seqs = data();
    train(
        &model(),
        cfg,
        &seqs,
        &seqs[..1],
        dir,
        serde_json::json!({"bins": 300}),
        resume,
        &mut |_| std::thread::sleep(pause),
    )
    .unwrap()
}

fn fresh_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("choreo-resume-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Not a test on its own: the training child that the SIGKILL test starts and kills.
#[test]
fn training_child_process() {
    if let Ok(dir) = std::env::var(CHILD_ENV) {
        run(
            Path::new(&dir),
            false,
            &config(),
            Duration::from_millis(150),
        );
    }
}

fn checkpoint_step(dir: &Path) -> Option<u64> {
    Checkpoint::load(dir)
        .ok()?
        .train_state
        .map(|s| s.global_step)
}

#[test]
fn resume_after_sigkill_reproduces_the_loss_curve() {
    let reference = run(&fresh_dir("ref"), false, &config(), Duration::ZERO);
    assert_eq!(reference.steps, 28);
    assert_eq!(reference.val_losses.len(), 4);

    let dir = fresh_dir("killed");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "training_child_process",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_ENV, &dir)
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let killed_at = loop {
        if let Some(step) = checkpoint_step(&dir).filter(|&s| s >= 6) {
            break step;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(300),
            "the child never checkpointed"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "the child finished before it was killed"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let on_disk = checkpoint_step(&dir).unwrap();
    assert!(
        on_disk >= killed_at && on_disk < reference.steps,
        "killed at {on_disk}"
    );

    let resumed = run(&dir, true, &config(), Duration::ZERO);
    assert_eq!(resumed.steps, reference.steps);
    assert_eq!(
        resumed.losses, reference.losses,
        "loss curves differ after resuming at step {on_disk}"
    );
    assert_eq!(resumed.val_losses, reference.val_losses);
    let a = Checkpoint::load(&reference.checkpoint).unwrap();
    let b = Checkpoint::load(&resumed.checkpoint).unwrap();
    assert_eq!(b.preprocessing, serde_json::json!({"bins": 300}));
    assert_eq!(a.train_state, b.train_state);
}

#[test]
fn stopping_at_max_steps_and_resuming_matches_and_changed_settings_are_refused() {
    let reference = run(&fresh_dir("ref2"), false, &config(), Duration::ZERO);
    let dir = fresh_dir("stopped");
    let first = run(
        &dir,
        false,
        &TrainConfig {
            max_steps: Some(10),
            ..config()
        },
        Duration::ZERO,
    );
    assert!(first.stopped_early && first.steps == 10);
    assert_eq!(first.losses[..], reference.losses[..10]);
    let seqs = data();
    let other = TrainConfig {
        lr: 2e-3,
        ..config()
    };
    let err = train(
        &model(),
        &other,
        &seqs,
        &seqs,
        &dir,
        serde_json::json!({}),
        true,
        &mut |_| {},
    );
    assert!(
        err.is_err(),
        "resuming with another learning rate must be refused"
    );
    let rest = run(&dir, true, &config(), Duration::ZERO);
    assert_eq!(rest.losses, reference.losses);
}
