//! The paper's music features on the motion frame grid: 13 MFCC + 13 deltas, onset strength,
//! tempo and beats (section 4.6: librosa features of 44.1 kHz, R128-normalised audio at 24 fps).
//!
//! Two grids are computed from one pass over the samples (see [`crate::stft`] for the grid):
//! - the **feature grid** at `fps` (default 24): STFT (n_fft 2048, periodic Hann, centred) ->
//!   128-band Slaney mel power -> dB (`top_db` 80) -> MFCC 13 + delta (width 9) and the mean
//!   onset envelope. librosa equivalent, when `sr / fps` is an integer `hop`:
//!   `S = librosa.power_to_db(librosa.feature.melspectrogram(y=y, sr=sr, n_fft=2048,
//!   hop_length=hop))`, `librosa.feature.mfcc(S=S, n_mfcc=13)`,
//!   `librosa.feature.delta(mfcc, width=9)`, `librosa.onset.onset_strength(y=y, sr=sr,
//!   hop_length=hop)`;
//! - the **beat grid** at `beat_fps` (default 100, hop 441 at 44.1 kHz, an integer hop so the
//!   tracker is exactly `librosa.beat.beat_track(y=y, sr=44100, hop_length=441)`; a 24 fps
//!   onset envelope is too coarse for a 70 ms beat tolerance). Beat times are then snapped to
//!   the nearest feature frame for [`SongFeatures::beat_frames`]. The beat grid's FFT runs in
//!   float32 by default ([`FeatureConfig::beat_precision`]): its onset envelope still
//!   correlates with librosa's at r > 0.99999 and every beat matched on the parity set.
//!
//! Memory: only mel power (128 x f32 per frame and grid) is kept, never the STFT or the
//! samples: about 44 MB per hour of audio at 24 fps plus 184 MB per hour on the 100 fps beat
//! grid (measured: a 2-hour 48 kHz stereo WAV peaks at 468 MB RSS in `choreo audio features`,
//! against 1.3 GB for its decoded mono samples alone). The dB conversion needs the song's global maximum (librosa's `top_db`), so it runs
//! once all frames are in; the loudness gain is applied there too (mel power scales by
//! `gain^2`), which lets [`crate::analyze_file`] measure and analyse in a single decode.

use rayon::prelude::*;

use crate::AudioError;
use crate::beat::{BeatConfig, beat_track};
use crate::decode::Audio;
use crate::mel::{MelFilterbank, apply_top_db, db_f32, db_f32_fast};
use crate::mfcc::{Dct, delta};
use crate::onset::{Aggregate, onset_strength};
use crate::resample::TARGET_RATE;
use crate::stft::{FrameGrid, SpectrumPrecision, StreamingStft};

/// MFCC coefficients per frame (the paper's 13).
pub const N_MFCC: usize = 13;

/// Analysis settings; [`FeatureConfig::new`] gives the paper's / librosa's defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureConfig {
    /// Feature frames per second (the motion frame rate). Default 24.
    pub fps: f64,
    /// FFT size and window length (samples). Default 2048.
    pub n_fft: usize,
    /// Mel bands. Default 128.
    pub n_mels: usize,
    /// Dynamic range kept by `power_to_db` (dB). Default 80.
    pub top_db: f64,
    /// Delta window (frames, odd). Default 9.
    pub delta_width: usize,
    /// Onset-envelope rate for beat tracking (frames/s). Default 100.
    pub beat_fps: f64,
    /// FFT arithmetic on the beat grid (default f32: 2.5x faster, onsets unaffected; see
    /// [`SpectrumPrecision`]). The feature grid always uses f64.
    pub beat_precision: SpectrumPrecision,
    /// Tracker settings (of the librosa tracker).
    pub beat: BeatConfig,
    /// Which beat tracker decides [`SongFeatures::beat_times`].
    pub tracker: BeatTracker,
    /// Analyse only the first this many seconds of the song (None: all of it). Loudness,
    /// tempo and beats then come from that part alone.
    pub max_seconds: Option<f64>,
}

/// The beat trackers of [`FeatureExtractor`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BeatTracker {
    /// librosa's `beat_track` reproduced exactly: onset envelope, global tempo with a
    /// log-normal prior around 120 BPM, dynamic programming.
    #[default]
    Librosa,
    /// choreo's beat network over the beat grid's mel spectrogram, decoded by a tempo/phase
    /// DBN ([`crate::beat_net`]); needs the beat grid at 100 fps.
    Learned,
}

