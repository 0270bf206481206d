//! Diversity statistics over feature vectors and the ground-truth normalisation of the
//! AIST++ protocol.
//!
//! * **Div** (AIST++/Bailando `calculate_avg_distance`) and **A-seq-D** (paper §5.1.3):
//!   mean Euclidean distance over pairs of sequences. The paper draws random pairs; here every
//!   pair is used, which is the exact expectation of the random draw (1000 sequences are
//!   ~500 k pairs, milliseconds).
//! * **I-seq-D**: each sequence is cut into chunks, every pair of chunks of the same sequence
//!   contributes its distance, averaged over all pairs of all sequences.
//! * **S-music-D**: for each piece of music the mean distance between the dances generated for
//!   it, averaged over the pieces that have at least two dances.
//! * [`normalize_by_reference`]: z-scores with the ground truth's mean and (population) std, as
//!   Bailando's `normalize`; dimensions whose ground-truth std is ≤ 1e-6 are dropped (EDGE's
//!   variant) because dividing by ~0 would let one constant feature dominate FID and Div.

use crate::EvalError;
use crate::fid::check_features;

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// Sum of distances and number of pairs over all unordered pairs of `features`.
fn pair_sum(features: &[Vec<f64>]) -> (f64, usize) {
    let mut sum = 0.0;
    let mut pairs = 0usize;
    for (i, a) in features.iter().enumerate() {
        for b in &features[i + 1..] {
            sum += dist(a, b);
            pairs += 1;
        }
    }
    (sum, pairs)
}

/// Mean pairwise Euclidean distance (Div_k, Div_g, A-seq-D). Needs ≥ 2 vectors.
pub fn mean_pairwise_distance(features: &[Vec<f64>], what: &str) -> Result<f64, EvalError> {
    check_features(features, what, 2)?;
    let (sum, pairs) = pair_sum(features);
    Ok(sum / pairs as f64)
}

/// I-seq-D: chunk features per sequence; pairs are formed only within a sequence.
/// Sequences with fewer than two chunks contribute nothing; at least one pair overall is needed.
pub fn intra_sequence_diversity(chunks: &[Vec<Vec<f64>>]) -> Result<f64, EvalError> {
    grouped(chunks, "I-seq-D", false)
}

/// S-music-D: feature vectors of the dances generated for each piece of music.
pub fn same_music_diversity(groups: &[Vec<Vec<f64>>]) -> Result<f64, EvalError> {
    grouped(groups, "S-music-D", true)
}

/// `per_group_mean`: average each group first (S-music-D) or pool all pairs (I-seq-D).
fn grouped(groups: &[Vec<Vec<f64>>], what: &str, per_group_mean: bool) -> Result<f64, EvalError> {
    let mut dim = None;
    let (mut sum, mut pairs, mut means) = (0.0, 0usize, Vec::new());
    for g in groups.iter().filter(|g| g.len() >= 2) {
        let d = check_features(g, what, 2)?;
        if *dim.get_or_insert(d) != d {
            return Err(EvalError::DimensionMismatch {
                what: what.to_string(),
                expected: dim.unwrap_or(0),
                found: d,
            });
        }
        let (s, p) = pair_sum(g);
        sum += s;
        pairs += p;
        means.push(s / p as f64);
    }
    if pairs == 0 {
        return Err(EvalError::TooFew {
            what: format!("{what} (groups with two or more items)"),
            needed: 1,
            got: 0,
        });
    }
    Ok(if per_group_mean {
        means.iter().sum::<f64>() / means.len() as f64
    } else {
        sum / pairs as f64
    })
}

/// Normalised reference set, normalised other set, and the dimensions kept.
pub type Normalized = (Vec<Vec<f64>>, Vec<Vec<f64>>, Vec<usize>);

/// Z-scores `reference` and `other` with the reference's per-dimension mean and population std,
/// dropping dimensions that are constant in the reference. Returns the kept dimensions too.
pub fn normalize_by_reference(
    reference: &[Vec<f64>],
    other: &[Vec<f64>],
) -> Result<Normalized, EvalError> {
    let dim = check_features(reference, "normalisation reference", 1)?;
    let d2 = check_features(other, "normalised features", 0)?;
    if !other.is_empty() && d2 != dim {
        return Err(EvalError::DimensionMismatch {
            what: "normalised features".into(),
            expected: dim,
            found: d2,
        });
    }
    let n = reference.len() as f64;
    let mean: Vec<f64> = (0..dim)
        .map(|k| reference.iter().map(|f| f[k]).sum::<f64>() / n)
        .collect();
    let std: Vec<f64> = (0..dim)
        .map(|k| {
            (reference
                .iter()
                .map(|f| (f[k] - mean[k]).powi(2))
                .sum::<f64>()
                / n)
                .sqrt()
        })
        .collect();
    let keep: Vec<usize> = (0..dim).filter(|&k| std[k] > 1e-6).collect();
    let z = |set: &[Vec<f64>]| -> Vec<Vec<f64>> {
        set.iter()
            .map(|f| keep.iter().map(|&k| (f[k] - mean[k]) / std[k]).collect())
            .collect()
    };
    Ok((z(reference), z(other), keep))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairwise_distance_of_a_triangle() {
        let f = vec![vec![0.0, 0.0], vec![3.0, 4.0], vec![0.0, 4.0]];
        // Distances 5, 4, 3.
        assert!((mean_pairwise_distance(&f, "t").unwrap() - 4.0).abs() < 1e-12);
        assert!(mean_pairwise_distance(&f[..1], "t").is_err());
    }

    #[test]
    fn grouped_means_differ_between_pooling_and_averaging() {
        let groups = vec![
            vec![vec![0.0], vec![1.0]],
            vec![vec![0.0], vec![10.0], vec![20.0]],
            vec![vec![5.0]],
        ];
        // Pooled: (1 + 10 + 20 + 10) / 4; per group: (1 + 40/3) / 2.
        assert!((intra_sequence_diversity(&groups).unwrap() - 41.0 / 4.0).abs() < 1e-12);
        assert!((same_music_diversity(&groups).unwrap() - (1.0 + 40.0 / 3.0) / 2.0).abs() < 1e-12);
        assert!(same_music_diversity(&[vec![vec![1.0]]]).is_err());
    }

    #[test]
    fn normalisation_uses_reference_and_drops_constants() {
        let r = vec![vec![1.0, 7.0], vec![3.0, 7.0]];
        let o = vec![vec![5.0, 100.0]];
        let (zr, zo, keep) = normalize_by_reference(&r, &o).unwrap();
        assert_eq!(keep, vec![0]);
        assert_eq!(zr, vec![vec![-1.0], vec![1.0]]);
        assert_eq!(zo, vec![vec![3.0]]);
    }
}
