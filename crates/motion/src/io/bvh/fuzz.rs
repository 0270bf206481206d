//! The BVH round trip that fuzzing drives: parse, convert, write with choreo's writer, re-read.
//!
//! Kept apart from the forward kinematics (`fk.rs`) because it exercises the whole reader and
//! writer, not one step; `fuzz/fuzz_targets/bvh_parse.rs` (`cargo fuzz`) and
//! `tests/fuzz_bvh.rs` (stable Rust, seeded mutations of the real files) both call
//! [`fuzz_one`].

use super::parse;

/// Fuzzing entry point (used by `fuzz/` and `tests/fuzz_bvh.rs`): parses arbitrary bytes,
/// converts, writes the result with choreo's BVH writer and re-reads it. Any panic inside is a
/// bug; `Err` means choreo wrote a BVH it cannot read back, also a bug. Input that is simply
/// invalid returns `Ok`.
#[doc(hidden)]
pub fn fuzz_one(data: &[u8]) -> Result<(), String> {
    let Ok(text) = std::str::from_utf8(data) else {
        return Ok(());
    };
    let Ok(bvh) = parse(text) else {
        return Ok(());
    };
    let Ok(motion) = bvh.to_motion() else {
        return Ok(());
    };
    let Ok(out) = crate::io::bvh_write::to_string(&motion) else {
        return Ok(());
    };
    match parse(&out) {
        Ok(back) if back.num_frames() == motion.num_frames() => Ok(()),
        Ok(back) => Err(format!(
            "re-read {} frames of {}",
            back.num_frames(),
            motion.num_frames()
        )),
        Err(e) => Err(format!("choreo's own BVH does not re-read: {e}")),
    }
}
