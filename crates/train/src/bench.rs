//! The training-step benchmark behind `choreo bench model`: seconds per step (forward +
//! backward + Adam) of a random batch, and the peak resident memory of the phase. It prints a
//! figure; no test times it.

use std::time::Instant;

use choreo_model::bench::{cpu_seconds, cpu_since, peak_rss_mib, reset_peak};
use choreo_model::{ModelError, TsmtConfig};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::adam::{Adam, AdamHyper};
use crate::train::training_device;
use crate::tsmt::{Batch, DropoutRng, Tsmt};

/// What to measure.
#[derive(Clone, Debug)]
pub struct TrainBenchOptions {
    /// Model configuration.
    pub config: TsmtConfig,
    /// Windows per training batch (32).
    pub train_batch: usize,
    /// Frames per training window (240).
    pub train_frames: usize,
    /// Timed training steps (after one warm-up step).
    pub train_steps: usize,
}

/// Measured figures.
#[derive(Clone, Copy, Debug)]
pub struct TrainBenchReport {
    /// Mean seconds per training step (forward + backward + Adam).
    pub train_step_s: f64,
    /// Peak RSS of the training phase, MiB.
    pub train_peak_mib: f64,
}

/// Times training steps of a freshly initialised model; `log` receives the result line.
pub fn run(
    opts: &TrainBenchOptions,
    log: &mut dyn FnMut(&str),
) -> Result<TrainBenchReport, ModelError> {
    let cfg = &opts.config;
    cfg.validate()?;
    reset_peak();
    let device = training_device();
    let mut net = Tsmt::new(cfg, 0, &device)?;
    let mut adam = Adam::new(
        AdamHyper {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 1e-5,
            grad_clip: Some(0.25),
        },
        &net.params,
    );
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let (b, t) = (
        opts.train_batch.max(1),
        opts.train_frames.clamp(2, cfg.window),
    );
    let batch = Batch::random(cfg, b, t, 1.0, 0.1, &mut rng);
    let mut times = Vec::new();
    let mut cpu = 0.0;
    for step in 0..=opts.train_steps.max(1) {
        let c0 = cpu_seconds();
        let t0 = Instant::now();
        let mut drop = DropoutRng::new(step as u64, cfg.dropout);
        let loss = net.loss_inner(&batch, Some(&mut drop))?;
        let grads = loss.backward();
        let p = std::mem::take(&mut net.params);
        let (p, _) = adam.update(p, &grads, 1e-4)?;
        net.params = p;
        // Reading a value forces the lazy backend to finish the step.
        let _ = net.params[0]
            .clone()
            .slice([0..1, 0..1])
            .into_scalar::<f32>();
        if step > 0 {
            times.push(t0.elapsed().as_secs_f64());
            cpu += cpu_since(c0);
        }
    }
    let mean = times.iter().sum::<f64>() / times.len() as f64;
    let peak = peak_rss_mib().unwrap_or(f64::NAN);
    log(&format!(
        "training: {mean:.3} s/step for batch {b} x {t} frames ({:.0} frames/s); CPU {:.3} s/step; peak {peak:.0} MiB",
        (b * (t - 1)) as f64 / mean,
        cpu / times.len() as f64
    ));
    Ok(TrainBenchReport {
        train_step_s: mean,
        train_peak_mib: peak,
    })
}
