//! The [`Decoder`]: frame-by-frame logits for `n` dancers sharing one song, read top to
//! bottom as the model's forward pass: embed the known frames ([`Decoder::pose_input`]), run the
//! pose stream over them, keep the audio stream ahead ([`AudioSide::ahead`]), and apply the
//! output head ([`Decoder::head`]).
//!
//! It owns every buffer of a generation (stream caches, head scratch), so a step allocates
//! nothing, and it is the one place that applies the sliding-window policy of [`super::window`]
//! to the streams: after a slide both streams restart from the new window start and re-encode
//! the kept frames at their new positions.
//!
//! The audio stream does not depend on sampled tokens, so it runs ahead: one pass encodes the
//! next [`CHUNK`] frames of the current window and the paper head's audio term `W^A z^A` of all
//! of them is one GEMM, instead of a vector-matrix product (3.7 MB of weights) per frame.
//!
//! In a two-stream model the pose stream never sees the music, so music guidance (logits with
//! and without the song) needs one pose stream and two audio sides
//! ([`Decoder::with_silence`]): the second costs an audio stream of one sequence and a second
//! head, not a second pass over every dancer.

use rayon::prelude::*;

use crate::layout::Head;

use super::Engine;
use super::stream::StreamState;
use super::window::{CHUNK, keep_frames, pass_len, window_start};

/// One song as the model hears it: its audio embeddings, its audio stream (one sequence,
/// shared by every dancer) and the audio outputs computed ahead.
pub(super) struct AudioSide {
    stream: Option<StreamState>,
    /// Audio embeddings of the whole song `[frames, A]`.
    aemb: Vec<f32>,
    /// First frame whose audio output is held in `za` (and `head_a`), and how many are.
    za0: usize,
    za_len: usize,
    /// Audio stream outputs z^A `[CHUNK, audio d_model]` of frames `za0 ..`.
    za: Vec<f32>,
    /// Paper head's audio term `W^A z^A` `[CHUNK, pose_dims * n_bins]` of the same frames.
    head_a: Vec<f32>,
}

impl AudioSide {
    pub(super) fn new(e: &Engine, mfcc: &[f32], beats: &[bool], frames: usize) -> Self {
        let (c, l) = (&e.cfg, &e.layout);
        AudioSide {
            stream: l
                .audio
                .as_ref()
                .zip(l.audio_conv.as_ref())
                .map(|(s, conv)| StreamState::new(s, conv.d_in, 1, c.window, e.precision)),
            aemb: e.audio_embeddings(mfcc, beats, frames),
            za0: 0,
            za_len: 0,
            za: vec![0.0; CHUNK * l.audio.as_ref().map_or(0, |a| a.d_model)],
            head_a: match l.head {
                Head::Paper { wa: Some(_), .. } => vec![0.0; CHUNK * c.pose_dims * c.n_bins],
                _ => Vec::new(),
            },
        }
    }

    /// Forgets the stream after the window slid.
    pub(super) fn restart(&mut self) {
        self.za_len = 0;
        if let Some(a) = &mut self.stream {
            a.len = 0;
        }
    }

    /// Makes sure the audio output of frame `t` (window starting at `s`, song of `frames`
    /// frames) is held: brings the stream up to frame `t`, then encodes frames `t ..` up to
    /// [`CHUNK`] at once, without leaving the window or the song, keeping their outputs in `za`
    /// and the paper head's audio term of each in `head_a`.
    pub(super) fn ahead(&mut self, e: &Engine, t: usize, s: usize, frames: usize) {
        if (self.za0..self.za0 + self.za_len).contains(&t) {
            return;
        }
        let (Some(st), Some(stream)) = (&mut self.stream, &e.layout.audio) else {
            return;
        };
        let da = stream.d_model;
        // Frames of the window before t whose outputs are not needed (after a slide).
        while s + st.len < t {
            let f = s + st.len;
            let m = (t - f).min(CHUNK);
            audio_input(e, &self.aemb, f, m, s, st);
            e.stream_step(stream, &e.pos_audio, st, m);
        }
        let end = (s + e.cfg.window).min(frames);
        let m = (end - t).clamp(1, CHUNK);
        audio_input(e, &self.aemb, t, m, s, st);
        e.stream_step(stream, &e.pos_audio, st, m);
        self.za[..m * da].copy_from_slice(&st.x[..m * da]);
        (self.za0, self.za_len) = (t, m);
        if let Head::Paper { wa: Some(wa), .. } = e.layout.head {
            e.linear(&self.za, m, wa, &mut self.head_a);
        }
    }

