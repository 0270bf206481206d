//! The exact frame grid and a streaming short-time power spectrum on it.
//!
//! **Frame grid.** Frame `k` is centred at `t_k = k / fps` seconds, i.e. at sample
//! `c_k = round(k * sample_rate / fps)` (nearest sample, ties up). The hop is therefore
//! fractional when `sample_rate / fps` is not an integer (44 100 / 24 = 1837.5): each centre is
//! within half a sample (11 µs at 44.1 kHz) of `k / fps` and there is no cumulative drift.
//! A signal of `n` samples has `1 + floor(n * fps / sample_rate)` frames.
//!
//! **Relation to librosa.** librosa only supports an integer `hop_length`, with frame `k` centred
//! at `k * hop_length` (`center=True`). When `sample_rate / fps` is an integer (e.g. 100 fps at
//! 44.1 kHz, hop 441) the grids are identical, sample for sample, and our spectra equal
//! `np.abs(librosa.stft(y, n_fft=2048, hop_length=441, window='hann', center=True,
//! pad_mode='constant'))**2`. For fractional hops the oracle script builds the same frames itself
//! (`tools/oracles/audio_features.py`, `--frames exact`).
//!
//! **Window and padding** as librosa ≥ 0.10: periodic Hann of length `n_fft`
//! (`scipy.signal.get_window('hann', n_fft, fftbins=True)`), samples outside the signal are
//! zeros (`pad_mode='constant'`).

use std::sync::Arc;

use realfft::num_complex::Complex;
use realfft::{RealFftPlanner, RealToComplex};

use crate::AudioError;
use crate::power_fft::{PowerBuffers, PowerFft32};

/// A frame grid: where frame `k` sits in a signal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameGrid {
    /// Samples per second (Hz).
    pub sample_rate: u32,
    /// Frames per second.
    pub fps: f64,
}

impl FrameGrid {
    /// A grid of `fps` frames per second over a signal at `sample_rate` Hz.
    pub fn new(sample_rate: u32, fps: f64) -> Result<Self, AudioError> {
        if sample_rate == 0 {
            return Err(AudioError::InvalidParameter(
                "sample rate must be > 0 Hz".into(),
            ));
        }
        if !fps.is_finite() || fps <= 0.0 || fps > f64::from(sample_rate) {
            return Err(AudioError::InvalidParameter(format!(
                "frame rate must be in (0, {sample_rate}] frames/s, got {fps}"
            )));
        }
        Ok(Self { sample_rate, fps })
    }

    /// Hop between frame centres in samples (possibly fractional).
    pub fn hop(&self) -> f64 {
        f64::from(self.sample_rate) / self.fps
    }

    /// Centre sample of frame `k`.
    pub fn centre(&self, k: usize) -> i64 {
        (k as f64 * f64::from(self.sample_rate) / self.fps).round() as i64
    }

    /// Number of frames for a signal of `n_samples` samples (`1 + floor(n * fps / sr)`).
    pub fn num_frames(&self, n_samples: u64) -> usize {
        1 + (n_samples as f64 * self.fps / f64::from(self.sample_rate)).floor() as usize
    }

    /// Time of frame `k` in seconds (`k / fps`).
    pub fn time(&self, k: usize) -> f64 {
        k as f64 / self.fps
    }
}

/// Periodic Hann window of length `n` (`scipy.signal.get_window('hann', n, fftbins=True)`).
pub fn hann_periodic(n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / n as f64).cos())
        .collect()
}

/// Arithmetic of the FFT and the mel sums. `F64` reproduces librosa (whose FFT runs in float64):
/// on the parity set the dB mel spectrogram differs by at most 1.1e-5 dB. `F32` (the
/// [`crate::power_fft`] transform, f32 mel sums, a vectorised logarithm) is ~2.5x faster and
/// differs by up to 4.4e-4 dB, mostly in bands far below the frame's loudest bin: harmless for
/// onset detection (the beat grid uses it), too close to the 1e-3 dB parity bound for the MFCC
/// features.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpectrumPrecision {
    /// float64 FFT (librosa-exact).
    F64,
    /// float32 FFT (fast).
    F32,
}

