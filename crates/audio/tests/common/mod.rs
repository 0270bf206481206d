//! Shared helpers for the end-to-end tests: excerpts of real music and the librosa oracle.

#![allow(dead_code)]

use std::path::Path;

use choreo_audio::Audio;

/// `audio` from `start_s` for `len_s` seconds (clamped to the signal).
pub fn excerpt(audio: &Audio, start_s: f64, len_s: f64) -> Audio {
    let sr = f64::from(audio.sample_rate);
    let a = ((start_s * sr) as usize).min(audio.samples.len());
    let b = (((start_s + len_s) * sr) as usize).min(audio.samples.len());
    Audio {
        samples: audio.samples[a..b].to_vec(),
        sample_rate: audio.sample_rate,
    }
}

/// Writes raw little-endian f32 samples (the oracle's input format).
pub fn write_f32(path: &Path, samples: &[f32]) {
    let bytes: Vec<u8> = samples.iter().flat_map(|s| s.to_le_bytes()).collect();
    std::fs::write(path, bytes).unwrap();
}

/// Runs `tools/oracles/<script>` with `args`; panics with its stderr on failure.
pub fn run_oracle(script: &str, args: &[String]) {
    if let Err(e) = choreo_testdata::oracle::run(script, args) {
        panic!("{e}");
    }
}

/// One array of an npz written by the oracle, with its shape.
pub fn npz_f32(path: &Path, name: &str) -> (Vec<f32>, Vec<u64>) {
    let mut npz = npyz::npz::NpzArchive::open(path).unwrap();
    let arr = npz
        .by_name(name)
        .unwrap()
        .unwrap_or_else(|| panic!("{}: no array {name}", path.display()));
    let shape = arr.shape().to_vec();
    (arr.into_vec::<f32>().unwrap(), shape)
}

pub fn npz_i64(path: &Path, name: &str) -> Vec<i64> {
    let mut npz = npyz::npz::NpzArchive::open(path).unwrap();
    let arr = npz.by_name(name).unwrap().unwrap();
    arr.into_vec::<i64>().unwrap()
}

pub fn npz_f64(path: &Path, name: &str) -> Vec<f64> {
    let mut npz = npyz::npz::NpzArchive::open(path).unwrap();
    let arr = npz.by_name(name).unwrap().unwrap();
    arr.into_vec::<f64>().unwrap()
}

/// Pearson correlation.
pub fn correlation(a: &[f32], b: &[f32]) -> f64 {
    let n = a.len().min(b.len()) as f64;
    let ma = a.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
    let mb = b.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        let (x, y) = (f64::from(*x) - ma, f64::from(*y) - mb);
        sab += x * y;
        saa += x * x;
        sbb += y * y;
    }
    sab / (saa * sbb).sqrt()
}

/// Fraction of beats that agree within `tol` frames (one-to-one, over the longer list).
pub fn beat_agreement(a: &[usize], b: &[i64], tol: i64) -> f64 {
    let (mut i, mut j, mut m) = (0, 0, 0);
    while i < a.len() && j < b.len() {
        let d = a[i] as i64 - b[j];
        if d.abs() <= tol {
            m += 1;
            i += 1;
            j += 1;
        } else if d < 0 {
            i += 1;
        } else {
            j += 1;
        }
    }
    let n = a.len().max(b.len());
    if n == 0 { 1.0 } else { m as f64 / n as f64 }
}

/// A synthetic test song: a chord with a kick-like click every `60/bpm` s and a slow sweep.
pub fn synthetic_song(bpm: f64, secs: f64) -> Audio {
    choreo_audio::synth::click_song(bpm, secs)
}
