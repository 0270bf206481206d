//! Fuzz target for the audio front end (`choreo_audio::decode::load`: symphonia's containers
//! and codecs, the Opus adapter, the header checks before them): the first byte picks the
//! extension, the rest is the file. Any bytes must decode to finite samples or give an error
//! that names the file, never a panic.
//!
//! Run: `cd fuzz && ./make-corpus && cargo +nightly fuzz run audio_decode corpus/audio_decode`
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let exts = ["wav", "flac", "aiff", "mp3", "ogg", "opus", "webm"];
    let Some(path) = choreo_fuzz::write_input(&exts, data) else {
        return;
    };
    match choreo_audio::decode::load(&path) {
        Ok(a) => assert!(a.samples.iter().all(|s| s.is_finite())),
        Err(e) => assert!(e.to_string().contains("input."), "{e}"),
    }
});