/// Samples per block of a push: frames are computed block by block (one fork-join per block
/// in [`StreamingStft::push_rows`]), reading the block in place.
const PUSH_BLOCK: usize = 1 << 18;

enum Fft {
    F64 {
        fft: Arc<dyn RealToComplex<f64>>,
        input: Vec<f64>,
        spectrum: Vec<Complex<f64>>,
        scratch: Vec<Complex<f64>>,
    },
    F32 {
        fft: Arc<PowerFft32>,
        buffers: PowerBuffers,
        power: Vec<f32>,
    },
}

/// A frame's power spectrum, in the precision of the FFT that made it.
#[derive(Clone, Copy)]
pub enum Spectrum<'a> {
    /// float64 power (the librosa-exact path).
    F64(&'a [f64]),
    /// float32 power (the fast path).
    F32(&'a [f32]),
}

/// A shared FFT plan; each thread makes its own [`Worker`] (buffers) from it.
#[derive(Clone)]
enum Plan {
    F64(Arc<dyn RealToComplex<f64>>),
    F32(Arc<PowerFft32>),
}

impl Plan {
    fn new(n_fft: usize, precision: SpectrumPrecision) -> Self {
        match precision {
            SpectrumPrecision::F64 => {
                Plan::F64(RealFftPlanner::<f64>::new().plan_fft_forward(n_fft))
            }
            SpectrumPrecision::F32 => Plan::F32(Arc::new(PowerFft32::new(n_fft))),
        }
    }

    fn worker(&self, n_fft: usize) -> Worker {
        let fft = match self {
            Plan::F64(fft) => Fft::F64 {
                input: fft.make_input_vec(),
                spectrum: fft.make_output_vec(),
                scratch: fft.make_scratch_vec(),
                fft: Arc::clone(fft),
            },
            Plan::F32(fft) => Fft::F32 {
                buffers: fft.buffers(),
                power: vec![0.0; n_fft / 2 + 1],
                fft: Arc::clone(fft),
            },
        };
        Worker {
            fft,
            frame: vec![0.0; n_fft],
            power: vec![0.0; n_fft / 2 + 1],
        }
    }
}

/// The per-thread buffers of one frame's power spectrum.
struct Worker {
    fft: Fft,
    frame: Vec<f32>,
    power: Vec<f64>,
}

impl Worker {
    /// The spectrum last computed into this worker.
    fn spectrum(&self) -> Spectrum<'_> {
        match &self.fft {
            Fft::F64 { .. } => Spectrum::F64(&self.power),
            Fft::F32 { power, .. } => Spectrum::F32(power),
        }
    }
}

/// The read-only state a frame needs: window, grid and the samples, which are the buffered
/// tail of earlier pushes followed by the block being pushed (read in place, not copied).
struct Frames<'a> {
    grid: FrameGrid,
    n_fft: usize,
    window: &'a [f64],
    window32: &'a [f32],
    buf: &'a [f32],
    buf_start: i64,
    block: &'a [f32],
    block_start: i64,
}

