//! Does a dance follow its music beyond the beat phase? Two scores, both meant to be read
//! against the shuffled-music control of the report (the same dances scored against another
//! window's music): a score that does not drop there measures the dance, not the music.
//!
//! **Energy following** ([`energy_following`]): Pearson r between the dance's energy and the
//! music's loudness over time, both as envelopes smoothed to phrase scale. r ≈ 1: the dance
//! moves more when the music is louder; r ≈ 0: no relation; r ≈ −1: the opposite.
//! - dance energy: mean joint speed, (1/J) Σ_j ‖x_j(t) − x_j(t−1)‖ · fps, in m/s
//!   ([`choreo_motion::signal::joint_speed`], [`Reduce::Mean`], [`Precision::F64`]); the step
//!   from frame t − 1 to frame t is paired with the loudness of frame t, so frame 0 only serves
//!   as the first step's start;
//! - music loudness: one dB-like value per motion frame, given by the caller. For corpus
//!   windows choreo uses MFCC coefficient 0: the orthonormal DCT-II's first coefficient of the
//!   128-band log-mel spectrum (dB), i.e. √128 × the mean log-mel power in dB, a loudness
//!   proxy; Pearson r ignores the scale and offset;
//! - smoothing: both envelopes by a Gaussian whose full width at half maximum is
//!   [`ENVELOPE_FWHM_SECONDS`] = 2 s, σ = 2 s / (2√(2 ln 2)) ≈ 0.849 s (20.4 frames at
//!   24 fps), SciPy's kernel (`scipy.ndimage.gaussian_filter1d(x, sigma, mode="reflect",
//!   truncate=4.0)`, [`GaussianKernel::Scipy`]). Why a Gaussian of 2 s FWHM: it keeps
//!   changes over phrases (amplitude response 0.87 at a 10 s period, 0.41 at 4 s) and removes
//!   the beat itself (below 10⁻³ at 1 s, the slowest common beat), which BAS and groove
//!   alignment already measure; unlike a 2 s moving average it has no side lobes that would
//!   invert beat-rate ripples, and the kernel is the one the BAS variants already use.
//! - edges and lengths: a loudness envelope longer or shorter than the motion is cut to the
//!   common prefix *before* smoothing. With fewer than [`MIN_FOLLOWING_SECONDS`] (2 s, one
//!   smoothing width) of common frames, or when either smoothed envelope is flat (silence, a
//!   frozen dance: standard deviation ≤ 10⁻⁹ of its largest magnitude), the score is 0, not
//!   NaN: nothing to follow is reported as not following.
//!
//! **Groove alignment** ([`groove_alignment`]): the Beat Align Score with the motion beats
//! replaced by the local minima of the pelvis height (root joint 0, y in metres): dancers
//! bounce, and the pelvis is lowest on the beat. Minima: SciPy's
//! `argrelextrema(y, np.less, order=10 @ 60 fps)` (4 frames at 24 fps,
//! [`MinimumRule::Strict`] with [`bas::fact_order`]) on the raw height, no smoothing: a height
//! is a position, not a difference, so it carries no differentiation noise, and the order
//! already ignores dips within 1/6 s of a lower one. Score: the FACT formula
//! ([`bas::fact_score`]): each pelvis minimum against its nearest music beat,
//! exp(−d²/(2σ²)) with σ = 3 frames @ 60 fps, averaged over the minima. FACT's direction
//! (motion → music) rather than Bailando's (music → motion) because extra minima then count
//! against the dance: a jittery pelvis has a minimum near every beat, which the Bailando
//! direction would reward. The cost: a dancer who also bounces on the half-beats scores about
//! half. 0 when the pelvis has no minimum or the music no beat inside the motion.
//!
//! ```
//! use choreo_eval::music_following::pearson;
//! assert!((pearson(&[1.0, 2.0, 3.0], &[10.0, 20.0, 30.0]) - 1.0).abs() < 1e-12);
//! assert_eq!(pearson(&[1.0, 2.0, 3.0], &[5.0, 5.0, 5.0]), 0.0);
//! ```

