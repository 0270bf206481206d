//! Bone-length consistency at sampling time (the paper's future-work suggestion for
//! suppressing low-probability noise): the 3 coordinates of a joint are drawn independently,
//! so a draw from a distribution's tail can stretch or shrink a bone. After each frame is
//! drawn, every bone whose length is off by more than a tolerance has its child joint redrawn
//! from the same distributions, up to a number of times, keeping the best draw.
//!
//! Plain arrays only: the caller (who knows the quantizer and the skeleton) supplies the value
//! of every token and the bones.

use rand::Rng;

use crate::ModelError;
use crate::token_sampler::TokenSampler;

/// What [`BoneConstraint::enforce`] needs to know about the pose and the skeleton.
#[derive(Clone, Debug, PartialEq)]
pub struct BoneConstraint {
    /// `pose_dims * n_bins`: the value (metres, root-relative) token `t` of coordinate `d`
    /// decodes to, at `d * n_bins + t`. Coordinates are joint-major triples (x, y, z).
    pub bin_values: Vec<f32>,
    /// Bones as `(parent, child)` joint indices of the pose (`pose_dims / 3` joints), every
    /// parent listed before its own bone as a child; `None` is the root, at the origin.
    pub bones: Vec<(Option<usize>, usize)>,
    /// Reference length of each bone (metres, > 0).
    pub lengths: Vec<f32>,
    /// A bone is resampled when `|length / reference - 1|` exceeds this.
    pub tolerance: f32,
    /// Redraws of a joint before the best one is kept.
    pub max_redraws: usize,
}

impl BoneConstraint {
    /// Checks the shapes against a model of `pose_dims` coordinates and `n_bins` bins.
    pub fn validate(&self, pose_dims: usize, n_bins: usize) -> Result<(), ModelError> {
        let bad = |m: String| Err(ModelError::Input(format!("bone constraint: {m}")));
        if self.bin_values.len() != pose_dims * n_bins {
            return bad(format!(
                "{} bin values for {pose_dims} coordinates x {n_bins} bins",
                self.bin_values.len()
            ));
        }
        if self.bin_values.iter().any(|v| !v.is_finite()) {
            return bad("a bin value is not finite".into());
        }
        let joints = pose_dims / 3;
        if self.lengths.len() != self.bones.len() {
            return bad(format!(
                "{} lengths for {} bones",
                self.lengths.len(),
                self.bones.len()
            ));
        }
        let mut placed = vec![false; joints];
        for (&(parent, child), &len) in self.bones.iter().zip(&self.lengths) {
            if child >= joints || parent.is_some_and(|p| p >= joints || !placed[p]) {
                return bad(format!(
                    "bone {parent:?} -> {child} is outside the {joints} joints or its parent \
                     comes later"
                ));
            }
            placed[child] = true;
            if !(len > 0.0 && len.is_finite()) {
                return bad(format!("reference length {len} of bone -> {child}"));
            }
        }
        if !(self.tolerance > 0.0 && self.tolerance.is_finite()) {
            return bad(format!("tolerance {} must be positive", self.tolerance));
        }
        Ok(())
    }

    fn joint(&self, tokens: &[u16], j: usize, n_bins: usize) -> [f32; 3] {
        std::array::from_fn(|c| {
            let d = 3 * j + c;
            self.bin_values[d * n_bins + usize::from(tokens[d]).min(n_bins - 1)]
        })
    }

    /// Relative length error of bone `b` in the frame `tokens`.
    fn error(&self, tokens: &[u16], b: usize, n_bins: usize) -> f32 {
        let (parent, child) = self.bones[b];
        let parent = parent.map_or([0.0; 3], |p| self.joint(tokens, p, n_bins));
        let child = self.joint(tokens, child, n_bins);
        let len = (0..3)
            .map(|c| (child[c] - parent[c]).powi(2))
            .sum::<f32>()
            .sqrt();
        (len / self.lengths[b] - 1.0).abs()
    }

