//! Beat-synchronous retiming of a finished dance: the motion beats of a generated dance are
//! pulled onto the nearest music beats by a piecewise-linear time warp, the corpus's own
//! technique (Kim et al. 2003, see [`crate::warp`]) applied after sampling.
//!
//! A sampled dance keeps its own rhythm once it has one: the model continues the tempo and
//! phase of the frames it already produced, so a dance can move in time with the music's tempo
//! yet land its accents between the beats. Retiming shifts each motion beat by at most half a
//! beat period onto a music beat; the pieces in between play up to [`RetimeParams::limits`]
//! faster or slower, and a beat that cannot move within those limits stays where it is. The
//! warp is smooth (monotone cubic through the anchors), so the playback speed never jumps.
//! The dance keeps its length: the first and last frame do not move.

use choreo_motion::Motion;

use crate::DataError;
use crate::speed_minima::{BeatParams, motion_beats};
use crate::warp::{WarpLimits, sample_at, warp_factors};

/// Settings of [`beat_sync`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RetimeParams {
    /// Motion-beat detection (the corpus builder's defaults).
    pub beats: BeatParams,
    /// Allowed speed change of each piece between two anchored beats (0.5x to 2x by default,
    /// the corpus builder's limits, so a retimed move is never warped more than the training
    /// dances were).
    pub limits: WarpLimits,
    /// Largest shift of a motion beat, as a fraction of the local music-beat period (0.5: any
    /// motion beat can reach its nearest music beat).
    pub max_shift: f64,
}

impl Default for RetimeParams {
    fn default() -> Self {
        Self {
            beats: BeatParams::default(),
            limits: WarpLimits { min: 0.5, max: 2.0 },
            max_shift: 0.5,
        }
    }
}

/// What [`beat_sync`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct Retiming {
    /// Motion beats found in the dance.
    pub motion_beats: usize,
    /// Of those, how many now sit on a music beat.
    pub anchored: usize,
    /// Mean absolute shift of the anchored beats (seconds).
    pub mean_shift_s: f64,
    /// Knots of the warp: source times (seconds) of the input dance ...
    pub src_knots: Vec<f64>,
    /// ... and the output times they are shown at.
    pub out_knots: Vec<f64>,
}

/// Retimes `motion` so its motion beats land on `music_beats` (seconds, ascending).
///
/// Greedy in time order: each motion beat is paired with its nearest music beat when that is
/// within `max_shift` of the local beat period, later than the previous anchor's music beat, and
/// the piece since the previous anchor (and to the end) stays within `limits`. Returns the
/// retimed dance (same frame count and rate) and a summary. Without music beats or motion beats
/// the dance is returned unchanged.
pub fn beat_sync(
    motion: &Motion,
    music_beats: &[f64],
    params: &RetimeParams,
) -> Result<(Motion, Retiming), DataError> {
    if let Some(b) = music_beats.iter().find(|b| !b.is_finite()) {
        return Err(DataError::Retime(format!(
            "music beat time {b} is not finite"
        )));
    }
    let fps = motion.fps().get();
    let frames = motion.num_frames();
    let end = frames.saturating_sub(1) as f64 / fps;
    let beats: Vec<f64> = motion_beats(motion, &params.beats)
        .into_iter()
        .map(|f| f as f64 / fps)
        .collect();
    let mut music: Vec<f64> = music_beats
        .iter()
        .copied()
        .filter(|&b| b > 0.0 && b < end)
        .collect();
    music.sort_by(f64::total_cmp);
    music.dedup();

    let mut src = vec![0.0];
    let mut out = vec![0.0];
    let mut shifts = Vec::new();
    for &m in &beats {
        let Some(j) = nearest(&music, m) else { break };
        let b = music[j];
        let period = local_period(&music, j);
        let (last_src, last_out) = (src[src.len() - 1], out[out.len() - 1]);
        if (b - m).abs() > params.max_shift * period || b <= last_out || m <= last_src {
            continue;
        }
        // The piece into this anchor and the piece from it to the (fixed) end must both stay
        // within the limits, so that a later beat can always be left unanchored.
        let into = warp_factors(&[last_src, m], &[last_out, b])[0];
        let rest = warp_factors(&[m, end], &[b, end]);
        if params.limits.contains(into) && rest.first().is_none_or(|&f| params.limits.contains(f)) {
            src.push(m);
            out.push(b);
            shifts.push((b - m).abs());
        }
    }
    src.push(end);
    out.push(end);
    let anchored = shifts.len();
    let mean_shift_s = if anchored == 0 {
        0.0
    } else {
        shifts.iter().sum::<f64>() / anchored as f64
    };
    let info = Retiming {
        motion_beats: beats.len(),
        anchored,
        mean_shift_s,
        src_knots: src,
        out_knots: out,
    };
    if anchored == 0 {
        return Ok((motion.clone(), info));
    }
    let warp = SmoothWarp::new(&info.out_knots, &info.src_knots);
    let mut positions = Vec::with_capacity(frames * motion.num_joints());
    for f in 0..frames {
        sample_at(motion, warp.at(f as f64 / fps), &mut positions);
    }
    let (fps_v, skeleton, _) = motion.clone().into_parts();
    Ok((Motion::new(fps_v, skeleton, positions)?, info))
}

