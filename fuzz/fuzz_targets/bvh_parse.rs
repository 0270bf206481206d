//! Fuzz target for the BVH reader: any bytes must give a BVH or an error, never a panic; a
//! BVH that converts to a motion must also survive the writer and re-read.
//!
//! Run: `cd fuzz && cargo +nightly fuzz run bvh_parse -- -max_total_time=600`
//! (seed corpus: `scripts`-free, put real files in `fuzz/corpus/bvh_parse/`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Err(e) = choreo_motion::io::bvh::fuzz_one(data) {
        panic!("{e}");
    }
});
