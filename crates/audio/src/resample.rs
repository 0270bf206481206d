//! Streaming sample-rate conversion to the analysis rate (44.1 kHz) with rubato's synchronous
//! FFT resampler (`FftFixedInOut`: exact rational ratio, anti-aliased, no drift).
//!
//! The resampler's group delay is removed, so output sample `n` corresponds to input time
//! `n / rate_out`, and the output length is `ceil(len_in * rate_out / rate_in)`. Feeding the same
//! samples in any chunking gives the same output, so [`resample`] (whole buffer) and the
//! streaming path of [`crate::analyze_file`] agree bit for bit.
//!
//! Not bit-identical to librosa's default `soxr_hq`; parity tests therefore hand *our*
//! resampled signal to librosa.

use rubato::{FftFixedInOut, Resampler};

use crate::AudioError;
use crate::decode::Audio;

/// Highest sample rate accepted (Hz); a corrupt header claiming more would make the resampler
/// allocate absurd chunks.
pub const MAX_RATE: u32 = 768_000;

/// The paper's analysis rate (Hz).
pub const TARGET_RATE: u32 = 44_100;

fn gcd(a: u32, b: u32) -> u32 {
    if b == 0 { a } else { gcd(b, a % b) }
}

/// A push-based mono resampler.
pub struct StreamResampler {
    inner: Option<FftFixedInOut<f32>>,
    from: u32,
    to: u32,
    pending: Vec<f32>,
    out_buf: Vec<Vec<f32>>,
    to_skip: usize,
    consumed_in: u64,
    produced_out: u64,
}

impl StreamResampler {
    /// A resampler from `from` Hz to `to` Hz (identity when equal).
    pub fn new(from: u32, to: u32) -> Result<Self, AudioError> {
        if from == 0 || to == 0 || from > MAX_RATE || to > MAX_RATE {
            return Err(AudioError::InvalidParameter(format!(
                "sample rates must be in 1..={MAX_RATE} Hz (got {from} Hz -> {to} Hz)"
            )));
        }
        let (inner, to_skip, out_len) = if from == to {
            (None, 0, 0)
        } else {
            // The resampler's delay is half its output chunk: keep that chunk even so the delay
            // is a whole number of samples and can be cut exactly.
            let min_in = (from / gcd(from, to)) as usize;
            let chunk = 2 * min_in * 1024usize.div_ceil(2 * min_in);
            let r =
                FftFixedInOut::<f32>::new(from as usize, to as usize, chunk, 1).map_err(|e| {
                    AudioError::Resample {
                        from,
                        to,
                        reason: e.to_string(),
                    }
                })?;
            let delay = r.output_delay();
            let out_len = r.output_frames_max();
            (Some(r), delay, out_len)
        };
        Ok(Self {
            inner,
            from,
            to,
            pending: Vec::new(),
            out_buf: vec![vec![0.0; out_len]],
            to_skip,
            consumed_in: 0,
            produced_out: 0,
        })
    }

    fn err(&self, e: impl std::fmt::Display) -> AudioError {
        AudioError::Resample {
            from: self.from,
            to: self.to,
            reason: e.to_string(),
        }
    }

    fn run_chunks(&mut self, out: &mut Vec<f32>) -> Result<(), AudioError> {
        let Some(r) = self.inner.as_mut() else {
            return Ok(());
        };
        let need = r.input_frames_next();
        let mut start = 0;
        while self.pending.len() - start >= need {
            let input = [&self.pending[start..start + need]];
            let (_, n_out) = r
                .process_into_buffer(&input, &mut self.out_buf, None)
                .map_err(|e| AudioError::Resample {
                    from: self.from,
                    to: self.to,
                    reason: e.to_string(),
                })?;
            start += need;
            let produced = &self.out_buf[0][..n_out];
            let skip = self.to_skip.min(produced.len());
            self.to_skip -= skip;
            out.extend_from_slice(&produced[skip..]);
            self.produced_out += (n_out - skip) as u64;
        }
        self.pending.drain(..start);
        Ok(())
    }