    /// The song's absence for music guidance: zero features of `mfcc`'s width and no beats.
    pub(super) fn silence(e: &Engine, mfcc: &[f32], beats: &[bool], frames: usize) -> Self {
        let (no_mfcc, no_beats) = no_song(mfcc, beats);
        AudioSide::new(e, &no_mfcc, &no_beats, frames)
    }

    /// The row of frame `t` among the audio outputs held (by [`AudioSide::ahead`]).
    fn held_row(&self, t: usize) -> usize {
        t.saturating_sub(self.za0)
    }

    /// The audio output z^A held in row `j`; None without an audio stream.
    fn output_row(&self, e: &Engine, j: usize) -> Option<&[f32]> {
        e.layout
            .audio
            .as_ref()
            .map(|a| &self.za[j * a.d_model..(j + 1) * a.d_model])
    }
}

/// Incremental decoder for `n` dancers sharing one song.
pub(crate) struct Decoder<'e> {
    e: &'e Engine,
    n: usize,
    frames: usize,
    pose: StreamState,
    music: AudioSide,
    /// The song's absence (zero features, no beats), for music guidance.
    silence: Option<AudioSide>,
    start: usize,
    keep: usize,
    /// Logits `[n, pose_dims * n_bins]` of the last [`Decoder::step`].
    pub logits: Vec<f32>,
    /// The same without the song, when the decoder has a silent side.
    silent_logits: Vec<f32>,
    head_in: Vec<f32>,
    head_r: Vec<f32>,
}

impl<'e> Decoder<'e> {
    /// A decoder for `n` dancers over a song of `frames` frames (`mfcc`: `frames * 26`,
    /// `beats`: `frames`; lengths checked by the caller).
    pub fn new(e: &'e Engine, n: usize, mfcc: &[f32], beats: &[bool], frames: usize) -> Self {
        let c = &e.cfg;
        let l = &e.layout;
        let pose = StreamState::new(&l.pose, l.pose_in.d_in, n, c.window, e.precision);
        let out = c.pose_dims * c.n_bins;
        let (head_in, head_r) = match l.head {
            Head::Paper { .. } => (Vec::new(), Vec::new()),
            Head::Official { fuse, rank, .. } => {
                (vec![0.0; n * fuse.d_in], vec![0.0; n * c.pose_dims * rank])
            }
        };
        Decoder {
            e,
            n,
            frames,
            pose,
            music: AudioSide::new(e, mfcc, beats, frames),
            silence: None,
            start: 0,
            keep: keep_frames(c.window),
            logits: vec![0.0; n * out],
            silent_logits: Vec::new(),
            head_in,
            head_r,
        }
    }

    /// A decoder that also gives each step's logits without the song (zero features of the
    /// same width, no beats: what a model trained with music dropout learned for a missing
    /// song), from the same pose stream. None when the pose stream hears the music itself (a
    /// single-stream model), where silence needs a decoder of its own.
    pub fn with_silence(
        e: &'e Engine,
        n: usize,
        mfcc: &[f32],
        beats: &[bool],
        frames: usize,
    ) -> Option<Self> {
        if e.layout.pose_hears_music() {
            return None;
        }
        let mut dec = Decoder::new(e, n, mfcc, beats, frames);
        dec.silence = Some(AudioSide::silence(e, mfcc, beats, frames));
        dec.silent_logits = vec![0.0; dec.logits.len()];
        Some(dec)
    }

