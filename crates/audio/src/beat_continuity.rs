//! Continuity-based beat accuracy (CMLc, CMLt, AMLc, AMLt) with mir_eval semantics.
//!
//! A port of `mir_eval.beat.continuity` (mir_eval 0.8.2), after Hainsworth (2004) and Klapuri
//! et al. (2006). An estimated beat counts as correct when it lies within `phase_threshold`
//! inter-annotation intervals of the nearest unused reference beat *and* the estimated
//! inter-beat interval is within `period_threshold` (relative) of the reference one. "Correct
//! metric level" (CML) scores against the reference as given; "any metric level" (AML) takes the
//! best of the reference, its off-beat, double tempo and both half tempos. The `c` scores keep
//! only the longest unbroken run of correct beats, the `t` scores count every correct beat.
//!
//! ```
//! use choreo_audio::beat_continuity::continuity_default;
//! let reference: Vec<f64> = (0..40).map(|i| 1.0 + 0.5 * i as f64).collect();
//! let off_beat: Vec<f64> = reference.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect();
//! let c = continuity_default(&reference, &off_beat);
//! assert_eq!((c.cmlt, c.amlt), (0.0, 1.0)); // wrong phase, but a danceable pulse
//! ```
//!
//! Inputs are beat times in seconds, in any order; non-finite values are dropped. They are not
//! trimmed: `mir_eval.beat.evaluate` trims beats before 5 s first
//! ([`crate::beat_eval::trim_beats`]).

/// mir_eval's default `continuity_phase_threshold`: a beat may sit at most 17.5 % of a
/// reference inter-beat interval from its reference beat.
pub const PHASE_THRESHOLD: f64 = 0.175;

/// mir_eval's default `continuity_period_threshold`: the estimated inter-beat interval may differ
/// from the reference one by at most 17.5 % of it.
pub const PERIOD_THRESHOLD: f64 = 0.175;

/// The four continuity scores, each in `[0, 1]`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Continuity {
    /// Correct metric level, continuous: the longest unbroken stretch a dancer could follow at
    /// the right tempo and phase, as a fraction of the beats.
    pub cmlc: f64,
    /// Correct metric level, total: the fraction of beats at the right tempo and phase.
    pub cmlt: f64,
    /// Any metric level, continuous: as [`Continuity::cmlc`], also accepting double or half
    /// tempo and the off-beat.
    pub amlc: f64,
    /// Any metric level, total: the fraction of beats at the right tempo and phase, also
    /// accepting double or half tempo and the off-beat.
    pub amlt: f64,
}

/// `mir_eval.beat.continuity(reference, estimated, continuity_phase_threshold=phase_threshold,
/// continuity_period_threshold=period_threshold)`. Beat times in seconds; the thresholds are
/// fractions of an inter-beat interval. All zeros when either list has fewer than two beats.
pub fn continuity(
    reference: &[f64],
    estimated: &[f64],
    phase_threshold: f64,
    period_threshold: f64,
) -> Continuity {
    let reference = sorted_finite(reference);
    let estimated = sorted_finite(estimated);
    if reference.len() < 2 || estimated.len() < 2 {
        return Continuity::default();
    }
    let thresholds = (phase_threshold, period_threshold);
    let [original, variations @ ..] = reference_variations(&reference);
    let (cmlc, cmlt) = accuracy(&original, &estimated, thresholds);
    let (amlc, amlt) = variations
        .iter()
        .map(|v| accuracy(v, &estimated, thresholds))
        .fold((cmlc, cmlt), |(c, t), (vc, vt)| (c.max(vc), t.max(vt)));
    Continuity {
        cmlc,
        cmlt,
        amlc,
        amlt,
    }
}

/// [`continuity`] with mir_eval's default thresholds ([`PHASE_THRESHOLD`],
/// [`PERIOD_THRESHOLD`]).
pub fn continuity_default(reference: &[f64], estimated: &[f64]) -> Continuity {
    continuity(reference, estimated, PHASE_THRESHOLD, PERIOD_THRESHOLD)
}

