//! Spectral-flux onset strength (librosa `onset.onset_strength` semantics).
//!
//! Equivalent: `librosa.onset.onset_strength(y=y, sr=sr, hop_length=hop, n_fft=2048, lag=1,
//! max_size=1, center=True, aggregate=np.mean)` — log-power (dB, `top_db=80`) mel spectrogram
//! with 128 bands; `env[t] = aggregate_m max(0, S[m, t] - S[m, t - 1])`, then shifted right by
//! `lag + floor(n_fft / (2 * hop))` frames with zeros in front and cut to the spectrogram's
//! length (librosa's centring compensation: 2 frames at hop 441, none at hop 1837.5).
//! `librosa.beat.beat_track(y=...)` uses the same envelope with `aggregate=np.median`.

use rayon::prelude::*;

/// How the per-band flux is reduced to one value per frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Aggregate {
    /// `np.mean` (the `onset_strength` default).
    Mean,
    /// `np.median` (what `beat_track` uses).
    Median,
}

/// Onset strength of a dB mel spectrogram stored frame-major (`mel_db[t * n_mels + m]`), in dB
/// per frame, one value per frame. `hop` is the hop in samples (may be fractional).
pub fn onset_strength(
    mel_db: &[f32],
    n_mels: usize,
    n_fft: usize,
    hop: f64,
    aggregate: Aggregate,
) -> Vec<f32> {
    if n_mels == 0 {
        return Vec::new();
    }
    let t = mel_db.len() / n_mels;
    let lag = 1usize;
    let pad = lag + (n_fft as f64 / (2.0 * hop)).floor() as usize;
    let mut env = vec![0f32; t];
    // env[pad + i] = flux between frames i + lag and i; frames are independent, so they are
    // computed in parallel.
    if pad < t {
        env[pad..].par_iter_mut().enumerate().for_each_init(
            || vec![0f32; n_mels],
            |flux, (i, out)| {
                let Some(cur) = mel_db.get((i + lag) * n_mels..(i + lag + 1) * n_mels) else {
                    return;
                };
                let prev = &mel_db[i * n_mels..(i + 1) * n_mels];
                for ((f, c), p) in flux.iter_mut().zip(cur).zip(prev) {
                    // librosa subtracts in f32.
                    *f = (c - p).max(0.0);
                }
                *out = match aggregate {
                    Aggregate::Mean => {
                        (flux.iter().map(|&v| f64::from(v)).sum::<f64>() / n_mels as f64) as f32
                    }
                    Aggregate::Median => median(flux) as f32,
                };
            },
        );
    }
    env
}

/// Median with numpy's convention (mean of the two middle values for even lengths) of
/// non-negative values. Spectral flux is zero in every band whose energy fell, often in half of
/// them or more, so the zeros are counted first and only the positive values are searched
/// (a selection, not a sort): the same value as a selection over all of them, found faster.
fn median(v: &mut [f32]) -> f64 {
    let n = v.len();
    if n == 0 {
        return 0.0;
    }
    // Zeros to the front, positives after them.
    let mut zeros = 0;
    for i in 0..n {
        if v[i] <= 0.0 {
            v.swap(i, zeros);
            zeros += 1;
        }
    }
    let positive = &mut v[zeros..];
    // The `k`-th smallest value (0-based) of all of them.
    let mut nth = |k: usize| -> f64 {
        if k < zeros {
            return 0.0;
        }
        let (_, mid, _) = positive.select_nth_unstable_by(k - zeros, f32::total_cmp);
        f64::from(*mid)
    };
    let upper = nth(n / 2);
    if n % 2 == 1 {
        upper
    } else if n / 2 - 1 < zeros {
        0.5 * upper
    } else {
        // After selecting the upper middle, the lower one is the largest value before it.
        let below = &positive[..n / 2 - zeros];
        let lower = below.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        0.5 * (f64::from(lower) + upper)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_gives_one_peak_at_the_compensated_frame() {
        // 2 bands, 8 frames, energy jumps by 10 dB at frame 4.
        let mut s = vec![0f32; 16];
        for t in 4..8 {
            s[t * 2] = 10.0;
            s[t * 2 + 1] = 20.0;
        }
        // hop 441 with n_fft 2048: shift = 1 + 2 = 3 frames.
        let mean = onset_strength(&s, 2, 2048, 441.0, Aggregate::Mean);
        let mut expect = vec![0f32; 8];
        expect[6] = 15.0;
        assert_eq!(mean, expect);
        // fractional hop 1837.5: shift = 1, the peak lands on the frame of the jump.
        let med = onset_strength(&s, 2, 2048, 1837.5, Aggregate::Median);
        expect = vec![0f32; 8];
        expect[4] = 15.0;
        assert_eq!(med, expect);
    }

    #[test]
    fn median_of_flux_equals_numpys_median() {
        // Odd and even lengths, no zeros, a few, about half, most, all.
        for n in [1usize, 2, 5, 8, 127, 128] {
            for zero_every in [0usize, 7, 2, 1] {
                let mut v: Vec<f32> = (0..n)
                    .map(|i| {
                        let zero =
                            zero_every > 0 && (i % zero_every.max(1) == 0 || zero_every == 1);
                        if zero {
                            0.0
                        } else {
                            ((i * 37 % 101) as f32) * 0.25 + 0.5
                        }
                    })
                    .collect();
                let mut sorted = v.clone();
                sorted.sort_by(f32::total_cmp);
                let expect = if n % 2 == 1 {
                    f64::from(sorted[n / 2])
                } else {
                    0.5 * (f64::from(sorted[n / 2 - 1]) + f64::from(sorted[n / 2]))
                };
                assert_eq!(median(&mut v), expect, "n {n}, zero every {zero_every}");
            }
        }
    }

    #[test]
    fn falling_energy_is_not_an_onset() {
        let s: Vec<f32> = (0..10).map(|t| -(t as f32)).collect();
        assert!(
            onset_strength(&s, 1, 2048, 1837.5, Aggregate::Mean)
                .iter()
                .all(|&v| v == 0.0)
        );
    }
}