use choreo_motion::signal::{
    GaussianKernel, MinimumRule, Precision, Reduce, gaussian_smooth, joint_speed, local_minima,
};
use choreo_motion::{Motion, h36m};

use crate::EvalError;
use crate::bas;
use crate::joint_angles::check_h36m;

/// Full width at half maximum of the envelopes' Gaussian smoothing, in seconds.
pub const ENVELOPE_FWHM_SECONDS: f64 = 2.0;

/// Fewest seconds of common frames for which [`energy_following`] is measured (else 0).
pub const MIN_FOLLOWING_SECONDS: f64 = 2.0;

/// The envelopes' Gaussian: SciPy's `gaussian_filter1d` defaults (truncate 4, reflected edges).
const ENVELOPE_KERNEL: GaussianKernel = GaussianKernel::Scipy { truncate: 4.0 };

/// A smoothed envelope whose standard deviation is at most this fraction of its largest
/// magnitude is flat (rounding of a smoothed constant stays near 10⁻¹⁶).
const FLAT_RELATIVE_STD: f64 = 1e-9;

/// σ in frames at `fps` of the Gaussian whose FWHM is [`ENVELOPE_FWHM_SECONDS`]
/// (FWHM = 2√(2 ln 2) σ).
pub fn envelope_sigma_frames(fps: f64) -> f64 {
    ENVELOPE_FWHM_SECONDS * fps / (8.0 * std::f64::consts::LN_2).sqrt()
}

/// `x` (one value per frame at `fps`) smoothed by the 2 s FWHM Gaussian.
pub fn smooth_envelope(x: &[f64], fps: f64) -> Vec<f64> {
    gaussian_smooth(x, envelope_sigma_frames(fps), ENVELOPE_KERNEL)
}

/// Mean joint speed of every frame step in m/s (`frames − 1` values, step t − 1 → t at
/// index t − 1), unsmoothed.
pub fn speed_envelope(motion: &Motion) -> Vec<f64> {
    let fps = motion.fps().get();
    joint_speed(motion, Reduce::Mean, Precision::F64)
        .into_iter()
        .map(|v| v * fps)
        .collect()
}

/// Pearson correlation of `a` and `b` over their common prefix, in [−1, 1]; 0 when either is
/// flat (see the module docs) or shorter than 2.
pub fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    if n < 2 {
        return 0.0;
    }
    let (a, b) = (&a[..n], &b[..n]);
    let mean = |x: &[f64]| x.iter().sum::<f64>() / n as f64;
    let (ma, mb) = (mean(a), mean(b));
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        let (dx, dy) = (x - ma, y - mb);
        sab += dx * dy;
        saa += dx * dx;
        sbb += dy * dy;
    }
    let flat = |ss: f64, x: &[f64]| {
        let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        (ss / n as f64).sqrt() <= FLAT_RELATIVE_STD * peak || ss == 0.0
    };
    if flat(saa, a) || flat(sbb, b) {
        return 0.0;
    }
    let r = sab / (saa.sqrt() * sbb.sqrt());
    if r.is_finite() {
        r.clamp(-1.0, 1.0)
    } else {
        0.0
    }
}

/// Energy following from a precomputed [`speed_envelope`] (m/s, step t − 1 → t at index
/// t − 1) and the music's per-frame loudness at `fps`. Errors on a non-finite loudness.
pub fn energy_following_of(speed: &[f64], loudness: &[f32], fps: f64) -> Result<f64, EvalError> {
    if let Some((t, v)) = loudness.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(EvalError::NonFinite {
            what: format!("music loudness at frame {t}"),
            value: f64::from(*v),
        });
    }
    // Steps 0..steps pair with loudness frames 1..=steps.
    let steps = speed.len().min(loudness.len().saturating_sub(1));
    let min_frames = (MIN_FOLLOWING_SECONDS * fps).ceil() as usize;
    if steps + 1 < min_frames.max(3) {
        return Ok(0.0);
    }
    let loud: Vec<f64> = loudness[1..=steps].iter().map(|&v| f64::from(v)).collect();
    Ok(pearson(
        &smooth_envelope(&speed[..steps], fps),
        &smooth_envelope(&loud, fps),
    ))
}

