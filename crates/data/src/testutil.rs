//! Synthetic motions with known beats for the unit tests.

use choreo_motion::{Fps, Motion, Skeleton, h36m};

/// A rest-pose H36M dancer (the T-pose of [`Skeleton::h36m`]) whose wrists swing up and down as
/// `sin(2 pi hz t)`: the speed minima (motion beats) are the turning points, every `0.5 / hz` s.
pub(crate) fn swing(fps: f64, seconds: f64, hz: f64) -> Motion {
    let skeleton = Skeleton::h36m();
    let frames = (seconds * fps).round() as usize;
    let rest = rest_pose(&skeleton);
    let mut positions = Vec::with_capacity(frames * rest.len());
    for t in 0..frames {
        let phase = (2.0 * std::f64::consts::PI * hz * t as f64 / fps).sin() as f32;
        for (j, &p) in rest.iter().enumerate() {
            let mut p = p;
            if j == h36m::LWRIST || j == h36m::RWRIST {
                p[1] += 0.3 * phase;
            }
            positions.push(p);
        }
    }
    Motion::new(Fps::new(fps).unwrap(), skeleton, positions).unwrap()
}

/// Rest offsets accumulated along the tree.
pub(crate) fn rest_pose(skeleton: &Skeleton) -> Vec<[f32; 3]> {
    let mut p: Vec<[f32; 3]> = Vec::new();
    for j in skeleton.joints() {
        let base = j.parent.map_or([0.0; 3], |q| p[q]);
        p.push([
            base[0] + j.offset[0],
            base[1] + j.offset[1],
            base[2] + j.offset[2],
        ]);
    }
    p
}
