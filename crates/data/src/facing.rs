//! Facing direction, rotations about the vertical axis and mirroring of H36M poses.
//!
//! Used to align one move to the end of the previous one (same facing, same floor position)
//! and to compare poses independently of where the dancer faces.

use choreo_motion::h36m;

/// Heading of an H36M pose in radians about +y, 0 = facing +z, measured from the hip line
/// (the pelvis faces along `(lhip - rhip) x up`). Positive angles turn +z towards +x.
pub fn yaw(pose: &[[f32; 3]]) -> f64 {
    let (Some(l), Some(r)) = (pose.get(h36m::LHIP), pose.get(h36m::RHIP)) else {
        return 0.0;
    };
    // (dx, 0, dz) x (0, 1, 0) = (-dz, 0, dx)
    let (dx, dz) = (f64::from(l[0] - r[0]), f64::from(l[2] - r[2]));
    let (fx, fz) = (-dz, dx);
    if fx == 0.0 && fz == 0.0 {
        0.0
    } else {
        fx.atan2(fz)
    }
}

/// Rotates `p` by `angle` radians about the vertical axis through `pivot` (x, z only).
/// A pose facing yaw `a` faces `a + angle` afterwards.
pub fn rotate_y(p: [f32; 3], angle: f64, pivot: [f32; 3]) -> [f32; 3] {
    let (s, c) = angle.sin_cos();
    let (x, z) = (f64::from(p[0] - pivot[0]), f64::from(p[2] - pivot[2]));
    [
        (x * c + z * s) as f32 + pivot[0],
        p[1],
        (-x * s + z * c) as f32 + pivot[2],
    ]
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let w = a.rem_euclid(tau);
    if w > std::f64::consts::PI { w - tau } else { w }
}

/// The pose relative to its root, turned to face +z: what two poses are compared by.
pub fn canonical(pose: &[[f32; 3]]) -> Vec<[f32; 3]> {
    let Some(&root) = pose.first() else {
        return Vec::new();
    };
    let angle = -yaw(pose);
    pose.iter()
        .map(|&p| {
            let q = rotate_y(p, angle, root);
            [q[0] - root[0], q[1] - root[1], q[2] - root[2]]
        })
        .collect()
}

/// Mean Euclidean distance between corresponding joints, in metres.
pub fn pose_distance(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
    let n = a.len().min(b.len());
    if n == 0 {
        return 0.0;
    }
    a.iter()
        .zip(b)
        .map(|(p, q)| {
            (0..3)
                .map(|k| f64::from(p[k] - q[k]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .sum::<f64>()
        / n as f64
}

/// H36M left/right mirror of frame-major positions: x negated and partner joints swapped.
pub fn mirror_positions(positions: &[[f32; 3]]) -> Vec<[f32; 3]> {
    positions
        .chunks_exact(h36m::NUM_JOINTS)
        .flat_map(|frame| {
            h36m::MIRROR.iter().map(move |&src| {
                let p = frame[src];
                [-p[0], p[1], p[2]]
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use choreo_motion::Skeleton;

    fn rest() -> Vec<[f32; 3]> {
        crate::testutil::rest_pose(&Skeleton::h36m())
    }

    #[test]
    fn rest_pose_faces_plus_z_and_rotation_turns_it() {
        let pose = rest();
        assert!(yaw(&pose).abs() < 1e-9);
        let turned: Vec<_> = pose.iter().map(|&p| rotate_y(p, 0.7, pose[0])).collect();
        assert!((yaw(&turned) - 0.7).abs() < 1e-6);
        let c = canonical(&turned);
        assert!(yaw(&c).abs() < 1e-6);
        assert!(pose_distance(&c, &canonical(&pose)) < 1e-6);
    }

    #[test]
    fn mirror_is_an_involution_and_keeps_facing() {
        let mut pose = rest();
        pose[h36m::LWRIST][1] += 0.4; // raise the left hand
        let m = mirror_positions(&pose);
        assert!((m[h36m::RWRIST][1] - pose[h36m::LWRIST][1]).abs() < 1e-6);
        assert!(yaw(&m).abs() < 1e-6);
        assert_eq!(mirror_positions(&m), pose);
    }

    #[test]
    fn angles_wrap() {
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-9);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-12);
        assert_eq!(yaw(&[]), 0.0);
        assert!(canonical(&[]).is_empty());
    }
}
