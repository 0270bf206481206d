//! Beat Align Score, the two published variants, named apart.
//!
//! Both find motion beats as local minima of joint speed and score them against music beats
//! with a Gaussian of the frame distance; they differ in direction, smoothing and extrema order.
//! Reference frame rate 60 fps (AIST++); lengths stated in frames at 60 fps are scaled to the
//! motion's rate (`frames × fps / 60`).
//!
//! **FACT / AIST++** (Li et al. 2021, "AI Choreographer", `aist_plusplus` `calc_beat_align`):
//! envelope(t) = Σ_j ‖x_j(t) − x_j(t−1)‖ (envelope(0) = 0), motion beats =
//! `argrelextrema(envelope, np.less, order=10@60fps)`, and
//! BAS = (1/|B_motion|) Σ_{m ∈ B_motion} exp(−min_b (m − b)² / (2σ²)), σ = 3 frames @ 60 fps,
//! i.e. every *motion* beat is scored against its nearest music beat (0 when there is no
//! motion beat).
//!
//! **Bailando** (Li et al. 2022, `utils/metrics_new.py` `calc_db`/`BA`): speed(t) = mean_j
//! ‖x_j(t+1) − x_j(t)‖, smoothed with `gaussian_filter(speed, 5@60fps)`, motion beats =
//! `argrelextrema(speed, np.less)` (order 1), and
//! BAS = (1/|B_music|) Σ_{b ∈ B_music} exp(−min_m (m − b)² / (2σ²)), σ = 3 frames @ 60 fps,
//! i.e. every *music* beat is scored against its nearest motion beat.
//!
//! Music beats are given in seconds and placed on the motion's frame grid by rounding
//! (`round(t · fps)`); beats outside the motion are dropped. Speed, smoothing and minima come
//! from [`choreo_motion::signal`] (SciPy's `gaussian_filter1d` and `argrelextrema` rules). The
//! oracle is `tools/oracles/eval_bas.py` (numpy + scipy, the reference formulas verbatim).

use choreo_motion::Motion;
use choreo_motion::signal::{
    GaussianKernel, MinimumRule, Precision, Reduce, gaussian_smooth, joint_speed, local_minima,
    scale_frames,
};

use crate::EvalError;
use crate::joint_angles::check_h36m;

/// The frame rate (AIST++'s 60 fps) at which the references state their lengths in frames.
pub const REF_FPS: f64 = 60.0;

/// σ of the alignment Gaussian in both variants: 3 frames at [`REF_FPS`] (0.05 s).
pub const SIGMA_FRAMES_AT_REF: f64 = 3.0;

/// FACT's `argrelextrema` order: 10 frames at [`REF_FPS`] (1/6 s).
pub const FACT_ORDER_AT_REF: f64 = 10.0;

/// Bailando's `scipy.ndimage.gaussian_filter(speed, sigma)`: SciPy's default truncate 4.0
/// (radius `int(4σ + 0.5)`) and `reflect` edges, so that the beats equal the oracle's.
const BAILANDO_SMOOTHING: GaussianKernel = GaussianKernel::Scipy { truncate: 4.0 };

/// Joint speeds sum their squares in `f32`, the precision the BAS values were first reported
/// and checked against the oracle with; [`Precision::F64`] can break near-ties differently.
const SPEED_PRECISION: Precision = Precision::F32;

/// Music beat times (seconds) as frame indices of a `frames`-long motion at `fps`.
pub fn music_beat_frames(beat_times: &[f64], fps: f64, frames: usize) -> Vec<usize> {
    beat_times
        .iter()
        .filter(|t| t.is_finite() && **t >= 0.0)
        .map(|t| (t * fps).round() as usize)
        .filter(|&f| f < frames)
        .collect()
}

/// FACT/AIST++ motion beats: strict local minima (order 10 frames @ 60 fps) of the summed
/// joint speed envelope, as frame indices.
pub fn fact_motion_beats(motion: &Motion) -> Result<Vec<usize>, EvalError> {
    check_h36m(motion, "BAS (FACT)", 1)?;
    // envelope(0) = 0: the reference pads the velocity with a zero first frame.
    let envelope: Vec<f64> = std::iter::once(0.0)
        .chain(joint_speed(motion, Reduce::Sum, SPEED_PRECISION))
        .collect();
    Ok(local_minima(
        &envelope,
        MinimumRule::Strict {
            order: fact_order(motion.fps().get()),
        },
    ))
}

/// Bailando motion beats: strict local minima of the mean joint speed smoothed with a Gaussian
/// of σ = 5 frames @ 60 fps.
pub fn bailando_motion_beats(motion: &Motion) -> Result<Vec<usize>, EvalError> {
    check_h36m(motion, "BAS (Bailando)", 2)?;
    let speed = joint_speed(motion, Reduce::Mean, SPEED_PRECISION);
    let sigma = scale_frames(5.0, REF_FPS, motion.fps().get());
    let smooth = gaussian_smooth(&speed, sigma, BAILANDO_SMOOTHING);
    Ok(local_minima(&smooth, MinimumRule::Strict { order: 1 }))
}