/// Energy following of `motion` (17-joint H36M, any frame rate) to `loudness` (one dB-like
/// value per motion frame): Pearson r of the two envelopes smoothed by a Gaussian of 2 s
/// FWHM, in [−1, 1]. 0 for silence, a frozen dance or under 2 s of common frames.
pub fn energy_following(motion: &Motion, loudness: &[f32]) -> Result<f64, EvalError> {
    check_h36m(motion, "energy following", 1)?;
    energy_following_of(&speed_envelope(motion), loudness, motion.fps().get())
}

/// Frames of the local minima of the pelvis height (joint 0, y), strict within ±10 frames
/// @ 60 fps, ascending.
pub fn pelvis_minima(motion: &Motion) -> Result<Vec<usize>, EvalError> {
    check_h36m(motion, "groove alignment", 1)?;
    let height: Vec<f64> = motion
        .frames()
        .map(|f| f.get(h36m::HIP).map_or(0.0, |p| f64::from(p[1])))
        .collect();
    Ok(local_minima(
        &height,
        MinimumRule::Strict {
            order: bas::fact_order(motion.fps().get()),
        },
    ))
}

/// Groove alignment of `motion` (17-joint H36M) to `music_beats` (seconds): the FACT Beat
/// Align Score of the pelvis-height minima, in [0, 1].
pub fn groove_alignment(motion: &Motion, music_beats: &[f64]) -> Result<f64, EvalError> {
    let minima = pelvis_minima(motion)?;
    Ok(bas::fact_score(
        &minima,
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

    const FPS: f64 = 24.0;

    /// The rest pose sliding along x, `speed(t)` metres per frame at step t − 1 → t.
    fn sliding(frames: usize, speed: impl Fn(usize) -> f64) -> Motion {
        let rest = rest_pose();
        let mut x = 0.0;
        let f: Vec<_> = (0..frames)
            .map(|t| {
                if t > 0 {
                    x += speed(t);
                }
                rest.map(|v| v + DVec3::new(x, 0.0, 0.0))
            })
            .collect();
        motion_from(&f, FPS)
    }

    /// A loudness ramp from −40 to 0 dB with a beat-rate ripple on top.
    fn ramp(frames: usize) -> Vec<f32> {
        (0..frames)
            .map(|t| {
                let u = t as f64 / frames as f64;
                let ripple = 3.0 * (2.0 * std::f64::consts::PI * t as f64 / 12.0).sin();
                (-40.0 + 40.0 * u + ripple) as f32
            })
            .collect()
    }

    #[test]
    fn sigma_is_the_fwhm_of_two_seconds() {
        let s = envelope_sigma_frames(FPS);
        assert!((s - 20.38).abs() < 0.01, "{s}");
        // The smoothed impulse falls to half its peak one FWHM / 2 (24 frames) either side.
        let mut imp = vec![0.0; 201];
        imp[100] = 1.0;
        let y = smooth_envelope(&imp, FPS);
        let half = y[100] / 2.0;
        assert!(y[100 - 23] > half && y[100 - 25] < half && y[125] < half && y[123] > half);
    }

    #[test]
    fn speed_following_a_ramp_scores_near_one_and_against_it_near_minus_one() {
        let n = 480;
        let loud = ramp(n);
        // Speed grows with loudness (0.002 .. 0.02 m/frame), with its own beat-rate bounce.
        let follow = sliding(n, |t| {
            0.002 + 0.018 * t as f64 / n as f64 + 0.004 * (t as f64 * 0.7).sin().abs()
        });
        let against = sliding(n, |t| 0.02 - 0.018 * t as f64 / n as f64);
        let r = energy_following(&follow, &loud).unwrap();
        let r_against = energy_following(&against, &loud).unwrap();
        assert!(r > 0.95, "{r}");
        assert!(r_against < -0.95, "{r_against}");
        // Silence and a frozen dance are no following at all: 0, not NaN.
        assert_eq!(energy_following(&follow, &vec![-80.0; n]).unwrap(), 0.0);
        let frozen = sliding(n, |_| 0.0);
        assert_eq!(energy_following(&frozen, &loud).unwrap(), 0.0);
    }

    #[test]
    fn lengths_use_the_common_prefix_and_short_input_scores_zero() {
        let n = 480;
        let loud = ramp(n);
        let follow = sliding(n, |t| 0.002 + 0.018 * t as f64 / n as f64);
        // Loudness for only the first half, and loudness running past the motion.
        let half = energy_following(&follow, &loud[..240]).unwrap();
        assert!(half > 0.95, "{half}");
        let mut longer = loud.clone();
        longer.extend(vec![0.0; 100]);
        let r_long = energy_following(&follow, &longer).unwrap();
        let r = energy_following(&follow, &loud).unwrap();
        assert_eq!(r_long, r);
        // Under 2 s (48 frames) of common frames: 0.
        assert_eq!(energy_following(&follow, &loud[..47]).unwrap(), 0.0);
        assert!(energy_following(&follow, &loud[..48]).unwrap() > 0.9);
        assert_eq!(energy_following(&follow, &[]).unwrap(), 0.0);
        let mut bad = loud.clone();
        bad[7] = f32::NAN;
        let e = energy_following(&follow, &bad).unwrap_err();
        assert!(e.to_string().contains("frame 7"), "{e}");
    }

    /// The whole body bouncing 4 cm, lowest at `phase` + k · 12 frames.
    fn bouncing(frames: usize, phase: f64) -> Motion {
        let rest = rest_pose();
        let f: Vec<_> = (0..frames)
            .map(|t| {
                let x = 2.0 * std::f64::consts::PI * (t as f64 - phase) / 12.0;
                let y = -0.02 * (1.0 + x.cos());
                rest.map(|v| v + DVec3::new(0.0, y, 0.0))
            })
            .collect();
        motion_from(&f, FPS)
    }

    #[test]
    fn a_pelvis_bouncing_on_the_beat_grooves_and_off_the_beat_does_not() {
        // Beats every 12 frames (0.5 s at 24 fps).
        let beats: Vec<f64> = (1..20).map(|k| k as f64 * 0.5).collect();
        // The pelvis is lowest a quarter frame after each beat, so one frame is strictly lowest.
        let on = bouncing(240, 0.25);
        let minima = pelvis_minima(&on).unwrap();
        assert_eq!(minima, (1..20).map(|k| 12 * k).collect::<Vec<_>>());
        let g_on = groove_alignment(&on, &beats).unwrap();
        assert!(g_on > 0.99, "{g_on}");
        // Lowest 3 frames after the beat, and on the half-beat.
        let late = groove_alignment(&bouncing(240, 3.25), &beats).unwrap();
        let half = groove_alignment(&bouncing(240, 6.25), &beats).unwrap();
        assert!(late < 0.1, "{late}");
        assert!(half < 1e-4, "{half}");
        // No bounce, or no beat: 0.
        let still = motion_from(&vec![rest_pose(); 100], FPS);
        assert_eq!(groove_alignment(&still, &beats).unwrap(), 0.0);
        assert_eq!(groove_alignment(&on, &[]).unwrap(), 0.0);
    }

    #[test]
    fn pearson_edge_cases() {
        assert_eq!(pearson(&[], &[]), 0.0);
        assert_eq!(pearson(&[1.0], &[2.0]), 0.0);
        assert!((pearson(&[1.0, 2.0, 3.0, 9.0], &[3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
        // A smoothed constant is flat despite rounding.
        let c = smooth_envelope(&[-37.3; 300], FPS);
        assert_eq!(
            pearson(&c, &ramp(300).iter().map(|&v| v as f64).collect::<Vec<_>>()),
            0.0
        );
    }
}
