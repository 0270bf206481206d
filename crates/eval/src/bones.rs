//! Bone-length drift: how much a dance's bones stretch and shrink. A performer's bones are
//! rigid, so real motion capture scores about 0; a model that draws every coordinate of a joint
//! independently (TSMT's per-coordinate tokens) can stretch them from frame to frame.
//!
//! drift = mean over bones and frames of `|length / median length of that bone - 1|`.

use choreo_motion::Motion;

use crate::EvalError;
use crate::joint_angles::check_h36m;

/// Bone-length drift of an H36M motion of at least 1 frame (see the module docs).
pub fn bone_length_drift(motion: &Motion) -> Result<f64, EvalError> {
    check_h36m(motion, "bone-length drift", 1)?;
    let skeleton = motion.skeleton();
    let (mut sum, mut count) = (0.0f64, 0usize);
    let mut lengths = Vec::with_capacity(motion.num_frames());
    for j in 0..skeleton.len() {
        let Some(p) = skeleton.parent(j) else {
            continue;
        };
        lengths.clear();
        lengths.extend(motion.frames().map(|f| {
            let (a, b) = (f[j], f[p]);
            f64::from((0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f32>().sqrt())
        }));
        let mut sorted = lengths.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[sorted.len() / 2];
        if !(median > 0.0 && median.is_finite()) {
            return Err(EvalError::Invalid {
                what: "bone-length drift".into(),
                message: format!("the bone to joint {j} has median length {median}"),
            });
        }
        sum += lengths
            .iter()
            .map(|l| (l / median - 1.0).abs())
            .sum::<f64>();
        count += lengths.len();
    }
    Ok(sum / count as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use choreo_motion::{Fps, Skeleton};

    fn rest_motion(frames: usize, stretch: impl Fn(usize) -> f32) -> Motion {
        let s = Skeleton::h36m();
        let mut positions = Vec::new();
        for t in 0..frames {
            let mut p: Vec<[f32; 3]> = Vec::new();
            for j in 0..s.len() {
                let o = s.joints()[j].offset;
                let base = s.parent(j).map_or([0.0; 3], |q| p[q]);
                let k = stretch(t);
                p.push([base[0] + k * o[0], base[1] + k * o[1], base[2] + k * o[2]]);
            }
            positions.extend(p);
        }
        Motion::new(Fps::new(24.0).unwrap(), s, positions).unwrap()
    }

    #[test]
    fn rigid_bones_do_not_drift_and_stretched_ones_do() {
        let rigid = bone_length_drift(&rest_motion(10, |_| 1.0)).unwrap();
        assert!(rigid < 1e-6, "{rigid}");
        // Half the frames 10 % longer (median = the shorter length): drift 0.05.
        let stretched =
            bone_length_drift(&rest_motion(11, |t| if t % 2 == 0 { 1.0 } else { 1.1 })).unwrap();
        assert!((stretched - 5.0 / 11.0 * 0.1).abs() < 1e-5, "{stretched}");
    }
}
