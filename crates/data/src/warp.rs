//! Time-warping a move so its motion beats land on music beats (Kim et al. 2003, §4).
//!
//! A warp is a piecewise-linear, strictly increasing map from output time to source time whose
//! knots pair each motion beat of the move with a music beat. Between knots the move plays at a
//! constant speed; the *warp factor* of a piece is output duration / source duration (2.0 = the
//! move plays at half speed). [`WarpLimits`] bound it so moves stay natural.

use choreo_motion::Motion;

/// Allowed range of warp factors (output duration / source duration).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WarpLimits {
    /// Fastest allowed playback: 0.5 plays a move at double speed (default).
    pub min: f64,
    /// Slowest allowed playback: 2.0 plays a move at half speed (default).
    pub max: f64,
}

impl Default for WarpLimits {
    fn default() -> Self {
        Self { min: 0.5, max: 2.0 }
    }
}

impl WarpLimits {
    pub fn contains(&self, factor: f64) -> bool {
        factor >= self.min && factor <= self.max
    }
}

/// Warp factors of consecutive pieces: `(out[i+1]-out[i]) / (src[i+1]-src[i])`.
///
/// Both slices hold knot times in seconds and have the same length; a piece with a
/// non-increasing source time gets factor `f64::INFINITY`.
pub fn warp_factors(src_knots: &[f64], out_knots: &[f64]) -> Vec<f64> {
    src_knots
        .windows(2)
        .zip(out_knots.windows(2))
        .map(|(s, o)| {
            let ds = s[1] - s[0];
            if ds > 0.0 {
                (o[1] - o[0]) / ds
            } else {
                f64::INFINITY
            }
        })
        .collect()
}

/// Source time (seconds) at output time `t` under the knot map; clamps outside the knots.
pub fn source_time(src_knots: &[f64], out_knots: &[f64], t: f64) -> f64 {
    let n = src_knots.len().min(out_knots.len());
    if n == 0 {
        return 0.0;
    }
    if n == 1 || t <= out_knots[0] {
        return src_knots[0];
    }
    if t >= out_knots[n - 1] {
        return src_knots[n - 1];
    }
    // Knots are few (a move has 2-5), a linear scan is fastest.
    let i = (1..n).find(|&i| out_knots[i] >= t).unwrap_or(n - 1);
    let (o0, o1, s0, s1) = (
        out_knots[i - 1],
        out_knots[i],
        src_knots[i - 1],
        src_knots[i],
    );
    if o1 > o0 {
        s0 + (t - o0) / (o1 - o0) * (s1 - s0)
    } else {
        s1
    }
}

/// Joint positions of `motion` at source time `time` (seconds) by Catmull-Rom interpolation of
/// the neighbouring frames (the cubic used by `choreo_motion::resample`); clamps to the clip.
/// Writes `motion.num_joints()` positions into `out`.
pub fn sample_at(motion: &Motion, time: f64, out: &mut Vec<[f32; 3]>) {
    let frames = motion.num_frames();
    if frames == 0 {
        return;
    }
    let x = (time * motion.fps().get()).clamp(0.0, (frames - 1) as f64);
    let i = x.floor() as usize;
    let u = (x - i as f64) as f32;
    let at = |k: isize| motion.frame(k.clamp(0, frames as isize - 1) as usize);
    let (p1, p2) = (at(i as isize), at(i as isize + 1));
    // Beyond either end the clip is extended linearly (reflected differences), so the cubic
    // stays exact on linear motion up to the first and last frame.
    let ghost = |inner: &[[f32; 3]], edge: &[[f32; 3]]| -> Vec<[f32; 3]> {
        edge.iter()
            .zip(inner)
            .map(|(e, n)| [2.0 * e[0] - n[0], 2.0 * e[1] - n[1], 2.0 * e[2] - n[2]])
            .collect()
    };
    let p0: Vec<[f32; 3]> = if i == 0 {
        ghost(p2, p1)
    } else {
        at(i as isize - 1).to_vec()
    };
    let p3: Vec<[f32; 3]> = if i + 2 >= frames {
        ghost(p1, p2)
    } else {
        at(i as isize + 2).to_vec()
    };
    let (u2, u3) = (u * u, u * u * u);
    for j in 0..motion.num_joints() {
        let mut q = [0.0f32; 3];
        for (k, qk) in q.iter_mut().enumerate() {
            let (a, b, c, d) = (p0[j][k], p1[j][k], p2[j][k], p3[j][k]);
            *qk = 0.5
                * (2.0 * b
                    + (c - a) * u
                    + (2.0 * a - 5.0 * b + 4.0 * c - d) * u2
                    + (3.0 * b - a - 3.0 * c + d) * u3);
        }
        out.push(q);
    }
}

