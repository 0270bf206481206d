//! Power spectra of real float32 frames, faster than realfft's.
//!
//! The standard even/odd split: a real frame of even length `n` is packed into `n / 2` complex
//! values (`z[i] = x[2i] + j x[2i + 1]`), transformed by one complex FFT (rustfft) and
//! untangled into the `n / 2 + 1` bins of the real DFT. realfft does the same, but spends more
//! time in its scalar untangling than in the FFT itself; here the untangling goes straight to
//! `|X[k]|^2` in a loop LLVM vectorises, and the window multiply is fused into the packing.
//! Same formula as realfft's (values agree to rounding). Used where float32 is enough: the
//! beat grid's STFT (the tempogram's spectra come from [`crate::sliding_dft`]). In float64 the
//! complex FFT itself dominates and this split measured only 7 % faster than realfft, so the
//! librosa-exact feature grid keeps realfft.

use std::sync::Arc;

use realfft::num_complex::Complex;

use crate::simd::avx2_dispatch;

/// A planned power-spectrum transform of length `n` (even).
pub struct PowerFft32 {
    fft: Arc<dyn rustfft::Fft<f32>>,
    /// `cos(2 pi k / n)` and `-sin(2 pi k / n)` for `k < n / 2`.
    cos: Vec<f32>,
    sin: Vec<f32>,
}

/// Per-thread work space of a [`PowerFft32`].
pub struct PowerBuffers {
    packed: Vec<Complex<f32>>,
    scratch: Vec<Complex<f32>>,
}

impl PowerFft32 {
    /// A transform of even length `n >= 2`.
    pub fn new(n: usize) -> Self {
        let m = n / 2;
        let angle = |k: usize| 2.0 * std::f64::consts::PI * k as f64 / n as f64;
        Self {
            fft: rustfft::FftPlanner::<f32>::new().plan_fft_forward(m),
            cos: (0..m).map(|k| angle(k).cos() as f32).collect(),
            sin: (0..m).map(|k| -angle(k).sin() as f32).collect(),
        }
    }

    /// Work space for one thread.
    pub fn buffers(&self) -> PowerBuffers {
        let zero = Complex::new(0.0, 0.0);
        PowerBuffers {
            packed: vec![zero; self.cos.len()],
            scratch: vec![zero; self.fft.get_inplace_scratch_len()],
        }
    }

    /// `|DFT(samples * window)|^2` (`n / 2 + 1` bins, unnormalised DFT) into `power`.
    /// `samples` and `window` hold up to `n` values; the frame is zero past the shorter of
    /// them (zero padding costs nothing). A shorter `power` gets the first bins
    /// only.
    pub fn power(&self, samples: &[f32], window: &[f32], b: &mut PowerBuffers, power: &mut [f32]) {
        pack(samples, window, &mut b.packed);
        self.fft.process_with_scratch(&mut b.packed, &mut b.scratch);
        untangle(&b.packed, &self.cos, &self.sin, power);
    }
}

avx2_dispatch! {
    /// `z[i] = x[2i] w[2i] + j x[2i + 1] w[2i + 1]`, zero past the samples.
    fn pack(samples: &[f32], window: &[f32], packed: &mut [Complex<f32>]) {
        // Complex<f32> is two f32 (repr(C)): as a flat slice, packing is an elementwise product.
        let flat: &mut [f32] = bytemuck::cast_slice_mut(packed);
        let len = samples.len().min(window.len()).min(flat.len());
        let (head, rest) = flat.split_at_mut(len);
        for ((z, s), w) in head.iter_mut().zip(samples).zip(window) {
            *z = s * w;
        }
        rest.fill(0.0);
    }
}

avx2_dispatch! {
    /// The real DFT's power from the half-length complex DFT `z` of the packed frame.
    fn untangle(z: &[Complex<f32>], cos: &[f32], sin: &[f32], power: &mut [f32]) {
        let m = z.len();
        let (Some(&z0), Some((p0, rest))) = (z.first(), power.split_first_mut()) else {
            return;
        };
        *p0 = (z0.re + z0.im) * (z0.re + z0.im);
        let fwd = &z[1..m];
        // X[k] = E[k] + W^k O[k], E = (Z[k] + conj Z[m-k]) / 2, O = (Z[k] - conj Z[m-k]) / 2j.
        for ((((p, a), b), c), s) in rest
            .iter_mut()
            .zip(fwd)
            .zip(fwd.iter().rev())
            .zip(&cos[1..m])
            .zip(&sin[1..m])
        {
            let (br, bi) = (b.re, -b.im);
            let (er, ei) = (0.5 * (a.re + br), 0.5 * (a.im + bi));
            let (or, oi) = (0.5 * (a.re - br), 0.5 * (a.im - bi));
            let xr = er + (c * oi + s * or);
            let xi = ei + (s * oi - c * or);
            *p = xr * xr + xi * xi;
        }
        if let Some(pm) = rest.get_mut(m - 1) {
            *pm = (z0.re - z0.im) * (z0.re - z0.im);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use realfft::RealFftPlanner;

    #[test]
    fn equals_realfft_power_for_window_lengths_in_use() {
        // 2048: the STFT; 1600 and 384: other even lengths, one of them zero-padded below.
        for n in [2048usize, 1600, 384, 2] {
            let x: Vec<f32> = (0..n)
                .map(|i| ((i * 7919 % 211) as f32 / 105.0 - 1.0) * 0.7)
                .collect();
            let w: Vec<f32> = (0..n)
                .map(|i| 0.5 + 0.5 * (i as f32 * 0.01).sin())
                .collect();
            let fft = PowerFft32::new(n);
            let mut p = vec![0.0; n / 2 + 1];
            fft.power(&x, &w, &mut fft.buffers(), &mut p);
            // Zero padding by a short frame equals explicit zeros.
            let half = (n / 2) | 1; // odd: the last sample shares a slot with the padding
            let half = half.min(n);
            let mut padded = x[..half].to_vec();
            padded.resize(n, 0.0);
            let (mut a, mut b) = (vec![0.0; n / 2 + 1], vec![0.0; n / 2 + 1]);
            fft.power(&x[..half], &w[..half], &mut fft.buffers(), &mut a);
            fft.power(&padded, &w, &mut fft.buffers(), &mut b);
            assert_eq!(a, b, "n {n}");

            let r2c = RealFftPlanner::<f64>::new().plan_fft_forward(n);
            let mut inp: Vec<f64> = x.iter().zip(&w).map(|(a, b)| f64::from(a * b)).collect();
            let mut out = r2c.make_output_vec();
            r2c.process(&mut inp, &mut out).unwrap();
            let peak = out.iter().map(|c| c.norm_sqr()).fold(0.0, f64::max);
            for (k, (a, b)) in p.iter().zip(&out).enumerate() {
                let e = (f64::from(*a) - b.norm_sqr()).abs();
                assert!(e <= 1e-5 * peak, "n {n} bin {k}: {a} vs {}", b.norm_sqr());
            }
        }
    }
}
