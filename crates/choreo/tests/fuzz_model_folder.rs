//! Stable-Rust fuzz harness for model folders: seeded mutations of the shipped model's
//! `config.json` and `preprocessing.json`, each loaded with `Dancer::load` (parse, validate,
//! the resource budget, the weights' shapes, the sampler). A panic is a bug, and so is a
//! mutated folder that loads into a model whose settings are outside the budget.
//! `CHOREO_FUZZ_SECS=N` runs for N seconds.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;
use std::time::Instant;

use choreo::{Dancer, ModelSource, Precision};
use choreo_testdata::mutate::{Rng, budget, mutate};

#[test]
fn model_folders_never_panic_when_their_json_is_mutated() {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/default");
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("model");
    std::fs::create_dir(&model).unwrap();
    for f in ["config.json", "preprocessing.json", "weights.safetensors"] {
        std::fs::copy(shipped.join(f), model.join(f)).unwrap();
    }
    let load = || Dancer::load(&ModelSource::Dir(model.clone()), Precision::F32);
    assert!(load().is_ok(), "the unmutated copy loads");
    let seeds: Vec<(&str, Vec<u8>)> = ["config.json", "preprocessing.json"]
        .into_iter()
        .map(|f| (f, std::fs::read(model.join(f)).unwrap()))
        .collect();
    let (max_inputs, secs) = budget(300);
    let start = Instant::now();
    let mut rng = Rng(0x94D0_49BB_1331_11EB);
    let (mut runs, mut loaded) = (0usize, 0usize);
    while runs < max_inputs && secs.is_none_or(|b| start.elapsed() < b) {
        let (file, seed) = &seeds[rng.below(seeds.len())];
        let input = mutate(&mut rng, seed);
        std::fs::write(model.join(file), &input).unwrap();
        match catch_unwind(AssertUnwindSafe(load)) {
            Ok(Ok(d)) => {
                loaded += 1;
                assert!(
                    choreo_limits::MODEL_FPS.contains(&d.fps()),
                    "input {runs} ({file}): fps {}",
                    d.fps()
                );
            }
            Ok(Err(e)) => assert!(!e.to_string().is_empty()),
            Err(_) => panic!(
                "input {runs} ({file}) panicked:\n{}",
                String::from_utf8_lossy(&input)
            ),
        }
        std::fs::write(model.join(file), seed).unwrap();
        runs += 1;
    }
    eprintln!(
        "model folder fuzz harness: {runs} inputs in {:.1} s, {loaded} still loaded, no panic",
        start.elapsed().as_secs_f64()
    );
    assert!(
        loaded > 0 && loaded < runs,
        "mutations should hit both paths"
    );
}