    /// The logits of the last step without the song (a decoder made by
    /// [`Decoder::with_silence`]; empty otherwise).
    pub fn silent_logits(&self) -> &[f32] {
        &self.silent_logits
    }

    /// Logits of frame `t >= 1` for every dancer, given `history` holding the tokens of frames
    /// `0 .. t` frame-major as `[frame][dancer][pose_dims]`.
    pub fn step(&mut self, t: usize, history: &[u16]) -> &[f32] {
        let c = &self.e.cfg;
        debug_assert!(t >= 1 && t < self.frames && history.len() >= t * self.n * c.pose_dims);
        let s = window_start(t, c.window, self.keep);
        if s != self.start {
            self.start = s;
            self.pose.len = 0;
            self.music.restart();
            if let Some(q) = &mut self.silence {
                q.restart();
            }
        }
        // Pose stream must hold frames s .. t-1, the audio stream frames s .. t. Known frames go
        // in passes of up to CHUNK positions; the newest one alone, so its output (the head's
        // input) is row b of `x` for every dancer.
        while self.pose.len < t - s {
            let f = s + self.pose.len;
            let m = pass_len(t - f);
            self.pose_input(f, m, history);
            self.e
                .stream_step(&self.e.layout.pose, &self.e.pos_pose, &mut self.pose, m);
        }
        self.music.ahead(self.e, t, s, self.frames);
        if let Some(q) = &mut self.silence {
            q.ahead(self.e, t, s, self.frames);
        }
        self.head(t);
        &self.logits
    }

    /// Embeds frames `f0 .. f0 + m` of every dancer into the pose stream's input (row
    /// `b * m + j` for frame `f0 + j` of dancer b) and projects them to D^M.
    fn pose_input(&mut self, f0: usize, m: usize, history: &[u16]) {
        let (n, music) = (self.n, &self.music);
        embed(self.e, &mut self.pose, n * m, |r| {
            (history, r / m, n, f0 + r % m, music)
        });
    }

    /// Logits of frame `t` from the pose stream's newest output and the audio of frame t,
    /// with the song and, when there is a silent side, without it.
    fn head(&mut self, t: usize) {
        let sides = [Some(&self.music), self.silence.as_ref()];
        let targets = [&mut self.logits, &mut self.silent_logits];
        for (side, logits) in sides.into_iter().zip(targets) {
            let Some(side) = side else { continue };
            // Every dancer hears the same audio, computed ahead.
            let audio = |_row: usize| (side, t);
            let scratch = (&mut self.head_in[..], &mut self.head_r[..]);
            head_rows(self.e, &self.pose.x, self.n, audio, scratch, logits);
        }
    }
}

/// The output head over `rows` rows of pose stream outputs `x` (`[rows, pose d_model]`):
/// row r hears frame t of the song `side`, `(side, t) = audio(r)`, whose audio output was
/// computed ahead ([`AudioSide::ahead`]); `scratch` is the official head's two buffers
/// (`[rows, fuse d_in]`, `[rows, pose_dims * rank]`).
pub(super) fn head_rows<'a>(
    e: &Engine,
    x: &[f32],
    rows: usize,
    audio: impl Fn(usize) -> (&'a AudioSide, usize),
    (head_in, head_r): (&mut [f32], &mut [f32]),
    logits: &mut [f32],
) {
    let (c, l) = (&e.cfg, &e.layout);
    let dm = c.pose.d_model;
    let out = c.pose_dims * c.n_bins;
    match l.head {
        Head::Paper { wx, wa } => {
            e.linear(x, rows, wx, logits);
            if wa.is_some() {
                for (r, row) in logits[..rows * out].chunks_exact_mut(out).enumerate() {
                    let (side, t) = audio(r);
                    let j = side.held_row(t);
                    if side.za_len > 0 {
                        let ha = &side.head_a[j * out..(j + 1) * out];
                        row.iter_mut().zip(ha).for_each(|(o, a)| *o += a);
                    }
                }
            }
        }
        Head::Official { fuse, out: o, .. } => {
            let d_in = fuse.d_in;
            for r in 0..rows {
                let row = &mut head_in[r * d_in..(r + 1) * d_in];
                row[..dm].copy_from_slice(&x[r * dm..(r + 1) * dm]);
                let (side, t) = audio(r);
                if let Some(za) = side.output_row(e, side.held_row(t)) {
                    row[dm..].copy_from_slice(za);
                }
            }
            // Low rank: each dancer's `pose_dims x rank` row block, then one shared map from
            // rank to bins for every coordinate.
            e.linear(head_in, rows, fuse, head_r);
            e.linear(head_r, rows * c.pose_dims, o, logits);
        }
    }
}

