//! Hann-windowed power spectra of every frame of a signal at hop 1, by a sliding DFT.
//!
//! The tempogram needs the spectrum of a `win`-sample frame (Hann window, zero-padded to
//! `n = 2 win`) at every sample position. One FFT per position costs `O(n log n)`; sliding the
//! rectangular-window DFT `R` by one sample costs `O(n)`:
//! `R_{t+1}(g) = W^g (R_t(g) - x[t] + (-1)^g x[t + win])` with `W = exp(2 pi j / n)` (the frame
//! length is half the DFT length, so the entering sample's phase is `(-1)^g`). The periodic
//! Hann window `0.5 - 0.5 cos(2 pi i / win)` is three complex exponentials two bins apart, so
//! the windowed spectrum is `X(f) = R(f) / 2 - (R(f - 2) + R(f + 2)) / 4`.
//!
//! A recursion accumulates rounding error, so the state is recomputed exactly by an FFT every
//! [`RESEED_EVERY`] positions: the error stays at the level of a single float32 FFT.

use std::sync::Arc;

use realfft::num_complex::Complex;
use realfft::{RealFftPlanner, RealToComplex};

use crate::simd::avx2_dispatch;

/// Positions between exact recomputations of the sliding state.
pub const RESEED_EVERY: usize = 32;

/// The sliding state of one frame position.
pub struct SlidingHann {
    win: usize,
    /// `R(g)` for `g = 0 ..= win + 2` (the Hann combination reads two bins past `win`).
    re: Vec<f32>,
    im: Vec<f32>,
    /// `W^g` and `(-1)^g`.
    cos: Vec<f32>,
    sin: Vec<f32>,
    sign: Vec<f32>,
    fft: Arc<dyn RealToComplex<f32>>,
    frame: Vec<f32>,
    spectrum: Vec<Complex<f32>>,
    scratch: Vec<Complex<f32>>,
}

impl SlidingHann {
    /// State for frames of `win >= 2` samples (all zero until [`Self::seed`]).
    pub fn new(win: usize) -> Self {
        let n = 2 * win;
        let bins = win + 3;
        let angle = |g: usize| 2.0 * std::f64::consts::PI * g as f64 / n as f64;
        let fft = RealFftPlanner::<f32>::new().plan_fft_forward(n);
        Self {
            win,
            re: vec![0.0; bins],
            im: vec![0.0; bins],
            cos: (0..bins).map(|g| angle(g).cos() as f32).collect(),
            sin: (0..bins).map(|g| angle(g).sin() as f32).collect(),
            sign: (0..bins)
                .map(|g| if g % 2 == 0 { 1.0 } else { -1.0 })
                .collect(),
            frame: fft.make_input_vec(),
            spectrum: fft.make_output_vec(),
            scratch: fft.make_scratch_vec(),
            fft,
        }
    }

    /// Sets the state to the frame `x` (`win` samples) exactly.
    pub fn seed(&mut self, x: &[f32]) {
        let win = self.win;
        self.frame[..win].copy_from_slice(&x[..win]);
        self.frame[win..].fill(0.0);
        if self
            .fft
            .process_with_scratch(&mut self.frame, &mut self.spectrum, &mut self.scratch)
            .is_err()
        {
            return;
        }
        for (g, c) in self.spectrum.iter().enumerate() {
            self.re[g] = c.re;
            self.im[g] = c.im;
        }
        // R(n - g) = conj R(g), and n - (win + k) = win - k.
        for k in 1..=2 {
            self.re[win + k] = self.re[win - k];
            self.im[win + k] = -self.im[win - k];
        }
    }

    /// Moves the frame one sample on: `leaving` drops out at its start, `entering` comes in
    /// at its end.
    pub fn slide(&mut self, leaving: f32, entering: f32) {
        slide(
            &mut self.re,
            &mut self.im,
            &self.cos,
            &self.sin,
            &self.sign,
            leaving,
            entering,
        );
    }

    /// `|DFT(hann * frame)|^2`, bins `0 ..= win`, into `power`.
    pub fn power(&self, power: &mut [f32]) {
        let (re, im) = (&self.re, &self.im);
        // Bins 0 and 1 read R(-2) = conj R(2) and R(-1) = conj R(1).
        for (f, p) in power.iter_mut().enumerate().take(2.min(self.win + 1)) {
            let (lr, li) = (re[2 - f], -im[2 - f]);
            let xr = 0.5 * re[f] - 0.25 * (lr + re[f + 2]);
            let xi = 0.5 * im[f] - 0.25 * (li + im[f + 2]);
            *p = xr * xr + xi * xi;
        }
        if self.win >= 2 && power.len() > 2 {
            hann_power(re, im, &mut power[2..=self.win]);
        }
    }
}

avx2_dispatch! {
    fn slide(
        re: &mut [f32],
        im: &mut [f32],
        cos: &[f32],
        sin: &[f32],
        sign: &[f32],
        leaving: f32,
        entering: f32,
    ) {
        for ((((r, i), c), s), sg) in re.iter_mut().zip(im.iter_mut()).zip(cos).zip(sin).zip(sign) {
            let a = *r - leaving + sg * entering;
            let b = *i;
            *r = a * c - b * s;
            *i = a * s + b * c;
        }
    }
}

avx2_dispatch! {
    /// `|R(f) / 2 - (R(f - 2) + R(f + 2)) / 4|^2` for `f = 2 .. 2 + out.len()`.
    fn hann_power(re: &[f32], im: &[f32], out: &mut [f32]) {
        let n = out.len();
        let (rl, rc, rr) = (&re[..n], &re[2..n + 2], &re[4..n + 4]);
        let (il, ic, ir) = (&im[..n], &im[2..n + 2], &im[4..n + 4]);
        for (k, p) in out.iter_mut().enumerate() {
            let xr = 0.5 * rc[k] - 0.25 * (rl[k] + rr[k]);
            let xi = 0.5 * ic[k] - 0.25 * (il[k] + ir[k]);
            *p = xr * xr + xi * xi;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stft::hann_periodic;

    #[test]
    fn sliding_spectra_equal_direct_windowed_ffts() {
        for win in [800usize, 192, 7, 2] {
            let n = 2 * win;
            let x: Vec<f32> = (0..win + 3 * RESEED_EVERY)
                .map(|i| ((i * 7919 % 211) as f32 / 105.0 - 1.0).abs() * 3.0)
                .collect();
            let w = hann_periodic(win);
            let r2c = RealFftPlanner::<f64>::new().plan_fft_forward(n);
            let mut sl = SlidingHann::new(win);
            let mut p = vec![0.0; win + 1];
            for t in 0..x.len() - win {
                if t % RESEED_EVERY == 0 {
                    sl.seed(&x[t..t + win]);
                } else {
                    sl.slide(x[t - 1], x[t - 1 + win]);
                }
                sl.power(&mut p);
                let mut inp = vec![0.0f64; n];
                for i in 0..win {
                    inp[i] = f64::from(x[t + i]) * w[i];
                }
                let mut out = r2c.make_output_vec();
                r2c.process(&mut inp, &mut out).unwrap();
                let peak = out.iter().map(|c| c.norm_sqr()).fold(0.0, f64::max);
                for (f, (a, b)) in p.iter().zip(&out).enumerate() {
                    let e = (f64::from(*a) - b.norm_sqr()).abs();
                    assert!(
                        e <= 2e-5 * peak,
                        "win {win} t {t} bin {f}: {a} vs {}",
                        b.norm_sqr()
                    );
                }
            }
        }
    }
}
