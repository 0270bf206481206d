//! A deterministic song-like signal for benchmarks and tests when no real song is at hand:
//! a decaying 60 Hz kick on every beat, a C major chord and a slow upward sweep, so it has
//! onsets, a clear tempo and tonal content.

use std::f64::consts::PI;

use crate::decode::Audio;

/// `secs` seconds of the test song at 44.1 kHz with a kick every `60 / bpm` seconds.
pub fn click_song(bpm: f64, secs: f64) -> Audio {
    let sr = 44_100.0;
    let n = (secs.max(0.0) * sr) as usize;
    let period = 60.0 / bpm;
    let samples = (0..n)
        .map(|i| {
            let t = i as f64 / sr;
            let ph = t % period;
            let kick = (-ph * 30.0).exp() * (2.0 * PI * 60.0 * ph).sin();
            let sweep = 0.1 * (2.0 * PI * (200.0 * t + 40.0 * t * t)).sin();
            let chord = 0.05
                * [261.6, 329.6, 392.0]
                    .iter()
                    .map(|f| (2.0 * PI * f * t).sin())
                    .sum::<f64>();
            (0.5 * kick + sweep + chord) as f32
        })
        .collect();
    Audio {
        samples,
        sample_rate: 44_100,
    }
}