impl Frames<'_> {
    fn start(&self, k: usize) -> i64 {
        self.grid.centre(k) - (self.n_fft / 2) as i64
    }

    /// Sample at absolute index `abs` (zero outside the signal).
    fn sample(&self, abs: i64) -> f32 {
        let from = |data: &[f32], data_start: i64| {
            let rel = abs - data_start;
            (rel >= 0)
                .then(|| data.get(rel as usize).copied())
                .flatten()
        };
        if abs < 0 {
            return 0.0;
        }
        from(self.block, self.block_start)
            .or_else(|| from(self.buf, self.buf_start))
            .unwrap_or(0.0)
    }

    /// `|FFT|^2` of frame `k` into `w`'s buffers (read them with [`Worker::spectrum`]).
    fn compute(&self, k: usize, w: &mut Worker) -> Result<(), AudioError> {
        let start = self.start(k);
        let within = |data: &'_ [f32], data_start: i64| {
            let rel = start - data_start;
            (start >= 0 && rel >= 0 && rel as usize + self.n_fft <= data.len()).then_some(rel)
        };
        // Fast path: the whole window lies in the block or in the buffer (every frame but a
        // few per block); only the others are assembled (with zero padding) in `frame` first.
        let samples: &[f32] = if let Some(r) = within(self.block, self.block_start) {
            &self.block[r as usize..r as usize + self.n_fft]
        } else if let Some(r) = within(self.buf, self.buf_start) {
            &self.buf[r as usize..r as usize + self.n_fft]
        } else {
            for (j, x) in w.frame.iter_mut().enumerate() {
                *x = self.sample(start + j as i64);
            }
            &w.frame
        };
        match &mut w.fft {
            Fft::F64 {
                fft,
                input,
                spectrum,
                scratch,
            } => {
                for ((x, s), win) in input.iter_mut().zip(samples).zip(self.window) {
                    *x = f64::from(*s) * win;
                }
                fft.process_with_scratch(input, spectrum, scratch)
                    .map_err(|e| AudioError::InvalidParameter(format!("FFT failed: {e}")))?;
                for (p, c) in w.power.iter_mut().zip(spectrum.iter()) {
                    *p = c.re * c.re + c.im * c.im;
                }
            }
            Fft::F32 {
                fft,
                buffers,
                power,
            } => {
                fft.power(samples, self.window32, buffers, power);
            }
        }
        Ok(())
    }

    /// `|FFT|^2` of frame `k`, in the FFT's precision.
    fn spectrum<'w>(&self, k: usize, w: &'w mut Worker) -> Result<Spectrum<'w>, AudioError> {
        self.compute(k, w)?;
        Ok(w.spectrum())
    }

    /// `|FFT|^2` of frame `k` in float64 (float32 spectra are widened).
    fn power<'w>(&self, k: usize, w: &'w mut Worker) -> Result<&'w [f64], AudioError> {
        self.compute(k, w)?;
        if let Fft::F32 { power, .. } = &w.fft {
            // Only the serial API widens float32 spectra (edge frames, tests).
            for (o, v) in w.power.iter_mut().zip(power) {
                *o = f64::from(*v);
            }
        }
        Ok(&w.power)
    }
}

/// Frames per parallel task in [`StreamingStft::push_rows`]: large enough that a task's set-up
/// (FFT buffers) is noise, small enough to balance two grids over the cores.
const FRAMES_PER_TASK: usize = 32;

/// Streaming power spectrogram: push samples, receive `|STFT|^2` frames (`n_fft / 2 + 1` bins,
/// squared magnitude of the unnormalised DFT, as `np.abs(librosa.stft(...))**2`) in order.
pub struct StreamingStft {
    grid: FrameGrid,
    n_fft: usize,
    window: Vec<f64>,
    window32: Vec<f32>,
    plan: Plan,
    /// Samples kept, starting at absolute sample `buf_start`.
    buf: Vec<f32>,
    buf_start: i64,
    pushed: u64,
    next_frame: usize,
}

impl StreamingStft {
    /// A streaming STFT with an `n_fft`-point periodic Hann window on `grid` (float64 FFT).
    pub fn new(grid: FrameGrid, n_fft: usize) -> Result<Self, AudioError> {
        Self::with_precision(grid, n_fft, SpectrumPrecision::F64)
    }

    /// [`Self::new`] with a choice of FFT arithmetic.
    pub fn with_precision(
        grid: FrameGrid,
        n_fft: usize,
        precision: SpectrumPrecision,
    ) -> Result<Self, AudioError> {
        if n_fft < 2 || !n_fft.is_multiple_of(2) {
            return Err(AudioError::InvalidParameter(format!(
                "n_fft must be even and >= 2, got {n_fft}"
            )));
        }
        let plan = Plan::new(n_fft, precision);
        let window = hann_periodic(n_fft);
        Ok(Self {
            grid,
            n_fft,
            window32: window.iter().map(|&w| w as f32).collect(),
            window,
            plan,
            buf: Vec::new(),
            buf_start: 0,
            pushed: 0,
            next_frame: 0,
        })
    }

