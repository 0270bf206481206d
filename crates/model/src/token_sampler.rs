//! Drawing one token per coordinate from its logits, fused: the softmax is never written out.
//!
//! Plain temperature sampling takes one vectorised pass over the `n_bins` logits computing
//! `exp((l - max) / T)` into a stack buffer and its sum, then a scan until the running sum passes
//! `u * sum`; no probability tensor is ever formed. Top-k and nucleus (top-p) need an order, so they sort a
//! reusable `(logit, bin)` scratch (top-k first narrows it with a selection).

use rand::Rng;

use crate::cpu::multiversion;
use crate::kernels::fast_exp;

/// Sampling settings shared by all coordinates.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SamplingParams {
    /// Softmax temperature; 0 means greedy (argmax).
    pub temperature: f32,
    /// Keep only the k most likely bins.
    pub top_k: Option<usize>,
    /// Keep the smallest set of most likely bins whose probability reaches p.
    pub top_p: Option<f32>,
}

/// Per-dancer sampler with its scratch buffer.
pub(crate) struct TokenSampler {
    params: SamplingParams,
    scratch: Vec<(f32, u16)>,
    /// The one-pass draw's weights, one per bin.
    weights: Vec<f32>,
}

const CHUNK: usize = 16;

impl TokenSampler {
    pub fn new(params: SamplingParams, n_bins: usize) -> Self {
        TokenSampler {
            params,
            scratch: Vec::with_capacity(n_bins),
            weights: vec![0.0; n_bins],
        }
    }

    /// One token from `logits` (length `n_bins`).
    pub fn sample(&mut self, logits: &[f32], rng: &mut impl Rng) -> u16 {
        let p = self.params;
        if p.temperature <= 0.0 || p.top_k == Some(1) {
            return argmax(logits);
        }
        let inv_t = 1.0 / p.temperature;
        let max = max_of(logits);
        let u: f32 = rng.random();
        if p.top_k.is_none() && p.top_p.is_none() {
            if self.weights.len() < logits.len() {
                self.weights.resize(logits.len(), 0.0);
            }
            return draw_full(logits, max, inv_t, u, &mut self.weights) as u16;
        }
        let s = &mut self.scratch;
        s.clear();
        s.extend(logits.iter().enumerate().map(|(i, &l)| (l, i as u16)));
        let desc = |a: &(f32, u16), b: &(f32, u16)| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1));
        if let Some(k) = p.top_k
            && k < s.len()
        {
            s.select_nth_unstable_by(k - 1, desc);
            s.truncate(k);
        }
        s.sort_unstable_by(desc);
        for e in s.iter_mut() {
            e.0 = fast_exp((e.0 - max) * inv_t);
        }
        let total: f32 = s.iter().map(|e| e.0).sum();
        let mut keep = s.len();
        if let Some(top_p) = p.top_p {
            let mut acc = 0.0;
            for (i, e) in s.iter().enumerate() {
                acc += e.0;
                if acc >= top_p * total {
                    keep = i + 1;
                    break;
                }
            }
        }
        let kept: f32 = s[..keep].iter().map(|e| e.0).sum();
        let target = u * kept;
        let mut acc = 0.0;
        for e in &s[..keep] {
            acc += e.0;
            if acc > target {
                return e.1;
            }
        }
        s[keep - 1].1
    }
}

multiversion! {
    /// The largest logit.
    fn max_of(logits: &[f32]) -> f32 {
        // Eight lanes of running maxima vectorise; a single fold would not.
        let mut m = [f32::NEG_INFINITY; 8];
        let chunks = logits.chunks_exact(8);
        let rest = chunks.remainder();
        // A compare and select is one `vmaxps`; `f32::max`'s NaN rule costs a blend more.
        // Logits are finite, so both give the same maximum.
        for c in chunks {
            for l in 0..8 {
                if c[l] > m[l] {
                    m[l] = c[l];
                }
            }
        }
        let _ = FMA;
        rest.iter().fold(m.iter().fold(f32::NEG_INFINITY, |a, &b| a.max(b)), |a, &b| a.max(b))
    }
}

