//! Gradient check of the whole burn model against central finite differences (test only).

use burn::tensor::Device;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::tsmt::{Batch, Tsmt};
use choreo_model::config::{HeadKind, StreamConfig, Streams, TsmtConfig};

fn micro() -> TsmtConfig {
    TsmtConfig {
        n_bins: 12,
        pose_dims: 6,
        embed_dim: 3,
        pose: StreamConfig {
            d_model: 8,
            n_blocks: 2,
            n_heads: 2,
            d_head: 4,
            d_inner: 16,
        },
        audio: StreamConfig {
            d_model: 6,
            n_blocks: 1,
            n_heads: 2,
            d_head: 3,
            d_inner: 8,
        },
        audio_embed: 5,
        audio_conv_kernel: 2,
        window: 10,
        dropout: 0.0,
        ..TsmtConfig::tiny()
    }
}

fn batch(cfg: &TsmtConfig, rng: &mut ChaCha8Rng) -> Batch {
    Batch::random(cfg, 2, 8, 1.5, 0.3, rng)
}

/// For every parameter tensor: backprop's partial derivatives of (up to) three of its
/// largest-gradient entries vs. central differences `(L(w + e) - L(w - e)) / 2e`. Entries whose
/// one-sided slopes disagree sit on a ReLU kink, where a difference quotient is meaningless, and
/// are replaced by the next largest.
fn check(cfg: &TsmtConfig) {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let b = batch(cfg, &mut rng);
    let ad = Device::flex().autodiff();
    let model = Tsmt::new(cfg, 2, &ad).unwrap();
    let grads = model.loss(&b).unwrap().backward();
    let weights = model.weights().unwrap();
    let plain = Device::flex();
    let loss_at = |w: &[Vec<f32>]| -> f64 {
        let m = Tsmt::from_weights(cfg, w, &plain).unwrap();
        m.loss(&b).unwrap().into_scalar::<f32>() as f64
    };
    let eps = 4e-3f32;
    let mut checked = 0;
    for (i, spec) in model.layout.specs.iter().enumerate() {
        let g: Vec<f32> = match model.params[i].grad(&grads) {
            Some(g) => g.into_data().try_to_vec().unwrap(),
            None => vec![0.0; weights[i].len()],
        };
        let mut order: Vec<usize> = (0..g.len()).collect();
        order.sort_by(|&a, &b| g[b].abs().total_cmp(&g[a].abs()));
        let l0 = loss_at(&weights);
        let mut verified = 0;
        for &j in order.iter().take(8) {
            let mut plus = weights.clone();
            let mut minus = weights.clone();
            plus[i][j] += eps;
            minus[i][j] -= eps;
            let (lp, lm) = (loss_at(&plus), loss_at(&minus));
            let (fwd, bwd) = ((lp - l0) / eps as f64, (l0 - lm) / eps as f64);
            // A ReLU kink inside [w - e, w + e] makes the one-sided slopes jump: skip that entry.
            if (fwd - bwd).abs() > 0.1 * fwd.abs().max(bwd.abs()) + 3e-4 {
                continue;
            }
            let numeric = (lp - lm) / (2.0 * eps as f64);
            let analytic = g[j] as f64;
            // f32 losses of ~2.5 carry ~1e-6 rounding, i.e. ~1.5e-4 on the difference quotient.
            let tol = 3e-2 * analytic.abs().max(numeric.abs()) + 3e-4;
            assert!(
                (analytic - numeric).abs() <= tol,
                "{}[{j}]: backprop {analytic:.6} vs finite difference {numeric:.6}",
                spec.name
            );
            verified += 1;
            if verified == 3 {
                break;
            }
        }
        assert!(
            verified >= g.len().min(2),
            "{}: only {verified} entries away from kinks",
            spec.name
        );
        if g[order[0]].abs() > 5e-3 {
            checked += 1;
        }
    }
    // Nearly every tensor must carry a clear gradient, or the check proves little.
    assert!(
        checked + 2 >= model.layout.specs.len(),
        "{checked} of {}",
        model.layout.specs.len()
    );
}

#[test]
fn paper_head_two_streams_matches_finite_differences() {
    check(&micro());
}

#[test]
fn official_head_and_single_stream_match_finite_differences() {
    check(&TsmtConfig {
        head: HeadKind::Official { rank: 4 },
        ..micro()
    });
    check(&TsmtConfig {
        streams: Streams::Single,
        ..micro()
    });
}
