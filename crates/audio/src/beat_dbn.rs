//! Beats from a beat activation by a dynamic Bayesian network over tempo and beat phase,
//! decoded with Viterbi (Krebs, Böck & Widmer 2015, "An efficient state-space model for joint
//! tempo and meter tracking"; what madmom's `DBNBeatTrackingProcessor` does).
//!
//! A state is a beat interval `tau` (whole frames) and a position `phi < tau` inside the beat.
//! Each frame the position advances by one; at the end of a beat the next beat starts at
//! position 0 with an interval drawn near the old one (`exp(-lambda |tau / tau' - 1|)`), so
//! the tempo may drift and change but not jump. The first `tau / observation_lambda` positions
//! are the beat: they expect a high activation, every other position a low one. Without a
//! [`DbnConfig::tempo_prior`] every tempo in the range is equally likely, and with one it is a
//! small cost per beat, so nothing picks one global tempo first; which pulse level wins is left
//! to the activation (a learned one knows the beat from the off-beat).
//!
//! The forward pass touches only what a beat start needs: each interval's ring of recent beat
//! starts, the boosts a beat collects (window sums of the activation's log-odds) and the
//! maximum over the intervals a new beat may come from, in f32 lanes renormalised every 128
//! frames. It keeps each frame's last-position scores (`frames * intervals` f32) instead of
//! backpointers; the backward pass finds the source of the few beat starts on the path from
//! them. A test holds it to the direct f64 decoder's beats.

use crate::AudioError;
use crate::simd::avx2_dispatch;

/// How the decoder reads an activation.
#[derive(Debug, Clone, PartialEq)]
pub struct DbnConfig {
    /// Frames per second of the activation.
    pub fps: f64,
    /// Slowest tempo considered (BPM).
    pub min_bpm: f64,
    /// Fastest tempo considered (BPM).
    pub max_bpm: f64,
    /// How strongly the tempo sticks from one beat to the next (madmom: 100).
    pub transition_lambda: f64,
    /// One beat period in `observation_lambda` is "the beat" (madmom: 16).
    pub observation_lambda: f64,
    /// A log-normal tempo prior paid at every beat: `(centre BPM, width in octaves)`, or none
    /// (madmom). Each beat at `bpm` costs `0.5 * (log2(bpm / centre) / width)^2` nats, so a
    /// song's evidence outweighs it beat by beat, unlike a prior on one global tempo.
    pub tempo_prior: Option<(f64, f64)>,
}

impl DbnConfig {
    /// madmom's defaults at `fps`: 55-215 BPM, lambda 100, observation lambda 16.
    pub fn new(fps: f64) -> Self {
        Self {
            fps,
            min_bpm: 55.0,
            max_bpm: 215.0,
            transition_lambda: 100.0,
            observation_lambda: 16.0,
            tempo_prior: None,
        }
    }
}

/// The tempo changes kept from one beat to the next: at most this relative change (larger
/// ones have probability below `exp(-lambda * 0.25)`, nil at madmom's lambda).
const MAX_RELATIVE_CHANGE: f64 = 0.25;

/// Activations are clipped to `[EPS, 1 - EPS]` before their logarithm.
const EPS: f64 = 1e-6;

