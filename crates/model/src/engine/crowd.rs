//! The [`CrowdDecoder`]: frame-by-frame logits for the dancers of many songs at once, each song
//! at its own frame (a live server's connections, which start whenever their clients come).
//!
//! Every dancer of every song is one sequence of a single pose stream, so a step's products
//! are one GEMM over all of them and each weight is read once per step, however many songs
//! there are; only the attention and the catching up after a song's window slides work song
//! by song. Each song keeps its own audio sides ([`AudioSide`]), window start and cached
//! length, and gets the logits the lockstep [`super::decoder::Decoder`] gives it alone.

use super::Engine;
use super::decoder::{AudioSide, embed, head_rows};
use super::stream::StreamState;
use super::window::{CHUNK, keep_frames, pass_len, window_start};

/// One song's dancers in the crowd.
struct Song {
    frames: usize,
    /// The pose stream's sequence of each dancer.
    slots: Vec<usize>,
    music: AudioSide,
    silence: Option<AudioSide>,
    /// First frame of the window and the pose positions cached from it.
    start: usize,
    cached: usize,
}

/// A song's part of a [`CrowdDecoder::step`]: its id, the frame `t >= 1` to predict, and its
/// tokens of frames `0 .. t` as `[frame][dancer][pose_dims]`.
pub(crate) struct SongStep<'h> {
    pub song: usize,
    pub t: usize,
    pub history: &'h [u16],
}

/// Incremental decoder for the dancers of many songs.
pub(crate) struct CrowdDecoder<'e> {
    e: &'e Engine,
    pose: StreamState,
    songs: Vec<Option<Song>>,
    free: Vec<usize>,
    /// The most dancers of one song so far.
    widest: usize,
    keep: usize,
    /// Per row of the last step: its song and frame.
    rows: Vec<(usize, usize)>,
    seqs: Vec<(usize, usize)>,
    /// Logits `[rows, pose_dims * n_bins]` of the last step, the song's dancers in the order
    /// of its steps.
    pub logits: Vec<f32>,
    /// The same without the songs (guided songs; the others' rows repeat their logits).
    pub silent_logits: Vec<f32>,
    head_in: Vec<f32>,
    head_r: Vec<f32>,
}

impl<'e> CrowdDecoder<'e> {
    pub fn new(e: &'e Engine) -> Self {
        let l = &e.layout;
        CrowdDecoder {
            e,
            pose: StreamState::with_rows(&l.pose, l.pose_in.d_in, 0, 0, e.cfg.window, e.precision),
            songs: Vec::new(),
            free: Vec::new(),
            widest: 0,
            keep: keep_frames(e.cfg.window),
            rows: Vec::new(),
            seqs: Vec::new(),
            logits: Vec::new(),
            silent_logits: Vec::new(),
            head_in: Vec::new(),
            head_r: Vec::new(),
        }
    }

    /// Whether songs can be decoded with a silent side (their logits without the song, for
    /// music guidance): the pose stream must not hear the music.
    pub fn can_guide(&self) -> bool {
        !self.e.layout.pose_hears_music()
    }

    /// Adds a song of `frames` frames (`mfcc` and `beats` as the lockstep decoder takes them)
    /// danced by `n` dancers, with a silent side when `silent` (see [`Self::can_guide`]);
    /// returns its id.
    pub fn add(
        &mut self,
        n: usize,
        mfcc: &[f32],
        beats: &[bool],
        frames: usize,
        silent: bool,
    ) -> usize {
        let e = self.e;
        let have = self.pose.n;
        let want = if self.free.len() < n {
            (have * 2).max(have + n - self.free.len())
        } else {
            have
        };
        // A pass holds every sequence's newest frame, or one song's catching up.
        self.widest = self.widest.max(n);
        let rows = want.max(self.widest * CHUNK);
        let l = &e.layout;
        self.pose.grow(&l.pose, l.pose_in.d_in, want, rows);
        self.free.extend((have..want).rev());
        let slots = self.free.split_off(self.free.len() - n);
        let silence =
            (silent && self.can_guide()).then(|| AudioSide::silence(e, mfcc, beats, frames));
        let song = Song {
            frames,
            slots,
            music: AudioSide::new(e, mfcc, beats, frames),
            silence,
            start: 0,
            cached: 0,
        };
        match self.songs.iter().position(Option::is_none) {
            Some(id) => {
                self.songs[id] = Some(song);
                id
            }
            None => {
                self.songs.push(Some(song));
                self.songs.len() - 1
            }
        }
    }