/// A monotone C¹ map through the knots (Fritsch-Carlson PCHIP). The playback speed changes
/// smoothly across a knot: with the piecewise-linear map of [`crate::warp`] a move slowed before
/// an anchored beat and sped up after it would have its slowest instant, the motion beat,
/// dragged off the knot into the slowed piece.
struct SmoothWarp<'a> {
    x: &'a [f64],
    y: &'a [f64],
    slope: Vec<f64>,
}

impl<'a> SmoothWarp<'a> {
    /// Knots `(x[i], y[i])`, both strictly increasing.
    fn new(x: &'a [f64], y: &'a [f64]) -> Self {
        let n = x.len();
        let secant: Vec<f64> = (1..n)
            .map(|i| (y[i] - y[i - 1]) / (x[i] - x[i - 1]))
            .collect();
        let mut slope = vec![0.0; n];
        for i in 0..n {
            slope[i] = match (i.checked_sub(1).map(|j| secant[j]), secant.get(i)) {
                (Some(a), Some(&b)) => {
                    // Weighted harmonic mean of the neighbouring secants (all positive here).
                    let (h0, h1) = (x[i] - x[i - 1], x[i + 1] - x[i]);
                    let (w0, w1) = (2.0 * h1 + h0, h1 + 2.0 * h0);
                    (w0 + w1) / (w0 / a + w1 / b)
                }
                (Some(a), None) | (None, Some(&a)) => a,
                (None, None) => 1.0,
            };
        }
        Self { x, y, slope }
    }

    /// The map at `t`, clamped to the knots' range.
    fn at(&self, t: f64) -> f64 {
        let (x, y) = (self.x, self.y);
        let n = x.len();
        if n < 2 || t <= x[0] {
            return y.first().copied().unwrap_or(0.0);
        }
        if t >= x[n - 1] {
            return y[n - 1];
        }
        let i = x.partition_point(|&v| v <= t) - 1;
        let h = x[i + 1] - x[i];
        let u = (t - x[i]) / h;
        let (h00, h10) = (
            2.0 * u.powi(3) - 3.0 * u * u + 1.0,
            u.powi(3) - 2.0 * u * u + u,
        );
        let (h01, h11) = (-2.0 * u.powi(3) + 3.0 * u * u, u.powi(3) - u * u);
        h00 * y[i] + h10 * h * self.slope[i] + h01 * y[i + 1] + h11 * h * self.slope[i + 1]
    }
}

/// Index of the music beat nearest to `t`.
fn nearest(music: &[f64], t: f64) -> Option<usize> {
    let i = music.partition_point(|&b| b < t);
    match (i.checked_sub(1), music.get(i)) {
        (Some(a), Some(&b)) if t - music[a] <= b - t => Some(a),
        (_, Some(_)) => Some(i),
        (Some(a), None) => Some(a),
        (None, None) => None,
    }
}

/// The beat period around music beat `j` (mean of its neighbouring intervals; 0.5 s when the
/// song has a single beat).
fn local_period(music: &[f64], j: usize) -> f64 {
    let before = j.checked_sub(1).map(|i| music[j] - music[i]);
    let after = music.get(j + 1).map(|b| b - music[j]);
    match (before, after) {
        (Some(a), Some(b)) => 0.5 * (a + b),
        (Some(a), None) | (None, Some(a)) => a,
        (None, None) => 0.5,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::swing;

    #[test]
    fn off_beat_accents_move_onto_the_beats() {
        // A swing with a motion beat every 0.5 s, starting off the beat grid.
        let dance = swing(24.0, 12.0, 1.0);
        let params = RetimeParams::default();
        let before: Vec<f64> = motion_beats(&dance, &params.beats)
            .into_iter()
            .map(|f| f as f64 / 24.0)
            .collect();
        assert!(before.len() >= 10, "{before:?}");
        // Music beats 0.2 s after each motion beat (less than half the period).
        let music: Vec<f64> = before.iter().map(|b| b + 0.2).collect();
        let (retimed, info) = beat_sync(&dance, &music, &params).unwrap();
        assert_eq!(retimed.num_frames(), dance.num_frames());
        assert!(info.anchored >= before.len() - 2, "{info:?}");
        let after: Vec<f64> = motion_beats(&retimed, &params.beats)
            .into_iter()
            .map(|f| f as f64 / 24.0)
            .collect();
        // Every retimed motion beat away from the ends is within a frame of a music beat.
        let err = |t: f64| {
            music
                .iter()
                .map(|b| (b - t).abs())
                .fold(f64::INFINITY, f64::min)
        };
        let inner: Vec<f64> = after
            .iter()
            .copied()
            .filter(|&t| t > 1.0 && t < 10.0)
            .collect();
        assert!(!inner.is_empty());
        for t in inner {
            assert!(
                err(t) <= 1.5 / 24.0,
                "motion beat at {t} s is {} s off",
                err(t)
            );
        }
        // Before, they were 0.2 s off.
        assert!(
            before
                .iter()
                .filter(|&&t| t > 1.0 && t < 10.0)
                .all(|&t| err(t) > 0.15)
        );
    }

    #[test]
    fn no_music_beats_leave_the_dance_alone() {
        let dance = swing(24.0, 4.0, 0.5);
        let (retimed, info) = beat_sync(&dance, &[], &RetimeParams::default()).unwrap();
        assert_eq!(info.anchored, 0);
        assert_eq!(retimed.positions(), dance.positions());
    }

    #[test]
    fn non_finite_beats_are_an_error() {
        let dance = swing(24.0, 2.0, 0.5);
        assert!(beat_sync(&dance, &[f64::NAN], &RetimeParams::default()).is_err());
    }
}