/// Beat frames of `activation` (a beat probability per frame, in `[0, 1]`), in order. Each
/// beat is the frame of highest activation within a stretch the Viterbi path spends in the
/// beat positions. An empty or all-zero activation gives no beats.
pub fn decode(activation: &[f32], cfg: &DbnConfig) -> Result<Vec<usize>, AudioError> {
    let (lo, hi) = intervals(cfg)?;
    let frames = activation.len();
    if frames == 0 || activation.iter().all(|&a| a.is_nan() || a <= 0.0) {
        return Ok(Vec::new());
    }
    let model = Model::new(lo, hi, cfg);
    let n_tau = model.taus.len();
    // Only the difference between beat and non-beat positions matters for the argmax, so the
    // non-beat positions observe 0 and the beat positions this boost. Frames before the song
    // (negative, `hi` of them) boost nothing: they stand for the initial states' past.
    let obs_lambda = cfg.observation_lambda;
    let mut boost = vec![0f32; hi + frames];
    for (b, &a) in boost[hi..].iter_mut().zip(activation) {
        let a = if a.is_finite() { f64::from(a) } else { 0.0 }.clamp(EPS, 1.0 - EPS);
        *b = (a.ln() - ((1.0 - a) / (obs_lambda - 1.0)).ln()) as f32;
    }
    // A beat entered at frame s collects the boosts of frames s..s+len: the window sums, one
    // table per beat length (a handful of lengths), indexed by s + hi.
    let max_len = model.beat_len.iter().copied().max().unwrap_or(1);
    let windows: Vec<Vec<f32>> = (0..=max_len)
        .map(|len| {
            (0..hi + frames)
                .map(|s| boost[s..(s + len).min(boost.len())].iter().sum())
                .collect()
        })
        .collect();
    let mut rings = vec![-(model.n_states as f32).ln(); model.n_states];
    let mut lasts = vec![0f32; frames * n_tau];
    forward(&model, &windows, hi, &mut rings, &mut lasts);
    // Best final state: the state (tau, p) at the last frame entered position 0 at frame
    // frames - 1 - p and has collected the boosts since, at most `len` of them.
    let last_frame = frames - 1;
    let (mut i, mut pos) = (0usize, 0usize);
    let mut best = f32::NEG_INFINITY;
    for (k, &tau) in model.taus.iter().enumerate() {
        for p in 0..tau {
            let entered = hi + last_frame - p;
            let collected = (p + 1).min(model.beat_len[k]);
            let v = rings[model.ring_start[k] + (last_frame + tau - p) % tau]
                + windows[collected][entered];
            if v > best {
                (best, i, pos) = (v, k, p);
            }
        }
    }
    let in_beat = walk_back(&model, frames, (i, pos), |t, i| {
        best_source(&model, i, &lasts[t * n_tau..(t + 1) * n_tau])
    });
    Ok(peaks(&in_beat, activation))
}

/// Which frames the path ending in state `(interval index, position)` at the last frame spends
/// in beat positions; `source(t, i)` is the interval a beat started at frame `t` in interval
/// `i` came from.
fn walk_back(
    model: &Model,
    frames: usize,
    (mut i, mut pos): (usize, usize),
    mut source: impl FnMut(usize, usize) -> usize,
) -> Vec<bool> {
    let mut in_beat = vec![false; frames];
    for t in (0..frames).rev() {
        in_beat[t] = pos < model.beat_len[i];
        if t == 0 {
            break;
        }
        if pos > 0 {
            pos -= 1;
        } else {
            i = source(t, i);
            pos = model.taus[i] - 1;
        }
    }
    in_beat
}

/// One beat per stretch of frames the path spends in beat positions: the stretch's frame of
/// highest activation (the first of equals).
fn peaks(in_beat: &[bool], activation: &[f32]) -> Vec<usize> {
    let frames = in_beat.len();
    let mut beats = Vec::new();
    let mut t = 0;
    while t < frames {
        if !in_beat[t] {
            t += 1;
            continue;
        }
        let start = t;
        while t < frames && in_beat[t] {
            t += 1;
        }
        let peak = (start..t)
            .max_by(|&x, &y| activation[x].total_cmp(&activation[y]).then(y.cmp(&x)))
            .unwrap_or(start);
        // A stretch cut by the song's start is a beat only if its peak is real.
        if start > 0 || activation[peak] > 0.0 {
            beats.push(peak);
        }
    }
    beats
}

/// The state space and its transitions, in the flat layout the forward pass reads.
struct Model {
    /// Beat interval (frames) of each tempo state, ascending.
    taus: Vec<usize>,
    /// Positions of each interval that are "the beat".
    beat_len: Vec<usize>,
    /// Where each interval's ring of beat starts begins in the flat ring array.
    ring_start: Vec<usize>,
    /// Sum of the intervals: every (interval, position) state.
    n_states: usize,
    /// Per new interval: its first source interval, its number of sources and its range in
    /// `costs` (padded to whole lanes).
    incoming: Vec<(usize, usize, std::ops::Range<usize>)>,
    /// log p(tau | tau') minus the tempo prior, sources in order, each interval's run padded
    /// with -inf to a multiple of [`LANES`].
    costs: Vec<f32>,
}