/// FACT's minimum order ([`FACT_ORDER_AT_REF`]) in frames at `fps`, rounded, at least 1.
pub fn fact_order(fps: f64) -> usize {
    scale_frames(FACT_ORDER_AT_REF, REF_FPS, fps)
        .round()
        .max(1.0) as usize
}

/// Mean over `from` of exp(−d²/(2σ²)), d = distance (frames) to the nearest beat of `to`;
/// 0 when either list is empty. The BAS formula of both variants, which differ only in
/// which beats are `from`.
pub fn gaussian_alignment(from: &[usize], to: &[usize], sigma: f64) -> f64 {
    if from.is_empty() || to.is_empty() {
        return 0.0;
    }
    let total: f64 = from
        .iter()
        .map(|&a| {
            let d = to
                .iter()
                .map(|&b| (a as f64 - b as f64).abs())
                .fold(f64::INFINITY, f64::min);
            (-d * d / (2.0 * sigma * sigma)).exp()
        })
        .sum();
    total / from.len() as f64
}

/// The FACT direction: every motion beat (frame index of a `frames`-long motion at `fps`)
/// against its nearest music beat (seconds), σ = [`SIGMA_FRAMES_AT_REF`] scaled to `fps`.
pub fn fact_score(motion_beats: &[usize], music_beats: &[f64], fps: f64, frames: usize) -> f64 {
    let music_b = music_beat_frames(music_beats, fps, frames);
    gaussian_alignment(
        motion_beats,
        &music_b,
        scale_frames(SIGMA_FRAMES_AT_REF, REF_FPS, fps),
    )
}

/// The Bailando direction: every music beat (seconds) against its nearest motion beat (frame
/// index of a `frames`-long motion at `fps`), σ = [`SIGMA_FRAMES_AT_REF`] scaled to `fps`.
pub fn bailando_score(motion_beats: &[usize], music_beats: &[f64], fps: f64, frames: usize) -> f64 {
    let music_b = music_beat_frames(music_beats, fps, frames);
    gaussian_alignment(
        &music_b,
        motion_beats,
        scale_frames(SIGMA_FRAMES_AT_REF, REF_FPS, fps),
    )
}

/// Beat Align Score, FACT/AIST++ variant: every motion beat against its nearest music beat.
/// `music_beats` in seconds. 0 when the motion has no beat or the music none inside it.
pub fn bas_fact(motion: &Motion, music_beats: &[f64]) -> Result<f64, EvalError> {
    let motion_b = fact_motion_beats(motion)?;
    Ok(fact_score(
        &motion_b,
        music_beats,
        motion.fps().get(),
        motion.num_frames(),
    ))
}

/// Beat Align Score, Bailando variant: every music beat against its nearest motion beat.
/// `music_beats` in seconds. 0 when either side has no beat.
pub fn bas_bailando(motion: &Motion, music_beats: &[f64]) -> Result<f64, EvalError> {
    let motion_b = bailando_motion_beats(motion)?;
    Ok(bailando_score(
        &motion_b,
        music_beats,
        motion.fps().get(),
        motion.num_frames(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{motion_from, rest_pose};
    use glam::DVec3;

    /// A body bobbing up and down, stopping (speed 0) at every `period / 2` frames from `phase`.
    fn bobbing(frames: usize, period: f64, phase: f64) -> Motion {
        let p = rest_pose();
        let f: Vec<_> = (0..frames)
            .map(|t| {
                let y = 0.1 * (2.0 * std::f64::consts::PI * (t as f64 - phase) / period).cos();
                p.map(|v| v + DVec3::new(0.0, y, 0.0))
            })
            .collect();
        motion_from(&f, 24.0)
    }

    #[test]
    fn aligned_motion_scores_high_and_shifted_lower() {
        // Music beats every 12 frames (0.5 s at 24 fps); the body stops on each beat.
        let beats: Vec<f64> = (1..20).map(|k| k as f64 * 0.5).collect();
        // Stops a quarter frame before each beat, so that the frame-difference speed has a
        // strict minimum (an exactly symmetric stop ties two frames, which neither
        // reference counts as a minimum).
        let aligned = bobbing(240, 24.0, -0.25);
        let shifted = bobbing(240, 24.0, 3.0 - 0.25);
        for f in [bas_fact, bas_bailando] {
            let a = f(&aligned, &beats).unwrap();
            let s = f(&shifted, &beats).unwrap();
            assert!(a > 0.6, "aligned {a}");
            assert!(s < a - 0.3, "shifted {s} vs aligned {a}");
        }
    }

    #[test]
    fn no_beats_scores_zero_and_beats_are_clipped() {
        let frozen = motion_from(&vec![rest_pose(); 50], 24.0);
        assert_eq!(bas_fact(&frozen, &[0.5, 1.0]).unwrap(), 0.0);
        assert_eq!(bas_bailando(&frozen, &[0.5, 1.0]).unwrap(), 0.0);
        assert_eq!(
            music_beat_frames(&[0.5, 99.0, -1.0, f64::NAN], 24.0, 50),
            vec![12]
        );
    }
}