impl FeatureConfig {
    /// Defaults at `fps` feature frames per second.
    pub fn new(fps: f64) -> Self {
        Self {
            fps,
            n_fft: 2048,
            n_mels: 128,
            top_db: 80.0,
            delta_width: 9,
            beat_fps: 100.0,
            beat_precision: SpectrumPrecision::F32,
            beat: BeatConfig::default(),
            tracker: BeatTracker::Librosa,
            max_seconds: None,
        }
    }

    /// How many samples at `rate` Hz [`FeatureConfig::max_seconds`] allows (None: no limit).
    pub fn max_samples(&self, rate: u32) -> Option<u64> {
        self.max_seconds
            .map(|s| (s.max(0.0) * f64::from(rate)).ceil().min(u64::MAX as f64) as u64)
    }
}

/// Per-frame music features of a song.
#[derive(Debug, Clone, PartialEq)]
pub struct SongFeatures {
    /// Feature frames per second.
    pub fps: f64,
    /// Number of frames; frame `k` is centred at `k / fps` s.
    pub num_frames: usize,
    /// MFCC (13, dB-scaled DCT-II ortho), one per frame.
    pub mfcc: Vec<[f32; N_MFCC]>,
    /// Savitzky-Golay delta of `mfcc` (width 9), one per frame.
    pub mfcc_delta: Vec<[f32; N_MFCC]>,
    /// Onset strength per frame (mean spectral flux of the dB mel spectrogram, dB).
    pub onset: Vec<f32>,
    /// Global tempo (BPM); 0 when the song has no onsets (silence).
    pub tempo_bpm: f64,
    /// Beat times (s), increasing.
    pub beat_times: Vec<f64>,
    /// Beats on the feature grid (`round(t * fps)`), increasing, without duplicates.
    pub beat_frames: Vec<usize>,
    /// The beat times that start a bar (s), a subset of `beat_times`; empty when the tracker
    /// does not find bars (the librosa-equivalent one).
    pub downbeat_times: Vec<f64>,
}

impl SongFeatures {
    /// One flag per frame, true on beat frames.
    pub fn beat_flags(&self) -> Vec<bool> {
        let mut flags = vec![false; self.num_frames];
        for &f in &self.beat_frames {
            if let Some(v) = flags.get_mut(f) {
                *v = true;
            }
        }
        flags
    }

    /// The song from frame `start` on, as if it began there: every per-frame feature from
    /// `start`, the beats after it moved earlier by `start` frames (a dance that joins a song
    /// midway hears the beats where they fall from then on). Empty past the end.
    pub fn from_frame(&self, start: usize) -> SongFeatures {
        let start = start.min(self.num_frames);
        let offset = start as f64 / self.fps;
        let later = |times: &[f64]| -> Vec<f64> {
            times
                .iter()
                .filter(|&&t| t >= offset)
                .map(|t| t - offset)
                .collect()
        };
        SongFeatures {
            fps: self.fps,
            num_frames: self.num_frames - start,
            mfcc: self.mfcc.get(start..).unwrap_or_default().to_vec(),
            mfcc_delta: self.mfcc_delta.get(start..).unwrap_or_default().to_vec(),
            onset: self.onset.get(start..).unwrap_or_default().to_vec(),
            tempo_bpm: self.tempo_bpm,
            beat_times: later(&self.beat_times),
            beat_frames: self
                .beat_frames
                .iter()
                .filter(|&&f| f >= start)
                .map(|f| f - start)
                .collect(),
            downbeat_times: later(&self.downbeat_times),
        }
    }

    /// The paper's 26-d audio vector of `frame`: MFCC then delta (zeros past the end).
    pub fn mfcc26(&self, frame: usize) -> [f32; 26] {
        let mut out = [0f32; 26];
        if let (Some(m), Some(d)) = (self.mfcc.get(frame), self.mfcc_delta.get(frame)) {
            out[..N_MFCC].copy_from_slice(m);
            out[N_MFCC..].copy_from_slice(d);
        }
        out
    }
}

/// Intermediate arrays, for parity tests and diagnostics.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureDetail {
    /// dB mel spectrogram on the feature grid, frame-major (`num_frames x n_mels`).
    pub mel_db: Vec<f32>,
    /// Median onset envelope on the beat grid (what the librosa tracker saw; empty with the
    /// learned tracker, which reads the spectrogram itself).
    pub beat_onset: Vec<f32>,
    /// Beats as frames of the beat grid.
    pub beat_grid_frames: Vec<usize>,
}