impl Model {
    fn new(lo: usize, hi: usize, cfg: &DbnConfig) -> Self {
        let taus: Vec<usize> = (lo..=hi).collect();
        let n_tau = taus.len();
        let prior_cost = |tau: usize| match cfg.tempo_prior {
            Some((centre, width)) => {
                let bpm = 60.0 * cfg.fps / tau as f64;
                0.5 * ((bpm / centre).log2() / width).powi(2)
            }
            None => 0.0,
        };
        // log p(tau | tau') per previous tau', normalised over the reachable tau.
        let lambda = cfg.transition_lambda;
        let mut by_target: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n_tau];
        for from in 0..n_tau {
            let prev = (lo + from) as f64;
            let row: Vec<(usize, f64)> = (0..n_tau)
                .filter_map(|to| {
                    let change = ((lo + to) as f64 / prev - 1.0).abs();
                    (change <= MAX_RELATIVE_CHANGE).then_some((to, -lambda * change))
                })
                .collect();
            let norm = row.iter().map(|&(_, l)| l.exp()).sum::<f64>().ln();
            for (to, l) in row {
                by_target[to].push((from, l - norm - prior_cost(lo + to)));
            }
        }
        // The sources of one tau are a contiguous range of previous taus (those within
        // MAX_RELATIVE_CHANGE), so each new beat start takes one max over a slice.
        let mut incoming = Vec::with_capacity(n_tau);
        let mut costs = Vec::new();
        for sources in &by_target {
            let first = sources.first().map_or(0, |s| s.0);
            debug_assert!(sources.iter().enumerate().all(|(k, s)| s.0 == first + k));
            let padded = sources.len().div_ceil(LANES) * LANES;
            let range = costs.len()..costs.len() + padded;
            costs.extend(sources.iter().map(|&(_, l)| l as f32));
            costs.resize(range.end, f32::NEG_INFINITY);
            incoming.push((first, sources.len(), range));
        }
        let beat_len = taus
            .iter()
            .map(|&tau| ((tau as f64 / cfg.observation_lambda).ceil() as usize).clamp(1, tau))
            .collect();
        let mut ring_start = Vec::with_capacity(n_tau);
        let mut n_states = 0;
        for &tau in &taus {
            ring_start.push(n_states);
            n_states += tau;
        }
        Self {
            taus,
            beat_len,
            ring_start,
            n_states,
            incoming,
            costs,
        }
    }
}

/// Renormalise the scores every this many frames, so f32 keeps its precision near the best.
const RENORM_FRAMES: usize = 128;

/// f32 lanes of the source maximum (an AVX2 register).
const LANES: usize = 8;

avx2_dispatch! {
    /// The Viterbi forward pass. Each interval keeps a ring of its last `tau` beat starts (the
    /// score of entering position 0 at that frame): the state at its last position one frame
    /// ago entered `tau` frames ago, so its score is that start plus the boosts it collected
    /// (`windows`), and the slot it read is the one this frame's start overwrites. Writes
    /// those last-position scores of every frame to `lasts` (`frames * intervals`), from
    /// which the backward pass finds each beat start's source.
    fn forward(
        model: &Model,
        windows: &[Vec<f32>],
        pad: usize,
        rings: &mut [f32],
        lasts: &mut [f32],
    ) {
        let n_tau = model.taus.len();
        let frames = lasts.len() / n_tau.max(1);
        // Padded so every source run reads whole lanes (the padding's costs are -inf).
        let mut last = vec![f32::NEG_INFINITY; n_tau + LANES];
        let mut starts = vec![0f32; n_tau];
        let window: Vec<&[f32]> = model.beat_len.iter().map(|&len| &windows[len][..]).collect();
        // cursor[k] = t mod tau_k.
        let mut cursor: Vec<usize> = model.taus.iter().map(|&tau| 1 % tau).collect();
        for t in 1..frames {
            for (k, l) in last[..n_tau].iter_mut().enumerate() {
                *l = rings[model.ring_start[k] + cursor[k]] + window[k][pad + t - model.taus[k]];
            }
            lasts[t * n_tau..(t + 1) * n_tau].copy_from_slice(&last[..n_tau]);
            for ((first, _, range), start) in model.incoming.iter().zip(starts.iter_mut()) {
                let sources = &last[*first..*first + range.len()];
                *start = source_max(sources, &model.costs[range.clone()]);
            }
            for (k, &start) in starts.iter().enumerate() {
                rings[model.ring_start[k] + cursor[k]] = start;
                cursor[k] += 1;
                if cursor[k] == model.taus[k] {
                    cursor[k] = 0;
                }
            }
            if t % RENORM_FRAMES == 0 {
                let top = rings.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                if top.is_finite() {
                    for v in rings.iter_mut() {
                        *v -= top;
                    }
                }
            }
        }
    }
}