    /// Feeds input samples; appends whatever output is ready to `out`.
    pub fn push(&mut self, input: &[f32], out: &mut Vec<f32>) -> Result<(), AudioError> {
        self.consumed_in += input.len() as u64;
        if self.inner.is_none() {
            out.extend_from_slice(input);
            self.produced_out += input.len() as u64;
            return Ok(());
        }
        self.pending.extend_from_slice(input);
        self.run_chunks(out)
    }

    /// Flushes the tail: appends the remaining output so that the total output length is
    /// `ceil(len_in * to / from)`.
    pub fn finish(&mut self, out: &mut Vec<f32>) -> Result<(), AudioError> {
        if self.inner.is_none() {
            return Ok(());
        }
        let total = (self.consumed_in * u64::from(self.to)).div_ceil(u64::from(self.from));
        let need = self
            .inner
            .as_ref()
            .map_or(1, |r| r.input_frames_next())
            .max(1);
        let mut guard = 0;
        while self.produced_out < total {
            let fill = need - self.pending.len() % need;
            self.pending.extend(std::iter::repeat_n(0.0, fill));
            let before = out.len();
            self.run_chunks(out)?;
            guard += 1;
            if guard > 64 && out.len() == before {
                return Err(self.err("resampler stopped producing output while flushing"));
            }
        }
        let excess = (self.produced_out - total) as usize;
        out.truncate(out.len().saturating_sub(excess));
        self.produced_out = total;
        Ok(())
    }
}

/// Resamples a whole buffer (identity when the rate already matches).
///
/// Equivalent (up to the resampler design): `librosa.resample(y, orig_sr=audio.sample_rate,
/// target_sr=to)`.
pub fn resample(audio: &Audio, to: u32) -> Result<Audio, AudioError> {
    if audio.sample_rate == to {
        return Ok(audio.clone());
    }
    let mut r = StreamResampler::new(audio.sample_rate, to)?;
    let expected =
        (audio.samples.len() as u64 * u64::from(to)).div_ceil(u64::from(audio.sample_rate.max(1)));
    let mut out = Vec::with_capacity(expected as usize);
    r.push(&audio.samples, &mut out)?;
    r.finish(&mut out)?;
    Ok(Audio {
        samples: out,
        sample_rate: to,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sine(rate: u32, hz: f64, secs: f64) -> Vec<f32> {
        let n = (f64::from(rate) * secs) as usize;
        (0..n)
            .map(|i| (2.0 * std::f64::consts::PI * hz * i as f64 / f64::from(rate)).sin() as f32)
            .collect()
    }

    #[test]
    fn length_and_phase_are_exact() {
        for from in [8_000u32, 48_000, 96_000, 22_050] {
            let x = sine(from, 440.0, 1.3);
            let y = resample(
                &Audio {
                    samples: x.clone(),
                    sample_rate: from,
                },
                TARGET_RATE,
            )
            .unwrap();
            let expect = (x.len() as u64 * 44_100).div_ceil(u64::from(from)) as usize;
            assert_eq!(y.samples.len(), expect, "{from} Hz");
            // Away from the edges the output is the same sine at the new rate: no delay.
            let reference = sine(TARGET_RATE, 440.0, 1.3);
            let err = (4_410..expect - 4_410)
                .map(|i| (y.samples[i] - reference[i]).abs())
                .fold(0.0f32, f32::max);
            assert!(err < 2e-3, "{from} Hz: max error {err}");
        }
    }

    #[test]
    fn chunking_does_not_change_output() {
        let x = sine(48_000, 1000.0, 0.7);
        let whole = resample(
            &Audio {
                samples: x.clone(),
                sample_rate: 48_000,
            },
            TARGET_RATE,
        )
        .unwrap();
        let mut r = StreamResampler::new(48_000, TARGET_RATE).unwrap();
        let mut out = Vec::new();
        for c in x.chunks(777) {
            r.push(c, &mut out).unwrap();
        }
        r.finish(&mut out).unwrap();
        assert_eq!(out, whole.samples);
    }
}