/// A row of a pose pass: the song's history, the dancer, the song's dancers, the frame, and
/// the song's audio (a single-stream model's pose input holds it).
pub(super) type RowInput<'a> = (&'a [u16], usize, usize, usize, &'a AudioSide);

/// Embeds `rows` rows of pose input, row r from `input(r)`, into the pose stream's input and
/// projects them to D^M, the rows of a pose pass.
pub(super) fn embed<'a>(
    e: &Engine,
    pose: &mut StreamState,
    rows: usize,
    input: impl Fn(usize) -> RowInput<'a> + Sync,
) {
    let (c, l) = (&e.cfg, &e.layout);
    let (p, de) = (c.pose_dims, c.embed_dim);
    let d_in = l.pose_in.d_in;
    let emb = e.w(l.tok_emb);
    let a = l.audio_in.dim;
    let single = l.pose_hears_music();
    let one = |(r, row): (usize, &mut [f32])| {
        let (history, b, n, f, audio) = input(r);
        let toks = &history[(f * n + b) * p..(f * n + b + 1) * p];
        for (ci, &tok) in toks.iter().enumerate() {
            let tok = (tok as usize).min(c.n_bins - 1);
            row[ci * de..(ci + 1) * de].copy_from_slice(&emb[tok * de..(tok + 1) * de]);
        }
        if single {
            // Single-stream: the audio of the frame being predicted (f + 1) joins the input.
            let g = (f + 1).min(audio.aemb.len() / a - 1);
            row[p * de..p * de + a].copy_from_slice(&audio.aemb[g * a..(g + 1) * a]);
        }
    };
    let inp = &mut pose.inp[..rows * d_in];
    if rows >= 256 {
        inp.par_chunks_mut(d_in).enumerate().for_each(one);
    } else {
        inp.chunks_mut(d_in).enumerate().for_each(one);
    }
    e.linear(&pose.inp, rows, l.pose_in, &mut pose.x);
}

/// Zero features of `mfcc`'s shape and no beats: what a model trained with music dropout
/// learned for a missing song, the input of the logits without the song.
pub(crate) fn no_song(mfcc: &[f32], beats: &[bool]) -> (Vec<f32>, Vec<bool>) {
    (vec![0.0; mfcc.len()], vec![false; beats.len()])
}