/// The largest `last[j] + costs[j]`, over whole lanes.
#[inline(always)]
fn source_max(last: &[f32], costs: &[f32]) -> f32 {
    let mut lanes = [f32::NEG_INFINITY; LANES];
    for (l, c) in last.chunks_exact(LANES).zip(costs.chunks_exact(LANES)) {
        for j in 0..LANES {
            let v = l[j] + c[j];
            lanes[j] = if v > lanes[j] { v } else { lanes[j] };
        }
    }
    lanes
        .into_iter()
        .fold(f32::NEG_INFINITY, |m, v| if v > m { v } else { m })
}

/// The source interval of a beat started in interval `to` at a frame whose last-position
/// scores are `last`: the first that reaches the maximum the forward pass took.
fn best_source(model: &Model, to: usize, last: &[f32]) -> usize {
    let (first, count, range) = &model.incoming[to];
    let costs = &model.costs[range.start..range.start + count];
    let (mut best, mut from) = (f32::NEG_INFINITY, *first);
    for (j, (l, c)) in last[*first..*first + count].iter().zip(costs).enumerate() {
        let v = l + c;
        if v > best {
            (best, from) = (v, first + j);
        }
    }
    from
}

/// The beat intervals (frames) of the tempo range, checked.
fn intervals(cfg: &DbnConfig) -> Result<(usize, usize), AudioError> {
    let ok = cfg.fps.is_finite()
        && cfg.fps > 0.0
        && cfg.min_bpm.is_finite()
        && cfg.min_bpm > 0.0
        && cfg.max_bpm.is_finite()
        && cfg.max_bpm > cfg.min_bpm
        && cfg.transition_lambda.is_finite()
        && cfg.transition_lambda >= 0.0
        && cfg.observation_lambda.is_finite()
        && cfg.observation_lambda > 1.0
        && cfg
            .tempo_prior
            .is_none_or(|(c, w)| c.is_finite() && c > 0.0 && w.is_finite() && w > 0.0);
    if !ok {
        return Err(AudioError::InvalidParameter(format!(
            "beat decoder settings {cfg:?}: need fps > 0, 0 < min_bpm < max_bpm, \
             lambda >= 0 and observation lambda > 1"
        )));
    }
    let lo = ((60.0 * cfg.fps / cfg.max_bpm).floor() as usize).max(2);
    let hi = (60.0 * cfg.fps / cfg.min_bpm).ceil() as usize;
    // Backpointers are one byte: at most 256 intervals.
    if hi < lo || hi - lo + 1 > 256 {
        return Err(AudioError::InvalidParameter(format!(
            "beat decoder: {}-{} BPM at {} fps spans {} beat intervals; at most 256",
            cfg.min_bpm,
            cfg.max_bpm,
            cfg.fps,
            hi.saturating_sub(lo) + 1
        )));
    }
    Ok((lo, hi))
}