fn sorted_finite(beats: &[f64]) -> Vec<f64> {
    let mut v: Vec<f64> = beats.iter().copied().filter(|t| t.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    v
}

/// `mir_eval.beat._get_reference_beat_variations`: the reference, its off-beat, double tempo,
/// half tempo on the odd (1st, 3rd, ...) and on the even beats. `reference` has at least 2 beats.
fn reference_variations(reference: &[f64]) -> [Vec<f64>; 5] {
    // np.interp at indices 0, 0.5, 1, ...: exact beats at whole indices, and at half indices
    // numpy's `slope * (x - x[j]) + y[j]` with a slope over a unit step.
    let mut double = Vec::with_capacity(2 * reference.len());
    for w in reference.windows(2) {
        double.extend([w[0], (w[1] - w[0]) * 0.5 + w[0]]);
    }
    double.extend(reference.last());
    let off_beat = double.iter().skip(1).step_by(2).copied().collect();
    let half_odd = reference.iter().step_by(2).copied().collect();
    let half_even = reference.iter().skip(1).step_by(2).copied().collect();
    [reference.to_vec(), off_beat, double, half_odd, half_even]
}

/// Continuous and total accuracy of `estimated` (at least 2 beats) against one reference
/// variation (at least 1 beat), as the loop body of `mir_eval.beat.continuity`.
fn accuracy(
    reference: &[f64],
    estimated: &[f64],
    (phase_thr, period_thr): (f64, f64),
) -> (f64, f64) {
    let mut used = vec![false; reference.len()];
    let (mut run, mut longest, mut hits) = (0usize, 0usize, 0usize);
    for (m, &beat) in estimated.iter().enumerate() {
        let hit = match nearest(reference, beat) {
            Some((n, _)) if used[n] => false,
            Some((n, min_difference)) => {
                let (phase, period) = if m == 0 || n == 0 {
                    // At the start, look forward (or back, at the end of a list).
                    let ref_interval = forward_interval(reference, n);
                    let est_interval = forward_interval(estimated, m);
                    if ref_interval == 0.0 {
                        // Repeated reference beats.
                        (
                            if min_difference == 0.0 {
                                1.0
                            } else {
                                f64::INFINITY
                            },
                            if est_interval == 0.0 {
                                0.0
                            } else {
                                f64::INFINITY
                            },
                        )
                    } else {
                        (
                            (min_difference / ref_interval).abs(),
                            (1.0 - est_interval / ref_interval).abs(),
                        )
                    }
                } else {
                    let ref_interval = reference[n] - reference[n - 1];
                    let est_interval = estimated[m] - estimated[m - 1];
                    (
                        (min_difference / ref_interval).abs(),
                        (1.0 - est_interval / ref_interval).abs(),
                    )
                };
                let ok = phase < phase_thr && period < period_thr;
                if ok {
                    used[n] = true;
                }
                ok
            }
            None => false,
        };
        if hit {
            hits += 1;
            run += 1;
            longest = longest.max(run);
        } else {
            run = 0;
        }
    }
    // mir_eval divides by the longer of the two lists, not by the estimated beats.
    let n = reference.len().max(estimated.len()) as f64;
    (longest as f64 / n, hits as f64 / n)
}

/// Index of the first beat nearest to `t` (`np.argmin`) and its distance.
fn nearest(beats: &[f64], t: f64) -> Option<(usize, f64)> {
    beats
        .iter()
        .map(|b| (t - b).abs())
        .enumerate()
        .fold(None, |best, (i, d)| match best {
            Some((_, bd)) if bd <= d => best,
            _ => Some((i, d)),
        })
}

/// `beats[i + 1] - beats[i]`, or `beats[i] - beats[i - 1]` for the last beat, where index `-1`
/// wraps to the end as in numpy (a one-beat list gives 0).
fn forward_interval(beats: &[f64], i: usize) -> f64 {
    let len = beats.len();
    match (beats.get(i), beats.get(i + 1)) {
        (Some(a), Some(b)) => b - a,
        (Some(a), None) => a - beats[(i + len - 1) % len],
        (None, _) => f64::NAN,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize, start: f64, period: f64) -> Vec<f64> {
        (0..n).map(|i| start + period * i as f64).collect()
    }

    fn all(c: Continuity) -> [f64; 4] {
        [c.cmlc, c.cmlt, c.amlc, c.amlt]
    }

    #[test]
    fn perfect_beats_score_one() {
        let r = grid(40, 1.0, 0.5);
        assert_eq!(all(continuity_default(&r, &r)), [1.0; 4]);
    }

    #[test]
    fn off_beat_is_only_any_metric_level() {
        let r = grid(40, 1.0, 0.5);
        let e = grid(39, 1.25, 0.5);
        assert_eq!(all(continuity_default(&r, &e)), [0.0, 0.0, 1.0, 1.0]);
    }

    #[test]
    fn double_and_half_tempo_are_only_any_metric_level() {
        // mir_eval 0.8.2 gives (0, 0, 1, 1) for all three.
        let r = grid(40, 1.0, 0.5);
        let double = grid(79, 1.0, 0.25);
        let half_odd: Vec<f64> = r.iter().step_by(2).copied().collect();
        let half_even: Vec<f64> = r.iter().skip(1).step_by(2).copied().collect();
        for e in [double, half_odd, half_even] {
            assert_eq!(all(continuity_default(&r, &e)), [0.0, 0.0, 1.0, 1.0]);
        }
    }

    #[test]
    fn fewer_than_two_beats_score_zero() {
        let r = grid(40, 1.0, 0.5);
        let (none, one): (&[f64], &[f64]) = (&[], &[2.0]);
        for (a, b) in [(&r[..], none), (none, &r), (&r, one), (one, &r)] {
            assert_eq!(continuity_default(a, b), Continuity::default());
        }
        // Non-finite values do not count as beats.
        assert_eq!(
            continuity_default(&r, &[f64::NAN, 1.0, f64::INFINITY]),
            Continuity::default()
        );
    }

    #[test]
    fn unsorted_and_non_finite_inputs_are_cleaned() {
        let r = grid(40, 1.0, 0.5);
        let mut e: Vec<f64> = r.iter().map(|t| t + 0.01).collect();
        e.truncate(30);
        let clean = continuity_default(&r, &e);
        e.reverse();
        e.extend([f64::NAN, f64::NEG_INFINITY]);
        let mut r2 = r.clone();
        r2.swap(3, 17);
        r2.push(f64::NAN);
        assert_eq!(continuity_default(&r2, &e), clean);
        // mir_eval divides by the longer list: 30 of 40 beats.
        assert_eq!(all(clean), [0.75; 4]);
    }

    #[test]
    fn a_gap_breaks_the_continuous_score_only() {
        let r = grid(40, 1.0, 0.5);
        let mut e = r.clone();
        e[20] += 0.2; // 40 % of a period off: wrong, and it breaks the next interval too
        let c = continuity_default(&r, &e);
        assert_eq!(c.cmlt, 38.0 / 40.0);
        assert_eq!(c.cmlc, 20.0 / 40.0);
    }
}