    /// Removes a song; its dancers' sequences go to the next songs added.
    pub fn remove(&mut self, song: usize) {
        if let Some(s) = self.songs.get_mut(song).and_then(Option::take) {
            self.free.extend(s.slots);
        }
    }

    /// Logits of the next frame of every song in `steps` (each at most once): rows in the
    /// order of `steps`, each song's dancers in order. With a silent side, a song's rows of
    /// [`Self::silent_logits`] hold its logits without the music.
    pub fn step(&mut self, steps: &[SongStep<'_>]) {
        let e = self.e;
        let c = &e.cfg;
        // Each song catches up alone: after a slide its kept frames are re-encoded, all but
        // the newest, in passes of up to CHUNK positions, as the lockstep decoder does.
        for st in steps {
            let Some(song) = self.songs.get_mut(st.song).and_then(Option::as_mut) else {
                continue;
            };
            let t = st.t;
            debug_assert!(t >= 1 && t < song.frames);
            let s = window_start(t, c.window, self.keep);
            if s != song.start {
                song.start = s;
                song.cached = 0;
                song.music.restart();
                if let Some(q) = &mut song.silence {
                    q.restart();
                }
            }
            while song.cached + 1 < t - s {
                let f = s + song.cached;
                let m = pass_len(t - f);
                self.seqs.clear();
                self.seqs
                    .extend(song.slots.iter().map(|&b| (b, song.cached)));
                let n = song.slots.len();
                let rows = |r: usize| (st.history, r / m, n, f + r % m, &song.music);
                embed(e, &mut self.pose, n * m, rows);
                e.stream_step_seqs(&e.layout.pose, &e.pos_pose, &mut self.pose, &self.seqs, m);
                song.cached += m;
            }
            song.music.ahead(e, t, s, song.frames);
            if let Some(q) = &mut song.silence {
                q.ahead(e, t, s, song.frames);
            }
        }
        // Then one pass adds the newest frame of every dancer of every song.
        self.seqs.clear();
        self.rows.clear();
        let mut inputs = Vec::with_capacity(steps.len());
        for st in steps {
            let Some(song) = self.songs.get(st.song).and_then(Option::as_ref) else {
                continue;
            };
            self.seqs
                .extend(song.slots.iter().map(|&b| (b, song.cached)));
            self.rows.extend(song.slots.iter().map(|_| (st.song, st.t)));
            inputs.extend(
                (0..song.slots.len())
                    .map(|d| (st.history, d, song.slots.len(), st.t - 1, &song.music)),
            );
        }
        let rows = self.rows.len();
        if rows == 0 {
            return;
        }
        embed(e, &mut self.pose, rows, |r| inputs[r]);
        e.stream_step_seqs(&e.layout.pose, &e.pos_pose, &mut self.pose, &self.seqs, 1);
        for st in steps {
            if let Some(song) = self.songs.get_mut(st.song).and_then(Option::as_mut) {
                song.cached += 1;
            }
        }
        // The head, with each row's own song.
        let out = c.pose_dims * c.n_bins;
        self.logits.resize(rows * out, 0.0);
        if let crate::layout::Head::Official { fuse, rank, .. } = e.layout.head {
            self.head_in.resize(rows * fuse.d_in, 0.0);
            self.head_r.resize(rows * c.pose_dims * rank, 0.0);
        }
        let songs = &self.songs;
        let song_of = |r: usize| {
            let (id, t) = self.rows[r];
            (songs[id].as_ref().expect("a stepped song"), t)
        };
        let music = |r: usize| {
            let (song, t) = song_of(r);
            (&song.music, t)
        };
        let scratch = (&mut self.head_in[..], &mut self.head_r[..]);
        head_rows(e, &self.pose.x, rows, music, scratch, &mut self.logits);
        if songs.iter().flatten().any(|s| s.silence.is_some()) {
            self.silent_logits.resize(rows * out, 0.0);
            let silent = |r: usize| {
                let (song, t) = song_of(r);
                (song.silence.as_ref().unwrap_or(&song.music), t)
            };
            let scratch = (&mut self.head_in[..], &mut self.head_r[..]);
            head_rows(
                e,
                &self.pose.x,
                rows,
                silent,
                scratch,
                &mut self.silent_logits,
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{HeadKind, TsmtConfig};
    use crate::engine::Precision;
    use crate::engine::decoder::Decoder;
    use crate::engine::decoder::tests::largest_difference;
    use crate::layout::Layout;

    /// A song of the test: its dancers, frames, features, tokens and the step it joins at.
    struct Case {
        n: usize,
        frames: usize,
        joins: usize,
        mfcc: Vec<f32>,
        beats: Vec<bool>,
        hist: Vec<u16>,
    }

    fn case(cfg: &TsmtConfig, n: usize, frames: usize, joins: usize, salt: usize) -> Case {
        let p = cfg.pose_dims;
        Case {
            n,
            frames,
            joins,
            mfcc: (0..frames * cfg.mfcc_dims)
                .map(|i| ((i * (salt + 3)) as f32 * 0.13).sin())
                .collect(),
            beats: (0..frames).map(|f| (f + salt).is_multiple_of(5)).collect(),
            hist: (0..frames * n * p)
                .map(|i| ((i * 29 + salt * 101) % cfg.n_bins) as u16)
                .collect(),
        }
    }

    /// The same logits within rounding: a product's kernel may sum a row of a batch in
    /// another order than a row alone (the portable ones do; on AVX-512 they agree to the
    /// last bit).
    fn assert_close(got: &[f32], want: &[f32], what: &str) {
        assert_eq!(got.len(), want.len(), "{what}");
        let worst = largest_difference(got, want);
        assert!(worst <= 1e-4, "{what}: logits differ by {worst}");
    }

    /// Songs that join at different steps, with different dancers, lengths and guidance, and
    /// slides of their windows at different steps, get from the crowd the logits the
    /// lockstep decoder gives each alone; a song that ends gives its sequences to the next.
    #[test]
    fn each_song_of_a_crowd_gets_its_own_logits() {
        for head in [HeadKind::Paper, HeadKind::Official { rank: 3 }] {
            for precision in [Precision::F32, Precision::Int8] {
                let cfg = TsmtConfig {
                    window: 16,
                    head,
                    ..TsmtConfig::tiny()
                };
                let e = Engine::new(&cfg, Layout::new(&cfg).init(3), precision);
                let cases = [
                    case(&cfg, 2, 30, 0, 1),
                    case(&cfg, 1, 20, 4, 2),
                    case(&cfg, 3, 26, 9, 3),
                    case(&cfg, 2, 12, 25, 4),
                ];
                let mut crowd = CrowdDecoder::new(&e);
                let mut alone = Vec::new();
                let mut ids = Vec::new();
                let row = cfg.pose_dims * cfg.n_bins;
                for step in 0..40 {
                    for (k, c) in cases.iter().enumerate() {
                        if c.joins == step {
                            let guided = k % 2 == 0;
                            ids.push(Some(crowd.add(c.n, &c.mfcc, &c.beats, c.frames, guided)));
                            let dec = if guided {
                                Decoder::with_silence(&e, c.n, &c.mfcc, &c.beats, c.frames).unwrap()
                            } else {
                                Decoder::new(&e, c.n, &c.mfcc, &c.beats, c.frames)
                            };
                            alone.push((k, dec));
                        }
                    }
                    let live: Vec<(usize, usize)> = ids
                        .iter()
                        .enumerate()
                        .filter_map(|(k, id)| id.map(|id| (k, id)))
                        .collect();
                    let steps: Vec<SongStep> = live
                        .iter()
                        .map(|&(k, id)| SongStep {
                            song: id,
                            t: step - cases[k].joins + 1,
                            history: &cases[k].hist,
                        })
                        .collect();
                    if steps.is_empty() {
                        continue;
                    }
                    crowd.step(&steps);
                    let mut r0 = 0;
                    for (&(k, id), st) in live.iter().zip(&steps) {
                        let c = &cases[k];
                        let dec = &mut alone[k].1;
                        let want = dec.step(st.t, &c.hist).to_vec();
                        let got = &crowd.logits[r0 * row..(r0 + c.n) * row];
                        let what = format!("{head:?} {precision:?} song {k} t {}", st.t);
                        assert_close(got, &want, &what);
                        if k % 2 == 0 {
                            let got = &crowd.silent_logits[r0 * row..(r0 + c.n) * row];
                            assert_close(got, dec.silent_logits(), &format!("{what} silent"));
                        }
                        r0 += c.n;
                        if st.t + 1 == c.frames {
                            crowd.remove(id);
                            ids[k] = None;
                        }
                    }
                }
                assert!(ids.iter().all(Option::is_none));
                // The crowd grew by doubling to 8 sequences (6 dancers at most at once) and
                // the last song took sequences left free, so it did not grow again.
                assert_eq!(crowd.pose.n, 8);
            }
        }
    }
}
