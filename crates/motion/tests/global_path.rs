//! The foot-anchored global path on real mocap whose root path is known (CMU 01_01 / 01_03,
//! Boxing_Toes and the 15 DeepMimic clips, fetched by `scripts/fetch-test-data`): put on one
//! spot as a sampled dance is, how well is the true root path recovered, against a fixed root
//! and a constant mean velocity fitted on the other clips?

use choreo_motion::contact;
use choreo_motion::path::{self, PathGuess, PathParams};
use choreo_motion::{Fps, Motion, filter, io, resample, retarget};

/// Every clip as the corpus prepares it: H36M, HP-filtered (lambda 1), 24 fps.
fn clips() -> Vec<(String, Motion)> {
    let mut files: Vec<_> = ["01_01.bvh", "01_03.bvh", "Boxing_Toes.bvh"]
        .iter()
        .map(|n| choreo_testdata::path(&format!("bvh/{n}")))
        .collect();
    files.extend(choreo_testdata::files("deepmimic", "txt"));
    files
        .iter()
        .map(|f| {
            let m = io::read(f).expect("read");
            let m = retarget::to_h36m(&m).expect("retarget");
            let m = filter::hp_filter_motion(&m, filter::DEFAULT_LAMBDA);
            let m = resample::resample(&m, Fps::new(24.0).unwrap());
            let name = f.file_stem().unwrap().to_string_lossy().into_owned();
            (name, m)
        })
        .collect()
}

/// Mean horizontal speed (m/s) of the ankles while they are on the floor by height alone.
fn skating(m: &Motion) -> f64 {
    contact::foot_stats(m).unwrap().foot_skating
}

#[test]
fn the_anchored_path_recovers_real_root_motion_better_than_a_fixed_root_or_a_mean_velocity() {
    let clips = clips();
    let window = 96; // 4 s at 24 fps; shorter clips use their whole length
    let mut totals = [0.0f32; 3];
    let mut wins = 0;
    println!(
        "{:<28} {:>6} {:>8} {:>8} {:>8}   skate fixed -> anchored (truth)",
        "clip", "frames", "fixed", "meanvel", "anchored"
    );
    for (i, (name, m)) in clips.iter().enumerate() {
        let others: Vec<&Motion> = clips
            .iter()
            .enumerate()
            .filter(|(k, _)| *k != i)
            .map(|(_, (_, m))| m)
            .collect();
        let (forward, sideways) = path::mean_body_velocity(&others);
        let w = window.min(m.num_frames());
        let errors = [
            PathGuess::Fixed,
            PathGuess::ConstantVelocity { forward, sideways },
            PathGuess::Anchored(PathParams::default()),
        ]
        .map(|g| path::trajectory_error(m, g, w).unwrap().mean_m);
        let spot = path::on_one_spot(m).unwrap();
        let (anchored, _) = path::anchor_path(&spot, &PathParams::default()).unwrap();
        println!(
            "{name:<28} {:>6} {:>8.3} {:>8.3} {:>8.3}   {:.3} -> {:.3} ({:.3})",
            m.num_frames(),
            errors[0],
            errors[1],
            errors[2],
            skating(&spot),
            skating(&anchored),
            skating(m)
        );
        for (t, e) in totals.iter_mut().zip(errors) {
            *t += e / clips.len() as f32;
        }
        wins += usize::from(errors[2] < errors[0].min(errors[1]));
    }
    println!(
        "mean over {} clips: fixed {:.3} m, mean velocity {:.3} m, anchored {:.3} m; anchored best on {wins}",
        clips.len(),
        totals[0],
        totals[1],
        totals[2]
    );
    assert!(totals[2] < 0.7 * totals[0].min(totals[1]), "{totals:?}");
    assert!(wins * 3 >= clips.len() * 2, "anchored best on only {wins}");
}
