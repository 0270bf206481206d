//! Prints the joint rotations and angular speeds that real mocap reaches, from which the
//! limits in `src/limits.rs` were set: every DeepMimic clip and CMU BVH in `.data`, retargeted
//! to H36M and resampled to 24 fps.
//!
//! `cargo run -p choreo-eval --example mocap_ranges`

use choreo_eval::joint_angles::{self, SPEED_JOINTS};
use choreo_eval::limits::ROTATION_LIMITS;
use choreo_eval::plausibility;
use choreo_motion::{Fps, io, resample, retarget};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut clips = choreo_testdata::files("deepmimic", "txt");
    clips.extend(choreo_testdata::files("bvh", "bvh"));
    let mut rot: Vec<Vec<f64>> = vec![Vec::new(); ROTATION_LIMITS.len()];
    let mut speed: Vec<Vec<f64>> = vec![Vec::new(); SPEED_JOINTS.len()];
    println!(
        "{:<28} {:>7} {:>13} {:>10}",
        "clip", "frames", "authenticity", "coherence"
    );
    for path in &clips {
        let m = retarget::to_h36m(&io::read(path)?)?;
        let m = resample::resample(&m, Fps::new(24.0)?);
        for t in 0..m.num_frames() {
            let a = joint_angles::joint_angles(&joint_angles::frame_vectors(&m, t));
            for (v, l) in rot.iter_mut().zip(ROTATION_LIMITS.iter()) {
                let x = l.rotation.value(&a).to_degrees();
                if x.is_finite() {
                    v.push(x);
                }
            }
        }
        for row in joint_angles::motion_angular_speeds(&m)? {
            for (v, x) in speed.iter_mut().zip(row) {
                if x.is_finite() {
                    v.push(x);
                }
            }
        }
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy())
            .unwrap_or_default();
        println!(
            "{:<28} {:>7} {:>13.4} {:>10.4}",
            name,
            m.num_frames(),
            plausibility::authenticity(&m)?,
            plausibility::coherence(&m)?
        );
    }
    let q = |v: &mut Vec<f64>, p: f64| {
        v.sort_by(f64::total_cmp);
        let i = ((v.len() as f64 - 1.0) * p).round() as usize;
        v.get(i).copied().unwrap_or(f64::NAN)
    };
    println!("\nrotation (deg)                 min    p0.1   p99.9     max   limit");
    for (v, l) in rot.iter_mut().zip(ROTATION_LIMITS.iter()) {
        println!(
            "{:<28} {:>7.1} {:>7.1} {:>7.1} {:>7.1}   [{}, {}]",
            l.name,
            q(v, 0.0),
            q(v, 0.001),
            q(v, 0.999),
            q(v, 1.0),
            l.min_deg,
            l.max_deg
        );
    }
    println!("\nangular speed (rad/s)     p99     p99.9       max   limit");
    for ((v, name), lim) in speed
        .iter_mut()
        .zip(SPEED_JOINTS)
        .zip(choreo_eval::limits::ANGULAR_SPEED_LIMITS)
    {
        println!(
            "{:<20} {:>8.2} {:>8.2} {:>9.2} {:>7.1}",
            name,
            q(v, 0.99),
            q(v, 0.999),
            q(v, 1.0),
            lim
        );
    }
    Ok(())
}