/// One mel-power accumulator per grid.
struct GridState {
    stft: StreamingStft,
    mel_power: Vec<f32>,
    precision: SpectrumPrecision,
}

impl GridState {
    fn new(
        grid: FrameGrid,
        n_fft: usize,
        precision: SpectrumPrecision,
    ) -> Result<Self, AudioError> {
        Ok(Self {
            stft: StreamingStft::with_precision(grid, n_fft, precision)?,
            mel_power: Vec::new(),
            precision,
        })
    }

    /// Computes the frames completed by `x` in parallel and stores their mel power.
    fn push(&mut self, fb: &MelFilterbank, x: &[f32]) -> Result<(), AudioError> {
        self.stft
            .push_rows(x, fb.n_mels(), &mut self.mel_power, &|p, out| {
                fb.apply_spectrum(p, out)
            })
    }

    fn finish(&mut self, fb: &MelFilterbank, tmp: &mut [f64]) -> Result<usize, AudioError> {
        let mel = &mut self.mel_power;
        self.stft.finish(&mut |_, p| {
            fb.apply(p, tmp);
            mel.extend(tmp.iter().map(|&v| v as f32));
        })
    }

    /// Converts the stored power (times `gain^2`) to clamped dB in place, in parallel.
    fn take_db(&mut self, gain: f64, top_db: f64) -> Vec<f32> {
        use rayon::prelude::*;
        const CHUNK: usize = 1 << 14;
        let g2 = (gain * gain) as f32;
        let mut v = std::mem::take(&mut self.mel_power);
        // librosa's power_to_db runs in float32 on a float32 spectrogram; so do we, with libm's
        // logarithm on the exact grid and a vectorised one on the fast grid.
        let fast = self.precision == SpectrumPrecision::F32;
        v.par_chunks_mut(CHUNK).for_each(|c| {
            if g2 != 1.0 {
                c.iter_mut().for_each(|x| *x *= g2);
            }
            if fast {
                c.iter_mut().for_each(|x| *x = db_f32_fast(*x));
            } else {
                c.iter_mut().for_each(|x| *x = db_f32(*x));
            }
        });
        apply_top_db(&mut v, top_db);
        v
    }
}

/// The Slaney mel filterbank of both grids: `cfg.n_mels` bands from 0 Hz to Nyquist.
fn filterbank(cfg: &FeatureConfig, sample_rate: u32) -> Result<MelFilterbank, AudioError> {
    if cfg.n_mels == 0 {
        return Err(AudioError::InvalidParameter("n_mels must be > 0".into()));
    }
    Ok(MelFilterbank::slaney(
        sample_rate,
        cfg.n_fft,
        cfg.n_mels,
        0.0,
        f64::from(sample_rate) / 2.0,
    ))
}

/// Streaming feature extractor: push 44.1 kHz mono samples, then [`Self::finish`].
pub struct FeatureExtractor {
    cfg: FeatureConfig,
    sample_rate: u32,
    fb: MelFilterbank,
    feat: GridState,
    beat: Option<GridState>,
    tmp: Vec<f64>,
    tmp_beat: Vec<f64>,
    /// Samples waiting for a full batch (see [`Self::BATCH_SAMPLES`]).
    pending: Vec<f32>,
    pushed: u64,
}

impl FeatureExtractor {
    /// An extractor for audio at `sample_rate` Hz (the paper uses 44.1 kHz; any rate works).
    pub fn new(cfg: FeatureConfig, sample_rate: u32) -> Result<Self, AudioError> {
        let feat_grid = FrameGrid::new(sample_rate, cfg.fps)?;
        let beat_grid = FrameGrid::new(sample_rate, cfg.beat_fps)?;
        let fb = filterbank(&cfg, sample_rate)?;
        let beat = if cfg.beat_fps == cfg.fps {
            None
        } else {
            Some(GridState::new(beat_grid, cfg.n_fft, cfg.beat_precision)?)
        };
        Ok(Self {
            tmp: vec![0.0; cfg.n_mels],
            tmp_beat: vec![0.0; cfg.n_mels],
            feat: GridState::new(feat_grid, cfg.n_fft, SpectrumPrecision::F64)?,
            beat,
            fb,
            cfg,
            sample_rate,
            pending: Vec::new(),
            pushed: 0,
        })
    }

