//! Writing [`SongFeatures`] as a NumPy `.npz` archive (atomically).
//!
//! Arrays: `mfcc` (T, 13) f32, `mfcc_delta` (T, 13) f32, `mfcc26` (T, 26) f32, `onset` (T,) f32,
//! `beat_flags` (T,) u8, `beat_frames` (B,) i64, `beat_times` (B,) f64 seconds,
//! `downbeat_times` (D,) f64 seconds (empty unless the tracker finds bars), `fps` () f64,
//! `tempo_bpm` () f64. Load with `np.load("feats.npz")`.

use std::io::Cursor;
use std::path::Path;

use npyz::WriterBuilder;
use npyz::npz::NpzWriter;

use crate::AudioError;
use crate::features::SongFeatures;
use crate::wav::write_atomic;

fn put<T: npyz::AutoSerialize + Clone>(
    npz: &mut NpzWriter<Cursor<Vec<u8>>>,
    name: &str,
    shape: &[u64],
    data: &[T],
) -> std::io::Result<()> {
    let mut w = npz
        .array::<T>(name, crate::npz_entry())?
        .default_dtype()
        .shape(shape)
        .begin_nd()?;
    w.extend(data.iter().cloned())?;
    w.finish()
}

/// Writes `f` to `path` (temporary sibling + rename).
pub fn write_npz(path: &Path, f: &SongFeatures) -> Result<(), AudioError> {
    let werr = |source| AudioError::Write {
        path: path.to_path_buf(),
        source,
    };
    let t = f.num_frames as u64;
    let bytes = (|| -> std::io::Result<Vec<u8>> {
        let mut npz = NpzWriter::new(Cursor::new(Vec::new()));
        let mfcc: Vec<f32> = f.mfcc.iter().flatten().copied().collect();
        let delta: Vec<f32> = f.mfcc_delta.iter().flatten().copied().collect();
        let both: Vec<f32> = (0..f.num_frames).flat_map(|k| f.mfcc26(k)).collect();
        let flags: Vec<u8> = f.beat_flags().iter().map(|&b| u8::from(b)).collect();
        let frames: Vec<i64> = f.beat_frames.iter().map(|&b| b as i64).collect();
        put(&mut npz, "mfcc", &[t, 13], &mfcc)?;
        put(&mut npz, "mfcc_delta", &[t, 13], &delta)?;
        put(&mut npz, "mfcc26", &[t, 26], &both)?;
        put(&mut npz, "onset", &[t], &f.onset)?;
        put(&mut npz, "beat_flags", &[t], &flags)?;
        put(&mut npz, "beat_frames", &[frames.len() as u64], &frames)?;
        put(
            &mut npz,
            "beat_times",
            &[f.beat_times.len() as u64],
            &f.beat_times,
        )?;
        put(
            &mut npz,
            "downbeat_times",
            &[f.downbeat_times.len() as u64],
            &f.downbeat_times,
        )?;
        put(&mut npz, "fps", &[], &[f.fps])?;
        put(&mut npz, "tempo_bpm", &[], &[f.tempo_bpm])?;
        let cursor = npz.zip_writer().finish().map_err(std::io::Error::other)?;
        Ok(cursor.into_inner())
    })()
    .map_err(werr)?;
    write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npz_round_trips() {
        let f = SongFeatures {
            fps: 24.0,
            num_frames: 3,
            mfcc: vec![[1.0; 13], [2.0; 13], [3.0; 13]],
            mfcc_delta: vec![[0.5; 13]; 3],
            onset: vec![0.0, 1.5, 0.25],
            tempo_bpm: 120.0,
            beat_times: vec![0.04],
            beat_frames: vec![1],
            downbeat_times: vec![0.04],
        };
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.npz");
        write_npz(&p, &f).unwrap();
        let mut npz = npyz::npz::NpzArchive::open(&p).unwrap();
        let m = npz.by_name("mfcc26").unwrap().unwrap();
        assert_eq!(m.shape(), &[3, 26]);
        let v: Vec<f32> = m.into_vec().unwrap();
        assert_eq!(v[26], 2.0);
        assert_eq!(v[26 + 13], 0.5);
        let flags: Vec<u8> = npz
            .by_name("beat_flags")
            .unwrap()
            .unwrap()
            .into_vec()
            .unwrap();
        assert_eq!(flags, vec![0, 1, 0]);
        let downbeats: Vec<f64> = npz
            .by_name("downbeat_times")
            .unwrap()
            .unwrap()
            .into_vec()
            .unwrap();
        assert_eq!(downbeats, vec![0.04]);
    }
}