/// An onset-strength envelope as a beat activation for [`decode`]: each value divided by the
/// envelope's 99th percentile and clipped to 1, so a few huge onsets do not flatten the rest.
pub fn envelope_activation(envelope: &[f32]) -> Vec<f32> {
    let mut sorted: Vec<f32> = envelope.iter().copied().filter(|v| v.is_finite()).collect();
    sorted.sort_by(f32::total_cmp);
    let Some(&top) = sorted.get((sorted.len() * 99 / 100).min(sorted.len().saturating_sub(1)))
    else {
        return vec![0.0; envelope.len()];
    };
    if top.is_nan() || top <= 0.0 {
        return vec![0.0; envelope.len()];
    }
    envelope
        .iter()
        .map(|&v| {
            if v.is_finite() {
                (v / top).clamp(0.0, 1.0)
            } else {
                0.0
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Peaks of height `h` every `period` frames starting at `phase`, `floor` elsewhere.
    fn pulses(frames: usize, period: f64, phase: f64, h: f32, floor: f32) -> Vec<f32> {
        let mut a = vec![floor; frames];
        let mut t = phase;
        while (t.round() as usize) < frames {
            a[t.round() as usize] = h;
            t += period;
        }
        a
    }

    /// The decoder as first written: every state's score in f64, every beat position boosted
    /// each frame, a backpointer per beat start. The forward pass must find the same path.
    fn reference(activation: &[f32], cfg: &DbnConfig) -> Vec<usize> {
        let (lo, hi) = intervals(cfg).unwrap();
        let n_tau = hi - lo + 1;
        let frames = activation.len();
        let model = Model::new(lo, hi, cfg);
        let mut score: Vec<Vec<f64>> = (lo..=hi)
            .map(|tau| vec![-((model.n_states) as f64).ln(); tau])
            .collect();
        let mut back = vec![0usize; frames * n_tau];
        for (t, &a) in activation.iter().enumerate() {
            let a = if a.is_finite() { f64::from(a) } else { 0.0 }.clamp(EPS, 1.0 - EPS);
            let boost = a.ln() - ((1.0 - a) / (cfg.observation_lambda - 1.0)).ln();
            if t > 0 {
                let last: Vec<f64> = score.iter().map(|s| s[s.len() - 1]).collect();
                for (to, (first, count, range)) in model.incoming.iter().enumerate() {
                    let (mut best, mut from) = (f64::NEG_INFINITY, 0);
                    for (j, c) in model.costs[range.start..range.start + count]
                        .iter()
                        .enumerate()
                    {
                        let v = last[first + j] + f64::from(*c);
                        if v > best {
                            (best, from) = (v, first + j);
                        }
                    }
                    back[t * n_tau + to] = from;
                    score[to].rotate_right(1);
                    score[to][0] = best;
                }
            }
            for (s, &len) in score.iter_mut().zip(&model.beat_len) {
                for v in &mut s[..len] {
                    *v += boost;
                }
            }
        }
        let (mut i, mut pos, mut best) = (0, 0, f64::NEG_INFINITY);
        for (k, s) in score.iter().enumerate() {
            for (p, &v) in s.iter().enumerate() {
                if v > best {
                    (best, i, pos) = (v, k, p);
                }
            }
        }
        let in_beat = walk_back(&model, frames, (i, pos), |t, i| back[t * n_tau + i]);
        peaks(&in_beat, activation)
    }

    #[test]
    fn the_forward_pass_finds_the_reference_decoders_beats() {
        // Noisy pulses whose tempo drifts and jumps, off-beats, dropouts and a silent gap.
        let mut state = 7u64;
        // splitmix64, as a uniform draw in lo..hi.
        let mut uniform = |lo: f64, hi: f64| {
            state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            lo + (hi - lo) * ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        for (case, bpm) in [70.0, 97.0, 121.0, 160.0, 203.0].into_iter().enumerate() {
            let frames = 6000;
            let mut act: Vec<f32> = (0..frames).map(|_| uniform(0.0, 0.15) as f32).collect();
            let mut t = uniform(0.0, 30.0);
            let mut period = 6000.0 / bpm;
            while (t as usize) < frames {
                let k = t.round() as usize;
                if uniform(0.0, 1.0) > 0.1 && !(2500..2900).contains(&k) {
                    act[k.min(frames - 1)] = uniform(0.4, 1.0) as f32;
                }
                let off = ((t + period / 2.0).round() as usize).min(frames - 1);
                act[off] = act[off].max(uniform(0.0, 0.5) as f32);
                period *= 1.0 + uniform(-0.01, 0.01);
                if k > 4000 && k < 4000 + period as usize {
                    period *= 0.85;
                }
                t += period;
            }
            let cfg = DbnConfig {
                tempo_prior: (case % 2 == 0).then_some((120.0, 1.0)),
                ..DbnConfig::new(100.0)
            };
            let ours = decode(&act, &cfg).unwrap();
            let theirs = reference(&act, &cfg);
            assert!(ours.len() > 50, "{bpm} BPM: {} beats", ours.len());
            assert_eq!(ours, theirs, "{bpm} BPM");
        }
    }

    #[test]
    fn a_steady_pulse_is_found_at_any_tempo_in_range() {
        let cfg = DbnConfig::new(100.0);
        for bpm in [60.0, 90.0, 120.0, 150.0, 200.0] {
            let period = 6000.0 / bpm;
            let act = pulses(3000, period, 17.0, 0.9, 0.01);
            let beats = decode(&act, &cfg).unwrap();
            let expected: Vec<usize> = (0..)
                .map(|k| (17.0 + k as f64 * period).round() as usize)
                .take_while(|&f| f < 3000)
                .collect();
            assert_eq!(beats, expected, "{bpm} BPM");
        }
    }

    #[test]
    fn strong_beats_win_over_weaker_off_beats() {
        // Quarter notes at 0.9, eighths between them at 0.3: the quarter-note level wins,
        // neither double tempo nor the off-beat.
        let frames = 2000;
        let mut act = pulses(frames, 50.0, 10.0, 0.9, 0.01);
        for (k, v) in pulses(frames, 50.0, 35.0, 0.3, 0.0).iter().enumerate() {
            act[k] = act[k].max(*v);
        }
        let beats = decode(&act, &DbnConfig::new(100.0)).unwrap();
        assert_eq!(beats.len(), 40);
        assert!(beats.iter().all(|&b| (b + 40) % 50 == 0), "{beats:?}");
    }

    #[test]
    fn a_tempo_change_is_followed() {
        let mut act = pulses(1500, 50.0, 0.0, 0.9, 0.01);
        act.extend(pulses(1500, 40.0, 0.0, 0.9, 0.01));
        let beats = decode(&act, &DbnConfig::new(100.0)).unwrap();
        let late: Vec<usize> = beats.iter().copied().filter(|&b| b > 1700).collect();
        assert!(late.windows(2).all(|w| w[1] - w[0] == 40), "{late:?}");
        let early: Vec<usize> = beats.iter().copied().filter(|&b| b < 1400).collect();
        assert!(early.windows(2).all(|w| w[1] - w[0] == 50), "{early:?}");
    }

    #[test]
    fn silence_and_nonsense_give_no_beats_and_no_panic() {
        let cfg = DbnConfig::new(100.0);
        assert!(decode(&[], &cfg).unwrap().is_empty());
        assert!(decode(&[0.0; 500], &cfg).unwrap().is_empty());
        assert!(decode(&[f32::NAN; 500], &cfg).unwrap().is_empty());
        let mut wild = pulses(800, 50.0, 0.0, 0.9, 0.01);
        wild[100] = f32::INFINITY;
        wild[200] = f32::NAN;
        wild[300] = -5.0;
        assert!(!decode(&wild, &cfg).unwrap().is_empty());
        let bad = DbnConfig {
            min_bpm: 10.0,
            max_bpm: 400.0,
            ..cfg
        };
        assert!(decode(&[0.5; 100], &bad).is_err());
        assert_eq!(envelope_activation(&[]), Vec::<f32>::new());
        assert_eq!(envelope_activation(&[0.0, 0.0]), vec![0.0, 0.0]);
    }
}