    /// Samples analysed together: callers push whatever their decoder yields (often a few
    /// thousand samples), and each batch costs one fork-join of the thread pool, so small
    /// batches leave cores idle. 2^18 samples (6 s at 44.1 kHz, 1 MB) keep both grids' frames
    /// balanced over the cores.
    pub const BATCH_SAMPLES: usize = 1 << 18;

    /// Samples held right now: the batch waiting to be analysed (under
    /// [`Self::BATCH_SAMPLES`]) plus each STFT's tail of about `n_fft`.
    pub fn buffered_samples(&self) -> usize {
        self.pending.len()
            + self.feat.stft.buffered()
            + self.beat.as_ref().map_or(0, |b| b.stft.buffered())
    }

    /// Mel values stored so far (the only state that grows with the song's length).
    pub fn stored_floats(&self) -> usize {
        self.feat.mel_power.len() + self.beat.as_ref().map_or(0, |b| b.mel_power.len())
    }

    /// Adds samples. Non-finite samples are an error (they would poison every later frame).
    pub fn push(&mut self, samples: &[f32]) -> Result<(), AudioError> {
        // A branch-free check first (it vectorises; big pushes are checked in parallel); the
        // position only when something is off.
        let all_finite = samples.par_chunks(1 << 16).all(|c| {
            c.iter()
                .fold(0u32, |bad, s| bad | u32::from(!s.is_finite()))
                == 0
        });
        if let Some(i) = (!all_finite)
            .then(|| samples.iter().position(|s| !s.is_finite()))
            .flatten()
        {
            return Err(AudioError::NonFinite {
                what: "audio".into(),
                index: self.pushed as usize + i,
                value: samples[i],
            });
        }
        self.pushed += samples.len() as u64;
        if self.pending.is_empty() && samples.len() >= Self::BATCH_SAMPLES {
            return self.analyse(samples);
        }
        self.pending.extend_from_slice(samples);
        if self.pending.len() >= Self::BATCH_SAMPLES {
            self.flush()?;
        }
        Ok(())
    }

    /// Analyses the pending samples.
    fn flush(&mut self) -> Result<(), AudioError> {
        let pending = std::mem::take(&mut self.pending);
        self.analyse(&pending)?;
        self.pending = pending;
        self.pending.clear();
        Ok(())
    }

    /// Runs both grids' STFT + mel over `samples`.
    fn analyse(&mut self, samples: &[f32]) -> Result<(), AudioError> {
        let fb = &self.fb;
        match self.beat.as_mut() {
            // The two grids are independent; rayon balances their frames over the cores.
            Some(beat) => {
                let feat = &mut self.feat;
                let (a, b) = rayon::join(|| feat.push(fb, samples), || beat.push(fb, samples));
                a?;
                b?;
            }
            None => self.feat.push(fb, samples)?,
        }
        Ok(())
    }

    /// Finishes the analysis; `gain` is the linear loudness gain to apply (1 if the samples
    /// were already normalised).
    pub fn finish(self, gain: f64) -> Result<SongFeatures, AudioError> {
        self.finish_detailed(gain).map(|(f, _)| f)
    }

