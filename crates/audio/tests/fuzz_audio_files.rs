//! Stable-Rust fuzz harness for the audio front end (containers and codecs through symphonia
//! and the Opus adapter): seeded mutations of short real files of every format the fixtures
//! hold (WAV 16-bit and 6-channel, FLAC, AIFF, MP3, Ogg Vorbis, Ogg Opus), each decoded with
//! `decode::load`. A panic is a bug; an error must name the file; decoded samples must be
//! finite. `CHOREO_FUZZ_SECS=N` runs for N seconds.

mod common;

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::Instant;

use choreo_audio::decode;
use choreo_testdata::mutate::{Rng, budget, mutate};
use common::run_oracle;

#[test]
fn audio_decoding_never_panics_on_mutated_files() {
    let dir = tempfile::tempdir().unwrap();
    let fx = dir.path().join("fixtures");
    run_oracle("audio_fixtures.py", &[fx.display().to_string()]);
    // The first 24 KB of each file (headers and the first packets, quick to decode).
    let seeds: Vec<(String, Vec<u8>)> = [
        "clicks_120bpm_8k.wav",
        "clicks_120bpm_6ch.wav",
        "clicks_120bpm_96k.flac",
        "clicks_120bpm.aiff",
        "clicks_120bpm_stereo.mp3",
        "clicks_120bpm.ogg",
        "clicks_120bpm.opus",
    ]
    .iter()
    .map(|name| {
        let mut bytes = std::fs::read(fx.join(name)).unwrap();
        bytes.truncate(24 << 10);
        let ext = name.rsplit('.').next().unwrap().to_string();
        (ext, bytes)
    })
    .collect();
    for (ext, bytes) in &seeds {
        let p = dir.path().join(format!("seed.{ext}"));
        std::fs::write(&p, bytes).unwrap();
        assert!(decode::load(&p).is_ok(), "the cut {ext} seed decodes");
    }
    let (max_inputs, secs) = budget(1500);
    let start = Instant::now();
    let mut rng = Rng(0xA076_1D64_78BD_642F);
    let (mut runs, mut decoded) = (0usize, 0usize);
    while runs < max_inputs && secs.is_none_or(|b| start.elapsed() < b) {
        let (ext, seed) = &seeds[rng.below(seeds.len())];
        let input = mutate(&mut rng, seed);
        let path = dir.path().join(format!("input.{ext}"));
        std::fs::write(&path, &input).unwrap();
        match catch_unwind(AssertUnwindSafe(|| decode::load(&path))) {
            Ok(Ok(a)) => {
                decoded += 1;
                assert!(
                    a.samples.iter().all(|s| s.is_finite()),
                    "input {runs} ({ext})"
                );
            }
            Ok(Err(e)) => assert!(e.to_string().contains("input."), "input {runs}: {e}"),
            Err(_) => {
                std::fs::copy(&path, dir.path().join(format!("crash-{runs}.{ext}"))).unwrap();
                panic!("input {runs} ({ext}) panicked");
            }
        }
        runs += 1;
    }
    eprintln!(
        "audio file fuzz harness: {runs} inputs in {:.1} s, {decoded} still decoded, no panic",
        start.elapsed().as_secs_f64()
    );
    assert!(
        decoded > 0 && decoded < runs,
        "mutations should hit both paths"
    );
}
