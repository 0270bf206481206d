//! Beats from a beat activation by a dynamic Bayesian network over tempo and beat phase,
//! decoded with Viterbi (Krebs, Böck & Widmer 2015, "An efficient state-space model for joint
//! tempo and meter tracking"; what madmom's `DBNBeatTrackingProcessor` does).
//!
//! A state is a beat interval `tau` (whole frames) and a position `phi < tau` inside the beat.
//! Each frame the position advances by one; at the end of a beat the next beat starts at
//! position 0 with an interval drawn near the old one (`exp(-lambda |tau / tau' - 1|)`), so
//! the tempo may drift and change but not jump. The first `tau / observation_lambda` positions
//! are the beat: they expect a high activation, every other position a low one. Every tempo
//! in the range is equally likely a priori, so nothing pulls the answer towards 120 BPM; which
//! pulse level wins is left to the activation (a learned one knows the beat from the
//! off-beat). Backpointers are kept only where a beat starts, one byte per interval and
//! frame: memory is `frames * intervals` bytes.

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
    let n_tau = hi - lo + 1;
    let frames = activation.len();
    if frames == 0 || activation.iter().all(|&a| a.is_nan() || a <= 0.0) {
        return Ok(Vec::new());
    }
    // log p(tau | tau'): row tau' (previous), entries for the reachable tau only.
    let lambda = cfg.transition_lambda;
    let prior_cost = |tau: usize| match cfg.tempo_prior {
        Some((centre, width)) => {
            let bpm = 60.0 * cfg.fps / tau as f64;
            0.5 * ((bpm / centre).log2() / width).powi(2)
        }
        None => 0.0,
    };
    let transitions: Vec<Vec<(usize, f64)>> = (0..n_tau)
        .map(|from| {
            let prev = (lo + from) as f64;
            let row: Vec<(usize, f64)> = (0..n_tau)
                .filter_map(|to| {
                    let change = ((lo + to) as f64 / prev - 1.0).abs();
                    (change <= MAX_RELATIVE_CHANGE).then_some((to, -lambda * change))
                })
                .collect();
            let norm = row.iter().map(|&(_, l)| l.exp()).sum::<f64>().ln();
            row.into_iter()
                .map(|(to, l)| (to, l - norm - prior_cost(lo + to)))
                .collect()
        })
        .collect();
    // Incoming edges per tau, so each new beat start takes one max over its sources: the
    // sources of one tau are a contiguous range of previous taus (those within
    // MAX_RELATIVE_CHANGE), stored as its first index and the costs in order.
    let mut incoming: Vec<(usize, Vec<f64>)> = vec![(usize::MAX, Vec::new()); n_tau];
    for (from, row) in transitions.iter().enumerate() {
        for &(to, l) in row {
            let (first, costs) = &mut incoming[to];
            if costs.is_empty() {
                *first = from;
            }
            debug_assert_eq!(*first + costs.len(), from, "sources are contiguous");
            costs.push(l);
        }
    }
    // Positions of each interval that are "the beat".
    let beat_len: Vec<usize> = (lo..=hi)
        .map(|tau| ((tau as f64 / cfg.observation_lambda).ceil() as usize).max(1))
        .collect();
    // Ring buffers: delta[t][pos] lives at ring[t][(offset[t] + pos) % tau].
    let n_states: usize = (lo..=hi).sum();
    let init = -(n_states as f64).ln();
    let mut ring: Vec<Vec<f64>> = (lo..=hi).map(|tau| vec![init; tau]).collect();
    let mut offset = vec![0usize; n_tau];
    let mut back = vec![0u8; frames * n_tau];
    let mut starts = vec![0f64; n_tau];
    let mut last = vec![0f64; n_tau];
    let obs_lambda = cfg.observation_lambda;
    for (t, &a) in activation.iter().enumerate() {
        let a = if a.is_finite() { f64::from(a) } else { 0.0 }.clamp(EPS, 1.0 - EPS);
        // Only the difference between beat and non-beat positions matters for the argmax.
        let boost = a.ln() - ((1.0 - a) / (obs_lambda - 1.0)).ln();
        if t > 0 {
            // Each interval's last position, read once per frame.
            for ((ring_t, l), &off) in ring.iter().zip(last.iter_mut()).zip(&offset) {
                *l = ring_t[wrap(off + ring_t.len() - 1, ring_t.len())];
            }
            for (to, (first, costs)) in incoming.iter().enumerate() {
                let (best, from) = best_source(&last[*first..*first + costs.len()], costs);
                starts[to] = best;
                back[t * n_tau + to] = (first + from) as u8;
            }
            // Advance every position by one: position 0 moves to the slot of the old last.
            for ((ring_t, off), &start) in ring.iter_mut().zip(&mut offset).zip(&starts) {
                *off = wrap(*off + ring_t.len() - 1, ring_t.len());
                ring_t[*off] = start;
            }
        }
        for ((ring_t, &off), &len) in ring.iter_mut().zip(&offset).zip(&beat_len) {
            // Positions 0..len, which wrap around the ring's end at most once.
            let head = len.min(ring_t.len() - off);
            for v in &mut ring_t[off..off + head] {
                *v += boost;
            }
            for v in &mut ring_t[..len - head] {
                *v += boost;
            }
        }
    }
    // Best final state, then walk back.
    let (mut i, mut pos) = (0usize, 0usize);
    let mut best = f64::NEG_INFINITY;
    for (k, ring_t) in ring.iter().enumerate() {
        let tau = lo + k;
        for p in 0..tau {
            let v = ring_t[(offset[k] + p) % tau];
            if v > best {
                (best, i, pos) = (v, k, p);
            }
        }
    }
    let mut in_beat = vec![false; frames];
    for t in (0..frames).rev() {
        in_beat[t] = pos < beat_len[i];
        if t == 0 {
            break;
        }
        if pos > 0 {
            pos -= 1;
        } else {
            i = usize::from(back[t * n_tau + i]);
            pos = lo + i - 1;
        }
    }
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
    Ok(beats)
}

/// `i % n` for `i < 2n`, without a division.
#[inline(always)]
fn wrap(i: usize, n: usize) -> usize {
    if i >= n { i - n } else { i }
}

avx2_dispatch! {
    /// The largest `last[j] + costs[j]` and the first `j` that reaches it (as a plain scan
    /// would pick), vectorised: the maximum first, in lanes, then its first position.
    fn best_source(last: &[f64], costs: &[f64]) -> (f64, usize) {
        let mut lanes = [f64::NEG_INFINITY; 4];
        let (lc, cc) = (last.chunks_exact(4), costs.chunks_exact(4));
        let mut best = lc
            .remainder()
            .iter()
            .zip(cc.remainder())
            .map(|(l, c)| l + c)
            .fold(f64::NEG_INFINITY, |m, v| if v > m { v } else { m });
        for (l, c) in lc.zip(cc) {
            for ((m, l), c) in lanes.iter_mut().zip(l).zip(c) {
                let v = l + c;
                *m = if v > *m { v } else { *m };
            }
        }
        for m in lanes {
            best = if m > best { m } else { best };
        }
        let from = last
            .iter()
            .zip(costs)
            .position(|(l, c)| l + c == best)
            .unwrap_or(0);
        (best, from)
    }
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
