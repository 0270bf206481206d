//! Resampling a motion to another frame rate with cubic (Catmull-Rom) interpolation.
//!
//! Output frame `k` is at `k / fps` seconds; frames run while that time is within the input's
//! span `(T − 1) / fps_in`, so 2752 frames at 120 fps become `floor(2751 · 24 / 120) + 1 = 551`
//! frames at 24 fps (the paper's rate). Each coordinate is interpolated with the uniform
//! Catmull-Rom cubic (a cubic Hermite spline whose tangents are central differences; it passes
//! through every input sample, is C¹, and needs only the four surrounding samples). At the ends
//! the missing neighbour is reflected (`p₋₁ = 2p₀ − p₁`), so a linear motion stays linear.
//!
//! ```
//! use choreo_motion::{Fps, Motion, Skeleton, resample::resample};
//! let sk = Skeleton::h36m();
//! let positions = vec![[0.0f32; 3]; 17 * 121];
//! let m = Motion::new(Fps::new(120.0).unwrap(), sk, positions).unwrap();
//! assert_eq!(resample(&m, Fps::new(24.0).unwrap()).num_frames(), 25);
//! ```

use crate::{Fps, Motion};

/// Number of output frames at `fps_out` for `frames` input frames at `fps_in`.
pub fn resampled_len(frames: usize, fps_in: Fps, fps_out: Fps) -> usize {
    if frames == 0 {
        return 0;
    }
    let span = (frames - 1) as f64 / fps_in.get();
    // A hair of tolerance so exact multiples (e.g. 120 -> 24 fps over 121 frames) are kept.
    (span * fps_out.get() + 1e-9).floor() as usize + 1
}

/// Resamples every joint coordinate to `fps` (see the module docs).
pub fn resample(motion: &Motion, fps: Fps) -> Motion {
    let (t_in, j_count) = (motion.num_frames(), motion.num_joints());
    let t_out = resampled_len(t_in, motion.fps(), fps);
    let src = motion.positions();
    let at = |t: isize, j: usize| -> [f64; 3] {
        // Reflect beyond the ends: p(-1) = 2 p(0) - p(1), p(T) = 2 p(T-1) - p(T-2).
        let last = t_in as isize - 1;
        let get = |t: isize| src[t.clamp(0, last) as usize * j_count + j].map(f64::from);
        if t < 0 && t_in > 1 {
            let (a, b) = (get(0), get(1));
            [2.0 * a[0] - b[0], 2.0 * a[1] - b[1], 2.0 * a[2] - b[2]]
        } else if t > last && t_in > 1 {
            let (a, b) = (get(last), get(last - 1));
            [2.0 * a[0] - b[0], 2.0 * a[1] - b[1], 2.0 * a[2] - b[2]]
        } else {
            get(t)
        }
    };
    let ratio = motion.fps().get() / fps.get();
    let mut out = Vec::with_capacity(t_out * j_count);
    for k in 0..t_out {
        let x = k as f64 * ratio;
        let i = x.floor() as isize;
        let u = x - i as f64;
        // Catmull-Rom basis weights for p(i-1), p(i), p(i+1), p(i+2).
        let (u2, u3) = (u * u, u * u * u);
        let w = [
            0.5 * (-u3 + 2.0 * u2 - u),
            0.5 * (3.0 * u3 - 5.0 * u2 + 2.0),
            0.5 * (-3.0 * u3 + 4.0 * u2 + u),
            0.5 * (u3 - u2),
        ];
        for j in 0..j_count {
            let mut p = [0.0f64; 3];
            for (o, wk) in w.iter().enumerate() {
                let q = at(i - 1 + o as isize, j);
                for c in 0..3 {
                    p[c] += wk * q[c];
                }
            }
            out.push(p.map(|v| v as f32));
        }
    }
    let skeleton = motion.skeleton().clone();
    // Weights sum to 1 and inputs are finite, so the result is valid.
    Motion::new(fps, skeleton, out).unwrap_or_else(|_| motion.clone())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Joint, Skeleton};

    fn one_joint(values: &[f32], fps: f64) -> Motion {
        let sk = Skeleton::new(vec![Joint {
            name: "a".into(),
            parent: None,
            offset: [0.0; 3],
        }])
        .unwrap();
        Motion::new(
            Fps::new(fps).unwrap(),
            sk,
            values.iter().map(|&v| [v, 2.0 * v, 0.0]).collect(),
        )
        .unwrap()
    }

    #[test]
    fn frame_counts_match_the_cmu_example() {
        let f = |x| Fps::new(x).unwrap();
        assert_eq!(resampled_len(2752, f(120.0), f(24.0)), 551);
        assert_eq!(resampled_len(121, f(120.0), f(24.0)), 25);
        assert_eq!(resampled_len(1, f(120.0), f(24.0)), 1);
        assert_eq!(resampled_len(10, f(24.0), f(24.0)), 10);
    }

    #[test]
    fn passes_through_samples_and_keeps_lines_and_cubics_close() {
        // Downsampling by an integer keeps the samples exactly.
        let v: Vec<f32> = (0..13).map(|t| ((t * 37) % 11) as f32).collect();
        let r = resample(&one_joint(&v, 60.0), Fps::new(20.0).unwrap());
        for (k, p) in r.positions().iter().enumerate() {
            assert!((p[0] - v[3 * k]).abs() < 1e-5);
        }
        // A line stays a line, also at the ends.
        let line: Vec<f32> = (0..10).map(|t| 0.5 * t as f32).collect();
        let r = resample(&one_joint(&line, 10.0), Fps::new(33.0).unwrap());
        for (k, p) in r.positions().iter().enumerate() {
            let want = 0.5 * (k as f64 * 10.0 / 33.0);
            assert!(
                (f64::from(p[0]) - want).abs() < 1e-5,
                "{k}: {} vs {want}",
                p[0]
            );
            assert!((f64::from(p[1]) - 2.0 * want).abs() < 1e-5);
        }
        // A smooth curve upsampled lies close to the truth between samples.
        let s: Vec<f32> = (0..40).map(|t| (t as f32 * 0.2).sin()).collect();
        let r = resample(&one_joint(&s, 10.0), Fps::new(40.0).unwrap());
        for (k, p) in r.positions().iter().enumerate() {
            let want = (k as f32 * 0.25 * 0.2).sin();
            // The reflected end neighbours assume no curvature, so the ends are looser.
            let tol = if (4..r.num_frames() - 4).contains(&k) {
                2e-3
            } else {
                1e-2
            };
            assert!((p[0] - want).abs() < tol, "{k}: {} vs {want}", p[0]);
        }
    }
}