    /// Samples currently held (at most about `n_fft` plus the last pushed block).
    pub fn buffered(&self) -> usize {
        self.buf.len()
    }

    /// The grid.
    pub fn grid(&self) -> FrameGrid {
        self.grid
    }

    fn frame_start(&self, k: usize) -> i64 {
        self.grid.centre(k) - (self.n_fft / 2) as i64
    }

    /// The samples: the buffer, then `block` (the samples just counted in `pushed`).
    fn frames<'a>(&'a self, block: &'a [f32]) -> Frames<'a> {
        Frames {
            grid: self.grid,
            n_fft: self.n_fft,
            window: &self.window,
            window32: &self.window32,
            buf: &self.buf,
            buf_start: self.buf_start,
            block,
            block_start: self.pushed as i64 - block.len() as i64,
        }
    }

    /// Keeps the samples later frames still need (from the next frame's start on): the
    /// buffer covers `[buf_start, pushed)` again, at most about `n_fft` samples when the
    /// block was longer than that.
    fn keep_tail(&mut self, block: &[f32]) {
        let block_start = self.pushed as i64 - block.len() as i64;
        let keep_from = self.frame_start(self.next_frame).max(self.buf_start);
        let from_buf = (keep_from - self.buf_start).clamp(0, self.buf.len() as i64) as usize;
        self.buf.drain(..from_buf);
        self.buf_start += from_buf as i64;
        let from_block = (keep_from - block_start).clamp(0, block.len() as i64) as usize;
        if from_block > 0 {
            self.buf.clear();
            self.buf_start = block_start + from_block as i64;
        }
        self.buf.extend_from_slice(&block[from_block..]);
    }

    /// Adds samples; calls `sink(frame_index, power)` for every frame whose window is complete.
    pub fn push(
        &mut self,
        samples: &[f32],
        sink: &mut dyn FnMut(usize, &[f64]),
    ) -> Result<(), AudioError> {
        // Blocks keep each fork-join (push_rows) and the frame search bounded.
        for block in samples.chunks(PUSH_BLOCK) {
            let ready = self.advance(block.len());
            self.emit_serial(ready, block, sink)?;
            self.keep_tail(block);
        }
        Ok(())
    }

