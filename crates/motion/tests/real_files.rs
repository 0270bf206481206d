//! End-to-end tests on the real mocap of docs/ARCHITECTURE.md §4 (fetched by `scripts/fetch-test-data`):
//! CMU 01_01 / 01_03 and Boxing_Toes BVH, the 15 DeepMimic humanoid clips.

use choreo_motion::io::{self, bvh};
use choreo_motion::retarget::{median_bone_lengths, to_h36m};
use choreo_motion::{Fps, Motion, MotionError, h36m, pose, quantize::Quantizer, resample};

fn bvh_path(name: &str) -> std::path::PathBuf {
    choreo_testdata::path(&format!("bvh/{name}"))
}

/// Every real clip: the three CMU/boxing BVHs, then the 15 DeepMimic clips.
fn all_clips() -> Vec<std::path::PathBuf> {
    let mut clips: Vec<std::path::PathBuf> = ["01_01.bvh", "01_03.bvh", "Boxing_Toes.bvh"]
        .iter()
        .map(|n| bvh_path(n))
        .collect();
    clips.extend(choreo_testdata::files("deepmimic", "txt"));
    clips
}

/// Mean per-joint position error in metres (same skeleton and frame count).
fn mpjpe(a: &Motion, b: &Motion) -> f64 {
    assert_eq!(a.positions().len(), b.positions().len());
    let sum: f64 = a
        .positions()
        .iter()
        .zip(b.positions())
        .map(|(p, q)| {
            (0..3)
                .map(|c| f64::from(p[c] - q[c]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .sum();
    sum / a.positions().len() as f64
}

fn assert_plausible_h36m(m: &Motion, what: &str) {
    assert!(m.skeleton().is_h36m(), "{what}");
    let len = median_bone_lengths(m);
    let thigh = 0.5 * (len[h36m::RKNEE] + len[h36m::LKNEE]);
    let shin = 0.5 * (len[h36m::RANKLE] + len[h36m::LANKLE]);
    let upper_arm = 0.5 * (len[h36m::LELBOW] + len[h36m::RELBOW]);
    assert!((0.33..0.48).contains(&thigh), "{what}: thigh {thigh}");
    assert!((0.33..0.48).contains(&shin), "{what}: shin {shin}");
    assert!(
        (0.2..0.36).contains(&upper_arm),
        "{what}: upper arm {upper_arm}"
    );
    for (j, l) in len.iter().enumerate().skip(1) {
        assert!(
            (0.04..0.5).contains(l),
            "{what}: bone to {} is {l} m",
            h36m::NAMES[j]
        );
    }
    // Left is left: in the first frame the left hip is on the subject's left of the right hip
    // relative to the facing direction (spine up, hips across).
    let f = m.frame(0);
    let across = glam::Vec3::from_array(f[h36m::LHIP]) - glam::Vec3::from_array(f[h36m::RHIP]);
    let up = glam::Vec3::from_array(f[h36m::THORAX]) - glam::Vec3::from_array(f[h36m::HIP]);
    assert!(
        up.y > 0.0
            || what.contains("getup")
            || what.contains("roll")
            || what.contains("crawl")
            || what.contains("backflip"),
        "{what}: torso up {up:?}"
    );
    assert!(across.length() > 0.1, "{what}: hips {across:?}");
}

#[test]
fn cmu_01_01_reads_and_converts_like_the_acceptance_says() {
    let m = io::read(&bvh_path("01_01.bvh")).unwrap();
    assert_eq!(m.num_frames(), 2752);
    assert_eq!(m.num_joints(), 31);
    assert!((m.fps().get() - 120.0).abs() < 0.01, "{}", m.fps().get());
    assert!((m.duration_seconds() - 22.93).abs() < 0.01);
    let h = to_h36m(&m).unwrap();
    let h24 = resample::resample(&h, Fps::new(24.0).unwrap());
    assert_eq!(h24.num_frames(), 551);
    assert_plausible_h36m(&h24, "01_01");
    let thigh = median_bone_lengths(&h24)[h36m::RKNEE];
    assert!((thigh - 0.40).abs() < 0.03, "thigh {thigh}");
    // Through NPZ and back.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("01_01.npz");
    io::write(&out, &h24).unwrap();
    let back = io::read(&out).unwrap();
    assert_eq!(back.num_frames(), 551);
    assert!(back.skeleton().is_h36m());
    assert_eq!(back.fps().get(), 24.0);
    assert!(mpjpe(&back, &h24) < 1e-7);
}

#[test]
fn every_bvh_and_deepmimic_clip_retargets_with_plausible_bones() {
    let clips = all_clips();
    assert_eq!(clips.len(), 18);
    for path in &clips {
        let what = path.file_name().unwrap().to_string_lossy().to_string();
        let m = io::read(path).unwrap_or_else(|e| panic!("{e}"));
        let h = to_h36m(&m).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_eq!(h.num_frames(), m.num_frames());
        assert_plausible_h36m(&h, &what);
        // Feet reach the floor at some point (y is up, floor near 0).
        let lowest = h
            .frames()
            .map(|f| f[h36m::LANKLE][1].min(f[h36m::RANKLE][1]))
            .fold(f32::INFINITY, f32::min);
        assert!(
            (-0.1..0.25).contains(&lowest),
            "{what}: lowest ankle {lowest}"
        );
    }
}

#[test]
fn bvh_write_read_round_trip_is_below_1_mm() {
    let dir = tempfile::tempdir().unwrap();
    let clips = all_clips();
    let out = dir.path().join("rt.bvh");
    let (mut worst, mut worst_24) = (0.0f64, 0.0f64);
    for path in &clips {
        let what = path.file_name().unwrap().to_string_lossy().to_string();
        // At the native rate the retargeted clips are rigid (FK-derived): the BVH keeps them.
        let h = to_h36m(&io::read(path).unwrap()).unwrap();
        io::write(&out, &h).unwrap();
        let back = io::read(&out).unwrap();
        assert!(back.skeleton().is_h36m(), "{what}: helpers were not folded");
        assert_eq!(back.num_frames(), h.num_frames());
        assert!((back.fps().get() - h.fps().get()).abs() < 1e-6);
        let e = mpjpe(&back, &h);
        assert!(e < 1e-3, "{what}: MPJPE {} mm", e * 1000.0);
        worst = worst.max(e);
        // Cubic resampling to 24 fps bends bone lengths slightly; the BVH's fixed median
        // lengths then cost a little more.
        let h24 = resample::resample(&h, Fps::new(24.0).unwrap());
        io::write(&out, &h24).unwrap();
        let e24 = mpjpe(&io::read(&out).unwrap(), &h24);
        eprintln!(
            "BVH round trip {what}: MPJPE {:.4} mm native, {:.4} mm at 24 fps",
            e * 1e3,
            e24 * 1e3
        );
        assert!(e24 < 5e-3, "{what} at 24 fps: MPJPE {} mm", e24 * 1000.0);
        worst_24 = worst_24.max(e24);
    }
    // The writer works on source skeletons too (CMU's 31 joints, several branching joints).
    let cmu = io::read(&bvh_path("01_03.bvh")).unwrap();
    let out = dir.path().join("cmu.bvh");
    io::write(&out, &cmu).unwrap();
    let back = io::read(&out).unwrap();
    assert_eq!(back.num_joints(), 31);
    let e = mpjpe(&back, &cmu);
    eprintln!(
        "BVH round trip 01_03 on its own 31 joints: MPJPE {:.4} mm",
        e * 1000.0
    );
    assert!(e < 1e-3);
    eprintln!(
        "BVH round trip, worst of 18 clips on H36M: {:.4} mm native, {:.4} mm at 24 fps",
        worst * 1e3,
        worst_24 * 1e3
    );
}

/// The rotation of a BVH joint's rotation channels (the product in the order listed).
fn channel_rotation(channels: &[bvh::Channel], values: &[f64]) -> glam::DQuat {
    use bvh::Channel::{Xrotation, Yrotation, Zrotation};
    channels
        .iter()
        .zip(values)
        .fold(glam::DQuat::IDENTITY, |q, (c, v)| match c {
            Xrotation => q * glam::DQuat::from_rotation_x(v.to_radians()),
            Yrotation => q * glam::DQuat::from_rotation_y(v.to_radians()),
            Zrotation => q * glam::DQuat::from_rotation_z(v.to_radians()),
            _ => q,
        })
}

/// The BVH root carries the pelvis: on clips that turn (a spin, a cartwheel, a spin kick) and
/// on CMU's captured walk and boxing, the root bone's rotation channels face the way the hips
/// and spine face, frame by frame, within 5 degrees of heading.
#[test]
fn the_bvh_root_turns_with_the_pelvis() {
    use glam::{DQuat, DVec3};
    use std::f64::consts::PI;
    let v = |p: [f32; 3]| DVec3::from_array(p.map(f64::from));
    // Forward is across the hip line and the spine.
    let forward = |right_hip: DVec3, left_hip: DVec3, spine: DVec3| {
        (left_hip - right_hip).cross(spine).normalize()
    };
    let heading = |d: DVec3| d.x.atan2(d.z);
    let sk = choreo_motion::Skeleton::h36m();
    let rest = |j: usize| v(sk.joints()[j].offset);
    let rest_forward = forward(rest(h36m::RHIP), rest(h36m::LHIP), rest(h36m::SPINE));
    let clips = [
        ("deepmimic/humanoid3d_spin.txt", 90.0),
        ("deepmimic/humanoid3d_cartwheel.txt", 45.0),
        ("deepmimic/humanoid3d_spinkick.txt", 90.0),
        ("bvh/01_01.bvh", 90.0),
        ("bvh/Boxing_Toes.bvh", 90.0),
    ];
    for (name, must_turn) in clips {
        let clip = to_h36m(&io::read(&choreo_testdata::path(name)).unwrap()).unwrap();
        let b = bvh::parse(&io::bvh_write::to_string(&clip).unwrap()).unwrap();
        let per_frame: usize = b.joints.iter().map(|j| j.channels.len()).sum();
        let (mut worst, mut turned) = (0.0f64, 0.0f64);
        for (t, c) in b.values.chunks_exact(per_frame).enumerate() {
            let root: DQuat = channel_rotation(&b.joints[0].channels, c);
            let f = clip.frame(t);
            let pelvis = forward(
                v(f[h36m::RHIP]) - v(f[h36m::HIP]),
                v(f[h36m::LHIP]) - v(f[h36m::HIP]),
                v(f[h36m::SPINE]) - v(f[h36m::HIP]),
            );
            // Heading only where the body is upright enough for it to mean something.
            if pelvis.y.abs() < 0.7 {
                let e = heading(root * rest_forward) - heading(pelvis);
                worst = worst.max(((e + PI).rem_euclid(2.0 * PI) - PI).abs());
            }
            turned = turned.max((root * rest_forward).angle_between(rest_forward));
        }
        eprintln!(
            "{name}: root heading within {:.2} deg of the pelvis; root turned up to {:.0} deg",
            worst.to_degrees(),
            turned.to_degrees()
        );
        assert!(
            worst.to_degrees() < 5.0,
            "{name}: {:.1} deg",
            worst.to_degrees()
        );
        assert!(
            turned.to_degrees() >= must_turn,
            "{name}: the root never turned"
        );
    }
}

/// No twist builds up along a limb: each joint's BVH rotation turns its bone from the rest
/// direction to the observed one without spinning about it (positions do not say how a bone
/// is twisted, so a skinned character must not get candy-wrapper forearms from the writer).
#[test]
fn bvh_rotations_carry_no_twist_about_the_bone() {
    use glam::DVec3;
    for name in [
        "bvh/01_01.bvh",
        "bvh/Boxing_Toes.bvh",
        "deepmimic/humanoid3d_dance_a.txt",
        "deepmimic/humanoid3d_spinkick.txt",
    ] {
        let clip = to_h36m(&io::read(&choreo_testdata::path(name)).unwrap()).unwrap();
        let text =
            io::bvh_write::to_string(&resample::resample(&clip, Fps::new(24.0).unwrap())).unwrap();
        let b = bvh::parse(&text).unwrap();
        let per_frame: usize = b.joints.iter().map(|j| j.channels.len()).sum();
        // (first channel, channels, bone direction at rest) of every joint aiming one bone.
        let mut aims = Vec::new();
        let mut at = 0;
        for (i, j) in b.joints.iter().enumerate() {
            let kids: Vec<&bvh::BvhJoint> =
                b.joints.iter().filter(|c| c.parent == Some(i)).collect();
            if let [c] = kids.as_slice() {
                let dir = DVec3::from_array(c.offset);
                if j.parent.is_some() && dir.length() > 1e-9 {
                    aims.push((j.name.clone(), at, &j.channels, dir.normalize()));
                }
            }
            at += j.channels.len();
        }
        assert!(aims.len() >= 10, "{name}: {} aiming joints", aims.len());
        let mut worst = (0.0f64, String::new());
        for frame in b.values.chunks_exact(per_frame) {
            for (joint, at, channels, axis) in &aims {
                let q = channel_rotation(channels, &frame[*at..*at + channels.len()]);
                // Swing-twist: the twist is the part of q about the bone's axis.
                let along = DVec3::new(q.x, q.y, q.z).dot(*axis);
                let twist = (2.0 * along.atan2(q.w)).abs();
                let twist = twist.min(2.0 * std::f64::consts::PI - twist).to_degrees();
                if twist > worst.0 {
                    worst = (twist, joint.clone());
                }
            }
        }
        eprintln!("{name}: largest twist {:.2} deg ({})", worst.0, worst.1);
        assert!(
            worst.0 < 1.0,
            "{name}: {} twisted {:.1} deg",
            worst.1,
            worst.0
        );
    }
}

/// Euler curves follow the rotation: between two frames no channel of any joint jumps by more
/// than 30 degrees beyond what the joint actually turns (gimbal lock makes the outer two
/// angles of an Euler triple trade off wildly while the rotation hardly moves).
#[test]
fn bvh_euler_channels_do_not_jump_near_gimbal_lock() {
    let clips = all_clips();
    for path in &clips {
        let name = path.file_name().unwrap().to_string_lossy();
        let clip = to_h36m(&io::read(path).unwrap()).unwrap();
        let text =
            io::bvh_write::to_string(&resample::resample(&clip, Fps::new(24.0).unwrap())).unwrap();
        let b = bvh::parse(&text).unwrap();
        let per_frame: usize = b.joints.iter().map(|j| j.channels.len()).sum();
        let frames: Vec<&[f64]> = b.values.chunks_exact(per_frame).collect();
        let mut jumps = Vec::new();
        let mut at = 0;
        for j in &b.joints {
            let n = j.channels.len();
            let rot = n - 3;
            for (t, w) in frames.windows(2).enumerate() {
                let (a, c) = (&w[0][at..at + n], &w[1][at..at + n]);
                let turned = channel_rotation(&j.channels, a)
                    .angle_between(channel_rotation(&j.channels, c))
                    .to_degrees();
                let moved = (rot..n).map(|k| (c[k] - a[k]).abs()).fold(0.0, f64::max);
                if moved > 30.0 && moved > 3.0 * turned {
                    jumps.push((t, j.name.clone(), moved, turned));
                }
            }
            at += n;
        }
        assert!(jumps.is_empty(), "{name}: {jumps:?}");
    }
}

/// Real people's knees bend forwards and no limb folds flat: the hinge fix-ups leave
/// captured motion alone.
#[test]
fn captured_knees_never_count_as_bent_backwards() {
    let clips = all_clips();
    let mut frames = 0;
    for path in &clips {
        let h = to_h36m(&io::read(path).unwrap()).unwrap();
        let (_, turned) = choreo_motion::rigid::knees_forward(&h).unwrap();
        let (_, opened) = choreo_motion::rigid::limit_flexion(&h).unwrap();
        frames += h.num_frames();
        assert_eq!((turned, opened), (0, 0), "{}", path.display());
    }
    assert!(frames > 3000, "{frames} frames");
}

#[test]
fn malformed_real_bvh_names_the_line() {
    let text = std::fs::read_to_string(bvh_path("01_01.bvh")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let first_frame = lines
        .iter()
        .position(|l| l.starts_with("Frame Time"))
        .unwrap()
        + 1;
    let edit = |line: usize, new: &str| -> String {
        let mut l = lines.clone();
        l[line] = new;
        l.join("\n")
    };
    let fail = |t: &str| match bvh::parse(t) {
        Ok(_) => panic!("a corrupted file parsed"),
        Err(e) => e,
    };

    // Truncated in the middle of the motion data.
    let cut = lines[..first_frame + 100].join("\n");
    assert!(matches!(
        fail(&cut),
        bvh::BvhError::Truncated {
            declared: 2752,
            found: 100,
            ..
        }
    ));
    // Truncated inside the hierarchy.
    let cut = lines[..50].join("\n");
    assert!(matches!(fail(&cut), bvh::BvhError::UnexpectedEof { .. }));
    // A frame with one value missing.
    let short: Vec<&str> = lines[first_frame + 7].split_whitespace().skip(1).collect();
    let e = fail(&edit(first_frame + 7, &short.join(" ")));
    assert_eq!(
        e,
        bvh::BvhError::ChannelCount {
            line: first_frame + 8,
            found: 95,
            expected: 96
        }
    );
    assert!(
        e.to_string()
            .starts_with(&format!("line {}:", first_frame + 8))
    );
    // NaN in a frame.
    let mut tokens: Vec<&str> = lines[first_frame + 3].split_whitespace().collect();
    tokens[3] = "NaN";
    let nan = tokens.join(" ");
    assert!(
        matches!(fail(&edit(first_frame + 3, &nan)), bvh::BvhError::NonFinite { line, .. } if line == first_frame + 4)
    );
    // Unknown keyword in the hierarchy.
    assert!(lines[8].contains("CHANNELS"));
    let kw = lines[8].replace("CHANNELS", "CHANELS");
    assert!(matches!(
        fail(&edit(8, &kw)),
        bvh::BvhError::UnknownKeyword { line: 9, .. }
    ));
    // And through the file API the error names the file.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.bvh");
    std::fs::write(&p, edit(8, &kw)).unwrap();
    let e = io::read(&p).unwrap_err();
    assert!(matches!(e, MotionError::Bvh { .. }));
    assert!(
        e.to_string().contains("bad.bvh") && e.to_string().contains("line 9"),
        "{e}"
    );
}

#[test]
fn quantizer_round_trip_on_real_clips() {
    // Fit on every clip's root-relative poses at 24 fps, as the training corpus would.
    let clips = all_clips();
    let mut data: Vec<f32> = Vec::new();
    for path in &clips {
        let h = resample::resample(
            &to_h36m(&io::read(path).unwrap()).unwrap(),
            Fps::new(24.0).unwrap(),
        );
        let (_, poses) = pose::to_root_relative(&h).unwrap();
        data.extend(poses.iter().flatten());
    }
    let q = Quantizer::fit(&data, pose::POSE_DIMS, 300, 0.05).unwrap();
    let e = q.round_trip_error(&data).unwrap();
    let widest = (0..q.dims()).map(|d| q.bin_width(d)).fold(0.0, f32::max);
    eprintln!(
        "Quantizer 300 bins, margin 5%, {} frames: per-coordinate mean {:.3} mm, max {:.3} mm; per-joint mean {:.3} mm, max {:.3} mm; widest bin {:.3} mm",
        data.len() / pose::POSE_DIMS,
        e.mean_abs * 1e3,
        e.max_abs * 1e3,
        e.mean_point.unwrap() * 1e3,
        e.max_point.unwrap() * 1e3,
        widest * 1e3
    );
    assert!(e.max_abs <= f64::from(widest) / 2.0 + 1e-6);
    assert!(e.mean_point.unwrap() < 0.01, "mean joint error under 1 cm");
}
