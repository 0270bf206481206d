//! Beat-tracking accuracy, with `mir_eval.beat` semantics.

/// `mir_eval.beat.f_measure(reference, estimated, f_measure_threshold=window_s)`: the largest
/// one-to-one matching of estimated to reference beats with `|ref - est| <= window_s` (default
/// in mir_eval: 0.07 s), then `F = 2PR / (P + R)`. 0 when either list is empty. Inputs are
/// sorted here; mir_eval's own `evaluate` also trims beats before 5 s first (see
/// [`trim_beats`]), `f_measure` alone does not.
pub fn f_measure(reference: &[f64], estimated: &[f64], window_s: f64) -> f64 {
    if reference.is_empty() || estimated.is_empty() {
        return 0.0;
    }
    let mut r: Vec<f64> = reference.to_vec();
    let mut e: Vec<f64> = estimated.to_vec();
    r.sort_by(f64::total_cmp);
    e.sort_by(f64::total_cmp);
    let matched = match_events(&r, &e, window_s) as f64;
    let precision = matched / e.len() as f64;
    let recall = matched / r.len() as f64;
    if precision + recall == 0.0 {
        0.0
    } else {
        2.0 * precision * recall / (precision + recall)
    }
}

/// Size of a maximum matching between sorted event lists within `window` (what
/// `mir_eval.util.match_events` computes with Hopcroft-Karp). On a line with a symmetric
/// window, greedily matching each reference to the earliest unmatched estimate in reach is
/// optimal.
pub fn match_events(reference: &[f64], estimated: &[f64], window: f64) -> usize {
    let (mut i, mut j, mut n) = (0, 0, 0);
    while i < reference.len() && j < estimated.len() {
        let d = estimated[j] - reference[i];
        if d.abs() <= window {
            n += 1;
            i += 1;
            j += 1;
        } else if d < 0.0 {
            j += 1;
        } else {
            i += 1;
        }
    }
    n
}

/// `mir_eval.beat.trim_beats(beats, min_beat_time)`: drops beats before `min_beat_time`
/// (mir_eval uses 5 s in `evaluate`, to ignore the tracker's start-up).
pub fn trim_beats(beats: &[f64], min_beat_time: f64) -> Vec<f64> {
    beats
        .iter()
        .copied()
        .filter(|&b| b >= min_beat_time)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_half_and_none() {
        let r: Vec<f64> = (0..10).map(|i| i as f64 * 0.5).collect();
        assert_eq!(f_measure(&r, &r, 0.07), 1.0);
        let shifted: Vec<f64> = r.iter().map(|t| t + 0.069).collect();
        assert_eq!(f_measure(&r, &shifted, 0.07), 1.0);
        let off: Vec<f64> = r.iter().map(|t| t + 0.2).collect();
        assert_eq!(f_measure(&r, &off, 0.07), 0.0);
        // Double-time estimate: precision 1/2, recall 1 -> F = 2/3.
        let double: Vec<f64> = (0..20).map(|i| i as f64 * 0.25).collect();
        let f = f_measure(&r, &double, 0.07);
        assert!((f - 2.0 / 3.0).abs() < 0.06, "{f}");
        assert_eq!(f_measure(&[], &r, 0.07), 0.0);
    }

    #[test]
    fn one_estimate_matches_at_most_one_reference() {
        // Two references 0.1 s apart, one estimate between them within reach of both.
        assert_eq!(match_events(&[1.0, 1.1], &[1.05], 0.07), 1);
        // Greedy must not steal the only partner of the next reference.
        assert_eq!(match_events(&[1.0, 1.1], &[0.95, 1.05], 0.07), 2);
    }
}
