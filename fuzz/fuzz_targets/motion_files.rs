//! Fuzz target for the NPY, NPZ and JSON motion readers (`choreo_motion::io::read`): the
//! first byte picks the format, the rest is the file. Any bytes must give a valid motion or
//! an error, never a panic.
//!
//! Run: `cd fuzz && ./make-corpus && cargo +nightly fuzz run motion_files corpus/motion_files`
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some(path) = choreo_fuzz::write_input(&["npy", "npz", "json"], data) else {
        return;
    };
    if let Ok(m) = choreo_motion::io::read(&path) {
        assert!(m.num_frames() > 0 && m.num_joints() > 0);
        assert!(m.positions().iter().flatten().all(|v| v.is_finite()));
    }
});