    /// Like [`Self::push`], but each complete frame is reduced by `row(power, out)` to
    /// `row_len` values appended to `rows`, and the frames are computed in parallel (rayon).
    /// The result is the same as the serial push, value for value.
    pub fn push_rows(
        &mut self,
        samples: &[f32],
        row_len: usize,
        rows: &mut Vec<f32>,
        row: &(dyn Fn(Spectrum<'_>, &mut [f32]) + Sync),
    ) -> Result<(), AudioError> {
        for block in samples.chunks(PUSH_BLOCK) {
            let ready = self.advance(block.len());
            self.emit_rows(ready, block, row_len, rows, row)?;
            self.keep_tail(block);
        }
        Ok(())
    }

    /// Counts `len` more samples and returns the frames whose window is now complete.
    fn advance(&mut self, len: usize) -> std::ops::Range<usize> {
        self.pushed += len as u64;
        let end = self.pushed as i64;
        let first = self.next_frame;
        let mut k = first;
        while self.frame_start(k) + self.n_fft as i64 <= end {
            k += 1;
        }
        first..k
    }

    fn emit_serial(
        &mut self,
        ready: std::ops::Range<usize>,
        block: &[f32],
        sink: &mut dyn FnMut(usize, &[f64]),
    ) -> Result<(), AudioError> {
        // Buffers per call (a few KB): cheap next to the FFTs of a pushed block.
        let mut w = self.plan.worker(self.n_fft);
        let frames = self.frames(block);
        for k in ready.clone() {
            sink(k, frames.power(k, &mut w)?);
        }
        self.next_frame = ready.end;
        Ok(())
    }

    fn emit_rows(
        &mut self,
        ready: std::ops::Range<usize>,
        block: &[f32],
        row_len: usize,
        rows: &mut Vec<f32>,
        row: &(dyn Fn(Spectrum<'_>, &mut [f32]) + Sync),
    ) -> Result<(), AudioError> {
        use rayon::prelude::*;
        let first_row = rows.len();
        rows.resize(first_row + ready.len() * row_len, 0.0);
        let frames = self.frames(block);
        let (plan, n_fft, k0) = (&self.plan, self.n_fft, ready.start);
        rows[first_row..]
            .par_chunks_mut(FRAMES_PER_TASK * row_len.max(1))
            .enumerate()
            .try_for_each(|(task, out)| -> Result<(), AudioError> {
                let mut w = plan.worker(n_fft);
                for (i, out) in out.chunks_exact_mut(row_len.max(1)).enumerate() {
                    row(
                        frames.spectrum(k0 + task * FRAMES_PER_TASK + i, &mut w)?,
                        out,
                    );
                }
                Ok(())
            })?;
        self.next_frame = ready.end;
        Ok(())
    }

    /// Emits the remaining frames (zero padding past the end). Returns the total frame count,
    /// `grid.num_frames(samples pushed)`.
    pub fn finish(&mut self, sink: &mut dyn FnMut(usize, &[f64])) -> Result<usize, AudioError> {
        let total = self.grid.num_frames(self.pushed);
        self.emit_serial(self.next_frame..total, &[], sink)?;
        Ok(total)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fractional_grid_does_not_drift() {
        let g = FrameGrid::new(44_100, 24.0).unwrap();
        assert_eq!(g.centre(0), 0);
        assert_eq!(g.centre(1), 1838); // 1837.5 rounds up
        assert_eq!(g.centre(2), 3675);
        // One hour later the centre is still the exact sample.
        assert_eq!(g.centre(24 * 3600), 44_100 * 3600);
        assert_eq!(g.num_frames(44_100), 25);
        assert_eq!(
            FrameGrid::new(44_100, 100.0)
                .unwrap()
                .num_frames(44_100 * 3 + 440),
            301
        );
    }

    #[test]
    fn rejects_bad_rates() {
        assert!(FrameGrid::new(44_100, 0.0).is_err());
        assert!(FrameGrid::new(44_100, f64::NAN).is_err());
        assert!(FrameGrid::new(0, 24.0).is_err());
    }

    #[test]
    fn streaming_equals_direct_dft_and_ignores_chunking() {
        let grid = FrameGrid::new(8_000, 24.0).unwrap();
        let n_fft = 64;
        let x: Vec<f32> = (0..3_001)
            .map(|i| ((i * 37 % 101) as f32 / 50.0 - 1.0) * 0.5)
            .collect();
        let collect = |chunk: usize| {
            let mut s = StreamingStft::new(grid, n_fft).unwrap();
            let mut frames: Vec<Vec<f64>> = Vec::new();
            let mut sink = |k: usize, p: &[f64]| {
                assert_eq!(k, frames.len());
                frames.push(p.to_vec());
            };
            for c in x.chunks(chunk) {
                s.push(c, &mut sink).unwrap();
            }
            s.finish(&mut sink).unwrap();
            frames
        };
        let a = collect(1);
        let b = collect(1_000);
        assert_eq!(a, b);
        assert_eq!(a.len(), grid.num_frames(x.len() as u64));
        // Direct DFT of frame 3 (centre 1000, fractional hop 333.33).
        let w = hann_periodic(n_fft);
        let start = grid.centre(3) - 32;
        for bin in [0usize, 5, 32] {
            let (mut re, mut im) = (0.0f64, 0.0f64);
            for j in 0..n_fft {
                let s = f64::from(x[(start + j as i64) as usize]) * w[j];
                let ph = -2.0 * std::f64::consts::PI * (bin * j) as f64 / n_fft as f64;
                re += s * ph.cos();
                im += s * ph.sin();
            }
            let p = re * re + im * im;
            assert!((a[3][bin] - p).abs() <= 1e-9 * p.max(1.0), "bin {bin}");
        }
    }
}