/// Causal-conv inputs of audio frames `f0 .. f0 + m` in a window starting at `s` (row j for
/// frame `f = f0 + j`): the embeddings of frames `f - (k - 1) .. f`, zero before the window
/// start (as the burn forward pads each window).
fn audio_input(e: &Engine, aemb: &[f32], f0: usize, m: usize, s: usize, st: &mut StreamState) {
    let a = e.layout.audio_in.dim;
    let k = e.cfg.audio_conv_kernel;
    for r in 0..m {
        let f = f0 + r;
        for j in 0..k {
            let o = (r * k + j) * a;
            let dst = &mut st.inp[o..o + a];
            match (f + j).checked_sub(k - 1) {
                Some(g) if g >= s => dst.copy_from_slice(&aemb[g * a..(g + 1) * a]),
                _ => dst.fill(0.0),
            }
        }
    }
    if let Some(conv) = &e.layout.audio_conv {
        e.linear(&st.inp, m, *conv, &mut st.x);
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::config::{HeadKind, TsmtConfig};
    use crate::engine::Precision;
    use crate::layout::Layout;

    #[test]
    fn dancers_decoded_together_match_each_decoded_alone() {
        // In int8 a batch goes through other kernels (AMX tiles) than one row (VNNI), which
        // must give the same sums.
        for precision in [Precision::F32, Precision::Int8] {
            decode_together_and_alone(precision);
        }
    }

    fn decode_together_and_alone(precision: Precision) {
        // Window 16 slides every 8 frames, so the kept frames are re-encoded in multi-position
        // passes whose rows interleave the dancers.
        let cfg = TsmtConfig {
            window: 16,
            ..TsmtConfig::tiny()
        };
        let e = Engine::new(&cfg, Layout::new(&cfg).init(2), precision);
        let (n, frames, p) = (3, 40, cfg.pose_dims);
        let mfcc: Vec<f32> = (0..frames * cfg.mfcc_dims)
            .map(|i| (i as f32 * 0.37).sin())
            .collect();
        let beats: Vec<bool> = (0..frames).map(|f| f % 5 == 0).collect();
        let tok = |f: usize, b: usize, c: usize| ((f * 31 + b * 97 + c * 13) % cfg.n_bins) as u16;
        let together: Vec<u16> = (0..frames * n * p)
            .map(|i| tok(i / (n * p), i / p % n, i % p))
            .collect();
        let mut dec = Decoder::new(&e, n, &mfcc, &beats, frames);
        let mut alone: Vec<Decoder> = (0..n)
            .map(|_| Decoder::new(&e, 1, &mfcc, &beats, frames))
            .collect();
        let row = p * cfg.n_bins;
        for t in 1..frames {
            let all = dec.step(t, &together).to_vec();
            for (b, d) in alone.iter_mut().enumerate() {
                let hist: Vec<u16> = (0..frames * p).map(|i| tok(i / p, b, i % p)).collect();
                let one = d.step(t, &hist);
                let worst = largest_difference(one, &all[b * row..(b + 1) * row]);
                assert!(worst <= 1e-4, "{precision:?} frame {t} dancer {b}: {worst}");
            }
        }
    }

    /// The largest difference between two equally long rows of logits.
    pub(in crate::engine) fn largest_difference(a: &[f32], b: &[f32]) -> f32 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max)
    }

    /// The silent side on the shared pose stream gives, bit for bit, the logits of a decoder
    /// of its own fed zero features and no beats, for both heads and across a slide.
    #[test]
    fn the_silent_side_is_a_decoder_without_the_song() {
        for head in [HeadKind::Paper, HeadKind::Official { rank: 3 }] {
            for precision in [Precision::F32, Precision::Int8] {
                let cfg = TsmtConfig {
                    window: 16,
                    head,
                    ..TsmtConfig::tiny()
                };
                let e = Engine::new(&cfg, Layout::new(&cfg).init(5), precision);
                let (n, frames, p) = (2, 30, cfg.pose_dims);
                let mfcc: Vec<f32> = (0..frames * cfg.mfcc_dims)
                    .map(|i| (i as f32 * 0.29).sin())
                    .collect();
                let beats: Vec<bool> = (0..frames).map(|f| f % 4 == 0).collect();
                let hist: Vec<u16> = (0..frames * n * p)
                    .map(|i| ((i * 23 + 7) % cfg.n_bins) as u16)
                    .collect();
                let mut both = Decoder::with_silence(&e, n, &mfcc, &beats, frames).unwrap();
                let mut music = Decoder::new(&e, n, &mfcc, &beats, frames);
                let (zeros, none) = no_song(&mfcc, &beats);
                let mut silent = Decoder::new(&e, n, &zeros, &none, frames);
                for t in 1..frames {
                    both.step(t, &hist);
                    assert_eq!(both.logits, music.step(t, &hist), "{head:?} frame {t}");
                    assert_eq!(both.silent_logits(), silent.step(t, &hist), "frame {t}");
                    assert_ne!(both.logits, both.silent_logits());
                }
            }
        }
    }

    /// Decodes 40 frames of a tiny model in f32 and in `precision`; returns the largest
    /// logit difference, the largest |logit| and the share (%) of equal argmaxes.
    fn compare_with_f32(precision: Precision) -> (f32, f32, f64) {
        let cfg = TsmtConfig {
            window: 16,
            ..TsmtConfig::tiny()
        };
        let weights = Layout::new(&cfg).init(4);
        let full = Engine::new(&cfg, weights.clone(), Precision::F32);
        let other = Engine::new(&cfg, weights, precision);
        let (frames, p) = (40, cfg.pose_dims);
        let mfcc: Vec<f32> = (0..frames * cfg.mfcc_dims)
            .map(|i| (i as f32 * 0.21).cos())
            .collect();
        let beats: Vec<bool> = (0..frames).map(|f| f % 6 == 0).collect();
        let hist: Vec<u16> = (0..frames * p)
            .map(|i| ((i * 17 + 5) % cfg.n_bins) as u16)
            .collect();
        let mut a = Decoder::new(&full, 1, &mfcc, &beats, frames);
        let mut b = Decoder::new(&other, 1, &mfcc, &beats, frames);
        let (mut worst, mut scale, mut same_argmax, mut rows) = (0.0f32, 0.0f32, 0, 0);
        for t in 1..frames {
            let la = a.step(t, &hist).to_vec();
            let lb = b.step(t, &hist);
            for (ra, rb) in la.chunks_exact(cfg.n_bins).zip(lb.chunks_exact(cfg.n_bins)) {
                for (x, y) in ra.iter().zip(rb) {
                    worst = worst.max((x - y).abs());
                    scale = scale.max(x.abs());
                }
                let arg = |r: &[f32]| (0..r.len()).max_by(|&i, &j| r[i].total_cmp(&r[j]));
                same_argmax += usize::from(arg(ra) == arg(rb));
                rows += 1;
            }
        }
        (worst, scale, same_argmax as f64 * 100.0 / rows as f64)
    }

    #[test]
    fn half_precision_logits_stay_close_to_f32() {
        let (worst, scale, same) = compare_with_f32(Precision::F16);
        eprintln!(
            "f16 against f32: max |diff| {worst} (logits up to {scale}), {same:.1} % same argmax"
        );
        // Half precision rounds each weight and cached key/value by at most 2^-11 relative.
        assert!(
            worst > 0.0,
            "the half-precision engine read no half-precision data"
        );
        assert!(
            worst <= 5e-3 * scale.max(1.0),
            "max |f16 - f32| {worst} (logits up to {scale})"
        );
        assert!(same >= 98.0, "{same:.1} % of argmaxes agree");
    }

    #[test]
    fn int8_logits_stay_close_to_f32() {
        let (worst, scale, same) = compare_with_f32(Precision::Int8);
        eprintln!(
            "int8 against f32: max |diff| {worst} (logits up to {scale}), {same:.1} % same argmax"
        );
        // Each weight and activation rounds by up to 1/254 of its column's or row's largest
        // magnitude; the errors of a sum of many terms mostly cancel.
        assert!(worst > 0.0, "the int8 engine read no int8 data");
        assert!(
            worst <= 3e-2 * scale.max(1.0),
            "max |int8 - f32| {worst} (logits up to {scale})"
        );
        assert!(same >= 95.0, "{same:.1} % of argmaxes agree");
    }
}
