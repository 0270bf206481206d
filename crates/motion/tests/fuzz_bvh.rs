//! A stable-Rust fuzz harness for the BVH reader (the `cargo fuzz` target in `fuzz/` runs the
//! same `fuzz_one` under libFuzzer on nightly).
//!
//! Seeds are the real BVH files cut to 30 frames; each input is a seed with 1-4 random
//! mutations (digit swaps and sign flips that keep it valid, byte flips, inserted keywords/numbers/braces/line breaks, deleted or duplicated
//! spans, truncation). Deterministic for a seed. By default it runs a fixed number of inputs
//! (fast enough for CI); `CHOREO_FUZZ_SECS=N` runs for N seconds instead and prints the count.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::Instant;

use choreo_motion::io::bvh::fuzz_one;
use choreo_testdata::mutate::{Rng, budget};

const TOKENS: &[&str] = &[
    "{",
    "}",
    "ROOT x",
    "JOINT j",
    "End Site",
    "End",
    "OFFSET",
    "OFFSET 1 2",
    "CHANNELS",
    "CHANNELS 6",
    "CHANNELS 7",
    "CHANNELS 3 Xrotation",
    "Xposition",
    "Zrotation",
    "MOTION",
    "Frames:",
    "Frames: 0",
    "Frames: 18446744073709551616",
    "Frame Time:",
    "Frame Time: 0",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e308",
    "1e999",
    "-0",
    "0.0000001",
    "-",
    ".",
    "#",
    "//",
    "\r\n",
    "\n",
    "\t",
    " ",
    "\r",
    "__link",
    "HIERARCHY",
    "\u{feff}",
    "é",
];

fn seeds() -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    for name in ["01_01.bvh", "01_03.bvh", "Boxing_Toes.bvh"] {
        let text = std::fs::read_to_string(choreo_testdata::path(&format!("bvh/{name}"))).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        let header = lines
            .iter()
            .position(|l| l.starts_with("Frame Time"))
            .unwrap();
        let mut cut: Vec<String> = lines[..=header].iter().map(|s| s.to_string()).collect();
        for l in &mut cut {
            if l.starts_with("Frames:") {
                *l = "Frames: 30".into();
            }
        }
        cut.extend(lines[header + 1..header + 31].iter().map(|s| s.to_string()));
        out.push(cut.join("\n").into_bytes());
    }
    out
}

fn mutate(rng: &mut Rng, seed: &[u8]) -> Vec<u8> {
    let mut d = seed.to_vec();
    for _ in 0..1 + rng.below(4) {
        let at = rng.below(d.len() + 1);
        match rng.below(8) {
            // Digit swaps and sign flips keep the file valid, so FK and the writer see odd values.
            6 | 7 => {
                for _ in 0..1 + rng.below(16) {
                    let i = rng.below(d.len());
                    if d.get(i).is_some_and(u8::is_ascii_digit) {
                        d[i] = b'0' + rng.below(10) as u8;
                    } else if d.get(i) == Some(&b' ')
                        && d.get(i + 1).is_some_and(u8::is_ascii_digit)
                    {
                        d[i] = b'-';
                    }
                }
            }
            0 if !d.is_empty() => {
                let i = at.min(d.len() - 1);
                d[i] ^= 1 << rng.below(8);
            }
            1 | 2 => {
                let t = TOKENS[rng.below(TOKENS.len())].as_bytes();
                d.splice(at..at, t.iter().copied());
            }
            3 => {
                let end = (at + 1 + rng.below(64)).min(d.len());
                d.drain(at.min(end)..end);
            }
            4 => {
                let end = (at + 1 + rng.below(200)).min(d.len());
                let span: Vec<u8> = d[at.min(end)..end].to_vec();
                let to = rng.below(d.len() + 1);
                d.splice(to..to, span);
            }
            _ => d.truncate(at),
        }
    }
    d
}

#[test]
fn bvh_reader_never_panics_on_mutated_real_files() {
    let seeds = seeds();
    let (max_inputs, budget) = budget(3000);
    let start = Instant::now();
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let (mut runs, mut parsed) = (0usize, 0usize);
    // The unmodified seeds must parse and round-trip.
    for s in &seeds {
        fuzz_one(s).unwrap();
        assert!(choreo_motion::io::bvh::parse(std::str::from_utf8(s).unwrap()).is_ok());
    }
    while runs < max_inputs && budget.is_none_or(|b| start.elapsed() < b) {
        let seed = &seeds[rng.below(seeds.len())];
        let input = mutate(&mut rng, seed);
        let outcome = catch_unwind(AssertUnwindSafe(|| fuzz_one(&input)));
        match outcome {
            Ok(Ok(())) => {}
            Ok(Err(e)) => panic!("input {runs}: {e}\n{}", String::from_utf8_lossy(&input)),
            Err(_) => panic!(
                "input {runs} panicked:\n{}",
                String::from_utf8_lossy(&input)
            ),
        }
        if std::str::from_utf8(&input).is_ok_and(|t| choreo_motion::io::bvh::parse(t).is_ok()) {
            parsed += 1;
        }
        runs += 1;
    }
    eprintln!(
        "BVH fuzz harness: {runs} inputs in {:.1} s, {parsed} still valid BVH, no panic",
        start.elapsed().as_secs_f64()
    );
    assert!(
        parsed > 0 && parsed < runs,
        "mutations should hit both paths"
    );
}