    /// [`Self::finish`] plus the intermediate arrays.
    pub fn finish_detailed(
        mut self,
        gain: f64,
    ) -> Result<(SongFeatures, FeatureDetail), AudioError> {
        if self.pushed == 0 {
            return Err(AudioError::TooShort {
                what: "audio".into(),
                reason: "no samples".into(),
            });
        }
        self.flush()?;
        let cfg = self.cfg;
        let n_mels = cfg.n_mels;
        let num_frames = self.feat.finish(&self.fb, &mut self.tmp)?;
        let feat_hop = f64::from(self.sample_rate) / cfg.fps;
        let beat_hop = f64::from(self.sample_rate) / cfg.beat_fps;
        let sample_rate = self.sample_rate;
        if let Some(b) = self.beat.as_mut() {
            b.finish(&self.fb, &mut self.tmp_beat)?;
        }
        let (feat, beat) = (&mut self.feat, self.beat.as_mut());
        // The feature grid (MFCC, delta, onset) and the beat grid (onset, tempo, DP) finish in
        // parallel, each parallel inside too.
        let beat_work =
            move |mel_db: Option<&[f32]>| -> Result<(Vec<f32>, crate::beat::Beats), AudioError> {
                let owned;
                let db: &[f32] = match (beat, mel_db) {
                    (Some(b), _) => {
                        owned = b.take_db(gain, cfg.top_db);
                        &owned
                    }
                    (None, Some(db)) => db,
                    (None, None) => &[],
                };
                // Each tracker reads its own view of the spectrogram; only librosa's needs the
                // onset envelope.
                Ok(match cfg.tracker {
                    BeatTracker::Librosa => {
                        let env =
                            onset_strength(db, n_mels, cfg.n_fft, beat_hop, Aggregate::Median);
                        let beats = beat_track(&env, sample_rate, beat_hop, &cfg.beat);
                        (env, beats)
                    }
                    BeatTracker::Learned => (Vec::new(), learned_beats(db, &cfg)?),
                })
            };
        let mut feat_work = move || {
            let mel_db = feat.take_db(gain, cfg.top_db);
            let dct = Dct::new(n_mels, N_MFCC);
            let mfcc: Vec<[f32; N_MFCC]> = mel_db
                .par_chunks_exact(n_mels)
                .map(|frame| {
                    let mut c = [0f32; N_MFCC];
                    dct.apply(frame, &mut c);
                    c
                })
                .collect();
            let onset = onset_strength(&mel_db, n_mels, cfg.n_fft, feat_hop, Aggregate::Mean);
            (mel_db, mfcc, onset)
        };
        let ((mel_db, mfcc, onset), beat_result) = if cfg.beat_fps != cfg.fps {
            rayon::join(feat_work, move || beat_work(None))
        } else {
            let f = feat_work();
            let b = beat_work(Some(&f.0));
            (f, b)
        };
        let (beat_onset, beats) = beat_result?;
        let mfcc_delta = delta(&mfcc, cfg.delta_width)?;
        // librosa.frames_to_time: frame * hop / sr.
        let grid_time = |f: &usize| *f as f64 * beat_hop / f64::from(sample_rate);
        let beat_times: Vec<f64> = beats.frames.iter().map(grid_time).collect();
        let downbeat_times: Vec<f64> = beats.downbeats.iter().map(grid_time).collect();
        let mut beat_frames: Vec<usize> = beat_times
            .iter()
            .map(|&t| ((t * cfg.fps).round() as usize).min(num_frames.saturating_sub(1)))
            .collect();
        beat_frames.dedup();
        Ok((
            SongFeatures {
                fps: cfg.fps,
                num_frames,
                mfcc,
                mfcc_delta,
                onset,
                tempo_bpm: beats.bpm,
                beat_times,
                beat_frames,
                downbeat_times,
            },
            FeatureDetail {
                mel_db,
                beat_onset,
                beat_grid_frames: beats.frames,
            },
        ))
    }
}

/// Beats of the learned tracker from the beat grid's dB mel spectrogram.
fn learned_beats(db: &[f32], cfg: &FeatureConfig) -> Result<crate::beat::Beats, AudioError> {
    if cfg.beat_fps != crate::beat_input::BEAT_FPS {
        return Err(AudioError::InvalidParameter(format!(
            "the learned beat tracker needs a {} fps beat grid, not {}",
            crate::beat_input::BEAT_FPS,
            cfg.beat_fps
        )));
    }
    let input = crate::beat_input::from_mel_db(db, cfg.n_mels)?;
    let tracked = crate::beat_net::shipped()?.track(&input, &crate::beat_net::dbn_config())?;
    let frames = |times: &[f64]| {
        times
            .iter()
            .map(|t| (t * cfg.beat_fps).round() as usize)
            .collect()
    };
    Ok(crate::beat::Beats {
        bpm: tracked.tempo_bpm,
        frames: frames(&tracked.beats),
        downbeats: frames(&tracked.downbeats),
    })
}

/// The beat grid's dB mel spectrogram of `audio` (frame-major, `cfg.n_mels` per frame, top
/// `cfg.top_db` dB kept): what both beat trackers read, computed as [`FeatureExtractor`]
/// computes it.
pub fn beat_grid_db(audio: &Audio, cfg: &FeatureConfig) -> Result<Vec<f32>, AudioError> {
    let grid = FrameGrid::new(audio.sample_rate, cfg.beat_fps)?;
    let fb = filterbank(cfg, audio.sample_rate)?;
    let mut state = GridState::new(grid, cfg.n_fft, cfg.beat_precision)?;
    for chunk in audio.samples.chunks(FeatureExtractor::BATCH_SAMPLES) {
        state.push(&fb, chunk)?;
    }
    let mut tmp = vec![0.0; cfg.n_mels];
    state.finish(&fb, &mut tmp)?;
    Ok(state.take_db(1.0, cfg.top_db))
}

