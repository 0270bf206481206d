//! Fuzz target for model folders (`choreo::Dancer::load`: `config.json` and
//! `preprocessing.json` parsing, validation, the resource budget, the weights' shapes): the
//! first byte picks which of the two files the rest replaces in a copy of the shipped model.
//! Any bytes must load a model within the budget or give an error, never a panic.
//!
//! Run: `cd fuzz && ./make-corpus && cargo +nightly fuzz run model_folder corpus/model_folder`
#![no_main]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use choreo::{Dancer, ModelSource, Precision};
use libfuzzer_sys::fuzz_target;

const FILES: [&str; 2] = ["config.json", "preprocessing.json"];

/// A copy of the shipped model in the scratch folder.
fn model() -> &'static PathBuf {
    static MODEL: OnceLock<PathBuf> = OnceLock::new();
    MODEL.get_or_init(|| {
        let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/default");
        let dir = choreo_fuzz::scratch().path().join("model");
        std::fs::create_dir_all(&dir).expect("scratch model folder");
        for f in FILES.iter().chain(&["weights.safetensors"]) {
            std::fs::copy(shipped.join(f), dir.join(f)).expect("the shipped model copies");
        }
        dir
    })
}

fuzz_target!(|data: &[u8]| {
    let Some((&pick, bytes)) = data.split_first() else {
        return;
    };
    let dir = model();
    let file = FILES[usize::from(pick) % FILES.len()];
    let original = std::fs::read(dir.join(file)).expect("the copy is readable");
    std::fs::write(dir.join(file), bytes).expect("the copy is writable");
    let loaded = Dancer::load(&ModelSource::Dir(dir.clone()), Precision::F32);
    std::fs::write(dir.join(file), original).expect("the copy is writable");
    if let Ok(d) = loaded {
        assert!(choreo_limits::MODEL_FPS.contains(&d.fps()), "fps {}", d.fps());
    }
});
