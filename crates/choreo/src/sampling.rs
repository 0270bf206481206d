//! How a model is meant to be sampled, kept beside its weights in `sampling.json`: today the
//! classifier-free music guidance that `choreo generate` uses when none is asked for. Only a
//! model trained with music dropout has a "no music" branch worth guiding against, so the
//! default is 1 (off) and a model folder without the file gets it; a recipe's `[sampling]`
//! table writes the file when the model is exported.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::ChoreoError;

/// The file name inside a model folder.
pub const FILE: &str = "sampling.json";

/// Sampling settings a model folder recommends.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SamplingDefaults {
    /// Classifier-free music guidance weight (1: the model as trained; see
    /// [`choreo_model::Sampler::generate_guided`]).
    pub music_guidance: f32,
}

impl Default for SamplingDefaults {
    fn default() -> Self {
        SamplingDefaults {
            music_guidance: 1.0,
        }
    }
}

impl SamplingDefaults {
    /// Reads `dir/sampling.json`; the defaults when the folder has none.
    pub fn load(dir: &Path) -> Result<Self, ChoreoError> {
        let path = dir.join(FILE);
        let bad = |message: String| ChoreoError::ModelFile {
            path: path.clone(),
            message,
        };
        let text = match std::fs::read_to_string(&path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Self::default()),
            Err(e) => return Err(bad(e.to_string())),
        };
        let s: Self = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        s.validate().map_err(bad)?;
        Ok(s)
    }

    /// Writes `dir/sampling.json` (atomically).
    pub fn save(&self, dir: &Path) -> Result<(), ChoreoError> {
        let path = dir.join(FILE);
        self.validate().map_err(|message| ChoreoError::ModelFile {
            path: path.clone(),
            message,
        })?;
        let mut json = serde_json::to_vec_pretty(self).map_err(|e| ChoreoError::ModelFile {
            path: path.clone(),
            message: e.to_string(),
        })?;
        json.push(b'\n');
        choreo_atomic::write(&path, &json).map_err(|e| ChoreoError::ModelFile {
            path: path.clone(),
            message: e.to_string(),
        })
    }

    fn validate(&self) -> Result<(), String> {
        let g = self.music_guidance;
        if g.is_finite() && (0.0..=choreo_model::sample::MAX_GUIDANCE).contains(&g) {
            Ok(())
        } else {
            Err(format!(
                "music_guidance {g} must be in 0..={}",
                choreo_model::sample::MAX_GUIDANCE
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_folder_without_the_file_samples_the_model_as_trained() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(
            SamplingDefaults::load(dir.path()).unwrap().music_guidance,
            1.0
        );
        let s = SamplingDefaults {
            music_guidance: 3.0,
        };
        s.save(dir.path()).unwrap();
        assert_eq!(SamplingDefaults::load(dir.path()).unwrap(), s);
        for (text, needle) in [
            ("{\"music_guidance\": 40}", "music_guidance 40"),
            ("{\"music_guidance\": 2, \"temp\": 1}", "unknown field"),
            ("{not json", "key must be a string"),
        ] {
            std::fs::write(dir.path().join(FILE), text).unwrap();
            let err = SamplingDefaults::load(dir.path()).unwrap_err().to_string();
            assert!(err.contains(FILE) && err.contains(needle), "{err}");
        }
        assert!(
            SamplingDefaults {
                music_guidance: f32::NAN
            }
            .save(dir.path())
            .is_err()
        );
    }
}
