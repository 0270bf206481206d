//! Stable-Rust fuzz harness for the binary and JSON motion readers (NPY, NPZ stored and
//! deflated, JSON): seeded mutations of files choreo itself wrote, each read back through
//! `io::read`. A panic is a bug; an error is the right answer to a broken file, and a file
//! that still reads must hold a valid motion. `CHOREO_FUZZ_SECS=N` runs for N seconds.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::Instant;

use choreo_motion::{Fps, Motion, Skeleton, io};
use choreo_testdata::mutate::{Rng, budget, mutate};

fn sample() -> Motion {
    let rest = Skeleton::h36m();
    let positions = (0..6)
        .flat_map(|t| {
            (0..17).map(move |j| [j as f32 * 0.01, 1.0 + t as f32 * 0.02, -(j as f32) * 0.03])
        })
        .collect();
    Motion::new(Fps::new(24.0).unwrap(), rest, positions).unwrap()
}

/// Seeds: the sample written by choreo in every readable binary/JSON format, plus a stored
/// (uncompressed) NPZ so mutations reach the arrays and not only the deflate stream.
fn seeds(dir: &std::path::Path) -> Vec<(&'static str, Vec<u8>)> {
    let m = sample();
    let mut out = Vec::new();
    for ext in ["npy", "npz", "json"] {
        let p = dir.join(format!("seed.{ext}"));
        io::write(&p, &m).unwrap();
        out.push((ext, std::fs::read(&p).unwrap()));
    }
    let stored = dir.join("stored.npz");
    {
        let npz = std::fs::read(dir.join("seed.npz")).unwrap();
        let mut src = zip::ZipArchive::new(std::io::Cursor::new(npz)).unwrap();
        let mut dst = zip::ZipWriter::new(std::fs::File::create(&stored).unwrap());
        for i in 0..src.len() {
            let mut f = src.by_index(i).unwrap();
            let name = f.name().to_string();
            let opts = zip::write::FileOptions::default()
                .compression_method(zip::CompressionMethod::Stored);
            dst.start_file(name, opts).unwrap();
            std::io::copy(&mut f, &mut dst).unwrap();
        }
        dst.finish().unwrap();
    }
    out.push(("npz", std::fs::read(&stored).unwrap()));
    out
}

#[test]
fn motion_readers_never_panic_on_mutated_files() {
    let dir = tempfile::tempdir().unwrap();
    let seeds = seeds(dir.path());
    for (ext, bytes) in &seeds {
        let p = dir.path().join(format!("check.{ext}"));
        std::fs::write(&p, bytes).unwrap();
        assert_eq!(io::read(&p).unwrap().num_frames(), 6, "{ext} seed reads");
    }
    let (max_inputs, secs) = budget(4000);
    let start = Instant::now();
    let mut rng = Rng(0xD1B5_4A32_D192_ED03);
    let (mut runs, mut read) = (0usize, 0usize);
    while runs < max_inputs && secs.is_none_or(|b| start.elapsed() < b) {
        let (ext, seed) = &seeds[rng.below(seeds.len())];
        let input = mutate(&mut rng, seed);
        let path = dir.path().join(format!("input.{ext}"));
        std::fs::write(&path, &input).unwrap();
        match catch_unwind(AssertUnwindSafe(|| io::read(&path))) {
            Ok(Ok(m)) => {
                read += 1;
                assert!(
                    m.num_frames() > 0 && m.num_joints() > 0,
                    "input {runs} ({ext})"
                );
                assert!(m.positions().iter().flatten().all(|v| v.is_finite()));
            }
            Ok(Err(e)) => {
                let said = e.to_string();
                assert!(
                    !said.is_empty() && said.len() < 2000,
                    "input {runs}: {said}"
                );
            }
            Err(_) => {
                let keep = dir.path().join(format!("crash-{runs}.{ext}"));
                std::fs::copy(&path, &keep).unwrap();
                panic!("input {runs} ({ext}) panicked; bytes: {input:?}");
            }
        }
        runs += 1;
    }
    eprintln!(
        "motion file fuzz harness: {runs} inputs in {:.1} s, {read} still read, no panic",
        start.elapsed().as_secs_f64()
    );
    assert!(read > 0 && read < runs, "mutations should hit both paths");
}