multiversion! {
    /// Inverse-CDF draw from softmax(logits / T) with `u` in [0, 1): one vectorised pass writes
    /// the unnormalised weights to `w` (the sampler's, L1-resident, never a tensor; at least as
    /// long as `logits`) and sums them, a scan then finds the bin where the running sum passes
    /// `u * total`.
    fn draw_full(logits: &[f32], max: f32, inv_t: f32, u: f32, w: &mut [f32]) -> usize {
        let _ = FMA;
        let n = logits.len();
        let w = &mut w[..n];
        let mut lanes = [0.0f32; CHUNK];
        for (wc, lc) in w.chunks_mut(CHUNK).zip(logits.chunks(CHUNK)) {
            for ((wi, &l), a) in wc.iter_mut().zip(lc).zip(lanes.iter_mut()) {
                *wi = fast_exp((l - max) * inv_t);
                *a += *wi;
            }
        }
        let total: f32 = lanes.iter().sum();
        let target = u * total;
        let mut acc = 0.0f32;
        for (i, &wi) in w.iter().enumerate() {
            acc += wi;
            if acc > target {
                return i;
            }
        }
        // Rounding left the target just above the sum: the last bin with weight wins.
        w.iter().rposition(|&x| x > 0.0).unwrap_or(0)
    }
}

/// Index of the largest logit (the first on ties).
pub(crate) fn argmax(logits: &[f32]) -> u16 {
    let mut best = 0;
    for (i, &v) in logits.iter().enumerate() {
        if v > logits[best] {
            best = i;
        }
    }
    best as u16
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn histogram(params: SamplingParams, logits: &[f32], draws: usize) -> Vec<f64> {
        let mut s = TokenSampler::new(params, logits.len());
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut h = vec![0.0; logits.len()];
        for _ in 0..draws {
            h[s.sample(logits, &mut rng) as usize] += 1.0 / draws as f64;
        }
        h
    }

    fn softmax(logits: &[f32], t: f32) -> Vec<f64> {
        let m = logits.iter().cloned().fold(f32::MIN, f32::max);
        let e: Vec<f64> = logits
            .iter()
            .map(|&l| (((l - m) / t) as f64).exp())
            .collect();
        let s: f64 = e.iter().sum();
        e.iter().map(|v| v / s).collect()
    }

    #[test]
    fn temperature_sampling_follows_the_softmax() {
        let logits: Vec<f32> = (0..40).map(|i| ((i * 7 % 13) as f32) * 0.3).collect();
        for t in [1.0, 0.5] {
            let p = SamplingParams {
                temperature: t,
                top_k: None,
                top_p: None,
            };
            let h = histogram(p, &logits, 200_000);
            let want = softmax(&logits, t);
            for (a, b) in h.iter().zip(&want) {
                assert!((a - b).abs() < 0.006, "t={t}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn top_k_and_top_p_truncate_the_distribution() {
        let logits = [0.0f32, 3.0, 1.0, 2.9, -1.0, 2.0];
        let p = SamplingParams {
            temperature: 1.0,
            top_k: Some(2),
            top_p: None,
        };
        let h = histogram(p, &logits, 50_000);
        assert!(h[1] > 0.4 && h[3] > 0.4 && h[1] + h[3] > 0.999, "{h:?}");
        // Probabilities ~[.02,.40,.06,.37,.01,.14]: top-p 0.7 keeps bins 1 and 3 only.
        let p = SamplingParams {
            temperature: 1.0,
            top_k: None,
            top_p: Some(0.7),
        };
        let h = histogram(p, &logits, 50_000);
        assert!(h[1] + h[3] > 0.999, "{h:?}");
        let p = SamplingParams {
            temperature: 0.0,
            top_k: None,
            top_p: None,
        };
        assert!(histogram(p, &logits, 10)[1] > 0.999);
    }
}