/// Renders the warped move on the output frame grid: output frames `first..last` (exclusive) at
/// `out_fps`, frame `f` showing the source at [`source_time`] of `f / out_fps`.
/// Returns `(last - first) * joints` positions, frame-major.
pub fn render(
    motion: &Motion,
    src_knots: &[f64],
    out_knots: &[f64],
    out_fps: f64,
    first: usize,
    last: usize,
) -> Vec<[f32; 3]> {
    let mut out = Vec::with_capacity(last.saturating_sub(first) * motion.num_joints());
    for f in first..last {
        let t = source_time(src_knots, out_knots, f as f64 / out_fps);
        sample_at(motion, t, &mut out);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use choreo_motion::{Fps, Skeleton};

    fn ramp(fps: f64, frames: usize) -> Motion {
        // Every joint at x = frame time: sampling returns the source time itself.
        let skeleton = Skeleton::h36m();
        let positions = (0..frames)
            .flat_map(|t| std::iter::repeat_n([(t as f64 / fps) as f32, 0.0, 0.0], 17))
            .collect();
        Motion::new(Fps::new(fps).unwrap(), skeleton, positions).unwrap()
    }

    #[test]
    fn factors_and_limits() {
        let f = warp_factors(&[0.0, 0.5, 1.5], &[10.0, 11.0, 11.5]);
        assert_eq!(f, vec![2.0, 0.5]);
        let limits = WarpLimits::default();
        assert!(f.iter().all(|&x| limits.contains(x)));
        assert!(!limits.contains(2.01) && !limits.contains(0.49));
        assert_eq!(warp_factors(&[1.0, 1.0], &[0.0, 1.0]), vec![f64::INFINITY]);
    }

    #[test]
    fn source_time_is_piecewise_linear_and_clamped() {
        let (s, o) = ([0.0, 0.5, 1.5], [10.0, 11.0, 11.5]);
        assert_eq!(source_time(&s, &o, 9.0), 0.0);
        assert!((source_time(&s, &o, 10.5) - 0.25).abs() < 1e-12);
        assert!((source_time(&s, &o, 11.25) - 1.0).abs() < 1e-12);
        assert_eq!(source_time(&s, &o, 99.0), 1.5);
        assert_eq!(source_time(&[], &[], 1.0), 0.0);
    }

    #[test]
    fn cubic_sampling_reproduces_linear_motion() {
        let m = ramp(60.0, 61);
        let mut out = Vec::new();
        for t in [0.0, 0.013, 0.5, 0.9871, 1.0, 2.0] {
            out.clear();
            sample_at(&m, t, &mut out);
            assert_eq!(out.len(), 17);
            assert!((f64::from(out[5][0]) - t.min(1.0)).abs() < 1e-5, "t={t}");
        }
    }

    #[test]
    fn render_maps_knots_exactly() {
        // Source beats at 0.2 s and 0.7 s land on output frames 24 and 48 (1 s and 2 s at 24 fps).
        let m = ramp(60.0, 120);
        let out = render(&m, &[0.2, 0.7], &[1.0, 2.0], 24.0, 24, 49);
        assert_eq!(out.len(), 25 * 17);
        assert!((out[0][0] - 0.2).abs() < 1e-5);
        assert!((out[24 * 17][0] - 0.7).abs() < 1e-5);
        assert!((out[12 * 17][0] - 0.45).abs() < 1e-5);
    }
}