    /// Redraws the child joints of bones out of tolerance in one frame's `tokens` (`logits`:
    /// `pose_dims * n_bins`), parents first. Returns the number of bones still out of
    /// tolerance after `max_redraws` tries each.
    pub(crate) fn enforce(
        &self,
        tokens: &mut [u16],
        logits: &[f32],
        n_bins: usize,
        sampler: &mut TokenSampler,
        rng: &mut impl Rng,
    ) -> usize {
        let mut left = 0;
        for (b, &(_, child)) in self.bones.iter().enumerate() {
            let mut best = self.error(tokens, b, n_bins);
            let mut tries = 0;
            while best > self.tolerance && tries < self.max_redraws {
                tries += 1;
                let draw: [u16; 3] = std::array::from_fn(|c| {
                    let d = 3 * child + c;
                    sampler.sample(&logits[d * n_bins..(d + 1) * n_bins], rng)
                });
                let mut kept = [0u16; 3];
                kept.copy_from_slice(&tokens[3 * child..3 * child + 3]);
                tokens[3 * child..3 * child + 3].copy_from_slice(&draw);
                let err = self.error(tokens, b, n_bins);
                if err < best {
                    best = err;
                } else {
                    tokens[3 * child..3 * child + 3].copy_from_slice(&kept);
                }
            }
            left += usize::from(best > self.tolerance);
        }
        left
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::token_sampler::SamplingParams;
    use rand::SeedableRng;

    /// Two joints on a chain root -> 0 -> 1, bins 0..10 decoding to 0.0, 0.1, ..., 0.9 m.
    fn chain() -> BoneConstraint {
        let bins = 10;
        BoneConstraint {
            bin_values: (0..6 * bins).map(|i| (i % bins) as f32 * 0.1).collect(),
            bones: vec![(None, 0), (Some(0), 1)],
            lengths: vec![0.5, 0.3],
            tolerance: 0.05,
            max_redraws: 50,
        }
    }

    fn plain_sampler() -> TokenSampler {
        let params = SamplingParams {
            temperature: 1.0,
            top_k: None,
            top_p: None,
        };
        TokenSampler::new(params, 10)
    }

    #[test]
    fn stretched_bones_are_redrawn_from_the_model_distribution() {
        let bc = chain();
        bc.validate(6, 10).unwrap();
        // Joint 0 at (0.5, 0, 0): bone 0 exact. Joint 1 drawn at (0.9, 0, 0): 0.4 m, too long.
        let mut tokens = [5u16, 0, 0, 9, 0, 0];
        // The model puts most mass on x in {8, 9} and some on 8 exactly (0.3 m from joint 0).
        let mut logits = vec![-20.0f32; 6 * 10];
        for d in 0..6 {
            logits[d * 10 + tokens[d] as usize] = 0.0;
        }
        logits[3 * 10 + 8] = -1.0;
        let mut sampler = plain_sampler();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let left = bc.enforce(&mut tokens, &logits, 10, &mut sampler, &mut rng);
        assert_eq!(left, 0);
        assert_eq!(tokens, [5, 0, 0, 8, 0, 0]);
    }

    #[test]
    fn a_bone_the_model_cannot_fix_keeps_its_best_draw() {
        let bc = chain();
        let mut tokens = [5u16, 0, 0, 9, 0, 0];
        // Joint 1 can only be at x = 0.9: nothing to gain, the draw stays and is counted.
        let mut logits = vec![-1e9f32; 6 * 10];
        for d in 0..6 {
            logits[d * 10 + tokens[d] as usize] = 0.0;
        }
        let mut sampler = plain_sampler();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        assert_eq!(
            bc.enforce(&mut tokens, &logits, 10, &mut sampler, &mut rng),
            1
        );
        assert_eq!(tokens, [5, 0, 0, 9, 0, 0]);
    }

    #[test]
    fn malformed_constraints_are_errors() {
        let mut bc = chain();
        bc.bones = vec![(Some(1), 0), (None, 1)];
        assert!(bc.validate(6, 10).is_err(), "parent after child");
        let mut bc = chain();
        bc.lengths[1] = 0.0;
        assert!(bc.validate(6, 10).is_err());
        assert!(
            chain().validate(9, 10).is_err(),
            "wrong number of bin values"
        );
    }
}