/// The learned beat tracker's input for `audio`, which must be at 44.1 kHz (what
/// [`crate::prepare`] and the MIDI renderer give): [`crate::beat_input::from_mel_db`] of
/// [`beat_grid_db`].
pub fn beat_input(audio: &Audio) -> Result<crate::beat_input::BeatInput, AudioError> {
    if audio.sample_rate != TARGET_RATE {
        return Err(AudioError::InvalidParameter(format!(
            "the beat tracker needs {TARGET_RATE} Hz audio, got {} Hz",
            audio.sample_rate
        )));
    }
    let cfg = FeatureConfig::new(24.0);
    crate::beat_input::from_mel_db(&beat_grid_db(audio, &cfg)?, cfg.n_mels)
}

/// Features of `audio` at `fps` frames per second with the default settings.
///
/// Expects 44.1 kHz audio as returned by [`crate::prepare`]; other rates are resampled to
/// 44.1 kHz first (so features always mean the same thing). No loudness change is applied here.
pub fn analyze(audio: &Audio, fps: f64) -> Result<SongFeatures, AudioError> {
    analyze_with(audio, &FeatureConfig::new(fps))
}

/// [`analyze`] with explicit settings.
pub fn analyze_with(audio: &Audio, cfg: &FeatureConfig) -> Result<SongFeatures, AudioError> {
    analyze_detailed(audio, cfg).map(|(f, _)| f)
}

/// [`analyze_with`] plus the intermediate arrays.
pub fn analyze_detailed(
    audio: &Audio,
    cfg: &FeatureConfig,
) -> Result<(SongFeatures, FeatureDetail), AudioError> {
    let resampled;
    let audio = if audio.sample_rate == TARGET_RATE {
        audio
    } else {
        resampled = crate::resample::resample(audio, TARGET_RATE)?;
        &resampled
    };
    let mut fx = FeatureExtractor::new(*cfg, audio.sample_rate)?;
    let kept = cfg
        .max_samples(audio.sample_rate)
        .map_or(audio.samples.len(), |n| {
            audio
                .samples
                .len()
                .min(usize::try_from(n).unwrap_or(usize::MAX))
        });
    // Push in blocks so the STFT buffer stays small even for a huge in-memory song.
    for block in audio.samples[..kept].chunks(1 << 16) {
        fx.push(block)?;
    }
    fx.finish_detailed(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_song_from_a_frame_on_keeps_its_features_and_beats_from_there() {
        let frames = 10;
        let song = SongFeatures {
            fps: 24.0,
            num_frames: frames,
            mfcc: (0..frames).map(|f| [f as f32; N_MFCC]).collect(),
            mfcc_delta: (0..frames).map(|f| [-(f as f32); N_MFCC]).collect(),
            onset: (0..frames).map(|f| f as f32 * 0.5).collect(),
            tempo_bpm: 120.0,
            beat_times: vec![0.0, 2.0 / 24.0, 6.0 / 24.0, 9.0 / 24.0],
            beat_frames: vec![0, 2, 6, 9],
            downbeat_times: vec![0.0, 6.0 / 24.0],
        };
        let late = song.from_frame(4);
        assert_eq!(late.num_frames, 6);
        assert_eq!(late.mfcc[0], [4.0; N_MFCC]);
        assert_eq!(late.mfcc26(5)[N_MFCC], -9.0);
        assert_eq!(late.onset, vec![2.0, 2.5, 3.0, 3.5, 4.0, 4.5]);
        assert_eq!(late.beat_frames, vec![2, 5]);
        assert_eq!(late.downbeat_times.len(), 1);
        assert!((late.downbeat_times[0] - 2.0 / 24.0).abs() < 1e-12);
        assert_eq!(
            late.beat_flags(),
            vec![false, false, true, false, false, true]
        );
        for (t, f) in late.beat_times.iter().zip(&late.beat_frames) {
            assert!((t * 24.0 - *f as f64).abs() < 1e-9);
        }
        assert_eq!(late.tempo_bpm, 120.0);
        assert_eq!(song.from_frame(0), song);
        assert_eq!(song.from_frame(99).num_frames, 0);
    }
}
