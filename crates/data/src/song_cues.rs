//! Cues the dance reads from the song, shared by the move choice ([`crate::choreograph`]) and
//! the expression pass ([`crate::expression`]): the half-beat grid and the loudness rank; and
//! the one the network can be given to hear it too ([`song_level`]).

use choreo_motion::signal::{GaussianKernel, gaussian_smooth};

/// The song's beats extended to cover `[0, duration]` and subdivided into half beats.
///
/// `beats` are seconds; unsorted, duplicate or non-finite values are cleaned. Errors with fewer
/// than two distinct beats.
pub fn half_beat_grid(beats: &[f64], duration: f64) -> Result<Vec<f64>, String> {
    let mut b: Vec<f64> = beats.iter().copied().filter(|t| t.is_finite()).collect();
    b.sort_by(f64::total_cmp);
    b.dedup_by(|x, y| (*x - *y).abs() < 1e-3);
    if b.len() < 2 {
        return Err(format!("needs at least two beats, found {}", b.len()));
    }
    let mut gaps: Vec<f64> = b.windows(2).map(|w| w[1] - w[0]).collect();
    gaps.sort_by(f64::total_cmp);
    let step = gaps[gaps.len() / 2];
    let mut full = Vec::new();
    let mut t = b[0];
    while t > 0.0 {
        t -= step;
        full.push(t);
    }
    full.reverse();
    full.extend_from_slice(&b);
    let mut t = b[b.len() - 1];
    while t < duration {
        t += step;
        full.push(t);
    }
    let mut grid = Vec::with_capacity(2 * full.len());
    for w in full.windows(2) {
        grid.push(w[0]);
        grid.push(0.5 * (w[0] + w[1]));
    }
    grid.extend(full.last());
    Ok(grid)
}

/// Rank in `[0, 1]` of each frame's loudness within the song after Gaussian smoothing with
/// standard deviation `sigma_frames` (0 quietest, 1 loudest; ties by frame order).
pub fn loudness_rank(loudness: &[f64], sigma_frames: f64) -> Vec<f64> {
    let smooth = gaussian_smooth(
        loudness,
        sigma_frames,
        GaussianKernel::Scipy { truncate: 4.0 },
    );
    let mut order: Vec<usize> = (0..smooth.len()).collect();
    order.sort_by(|&a, &b| smooth[a].total_cmp(&smooth[b]).then(a.cmp(&b)));
    let top = (smooth.len().max(2) - 1) as f64;
    let mut rank = vec![0.0; smooth.len()];
    for (r, &frame) in order.iter().enumerate() {
        rank[frame] = r as f64 / top;
    }
    rank
}

/// Smoothing (s) of [`song_level`]: the move choice's ([`crate::choreograph::ChoreoParams`]).
pub const LEVEL_SMOOTH_SECONDS: f64 = 0.5;

/// The song-level loudness of each frame, as a model input: the rank of MFCC 0 (smoothed over
/// [`LEVEL_SMOOTH_SECONDS`]) within the whole song, centred and scaled to unit variance
/// (`(rank - 0.5) * sqrt(12)`, so within `[-sqrt(3), sqrt(3)]`). The corpus sizes each move by
/// this rank, which 20 s of past music cannot tell (is this the loud part of the song?); a
/// network that hears it can size its moves the same way. `mfcc` must be the whole song.
pub fn song_level(mfcc: &[[f32; 26]], fps: f64) -> Vec<f32> {
    let loudness: Vec<f64> = mfcc.iter().map(|m| f64::from(m[0])).collect();
    loudness_rank(&loudness, LEVEL_SMOOTH_SECONDS * fps)
        .into_iter()
        .map(|r| ((r - 0.5) * 12f64.sqrt()) as f32)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_covers_the_song_in_half_beats() {
        let g = half_beat_grid(&[1.0, 1.5, 2.0, f64::NAN, 1.5], 3.0).unwrap();
        assert!(g[0] <= 0.0 && *g.last().unwrap() >= 3.0);
        assert!(g.windows(2).all(|w| (w[1] - w[0] - 0.25).abs() < 1e-9));
        assert!(g.iter().any(|&t| (t - 1.0).abs() < 1e-9));
        assert!(half_beat_grid(&[1.0], 3.0).is_err());
    }

    #[test]
    fn loudness_rank_orders_frames_by_smoothed_loudness() {
        let loudness: Vec<f64> = (0..48)
            .map(|t| if t < 24 { -30.0 } else { -10.0 })
            .collect();
        let rank = loudness_rank(&loudness, 2.0);
        assert_eq!(rank.len(), 48);
        assert!(rank.iter().all(|r| (0.0..=1.0).contains(r)));
        assert!(rank[..12].iter().all(|&r| r < 0.5) && rank[36..].iter().all(|&r| r > 0.5));
        assert_eq!(rank.iter().copied().fold(f64::MIN, f64::max), 1.0);
        assert!(loudness_rank(&[], 2.0).is_empty());
        assert_eq!(loudness_rank(&[-20.0], 2.0), [0.0]);
    }

    #[test]
    fn song_level_is_centred_and_follows_the_whole_songs_loudness() {
        // A quiet first half and a loud second half: the level rises across the song, spans
        // the unit-variance range and averages zero.
        let mfcc: Vec<[f32; 26]> = (0..240)
            .map(|t| {
                let mut m = [0f32; 26];
                m[0] = if t < 120 { -300.0 } else { -100.0 } + (t % 7) as f32;
                m
            })
            .collect();
        let level = song_level(&mfcc, 24.0);
        assert_eq!(level.len(), 240);
        let mean = level.iter().sum::<f32>() / 240.0;
        let var = level.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / 240.0;
        assert!(
            mean.abs() < 1e-3 && (var - 1.0).abs() < 0.02,
            "{mean} {var}"
        );
        assert!(level[..100].iter().all(|&v| v < 0.0) && level[140..].iter().all(|&v| v > 0.0));
        let bound = 3f32.sqrt() + 1e-6;
        assert!(level.iter().all(|v| v.abs() <= bound));
        assert!(song_level(&[], 24.0).is_empty());
    }
}
