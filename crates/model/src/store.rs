//! File helpers shared by checkpoints: atomic writes (via choreo-atomic) and named f32 matrices in safetensors.

use std::collections::HashMap;
use std::path::Path;

use safetensors::{Dtype, SafeTensors, tensor::TensorView};

use crate::ModelError;

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, fsync, rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ModelError> {
    choreo_atomic::write(path, bytes).map_err(|e| ModelError::io(path, e))
}

/// Serialises `(name, shape, values)` triples as f32 safetensors with string metadata.
pub fn to_safetensors(
    tensors: &[(String, [usize; 2], &[f32])],
    metadata: HashMap<String, String>,
    path: &Path,
) -> Result<Vec<u8>, ModelError> {
    let bytes: Vec<Vec<u8>> = tensors
        .iter()
        .map(|(_, _, v)| v.iter().flat_map(|x| x.to_le_bytes()).collect())
        .collect();
    let mut views = Vec::with_capacity(tensors.len());
    for ((name, shape, _), b) in tensors.iter().zip(&bytes) {
        let view =
            TensorView::new(Dtype::F32, shape.to_vec(), b).map_err(|e| ModelError::Weights {
                path: path.into(),
                message: format!("{name}: {e}"),
            })?;
        views.push((name.clone(), view));
    }
    safetensors::serialize(views, Some(metadata)).map_err(|e| ModelError::Weights {
        path: path.into(),
        message: e.to_string(),
    })
}

/// A parsed safetensors file.
pub struct TensorFile {
    bytes: Vec<u8>,
    path: std::path::PathBuf,
}

impl TensorFile {
    pub fn read(path: &Path) -> Result<TensorFile, ModelError> {
        let bytes = std::fs::read(path).map_err(|e| ModelError::io(path, e))?;
        SafeTensors::deserialize(&bytes).map_err(|e| ModelError::Weights {
            path: path.into(),
            message: e.to_string(),
        })?;
        Ok(TensorFile {
            bytes,
            path: path.into(),
        })
    }

    /// The f32 values of `name`, checked against `shape` and for finiteness.
    pub fn get(&self, name: &str, shape: [usize; 2]) -> Result<Vec<f32>, ModelError> {
        let err = |message: String| ModelError::Weights {
            path: self.path.clone(),
            message,
        };
        let st = SafeTensors::deserialize(&self.bytes).map_err(|e| err(e.to_string()))?;
        let t = st
            .tensor(name)
            .map_err(|_| err(format!("missing tensor {name}")))?;
        let n = shape[0] * shape[1];
        let dims: usize = t.shape().iter().product();
        if dims != n || t.shape().len() > 2 {
            return Err(err(format!(
                "{name}: shape {:?}, expected {shape:?}",
                t.shape()
            )));
        }
        let values: Vec<f32> = match t.dtype() {
            Dtype::F32 => t
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect(),
            other => return Err(err(format!("{name}: dtype {other:?}, expected F32"))),
        };
        if values.len() != n {
            return Err(err(format!("{name}: truncated data")));
        }
        if values.iter().any(|v| !v.is_finite()) {
            return Err(err(format!("{name}: contains NaN or infinity")));
        }
        Ok(values)
    }
}
