//! MFCC (DCT-II, orthonormal) of a log-mel spectrogram, and librosa's Savitzky-Golay `delta`.
//!
//! Equivalent: `librosa.feature.mfcc(S=power_to_db(mel), n_mfcc=13, dct_type=2, norm='ortho',
//! lifter=0)` and `librosa.feature.delta(mfcc, width=9, order=1, axis=-1, mode='interp')`.

use crate::simd::{avx2_dispatch, dot_f64_f32};

use crate::AudioError;

/// An orthonormal DCT-II matrix keeping the first `n_out` of `n_in` coefficients
/// (`scipy.fft.dct(x, type=2, norm='ortho')[:n_out]`).
#[derive(Debug, Clone)]
pub struct Dct {
    rows: Vec<Vec<f64>>,
}

impl Dct {
    /// `n_out` coefficients of an `n_in`-point DCT-II.
    pub fn new(n_in: usize, n_out: usize) -> Self {
        let n = n_in as f64;
        let rows = (0..n_out)
            .map(|k| {
                let scale = if k == 0 {
                    (1.0 / n).sqrt()
                } else {
                    (2.0 / n).sqrt()
                };
                (0..n_in)
                    .map(|i| {
                        scale
                            * (std::f64::consts::PI * k as f64 * (2.0 * i as f64 + 1.0) / (2.0 * n))
                                .cos()
                    })
                    .collect()
            })
            .collect();
        Self { rows }
    }

    /// Transforms one frame.
    pub fn apply(&self, x: &[f32], out: &mut [f32]) {
        dct_rows(&self.rows, x, out);
    }
}

avx2_dispatch! {
    fn dct_rows(rows: &[Vec<f64>], x: &[f32], out: &mut [f32]) {
        for (row, o) in rows.iter().zip(out.iter_mut()) {
            *o = dot_f64_f32(row, x) as f32;
        }
    }
}

/// First-order delta along time with a Savitzky-Golay filter of odd `width` (default 9),
/// polynomial order 1, `mode='interp'` (`scipy.signal.savgol_filter(x, width, 1, deriv=1,
/// mode='interp')`, which librosa's `delta` calls).
///
/// Inside, `d[t] = sum_{j=-h..h} j * x[t+j] / sum j^2` with `h = width / 2`. At the edges a line
/// is fitted to the first (last) `width` frames, so the first `h` frames take `d[h]` and the last
/// `h` take `d[T-1-h]`. Frames are rows; every column is filtered independently.
pub fn delta<const D: usize>(
    frames: &[[f32; D]],
    width: usize,
) -> Result<Vec<[f32; D]>, AudioError> {
    if width < 3 || width.is_multiple_of(2) {
        return Err(AudioError::InvalidParameter(format!(
            "delta width must be odd and >= 3, got {width}"
        )));
    }
    let t = frames.len();
    if t < width {
        return Err(AudioError::TooShort {
            what: "delta".into(),
            reason: format!(
                "{t} frames but the delta window is {width} frames (librosa refuses too)"
            ),
        });
    }
    let h = width / 2;
    let norm: f64 = (1..=h).map(|j| 2.0 * (j * j) as f64).sum();
    let at = |c: usize| -> [f32; D] {
        let mut d = [0f32; D];
        for (dim, v) in d.iter_mut().enumerate() {
            let mut acc = 0.0f64;
            for j in 1..=h {
                acc += j as f64 * (f64::from(frames[c + j][dim]) - f64::from(frames[c - j][dim]));
            }
            *v = (acc / norm) as f32;
        }
        d
    };
    let mut out = Vec::with_capacity(t);
    let first = at(h);
    let last = at(t - 1 - h);
    for c in 0..t {
        out.push(if c < h {
            first
        } else if c >= t - h {
            last
        } else {
            at(c)
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dct_is_orthonormal() {
        let d = Dct::new(16, 16);
        for a in 0..16 {
            for b in 0..16 {
                let dot: f64 = d.rows[a].iter().zip(&d.rows[b]).map(|(x, y)| x * y).sum();
                assert!((dot - if a == b { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn delta_of_a_ramp_is_its_slope_everywhere() {
        let x: Vec<[f32; 2]> = (0..20).map(|i| [i as f32 * 0.5, 3.0]).collect();
        let d = delta(&x, 9).unwrap();
        for v in &d {
            assert!((v[0] - 0.5).abs() < 1e-6 && v[1].abs() < 1e-6);
        }
    }

    #[test]
    fn delta_edges_copy_the_fitted_line() {
        let x: Vec<[f32; 1]> = (0..12).map(|i| [((i * i) % 7) as f32]).collect();
        let d = delta(&x, 9).unwrap();
        for c in 0..4 {
            assert_eq!(d[c], d[4]);
        }
        for c in 8..12 {
            assert_eq!(d[c], d[7]);
        }
        assert!(delta(&x[..8], 9).is_err());
    }
}
